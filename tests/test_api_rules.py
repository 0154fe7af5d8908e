"""The input rules over the whole public API, so that a new function cannot skip them: every
count, size and duration parameter refuses 10**9 (a `ValueError` before any work starts), and
every real parameter refuses a string, a bool and NaN.

The public API is every callable in the ``__all__`` of the packages (and of the analysis
modules, whose package exports none). A parameter counts by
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

#: The packages' public names, and the analysis modules (their package exports none).
PACKAGES = ["drake_hoop.hoop", "drake_hoop.hoop.model", "drake_hoop.hoop.planning",
            "drake_hoop.hoop.control", "drake_hoop.hoop.rig", "drake_hoop.hoop.analysis",
            "drake_hoop.hoop.analysis.falsification", "drake_hoop.hoop.analysis.sysid",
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
#: Parameters of those names that are no count of work: ``wilson_interval(s, n)`` is a closed
#: form, ``sample_ellipsoid``'s ``boundary`` a flag.
FREE = {("wilson_interval", "trials"), ("sample_ellipsoid", "boundary")}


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

    import numpy as np

    from drake_hoop.hoop.analysis.regions import balance_region, hold_region

    plant = H.HoopPlant(H.HoopParams())
    region = balance_region()
    return {"region": region, "hold_region": hold_region(), "balance_region": region,
            "throw_start": [0.0, 0.0, 0.0, 0.0], "throw_duration": 0.5, "center": region.x_eq, "S": region.S, "rho": region.rho,
            "rng": np.random.default_rng(0), "system": plant, "plant": plant, "design": H.LOOP.design(loop_plan),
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


NAN = math.nan


def validate_region(*args, **kwargs):
    from drake_hoop.hoop.analysis.falsification import validate_region as run

    return run(*args, **kwargs)


def identify_hoop(*args, **kwargs):
    from drake_hoop.hoop.analysis.sysid import identify_hoop as run

    return run(*args, **kwargs)


def _constant_record():
    """A hoop identification record whose measured psi never changes."""
    import dataclasses

    import numpy as np

    from drake_hoop.hoop.analysis.sysid import simulate_hoop_experiment

    record = simulate_hoop_experiment(duration=5.0, amplitude=0.0)
    return dataclasses.replace(record, psi_measured=np.full_like(record.psi_measured, 0.1))


@pytest.mark.parametrize("call, says", [
    (lambda H, J, C, p: H.ViaPoint(NAN, ()), "ViaPoint.fraction must be finite"),
    (lambda H, J, C, p: H.ViaPoint("0.5", ()), "ViaPoint.fraction must be a finite number"),
    (lambda H, J, C, p: H.ViaPoint(True, ()), "ViaPoint.fraction must be a finite number"),
    (lambda H, J, C, p: H.ViaPoint(0.5, ((7, 1.0),)), "state index must be one of (0, 1, 2, 3)"),
    (lambda H, J, C, p: H.solve_rolling_ocp([0, 0, 0, 0], None), "final_conditions must be a dict"),
    (lambda H, J, C, p: H.solve_rolling_ocp([0, 0, 0, 0], [(2, 1.0)]),
     "final_conditions must be a dict"),
    (lambda H, J, C, p: H.solve_rolling_ocp([0, 0, 0, 0], {2: 1.0}, release_at_end="yes"),
     "release_at_end must be True or False"),
    (lambda H, J, C, p: H.plan_loop(direction=1.0), "direction must be +1 or -1, got 1.0"),
    (lambda H, J, C, p: H.run_rig(H.LOOP, None), "plan must be a plan of the loop task"),
    (lambda H, J, C, p: H.run_rig(H.SWING, p), "plan must be a plan of the swing task"),
    (lambda H, J, C, p: H.run_rig(H.THROW, p), "plan must be a plan of the throw task"),
    (lambda H, J, C, p: C.CampaignSettings(kind="robustness", hardware={"max_hoop_speed": NAN}),
     "max_hoop_speed must be finite"),
    (lambda H, J, C, p: C.CampaignSettings(kind="robustness", hardware={"bogus": 1}),
     "hardware has no RigConfig setting bogus"),
    (lambda H, J, C, p: C.CampaignSettings(kind="juggle", periods=(1.5,)),
     "above the juggler's longest reference period"),
    (lambda H, J, C, p: C.run_campaign(C.CampaignSettings(kind="juggle"), done=[{}]),
     "done[0] must be a row"),
    (lambda H, J, C, p: J.JugglerSetup(layer="hardware", peak_length=10.0),
     "peak_length must be below the period"),
    (lambda H, J, C, p: validate_region("x"), "region must be a RegionOfAttraction"),
    (lambda H, J, C, p: identify_hoop(_constant_record()), "measured psi is constant"),
], ids=["via nan", "via str", "via bool", "via index", "conditions None", "conditions list",
        "flag yes", "direction float", "rig no plan", "rig swing loop plan", "rig throw loop plan",
        "rig setting nan", "rig setting unknown", "juggler period", "done row", "peak length",
        "region str", "constant record"])
def test_input_at_fault_is_a_value_error_naming_it(loop_plan, call, says):
    from drake_hoop import campaign as C
    from drake_hoop import hoop as H
    from drake_hoop import juggler as J

    with pytest.raises(ValueError) as info:
        call(H, J, C, loop_plan)
    assert says in str(info.value)


@pytest.mark.parametrize("argv", [["drop", "--psi0", "1_0"], ["robustness", "task1", "--trials",
                                                               "1_0"],
                                  ["juggle", "--period", "0_2"], ["juggle", "--seed", "1_0"]])
def test_a_number_with_underscores_is_refused_on_the_command_line(tmp_path, run_cli, argv):
    code, err = run_cli([*argv, "--out", str(tmp_path / "out")])
    assert code == 2 and len(err) == 1 and ("1_0" in err[0] or "0_2" in err[0]), err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("run", ["loop", "juggler"])
def test_a_run_that_reaches_the_default_budget_says_so(loop_plan, monkeypatch, run):
    """Every simulation has a default wall-time budget (`DEFAULT_MAX_WALL_TIME`, shrunk here to
    10 ms, far below the runs' own seconds): the run ends early and its summary's
    ``termination`` says why."""
    from drake_hoop import hoop as H
    from drake_hoop import juggler as J
    from drake_hoop.hybrid import DEFAULT_MAX_WALL_TIME, simulate_hybrid

    assert simulate_hybrid.__kwdefaults__["max_wall_time"] == DEFAULT_MAX_WALL_TIME
    monkeypatch.setitem(simulate_hybrid.__kwdefaults__, "max_wall_time", 0.01)
    if run == "loop":
        _, summary = H.run_loop(loop_plan)
        assert summary["t_final"] < loop_plan.Tf + 2.0
    else:
        summary = J.run_summary(J.run_juggler(n_periods=200))
    assert "wall-time budget reached: max_wall_time = 0.01 s" in summary["termination"]
