"""The input rules over the whole public API, so that a new function cannot skip them: every
count, size and duration parameter refuses 10**9 (a `ValueError` before any work starts), and
every real parameter refuses a string, a bool and NaN.

The public API is every callable in the ``__all__`` of the packages below. A parameter counts by
its name (`COUNTS`, `DURATIONS`) or, for the reals, by a float default. Required arguments come
from the ``samples`` fixture; a function that needs one not there fails here until it is added.
"""

from __future__ import annotations

import enum
import importlib
import inspect
import math
import signal

import pytest

PACKAGES = ["drake_hoop.hoop", "drake_hoop.hoop.model", "drake_hoop.hoop.planning",
            "drake_hoop.hoop.control", "drake_hoop.hoop.rig", "drake_hoop.hoop.analysis",
            "drake_hoop.juggler", "drake_hoop.campaign", "drake_hoop.hybrid"]

#: Names of count and size parameters, and of durations (s).
COUNTS = {"samples", "grid", "iterations", "inside", "boundary", "n_periods", "knots", "trials",
          "count", "max_steps", "juggle_periods", "processes", "workers", "retries", "substeps",
          "warm_start"}
DURATIONS = {"t_final", "duration", "t_max", "t_after_landing", "max_wall_time"}

#: Records and results (dataclasses filled from a run), not work: their fields are not inputs.
RESULTS = {"PlannedTrajectory", "PlannedThrow", "CampaignResult", "HybridTrajectory",
           "HoopExperiment", "HoopIdentification", "JugglerRun", "RegionOfAttraction", "Funnel",
           "TvlqrDesign"}
#: Parameters where a huge value is legitimate and costs nothing (``wilson_interval(s, n)``
#: is a closed form).
FREE = {("wilson_interval", "trials")}


def public_callables():
    seen, found = set(), []
    for package in PACKAGES:
        module = importlib.import_module(package)
        for name in getattr(module, "__all__", []):
            obj = getattr(module, name)
            if (not callable(obj) or id(obj) in seen or name in RESULTS
                    or (isinstance(obj, type) and issubclass(obj, enum.Enum))):
                continue
            seen.add(id(obj))
            try:
                signature = inspect.signature(obj)
            except (TypeError, ValueError):
                continue
            found.append((f"{package}.{name}", obj, signature))
    return found


@pytest.fixture(scope="module")
def samples(loop_plan):
    """Valid values of the required arguments, by parameter name."""
    from drake_hoop import hoop as H
    from drake_hoop.campaign import CampaignSettings

    from drake_hoop import juggler as J

    plant = H.HoopPlant(H.HoopParams())
    return {"system": plant, "plant": plant, "design": H.LOOP.design(loop_plan),
            "trajectory": H.run_loop(loop_plan)[0], "lost_ball_frames": 5,
            "params": H.HoopParams(), "juggler.params": J.JugglerParams(),
            "reference": J.BouncingReference(), "t_final": 1.0, "seed": 0, "t0": 0.0,
            "trial": 0, "p0": 0.0, "v0": 0.0, "t_hit": 0.2, "p_hit": 0.0, "v_hit": 0.0,
            "lower": -0.01, "upper": 0.01, "plan": loop_plan, "task": H.LOOP, "x0": [0.0, 0.0, 0.1, 0.0],
            "x_initial": [0.0, 0.0, 0.0, 0.0], "final_conditions": {2: 0.5},
            "amplitude": 0.5, "period": 0.02, "pid": True, "settings": CampaignSettings(
                kind="juggle", periods=(0.2,), juggle_periods=1, trials=1),
            "successes": 1, "trials": 2}


class _TooSlow(Exception):
    pass


def _call_briefly(call, seconds=20):
    """``call()`` with an alarm: work that starts instead of a refusal fails the test."""
    def ring(signum, frame):
        raise _TooSlow(f"still running after {seconds} s: the value was not refused up front")

    previous = signal.signal(signal.SIGALRM, ring)
    signal.alarm(seconds)
    try:
        result = call()
        if hasattr(result, "__enter__"):  # a context manager checks when entered
            with result:
                pass
        return result
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def _cases(names, predicate):
    cases = []
    for qualified, obj, signature in public_callables():
        for pname, param in signature.parameters.items():
            if param.kind in (param.VAR_POSITIONAL, param.VAR_KEYWORD):
                continue
            if predicate(pname, param) and (qualified.rsplit(".", 1)[1], pname) not in FREE:
                cases.append(pytest.param(obj, signature, pname, id=f"{qualified}({pname})"))
    return cases


def _arguments(obj, signature, samples, pname, value):
    """The keyword arguments: ``pname`` set to ``value``, the required ones from ``samples``
    (a juggler's ``params`` is a `JugglerParams`)."""
    juggler = obj.__module__.startswith("drake_hoop.juggler")
    kwargs = {}
    for name, param in signature.parameters.items():
        if name == pname:
            kwargs[name] = value
        elif param.default is inspect.Parameter.empty and param.kind not in (
                param.VAR_POSITIONAL, param.VAR_KEYWORD):
            key = f"juggler.{name}" if juggler and f"juggler.{name}" in samples else name
            assert key in samples, f"add a valid {name!r} to the samples"
            kwargs[name] = samples[key]
    return kwargs


@pytest.mark.parametrize("obj, signature, pname",
                         _cases(COUNTS | DURATIONS, lambda n, p: n in COUNTS | DURATIONS))
def test_every_count_and_duration_refuses_a_billion_before_working(samples, obj, signature,
                                                                   pname):
    with pytest.raises(ValueError, match=pname):
        _call_briefly(lambda: obj(**_arguments(obj, signature, samples, pname, 10**9)))


def _is_real(name, param) -> bool:
    return isinstance(param.default, float) and name not in DURATIONS


@pytest.mark.parametrize("bad", ["1.0", True, math.nan], ids=["string", "bool", "nan"])
@pytest.mark.parametrize("obj, signature, pname", _cases(set(), _is_real))
def test_every_real_refuses_a_string_a_bool_and_nan(samples, obj, signature, pname, bad):
    with pytest.raises(ValueError, match=pname):
        _call_briefly(lambda: obj(**_arguments(obj, signature, samples, pname, bad)))
