"""What a run promises about its output folder: every file is written whole or not at all (an
interrupted run or a full disk leaves the previous file as it was), JSON is always valid, replays
are written for this run's records only, and a bad output path or an interrupt is one line with
its exit code."""

import errno
import json
import os
import pathlib

import numpy as np
import pytest

from drake_hoop.app import io
from drake_hoop.app.replays import write_replays
from drake_hoop.viz import record_kind

DROP = ["drop", "--t-final", "0.02"]




def leftovers(folder: pathlib.Path) -> list[str]:
    """Temporary files a write left behind."""
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


WRITERS = {
    "write_json": lambda path: io.write_json(path, {"new": list(range(1000))}),
    "write_text": lambda path: io.write_text(path, "new\n" * 1000),
    "save_npz": lambda path: io.save_npz(path, new=np.arange(1000.0)),
}


class Interrupted(BaseException):
    """Stands in for a Ctrl-C or a kill half-way through a write."""


@pytest.mark.parametrize("failure", [OSError(errno.ENOSPC, "No space left on device"),
                                     Interrupted()], ids=["disk full", "interrupted"])
@pytest.mark.parametrize("writer", WRITERS, ids=str)
def test_a_write_that_fails_half_way_leaves_the_previous_file(tmp_path, monkeypatch, writer,
                                                             failure):
    target = tmp_path / "result.out"
    target.write_bytes(b"previous run")

    def fail(fd):  # the content is in the temporary file; the failure comes before the rename
        raise failure

    monkeypatch.setattr(io.os, "fsync", fail)
    with pytest.raises(type(failure)):
        WRITERS[writer](target)
    assert target.read_bytes() == b"previous run"
    assert leftovers(tmp_path) == []


