"""A command's files are one set: a run that is interrupted (Ctrl-C at any point), fails or fills
the disk leaves every earlier file of its folder unchanged and no staging folder behind; Ctrl-C
from the entry point's first line is one line and exit code 130."""

from __future__ import annotations

import contextlib
import errno
import hashlib
import os
import pathlib
import random
import signal
import subprocess
import sys
import time

import pytest

from drake_hoop.app import io
from drake_hoop.app.cli import main

DRAKE_HOOP = pathlib.Path(sys.executable).with_name("drake-hoop")

#: Cheap runs of the commands that write more than one file (their replays too).
COMMANDS = {
    "drop": ["drop", "--t-final", "0.2"],
    "hoop-sysid": ["hoop-sysid", "--duration", "5"],
    "sysid": ["sysid"],
    "juggle": ["juggle", "--periods", "2"],
    "swing": ["swing", "--quick"],
    "task1": ["task1", "--quick"],
    "task2": ["task2", "--quick"],
    "roa": ["roa", "balance", "--quick"],
}
#: The cheapest run: its faults are in the quick tests, the others' in the slow ones.
FAST = ("hoop-sysid",)


def snapshot(folder: pathlib.Path) -> dict:
    """Every file under ``folder``: relative path -> (sha256, mode)."""
    return {str(p.relative_to(folder)): (hashlib.sha256(p.read_bytes()).hexdigest(),
                                         p.stat().st_mode)
            for p in sorted(folder.rglob("*")) if p.is_file()}


def staging_folders(folder: pathlib.Path) -> list:
    return [p for p in folder.rglob(f"{io.STAGING_PREFIX}*")]


def _faulty_writes(monkeypatch, fault_at: int, fault: BaseException) -> list:
    """Make the ``fault_at``-th file write (1-based; the replays too) raise ``fault`` mid-write;
    return the counter (its one entry: the writes started)."""
    count = [0]
    real_write = io.atomic_write

    def tick():
        count[0] += 1
        if count[0] == fault_at:
            raise fault

    @contextlib.contextmanager
    def atomic_write(path, mode="wb"):
        with real_write(path, mode) as f:
            tick()
            yield f

    monkeypatch.setattr(io, "atomic_write", atomic_write)
    return count


def _writes_of(name, tmp_path, monkeypatch) -> int:
    """Run ``name`` into a fresh folder, counting its writes; return the count."""
    with monkeypatch.context() as m:
        count = _faulty_writes(m, 0, RuntimeError)
        assert main([*COMMANDS[name], "--out", str(tmp_path / "count")]) == 0
    return count[0]


def _fault_cases(names, seeds):
    return [pytest.param(n, s, f, id=f"{n}-seed{s}-{f}",
                         marks=() if n in FAST and s == 0 else pytest.mark.slow)
            for n in names for s in seeds for f in ("interrupt", "full-disk")]


@pytest.mark.parametrize("name, seed, fault", _fault_cases(COMMANDS, (0, 1)))
def test_a_run_cut_at_any_write_leaves_the_earlier_run_as_it_was(
        tmp_path, monkeypatch, capsys, name, seed, fault):
    """The earlier run's files, byte for byte and with their modes, after a second run whose
    k-th write (k drawn with ``seed`` among the run's writes) is interrupted or finds the disk
    full; the exit code and the one line say which, and the line names the file."""
    out = tmp_path / "out"
    assert main([*COMMANDS[name], "--out", str(out)]) == 0
    (out / "unrelated.txt").write_text("kept\n")
    before = snapshot(out)
    writes = _writes_of(name, tmp_path, monkeypatch)
    k = random.Random(seed).randint(1, writes)
    error = (KeyboardInterrupt() if fault == "interrupt"
             else OSError(errno.ENOSPC, "No space left on device"))
    capsys.readouterr()
    with monkeypatch.context() as m:
        _faulty_writes(m, k, error)
        code = main([*COMMANDS[name], "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert snapshot(out) == before, f"write {k} of {writes}"
    assert staging_folders(out) == []
    assert len(err) == 1 and err[0].startswith(f"drake-hoop {name.split()[0]}: error: ")
    if fault == "interrupt":
        assert code == 130 and err[0].endswith("interrupted")
    else:
        assert code == 2 and "No space left on device" in err[0]
        assert f"cannot write {out}/" in err[0] and ".tmp" not in err[0]


def test_a_failed_run_into_a_new_folder_leaves_no_folder(tmp_path, monkeypatch):
    out = tmp_path / "new" / "deeper"
    (tmp_path / "new").mkdir()
    with monkeypatch.context() as m:
        _faulty_writes(m, 2, KeyboardInterrupt())
        assert main([*COMMANDS["hoop-sysid"], "--out", str(out)]) == 130
    assert not out.exists()


def test_the_run_set_puts_back_replaced_files_and_removes_new_ones(tmp_path):
    """The library of the run set alone: a kept file, a new file, a subfolder, a failure."""
    (tmp_path / "a.txt").write_text("old a")
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "b.txt").write_text("old b")
    with pytest.raises(RuntimeError), io.run_set(tmp_path):
        io.write_text(tmp_path / "a.txt", "new a")
        io.write_text(tmp_path / "sub" / "b.txt", "new b")
        io.write_text(tmp_path / "sub" / "c.txt", "new c")
        io.write_text(tmp_path / "a.txt", "newer a")
        assert (tmp_path / "a.txt").read_text() == "newer a"  # readable during the run
        raise RuntimeError("the run failed")
    assert snapshot(tmp_path) == snapshot_of({"a.txt": "old a", "sub/b.txt": "old b"}, tmp_path)
    with io.run_set(tmp_path):
        io.write_text(tmp_path / "a.txt", "new a")
    assert (tmp_path / "a.txt").read_text() == "new a" and staging_folders(tmp_path) == []


def snapshot_of(files: dict, folder) -> dict:
    for rel, text in files.items():
        assert (folder / rel).read_text() == text
    return snapshot(folder)


def test_a_staging_folder_of_a_killed_run_is_rolled_back_by_the_next_run_set(tmp_path):
    """A process killed outright mid-run leaves its staging folder; the next run set in that
    folder puts the earlier files back first."""
    (tmp_path / "a.txt").write_text("old a")
    script = (f"import os, signal; from drake_hoop.app import io\n"
              f"with io.run_set({str(tmp_path)!r}):\n"
              f"    io.write_text({str(tmp_path / 'a.txt')!r}, 'new a')\n"
              f"    os.kill(os.getpid(), signal.SIGKILL)\n")
    subprocess.run([sys.executable, "-c", script], check=False)
    assert (tmp_path / "a.txt").read_text() == "new a" and len(staging_folders(tmp_path)) == 1
    with io.run_set(tmp_path):
        assert (tmp_path / "a.txt").read_text() == "old a"
    assert staging_folders(tmp_path) == []


def test_a_folder_in_the_way_is_named_and_nothing_is_written(tmp_path, run_cli):
    out = tmp_path / "out"
    assert main([*COMMANDS["hoop-sysid"], "--out", str(out)]) == 0
    (out / "hoop_sysid.png").unlink()
    (out / "hoop_sysid.png").mkdir()
    before = snapshot(out)
    code, err = run_cli([*COMMANDS["hoop-sysid"], "--out", str(out)])
    assert code == 2 and len(err) == 1 and f"{out}/hoop_sysid.png" in err[0], err
    assert snapshot(out) == before


def _mount_tmpfs(where: pathlib.Path, size: str) -> bool:
    where.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)],
                          capture_output=True, check=False)
    return done.returncode == 0


