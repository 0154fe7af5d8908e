"""Time to answer ``--help``: the command line's parser imports the standard library only.

Rows: ``drake-hoop --help``, ``drake-hoop COMMAND --help`` for a task, the juggler and a campaign
kind, ``python -m drake_hoop --help``, each the fastest of ``REPEATS`` runs in a fresh process;
the baseline, measured in the same run, is the interpreter starting and exiting
(``python -c pass``), and the ratio column is the row over it. The target is an answer in under
``TARGET_S`` (printed beside each row); the exit code is 0 when every command answered (exit 0,
a usage text), whether or not the target is met (speed varies with the machine's load).
Run: ``python benchmarks/bench_cli.py`` (``make bench`` runs it with the others).
"""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys
import time

REPEATS = 5
TARGET_S = 0.5
BIN = pathlib.Path(sys.executable).parent
CLI = str(BIN / "drake-hoop") if (BIN / "drake-hoop").exists() else None
ROWS = {
    "drake-hoop --help": [CLI, "--help"],
    "drake-hoop task1 --help": [CLI, "task1", "--help"],
    "drake-hoop juggle --help": [CLI, "juggle", "--help"],
    "drake-hoop campaign latency --help": [CLI, "campaign", "latency", "--help"],
    "python -m drake_hoop --help": [sys.executable, "-m", "drake_hoop", "--help"],
}


def _fastest(argv) -> tuple[float, subprocess.CompletedProcess]:
    """The shortest wall time of ``REPEATS`` runs of ``argv`` and the last run's result."""
    best, run = float("inf"), None
    for _ in range(REPEATS):
        start = time.perf_counter()
        run = subprocess.run(argv, capture_output=True, text=True, timeout=60,
                             env={**os.environ, "PYTHONDONTWRITEBYTECODE": "1"})
        best = min(best, time.perf_counter() - start)
    return best, run


def main() -> int:
    baseline, _ = _fastest([sys.executable, "-c", "pass"])
    print(f"{'command':<36} {'wall (s)':>9} {'x python -c pass':>17} {'target':>8} met")
    print(f"{'python -c pass (baseline)':<36} {baseline:>9.3f} {1.0:>17.1f}")
    failures = 0
    for name, argv in ROWS.items():
        if argv[0] is None:
            print(f"{name:<36} skipped: no drake-hoop script beside {sys.executable}")
            continue
        wall, run = _fastest(argv)
        answered = run.returncode == 0 and "usage:" in run.stdout
        failures += not answered
        print(f"{name:<36} {wall:>9.3f} {wall / baseline:>17.1f} {TARGET_S:>8.2f} "
              f"{'yes' if wall < TARGET_S else 'NO'}" + ("" if answered else
                                                          f"  FAILED: exit {run.returncode}"))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
