"""Fixtures shared by the test modules: each default plan is solved once per test run."""

from __future__ import annotations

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
