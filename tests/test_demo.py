"""The demo in quick mode writes one page whose every link and picture exists."""

from __future__ import annotations

import html.parser
import json
import pathlib

import pytest

from drake_hoop.app import demo
from drake_hoop.app.cli import main


class _Links(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.targets, self.sections = [], []

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        for key in ("src", "href"):
            if attrs.get(key) and not attrs[key].startswith("#"):
                self.targets.append((tag, attrs[key]))
        if tag == "section":
            self.sections.append(attrs.get("id"))


@pytest.fixture(scope="module")
def quick_demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    code = main(["demo", "--out", str(out), "--quick"])
    return out, code


@pytest.mark.slow
def test_quick_demo_writes_index_with_existing_files(quick_demo, capsys):
    out, code = quick_demo
    index = out / "index.html"
    assert index.exists()
    parser = _Links()
    parser.feed(index.read_text(encoding="utf-8"))
    assert parser.sections == [*demo.STAGES, "notebooks"]
    assert parser.targets, "the page links nothing"
    missing = [t for _, t in parser.targets if not (out / t).exists()]
    assert not missing, f"index.html references missing files: {missing}"
    kinds = {pathlib.Path(t).suffix for _, t in parser.targets}
    assert {".png", ".html"} <= kinds, f"no figure or replay linked: {kinds}"
    # Every stage that ran has its summary; the page says what did not run.
    page = index.read_text(encoding="utf-8")
    summary = json.loads((out / "drop" / "summary.json").read_text())
    assert summary["mode_changes"] >= 2
    assert (out / "drop" / "drop.html").stat().st_size > 100_000  # the offline Meshcat page
    for key in demo.STAGES:
        assert f'id="{key}"' in page
    statuses = {key: page.split(f'id="{key}"', 1)[1].split('class="status ', 1)[1].split('"')[0]
                for key in demo.STAGES}
    assert set(statuses.values()) == {"done"}, f"stages not done: {statuses}"
    assert code == 0
    for key in ("task1", "task2", "juggler"):
        assert list((out / key).glob("*.html")), f"{key}: no Meshcat replay"
    for name in ("task1_ideal", "task1_hardware", "task2_ideal", "juggler_ideal"):
        assert f"diagrams/{name}.svg" in page


@pytest.mark.slow
def test_quick_demo_replays_every_record(quick_demo):
    out, _ = quick_demo
    from drake_hoop.viz import record_kind

    kinds = {}
    for record in out.rglob("*.npz"):
        kind = record_kind(record)
        kinds[record.name] = kind
        if kind is not None:
            assert record.with_suffix(".html").exists(), f"no replay for {record.name}"
    assert "hoop" in kinds.values(), f"no hoop record among {kinds}"


def test_demo_rejects_bad_arguments(tmp_path, capsys):
    afile = tmp_path / "file"
    afile.write_text("x")
    assert main(["demo", "--out", str(afile), "--only", "drop"]) == 2
    assert "not a directory" in capsys.readouterr().err
    with pytest.raises(ValueError, match="unknown stage"):
        demo.run_full_demo(tmp_path, only=["nope"])
