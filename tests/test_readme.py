"""The README's library tour runs as written: every ``python`` block, in order, in one process."""

from __future__ import annotations

import math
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


def test_the_readme_headline_numbers_hold_at_its_precision(loop_plan, throw_plan):
    """The table "What it shows" states these to the digits checked here."""
    from drake_hoop.hoop import release_state

    text = README.read_text()
    release = release_state()
    assert f"release psi = {release.psi:.3f} rad, psi_dot = {release.psi_dot:.2f} rad/s" in text
    assert f"Tf = {loop_plan.Tf:.1f} s, cost {loop_plan.cost:.0f}" in text
    assert f"Tf = {throw_plan.Tf:.2f} s, cost {throw_plan.cost:.0f}" in text
    assert f"guard gamma_1 <= {math.floor(-loop_plan.guard_max * 100) / -100:.2f}" in text
