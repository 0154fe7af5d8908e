"""Fixtures shared by the test modules: each default plan is solved once per test run."""

from __future__ import annotations

import functools

import pytest


@pytest.fixture(scope="session")
def loop_plan():
    """Task 1's default plan (`drake_hoop.hoop.plan_loop` with its defaults)."""
    from drake_hoop.hoop import plan_loop

    return plan_loop()


@pytest.fixture(scope="session")
def throw_plan():
    """Task 2's default plan (`drake_hoop.hoop.plan_throw` with its defaults)."""
    from drake_hoop.hoop import plan_throw

    return plan_throw()


@pytest.fixture(scope="session")
def memo():
    """``memo(run)``: ``run`` memoised on its arguments, so that closed-loop runs shared by
    several tests of a module run once."""
    return lambda run: functools.lru_cache(maxsize=None)(run)


@pytest.fixture
def run_cli(capsys):
    """``run_cli(argv)``: the exit code and the stderr lines of ``drake-hoop argv`` run in this
    process (argparse's errors exit through SystemExit)."""
    from drake_hoop.app.cli import main

    def run(argv):
        try:
            code = main(argv)
        except SystemExit as exit_:
            code = exit_.code
        return code, capsys.readouterr().err.strip().splitlines()

    return run
