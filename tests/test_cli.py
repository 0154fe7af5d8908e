"""The ``drake-hoop`` command line: the drop command's files, and one-line errors with exit code 2."""

import subprocess
import sys

import numpy as np
import pytest

from drake_hoop.app.cli import main
from drake_hoop.hoop import Mode


def test_drop_writes_its_files_and_prints_the_events(tmp_path, capsys):
    assert main(["drop", "--psi0", "2.6", "--psi-dot0", "3.0", "--t-final", "1", "--out",
                 str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    assert "OUTER -> FREE" in printed and "FREE -> INNER" in printed
    with np.load(tmp_path / "drop.npz") as data:
        assert data["state"].shape[1] == 8
        assert data["t"][-1] == pytest.approx(1.0)
        assert Mode.INNER in set(data["mode"].tolist())
        assert len(data["events"]) >= 2
    png = (tmp_path / "drop.png").read_bytes()
    assert png.startswith(b"\x89PNG") and len(png) > 10_000


@pytest.mark.slow
@pytest.mark.parametrize(
    "argv, says",
    [
        (["drop", "--psi0", "abc"], "--psi0: expected a number, got 'abc'"),
        (["drop", "--t-final", "-1"], "--t-final: expected a number >= 0, got '-1'"),
        (["drop", "--psi-dot0", "nan"], "expected a finite number"),
        (["fly"], "invalid choice: 'fly'"),
    ],
)
def test_a_bad_argument_prints_one_line_and_exits_2(argv, says):
    run = subprocess.run([sys.executable, "-m", "drake_hoop.app.cli", *argv], capture_output=True,
                         text=True, timeout=120)
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1, run.stderr
    assert says in lines[0]


def test_out_must_be_a_directory(tmp_path, capsys):
    target = tmp_path / "file"
    target.write_text("x")
    assert main(["drop", "--out", str(target)]) == 2
    assert "is not a directory" in capsys.readouterr().err
