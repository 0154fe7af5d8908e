"""The ``drake-hoop`` command line.

Each topic module registers its own subcommands with ``register(subparsers)``; a subcommand's
function takes the parsed arguments and returns an exit code. After a successful run, every
record of a hoop or juggler run that this run wrote gets its Meshcat replay page
(`drake_hoop.viz`); other files in ``--out`` are neither read nor replaced.

Exit codes; every error is one line on stderr, ``drake-hoop COMMAND: error: ...``, no traceback:

- 0: the run completed and its files were written.
- 2: bad input. An argument argparse rejects (wrong type, out of its range, missing, unknown
  choice), a `ValueError` or `OverflowError` from the library (a value outside its physical
  range), or an output that cannot be written (an ``--out`` that is a file, under a file, a
  dangling link, read-only, a name too long, a full disk: an `OSError`); the line names the value
  or the file and what is allowed.
- 1: valid input, but the run failed: a `PlanningError` (no feasible plan, e.g.
  ``task1 --u-max 20``), a `FloatingPointError` (the simulation diverged) or a `BudgetExceeded`
  (the run reached its wall-time or step budget; its files hold the run up to there) or a
  `ReplayFailed` (the run's files are written, a replay page is not); the line says why and what
  to change.
- 130: interrupted (Ctrl-C, also when a binding took the interrupt for another error); the line
  says ``interrupted``. Files are written whole or not at all (`drake_hoop.app.io`), so the
  folder holds only complete files.
"""

from __future__ import annotations

import argparse
import importlib
import re
import signal
import sys
import time

__all__ = ["main", "BudgetExceeded", "OnelineParser", "ReplayFailed", "stage"]

#: Modules that contribute subcommands, in the order they appear in ``--help``.
COMMAND_MODULES = [
    "drake_hoop.app.hoop",
    "drake_hoop.app.hoop_sysid",
    "drake_hoop.app.juggler",
    "drake_hoop.app.demo",
    "drake_hoop.app.regions",
    "drake_hoop.app.campaign",
]


class BudgetExceeded(RuntimeError):
    """A run stopped at its wall-time or step budget before its final time (exit code 1)."""


class ReplayFailed(RuntimeError):
    """A run succeeded but the replay of one of its records could not be written (exit code 1)."""


class OnelineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr and exit code 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


class stage:
    """Context manager printing one progress line per stage with its wall time.

    Parameters
    ----------
    name : str
        The stage's name, shown in brackets.
    stream : file-like, optional
        Where the lines go; `sys.stdout` by default.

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
    from .io import written_files

    first = len(written_files())
    code, interrupted = None, False
    with _RememberedInterrupt() as interrupt:
        try:
            code = int(args.func(args) or 0)
            if code == 0:
                _write_replays(args, written_files(since=first, suffix=".npz"))
        except KeyboardInterrupt:
            interrupted = True
        except BaseException as err:
            if not interrupt.pressed:
                return _failure(args, err)
    # A command that reports its interruption itself (a campaign) has returned 130.
    if interrupted or (interrupt.pressed and code != 130):
        return _error(args, "interrupted", 130)
    return code


class _RememberedInterrupt:
    """Ctrl-C raises `KeyboardInterrupt` as usual, and is remembered: a `KeyboardInterrupt`
    raised while pybind converts a call's arguments is taken for a failed conversion and comes
    out as a `TypeError` (or not at all), and the run must still end as interrupted."""

    def __init__(self):
        self.pressed = False
        self._previous = None

    def _handler(self, signum, frame):
        self.pressed = True
        signal.default_int_handler(signum, frame)

    def __enter__(self):
        try:
            self._previous = signal.signal(signal.SIGINT, self._handler)
        except ValueError:  # not the main thread (a test calling main): nothing to remember
            self._previous = None
        return self

    def __exit__(self, *exc):
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
        return False


def _failure(args, err: BaseException) -> int:
    """The exit code of a run that raised ``err``, its one line printed; ``err`` re-raised if it
    is none of the failures the module docstring lists."""
    from ..hoop.planning.ocp import PlanningError

    if isinstance(err, (ValueError, OverflowError)):
        return _error(args, err, 2)
    if isinstance(err, OSError):
        return _error(args, _describe_os_error(err), 2)
    if isinstance(err, PlanningError):
        return _error(args, _options_that_exist(args, str(err)), 1)
    if isinstance(err, (FloatingPointError, BudgetExceeded, ReplayFailed)):
        return _error(args, err, 1)
    raise err


#: Planner hints that name a library argument, and the pattern that drops the hint when the
#: command has no option for that argument.
_HINTS = {"guard_margin": re.compile(r",? lower guard_margin(?=,)| or guard_margin\b")}


def _options_that_exist(args, message: str) -> str:
    """``message`` without the hints that name an argument the command has no option for."""
    for name, hint in _HINTS.items():
        if not hasattr(args, name):
            message = hint.sub("", message)
    return message


def _describe_os_error(err: OSError) -> str:
    """``cannot write FILE: REASON`` for an output that could not be written."""
    where = f" {err.filename}" if err.filename else ""
    return f"cannot write{where}: {err.strerror or err}"


def _error(args, err, code: int) -> int:
    """Print ``err`` as the one line ``drake-hoop COMMAND: error: ...`` and return ``code``."""
    message = " ".join(str(err).split())
    print(f"drake-hoop {args.command}: error: {message}", file=sys.stderr)
    return code


def _write_replays(args, records) -> None:
    """A Meshcat replay ``<name>.html`` next to each record ``<name>.npz`` this run wrote."""
    if args.command == "demo" or not records:
        return  # the demo writes its own, into each stage's folder
    from .replays import write_replays

    try:
        write_replays(records, overwrite=True, stream=sys.stdout)
    except (ValueError, RuntimeError) as err:  # not bad input: the run itself succeeded
        raise ReplayFailed(f"the run's files are written, but a replay failed: {err}") from None


if __name__ == "__main__":
    sys.exit(main())