@pytest.mark.slow
@pytest.mark.parametrize("name", ["hoop-sysid", "juggle"])
def test_a_full_disk_leaves_the_earlier_run_as_it_was(tmp_path, run_cli, name):
    """On a small tmpfs filled up to a few kB after a first run: the second run fails (exit 2,
    the file named) and the first run's files are unchanged. Needs root (mount)."""
    disk = tmp_path / "disk"
    if not _mount_tmpfs(disk, "8m"):
        pytest.skip("cannot mount a tmpfs here")
    try:
        out = disk / "out"
        assert main([*COMMANDS[name], "--out", str(out)]) == 0
        before = snapshot(out)
        free = os.statvfs(disk).f_bavail * os.statvfs(disk).f_frsize
        (disk / "filler").write_bytes(b"\0" * max(0, free - 8 * 1024))
        code, err = run_cli([*COMMANDS[name], "--out", str(out)])
        assert code == 2 and "No space left on device" in err[-1] and f"{out}/" in err[-1], err
        assert snapshot(out) == before and staging_folders(out) == []
    finally:
        subprocess.run(["umount", str(disk)], check=False)


def _interrupt_after(argv, seconds: float, cwd) -> tuple:
    """Start ``drake-hoop argv``, send SIGINT after ``seconds``; (exit code, stderr)."""
    process = subprocess.Popen([str(DRAKE_HOOP), *argv], cwd=cwd, stdout=subprocess.DEVNULL,
                               stderr=subprocess.PIPE, text=True)
    time.sleep(seconds)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=120)
    return process.returncode, err


@pytest.mark.parametrize("seconds", [0.15, 1.0, pytest.param(0.5, marks=pytest.mark.slow),
                                     pytest.param(2.0, marks=pytest.mark.slow)])
def test_ctrl_c_while_starting_is_one_line_and_exit_130(tmp_path, seconds):
    """SIGINT while the entry point is still importing pydrake and the commands: ``interrupted``
    and exit code 130, no traceback (a drop of 60 s under a large input: still running at the
    signal)."""
    long_drop = ["drop", "--u", "10", "--t-final", "60", "--out", str(tmp_path / "out")]
    code, err = _interrupt_after(long_drop, seconds, tmp_path)
    assert code == 130, err
    assert err.strip().splitlines() == ["drake-hoop drop: error: interrupted"]
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_ctrl_c_at_a_random_time_of_a_swing_rerun_keeps_the_earlier_run(tmp_path, seed):
    """A subprocess ``swing --quick`` over a folder with an earlier swing run, SIGINT at a time
    drawn with ``seed`` over the run's length: the earlier files are unchanged."""
    out = tmp_path / "out"
    start = time.monotonic()
    subprocess.run([str(DRAKE_HOOP), *COMMANDS["swing"], "--out", str(out)], check=True,
                   capture_output=True)
    length = time.monotonic() - start
    before = snapshot(out)
    code, err = _interrupt_after([*COMMANDS["swing"], "--out", str(out)],
                                 random.Random(seed).uniform(0.1, 0.9 * length), tmp_path)
    if code == 0:  # the run finished before the signal: its files are a whole new set
        assert staging_folders(out) == []
        return
    assert code == 130 and err.strip().splitlines()[-1] == "drake-hoop swing: error: interrupted"
    assert snapshot(out) == before and staging_folders(out) == []
