"""The ``drake-hoop`` command line.

Each topic module registers its own subcommands with ``register(subparsers)``; a subcommand's
function takes the parsed arguments and returns an exit code. After a successful run, every
record of a hoop or juggler run in ``--out`` gets its Meshcat replay page (`drake_hoop.viz`).

Exit codes; every error is one line on stderr, ``drake-hoop COMMAND: error: ...``, no traceback:

- 0: the run completed and its files were written.
- 2: bad input. An argument argparse rejects (wrong type, out of its range, missing, unknown
  choice) or a `ValueError` from the library (a value outside its physical range, an ``--out``
  that is a file); the line names the value and what is allowed.
- 1: valid input, but the run failed: a `PlanningError` (no feasible plan, e.g.
  ``task1 --u-max 20``) or a `FloatingPointError` (the simulation diverged); the line says why
  and what to change.
"""

from __future__ import annotations

import argparse
import importlib
import pathlib
import sys
import time

__all__ = ["main", "OnelineParser", "stage"]

#: Modules that contribute subcommands, in the order they appear in ``--help``.
COMMAND_MODULES = [
    "drake_hoop.app.hoop",
    "drake_hoop.app.hoop_sysid",
    "drake_hoop.app.juggler",
    "drake_hoop.app.demo",
    "drake_hoop.app.regions",
    "drake_hoop.app.campaign",
]


class OnelineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr and exit code 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


class stage:
    """Context manager printing one progress line per stage with its wall time.

    Examples
    --------
    >>> with stage("planning"):  # doctest: +SKIP
    ...     plan = plan_loop()
    """

    def __init__(self, name: str, stream=None):
        self.name, self.stream = name, stream or sys.stdout

    def __enter__(self):
        self.start = time.perf_counter()
        print(f"[{self.name}] ...", file=self.stream, flush=True)
        return self

    def __exit__(self, exc_type, exc, tb):
        self.seconds = time.perf_counter() - self.start
        status = "done" if exc_type is None else "failed"
        print(f"[{self.name}] {status} in {self.seconds:.2f} s", file=self.stream, flush=True)
        return False


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every registered subcommand."""
    parser = OnelineParser(prog="drake-hoop", description="Hybrid optimal control on Drake: the ball in a double hoop and the 1-DOF juggler.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=OnelineParser,
                                metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv=None) -> int:
    """Run the command line; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")  # commands write figures to files; no window
    from ..hoop.planning import PlanningError

    try:
        code = int(args.func(args) or 0)
    except ValueError as err:
        return _error(args, err, 2)
    except (PlanningError, FloatingPointError) as err:
        return _error(args, err, 1)
    if code == 0:
        _write_replays(args)
    return code


def _error(args, err, code: int) -> int:
    """Print ``err`` as the one line ``drake-hoop COMMAND: error: ...`` and return ``code``."""
    message = " ".join(str(err).split())
    print(f"drake-hoop {args.command}: error: {message}", file=sys.stderr)
    return code


def _write_replays(args) -> None:
    """Every run leaves a Meshcat replay ``OUT/<name>.html`` next to each record ``OUT/<name>.npz``."""
    out = getattr(args, "out", None)
    if out is None or args.command == "demo" or not pathlib.Path(out).is_dir():
        return  # the demo writes its own, into each stage's folder
    from ..viz import write_replays

    write_replays(out, stream=sys.stdout)


if __name__ == "__main__":
    sys.exit(main())
