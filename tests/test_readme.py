"""The README: a guide of at most 200 lines whose links resolve and whose library tour runs as
written (every ``python`` block, in order, in one process). Its numbers live in docs/ pages,
checked by tests/test_docs.py."""

from __future__ import annotations

import pathlib
import re
import subprocess
import sys

import pytest

README = pathlib.Path(__file__).resolve().parents[1] / "README.md"


def _python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_the_readme_has_a_library_tour():
    assert len(_python_blocks()) >= 2


@pytest.mark.slow
def test_the_readme_library_tour_runs_as_written(tmp_path):
    script = tmp_path / "tour.py"
    script.write_text("\n\n".join(_python_blocks()))
    run = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                         timeout=900, cwd=tmp_path)
    assert run.returncode == 0, run.stderr[-3000:]


def test_the_readme_is_a_guide_of_at_most_200_lines():
    assert len(README.read_text().splitlines()) <= 200


@pytest.mark.parametrize("command", ["make demo", "make test"])
def test_the_readme_gives_the_two_commands(command):
    assert f"{command} " in README.read_text()


def test_every_local_link_and_picture_of_the_readme_exists():
    targets = re.findall(r"\]\(([^)#]+)\)", README.read_text())
    local = [t for t in targets if "://" not in t]
    assert local
    missing = [t for t in local if not (README.parent / t).exists()]
    assert not missing, f"README.md links to missing files: {missing}"
