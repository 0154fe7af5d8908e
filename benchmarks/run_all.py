"""Run every ``benchmarks/bench_*.py`` in turn (one at a time: the machine's cores are shared).

``make bench`` calls this. Each benchmark is a script with a ``main()`` returning an exit code; a
failing benchmark is reported and the others still run. Exit code: the number of failures.
"""

from __future__ import annotations

import pathlib
import runpy
import sys
import time
import traceback


def main() -> int:
    here = pathlib.Path(__file__).resolve().parent
    failures = 0
    for path in sorted(here.glob("bench_*.py")):
        print(f"== {path.name}", flush=True)
        start = time.perf_counter()
        try:
            module = runpy.run_path(str(path), run_name="benchmark")
            code = int(module["main"]() or 0)
        except Exception:  # noqa: BLE001 - report and go on with the next benchmark
            traceback.print_exc()
            code = 1
        failures += code != 0
        print(f"== {path.name}: {'ok' if code == 0 else 'FAILED'} in "
              f"{time.perf_counter() - start:.1f} s", flush=True)
    return failures


if __name__ == "__main__":
    sys.exit(main())
