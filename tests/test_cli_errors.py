"""The command line's errors: each names its command and, for a file, the file; bad scheduler
addresses are refused at once; a campaign whose scheduler does not answer writes nothing; a rerun
writes the same bytes except ``timings.json``."""

from __future__ import annotations

import hashlib
import json
import pathlib
import subprocess
import sys

import pytest

from drake_hoop.app.cli import main

DRAKE_HOOP = pathlib.Path(sys.executable).with_name("drake-hoop")
CHEAP = ["juggle", "--periods", "0.2,0.3", "--juggle-periods", "2", "--trials", "3"]


def snapshot(folder: pathlib.Path) -> dict:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("argv, command", [
    (["drop", "--bogus", "1"], "drop"),
    (["swing", "--loops", "2"], "swing"),
    (["campaign", "juggle", "--bogus"], "campaign juggle"),
    (["robustness", "task1", "--latencies", "1"], "robustness"),
])
def test_an_unknown_argument_is_the_commands_error(tmp_path, run_cli, argv, command):
    code, err = run_cli([*argv, "--out", str(tmp_path / "out")])
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith(f"drake-hoop {command}: error: unrecognized arguments: ")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("address", ["foo:bar", "tcp://127.0.0.1:0", "tcp://127.0.0.1:65536",
                                     "tcp://127.0.0.1:99999999", "127.0.0.1", "udp://h:1",
                                     "tcp://:8786", "tcp://h: 1", "tcp://h:1_0"])
@pytest.mark.parametrize("command", [["campaign", *CHEAP], ["robustness", "task1"]])
def test_a_bad_scheduler_address_is_exit_2_at_once(tmp_path, run_cli, address, command):
    code, err = run_cli([*command, "--scheduler", address, "--out", str(tmp_path / "out")])
    name = "campaign juggle" if command[0] == "campaign" else "robustness"
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith(f"drake-hoop {name}: error: argument --scheduler: expected a Dask "
                             "scheduler address [tcp://|tls://]HOST:PORT with PORT in [1, 65535]")
    assert "invalid literal" not in err[0] and not (tmp_path / "out").exists()


def test_the_scheduler_address_rule_of_the_library():
    from drake_hoop.campaign.runner import check_scheduler_address

    for good in ("tcp://127.0.0.1:8786", "127.0.0.1:1", "tls://[::1]:65535", "tcp://host:8786"):
        assert check_scheduler_address(good) == good
    for bad in ("foo:bar", "tcp://h:0", "tcp://h:65536", 8786, None, "tcp://h:١٢"):
        with pytest.raises(ValueError, match=r"PORT in \[1, 65535\]"):
            check_scheduler_address(bad)


@pytest.fixture(scope="module")
def complete_campaign(tmp_path_factory):
    """A finished CHEAP campaign (on a local cluster of one worker)."""
    out = tmp_path_factory.mktemp("campaign") / "out"
    assert main(["campaign", *CHEAP, "--workers", "1", "--out", str(out)]) == 0
    return out


@pytest.mark.slow
def test_a_failing_scheduler_leaves_a_complete_campaign_as_it_was(
        complete_campaign, tmp_path, run_cli, monkeypatch):
    """Nothing missing: no connection, and the files of the rerun are the same bytes (but
    timings.json); more trials on a scheduler that does not answer: exit 1, nothing touched."""
    from drake_hoop.campaign import runner

    monkeypatch.setattr(runner, "CONNECT_TIMEOUT_S", 1.0)
    before = snapshot(complete_campaign)
    code, err = run_cli(["campaign", *CHEAP, "--scheduler", "tcp://127.0.0.1:1",
                         "--out", str(complete_campaign)])
    after = snapshot(complete_campaign)
    assert code == 0, err
    assert {k: v for k, v in after.items() if k != "timings.json"} == {
        k: v for k, v in before.items() if k != "timings.json"}
    code, err = run_cli(["campaign", *CHEAP[:-1], "4", "--scheduler", "tcp://127.0.0.1:1",
                         "--out", str(complete_campaign)])
    assert code == 1 and len(err) == 1, err
    assert err[0].startswith("drake-hoop campaign: error: cannot reach the Dask scheduler")
    assert snapshot(complete_campaign) == after


@pytest.mark.slow
def test_a_scheduler_that_does_not_answer_writes_nothing(tmp_path, run_cli, monkeypatch):
    from drake_hoop.campaign import runner

    monkeypatch.setattr(runner, "CONNECT_TIMEOUT_S", 1.0)
    out = tmp_path / "fresh"
    code, err = run_cli(["robustness", "task1", "--trials", "2", "--scheduler",
                         "tcp://127.0.0.1:1", "--out", str(out)])
    assert code == 1 and len(err) == 1, err
    assert err[0].startswith("drake-hoop robustness: error: cannot reach the Dask scheduler")
    assert not out.exists()


def test_a_table_that_is_not_utf8_is_named(tmp_path, run_cli):
    from drake_hoop.app.campaign import read_table
    from drake_hoop.campaign import CampaignSettings

    table = tmp_path / "trials.csv"
    table.write_bytes(b"trial,success\n\xff\xfe1,1\n")
    with pytest.raises(ValueError, match=f"{table} is not a UTF-8 text table"):
        read_table(table, CampaignSettings(kind="juggle"))


def test_a_folder_named_like_a_campaign_file_is_refused_before_the_run(tmp_path, run_cli):
    out = tmp_path / "out"
    (out / "campaign.png").mkdir(parents=True)
    code, err = run_cli(["campaign", *CHEAP, "--workers", "1", "--out", str(out)])
    assert code == 2 and len(err) == 1 and "a folder named campaign.png" in err[0], err
    assert sorted(p.name for p in out.iterdir()) == ["campaign.png"]


RERUNS = {"roa": ["roa", "balance", "--quick"], "swing": ["swing", "--quick"],
          "task2": ["task2", "--quick"], "hoop-sysid": ["hoop-sysid", "--duration", "5"]}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(RERUNS))
def test_a_rerun_writes_the_same_bytes_but_timings(tmp_path, name):
    """Two runs into two folders: every file the same but ``timings.json``, which holds the
    solve and wall times that the result files leave out. Each run its own process, as from a
    shell (the replay pages of a second run in one process differ: Meshcat's scene is shared)."""
    first, second = tmp_path / "first", tmp_path / "second"
    for out in (first, second):
        if name == "roa":  # no replay
            assert main([*RERUNS[name], "--out", str(out)]) == 0
        else:
            subprocess.run([str(DRAKE_HOOP), *RERUNS[name], "--out", str(out)], check=True,
                           capture_output=True)
    a, b = snapshot(first), snapshot(second)
    assert set(a) == set(b)
    assert [k for k in a if a[k] != b[k] and k != "timings.json"] == []
    if (first / "timings.json").exists():
        timings = json.loads((first / "timings.json").read_text())
        assert all(isinstance(v, dict) and v for v in timings.values())
