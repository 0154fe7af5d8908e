"""What the task modules' tests share: the module fixtures (the default plan, the plan's design and
memoised closed-loop runs) and the check of a task command's summary. Imported by the task
modules; pytest collects no tests here."""

from __future__ import annotations

import json

import pytest


def task_fixtures(plan_fixture: str, design_of, run):
    """The module fixtures ``plan``, ``design`` and ``runs`` of one task, to be bound to those names
    in the test module.

    Parameters
    ----------
    plan_fixture : str
        The session fixture (of conftest.py) whose plan the module tests.
    design_of : callable
        ``design_of(plan)``: the plan's feedback design.
    run : callable
        ``run(plan, design, feedback, psi0)``: a closed-loop run; ``runs(feedback, psi0)`` runs it
        once for each arguments (the conftest's ``memo``).
    """

    @pytest.fixture(scope="module")
    def plan(request):
        return request.getfixturevalue(plan_fixture)

    @pytest.fixture(scope="module")
    def design(plan):
        return design_of(plan)

    @pytest.fixture(scope="module")
    def runs(plan, design, memo):
        return memo(lambda feedback, psi0: run(plan, design, feedback, psi0))

    return plan, design, runs


def task_command_summary(command: str, out) -> dict:
    """The JSON summary of ``drake-hoop COMMAND --out OUT --quick`` run in this process, after
    checking that the command succeeded, that the summary's plan block has the plan's data and
    that the plan's solve time went to ``timings.json`` (not into the summary).

    Parameters
    ----------
    command : str
        ``"task1"`` or ``"task2"``; the summary is ``OUT/COMMAND.json``.
    out : pathlib.Path
        The output folder.
    """
    from drake_hoop.app.cli import main

    assert main([command, "--out", str(out), "--quick"]) == 0
    summary = json.loads((out / f"{command}.json").read_text())
    assert set(summary["plan"]) >= {"Tf", "cost", "u_max", "knots", "solver"}
    timings = json.loads((out / "timings.json").read_text())[f"{command}.json"]
    assert "solve_time_s" not in summary["plan"] and timings["plan"]["solve_time_s"] > 0
    return summary
