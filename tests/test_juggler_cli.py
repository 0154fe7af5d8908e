"""``drake-hoop juggle`` / ``sysid`` files and errors, and `run_demo`."""

import json

import numpy as np
import pytest

from drake_hoop.app.cli import main
from drake_hoop.app.juggler import run_demo


@pytest.mark.slow
@pytest.mark.parametrize("extra", [[], ["--layer", "hardware"],
                                   ["--restitution-true", "0.70", "--estimate-restitution"]],
                         ids=["ideal", "hardware", "estimate"])
def test_juggle_writes_json_npz_and_pngs(tmp_path, capsys, extra):
    assert main(["juggle", "--period", "0.2", "--periods", "5", *extra, "--out", str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    assert "done in" in printed and "tracking from impact" in printed
    report = json.loads((tmp_path / "juggle.json").read_text())
    assert {"t", "t_ref", "timing_error_s", "speed_error_m_s"} <= set(report["impacts"][0])
    assert report["tracking_from_impact"] is not None and report["tracking_from_impact"] <= 4
    lo, hi = report["piston_range_m"]
    assert -0.01 <= lo < hi <= 0.01
    with np.load(tmp_path / "juggle.npz") as data:
        assert data["x"].shape[1] == 4 and data["z"].shape[1] == 2 and data["r"].shape[1] == 2
        assert len(data["t"]) == len(data["j"]) == len(data["x"])
        # Each impact appears twice: just before and just after, at the same instant.
        for t_imp in data["impact_times"]:
            assert np.sum(data["t"] == t_imp) >= 2
    for name in ("juggle_tracking.png", "juggle_zoom.png", "juggle_piston.png"):
        assert (tmp_path / name).read_bytes().startswith(b"\x89PNG")


def test_juggle_at_the_shortest_period_runs_with_a_shorter_delta(tmp_path, capsys):
    assert main(["juggle", "--period", "0.1", "--delta", "0.05", "--periods", "8",
                 "--out", str(tmp_path)]) == 0
    report = json.loads((tmp_path / "juggle.json").read_text())
    assert report["max_abs_timing_error_from_impact_5_s"] < 1e-4


@pytest.mark.slow
def test_hardware_npz_holds_the_bounce_signal_and_detection(tmp_path, capsys):
    assert main(["juggle", "--layer", "hardware", "--periods", "6", "--out", str(tmp_path)]) == 0
    with np.load(tmp_path / "juggle.npz") as data:
        assert data["bounce_signal"].shape == data["bounce_detected"].shape == (len(data["t"]), 1)
        assert set(np.unique(data["bounce_detected"])) <= {0.0, 1.0}
        assert "state" not in data.files and "signal_reference" not in data.files  # one key set
    assert (tmp_path / "juggle_bounces.png").read_bytes().startswith(b"\x89PNG")
    report = json.loads((tmp_path / "juggle.json").read_text())
    assert report["epsilon_tracking"]["after_impact"] == 5


@pytest.mark.slow
def test_sysid_writes_the_table(tmp_path, capsys):
    assert main(["sysid", "--out", str(tmp_path)]) == 0
    rows = json.loads((tmp_path / "sysid.json").read_text())["table"]
    assert [r["parameter"] for r in rows] == ["a_fu", "a_fd", "e"]
    assert all(r["within_2_standard_errors"] for r in rows)
    assert "Std Dev" in (tmp_path / "sysid.md").read_text()


@pytest.mark.slow
def test_run_demo_returns_numbers_and_files(tmp_path):
    result = run_demo(tmp_path, quick=True)
    s = result["summary"]
    assert s["ideal_0.2"]["tracking_from_impact"] == 3
    assert abs(s["restitution_estimated"]["steady_timing_offset_s"]) < abs(
        s["restitution_fixed"]["steady_timing_offset_s"])
    assert all((tmp_path / f).exists() for f in result["files"])
    assert any(f.endswith("sysid.md") for f in result["files"])