def test_a_figure_that_fails_to_render_leaves_the_previous_picture(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    target = tmp_path / "figure.png"
    target.write_bytes(b"previous picture")
    fig = plt.figure()
    with pytest.raises(ValueError):
        io.save_figure(fig, target, format="no-such-format")
    assert target.read_bytes() == b"previous picture"
    assert leftovers(tmp_path) == []


def test_written_files_are_logged_with_the_usual_permissions(tmp_path):
    first = len(io.written_files())
    io.write_text(tmp_path / "a.txt", "a")
    io.save_npz(tmp_path / "b.npz", x=np.zeros(2))
    assert io.written_files(since=first) == [tmp_path / "a.txt", tmp_path / "b.npz"]
    assert io.written_files(since=first, suffix=".npz") == [tmp_path / "b.npz"]
    mask = os.umask(0o022)
    os.umask(mask)
    assert (tmp_path / "a.txt").stat().st_mode & 0o777 == 0o666 & ~mask


@pytest.mark.parametrize("value", [float("inf"), -float("inf"), float("nan"), np.float64("inf"),
                                   np.array([1.0, np.inf, np.nan])], ids=repr)
def test_json_is_always_valid_non_finite_numbers_are_null(tmp_path, value):
    path = io.write_json(tmp_path / "summary.json", {"value": value})

    def refuse(token):
        raise AssertionError(f"non-JSON token {token}")

    data = json.loads(path.read_text(), parse_constant=refuse)
    flat = np.ravel(data["value"]).tolist()
    assert None in flat and all(v is None or np.isfinite(v) for v in flat)


def test_json_refuses_what_it_cannot_write_before_touching_the_file(tmp_path):
    target = tmp_path / "summary.json"
    target.write_text('{"previous": true}\n')
    with pytest.raises(TypeError, match="cannot write a object"):
        io.write_json(target, {"x": object()})
    assert json.loads(target.read_text()) == {"previous": True}


@pytest.mark.parametrize("content", [b"", b"PK\x03\x04 truncated", b"not a zip at all"],
                         ids=["empty", "truncated", "foreign"])
def test_a_broken_npz_is_not_a_record(tmp_path, content):
    broken = tmp_path / "broken.npz"
    broken.write_bytes(content)
    assert record_kind(broken) is None
    assert write_replays(tmp_path) == []
    assert not broken.with_suffix(".html").exists()


@pytest.fixture
def cluttered(tmp_path):
    """An ``--out`` holding a user's files: a foreign, a truncated and an older record with its
    page."""
    np.savez(tmp_path / "foreign.npz", t=np.arange(3.0), state=np.zeros((3, 8)))
    (tmp_path / "truncated.npz").write_bytes(b"PK\x03\x04")
    np.savez(tmp_path / "notes.npz", t=np.arange(3.0), state=np.zeros((3, 4)),
             r=np.zeros((3, 2)))
    (tmp_path / "notes.html").write_text("my notes")
    return tmp_path


@pytest.mark.slow  # starts Meshcat for the replay
def test_replays_are_written_for_this_runs_records_only(cluttered, run_cli):
    code, err = run_cli([*DROP, "--out", str(cluttered)])
    assert (code, err) == (0, [])
    assert (cluttered / "drop.html").stat().st_size > 1000
    assert (cluttered / "notes.html").read_text() == "my notes"
    assert not (cluttered / "foreign.html").exists() and not (cluttered / "truncated.html").exists()
    assert leftovers(cluttered) == []


@pytest.mark.slow
def test_a_command_without_records_leaves_a_users_page_alone(cluttered, run_cli):
    code, _ = run_cli(["sysid", "--out", str(cluttered)])
    assert code == 0
    assert (cluttered / "notes.html").read_text() == "my notes"


def _bad_out(tmp_path, kind: str) -> str:
    if kind == "under /proc":
        return "/proc/drake-hoop-out"
    if kind == "under a file":
        (tmp_path / "file").write_text("x")
        return str(tmp_path / "file" / "out")
    if kind == "a file":
        (tmp_path / "file").write_text("x")
        return str(tmp_path / "file")
    if kind == "dangling symlink":
        (tmp_path / "link").symlink_to(tmp_path / "missing" / "target")
        return str(tmp_path / "link")
    if kind == "name too long":
        return str(tmp_path / ("a" * 300))
    if kind == "empty":
        return ""
    raise AssertionError(kind)


@pytest.mark.parametrize("kind, says", [
    ("under /proc", "cannot be created"), ("under a file", "Not a directory"),
    ("a file", "is not a directory"), ("dangling symlink", "dangling symbolic link"),
    ("name too long", "File name too long"), ("empty", "must name a folder"),
])
@pytest.mark.parametrize("command", [DROP, ["juggle", "--periods", "1"]], ids=lambda c: c[0])
def test_a_bad_output_path_is_one_line_and_exit_2(tmp_path, run_cli, kind, says,
                                                  command):
    code, err = run_cli([*command, "--out", _bad_out(tmp_path, kind)])
    assert code == 2
    assert len(err) == 1, err
    assert err[0].startswith(f"drake-hoop {command[0]}: error: ") and says in err[0]


def _rerun_failing(monkeypatch, failure):
    """Make the drop's figure (its last file) fail with ``failure`` half-way through its write."""
    real = io.atomic_write

    def failing(path, mode="wb"):
        if pathlib.Path(path).suffix == ".png":
            raise failure
        return real(path, mode)

    monkeypatch.setattr(io, "atomic_write", failing)


@pytest.mark.slow
@pytest.mark.parametrize("failure, code, says", [
    (KeyboardInterrupt(), 130, "drake-hoop drop: error: interrupted"),
    (OSError(errno.ENOSPC, "No space left on device"), 2, "No space left on device"),
], ids=["ctrl-c", "disk full"])
def test_a_failed_rerun_is_one_line_and_leaves_whole_files(tmp_path, run_cli, monkeypatch,
                                                           failure,
                                                           code, says):
    assert run_cli([*DROP, "--out", str(tmp_path)])[0] == 0
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    _rerun_failing(monkeypatch, failure)
    got, err = run_cli(["drop", "--t-final", "0.03", "--out", str(tmp_path)])
    assert got == code
    assert len(err) == 1 and says in err[0], err
    # The run's files are one set: the earlier run's record and figure, both unchanged.
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("swallowed_as", [TypeError("incompatible function arguments"), None],
                         ids=["as another error", "silently"])
def test_ctrl_c_that_a_binding_swallows_still_ends_the_run_as_interrupted(tmp_path, run_cli,
                                                                         monkeypatch,
                                                                         swallowed_as):
    """pybind takes a `KeyboardInterrupt` raised while it converts a call's arguments for a
    failed conversion: it comes out as a `TypeError`, or the call goes on. Ctrl-C is remembered."""
    import os
    import signal
    import threading

    import drake_hoop.app.hoop as hoop_commands

    if threading.current_thread() is not threading.main_thread():
        pytest.skip("signal handlers can only be set in the main thread")

    def swallowing(args):
        try:
            os.kill(os.getpid(), signal.SIGINT)  # its handler runs at the next bytecode
        except KeyboardInterrupt:
            if swallowed_as is not None:
                raise swallowed_as from None
        return 0

    monkeypatch.setattr(hoop_commands, "run_drop", swallowing)
    code, err = run_cli([*DROP, "--out", str(tmp_path)])
    assert (code, err) == (130, ["drake-hoop drop: error: interrupted"])


def test_a_run_that_reaches_its_wall_time_budget_says_so_and_keeps_its_files(tmp_path,
                                                                                  run_cli):
    # A budget of 1 ms: the whole 60 s drop takes a few tenths of a second on a quiet machine, so a
    # larger budget would make the test depend on the machine's speed.
    code, err = run_cli(["drop", "--t-final", "60", "--max-wall-time", "0.001", "--out",
                         str(tmp_path)])
    assert code == 1
    assert len(err) == 1 and "wall-time budget reached" in err[0], err
    with np.load(tmp_path / "drop.npz") as data:
        assert 0.0 < data["t"][-1] < 60.0


@pytest.mark.slow  # a planned loop and a 5 s closed-loop run
def test_a_record_ending_on_a_grid_time_has_non_decreasing_times_for_its_replay(tmp_path):
    from drake_hoop.hoop import plan_loop, run_loop
    from drake_hoop.app.replays import replay_hoop

    # With the paper's guard margin this plan ends at t_max = 3 s: the run goes to 5 s.
    plan = plan_loop(knots=31, u_max=1e308, guard_margin=1.0)
    record, _ = run_loop(plan, feedback=False)
    assert record.t[-1] == pytest.approx(5.0)
    assert np.all(np.diff(record.t) >= 0.0)
    assert replay_hoop(record, tmp_path / "ff.html").stat().st_size > 1000


def test_a_replay_that_fails_after_a_successful_run_is_exit_1_not_bad_input(tmp_path, run_cli,
                                                                            monkeypatch):
    import drake_hoop.app.replays as viz

    def refuse(*args, **kwargs):
        raise ValueError("t must be a non-empty, finite, non-decreasing 1-D array")

    monkeypatch.setattr(viz, "write_replays", refuse)
    code, err = run_cli([*DROP, "--out", str(tmp_path)])
    assert code == 1
    assert len(err) == 1 and "the run's files are written, but a replay failed" in err[0], err
    assert (tmp_path / "drop.npz").exists() and (tmp_path / "drop.png").exists()


@pytest.mark.slow  # a child process and its imports
def test_ctrl_c_during_a_run_is_one_line_exit_130_and_no_partial_file(tmp_path):
    import signal
    import subprocess
    import sys

    out = tmp_path / "out"
    child = subprocess.Popen(
        [sys.executable, "-m", "drake_hoop.app.cli", "drop", "--u", "10", "--t-final", "60",
         "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))  # a shell may ignore it
    try:
        assert child.stdout.readline().startswith("[simulation]")  # the run is under way
        child.send_signal(signal.SIGINT)
        _, err = child.communicate(timeout=60)
    finally:
        child.kill()
    assert child.returncode == 130, err
    assert err.strip().splitlines() == ["drake-hoop drop: error: interrupted"]
    assert not out.exists()  # the run's folder, new and left empty, is removed too
