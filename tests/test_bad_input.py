"""Bad input fails fast with one clear error: the CLI prints one line and exits 2 (bad input) or 1
(a legitimate failure such as an infeasible plan); the library raises a `ValueError` naming the
value and what is allowed, before any heavy work, and never returns NaN in a summary."""

import argparse
import math
from functools import partial

import numpy as np
import pytest

from drake_hoop import hoop as H
from drake_hoop import juggler as J
from drake_hoop.campaign import robustness

NAN, INF = float("nan"), float("inf")




@pytest.mark.parametrize("argv, says", [
    (["drop", "--t-final", "1e300"], "--t-final: expected a number of magnitude <= 60"),
    (["drop", "--u", "1e300"], "--u: expected a number of magnitude <= 1000"),
    (["drop", "--psi-dot0", "1e6"], "--psi-dot0: expected a number of magnitude <= 100"),
    (["drop", "--psi0", "1e300"], "--psi0: expected a number of magnitude <= 100"),
    (["task1", "--knots", "100000"], "--knots: expected an integer <= 401"),
    (["task1", "--t-max", "1e300"], "--t-max: expected a number of magnitude <= 30"),
    (["task2", "--knots", "2"], "--knots: expected an integer >= 5"),
    (["task1", "--t-max", "0"], "--t-max: expected a number > 0"),
    (["swing", "--amplitude", "90"], "--amplitude: expected a number with 0 < |DEG| <= 84.1"),
    (["swing", "--amplitude", "0"], "0 < |DEG| <= 84.1, got '0'"),
    (["swing", "--amplitude", "abc"], "--amplitude: expected a number, got 'abc'"),
    (["swing", "--amplitude", "inf"], "--amplitude: expected a finite number"),
    (["task1", "--loops", "0"], "--loops: expected an integer >= 1, got '0'"),
    (["task1", "--loops", "5"], "--loops: expected an integer <= 4, got '5'"),
    (["task1", "--loops", "1.5"], "--loops: expected an integer >= 1, got '1.5'"),
    (["task1", "--direction", "0"], "--direction: expected +1 or -1, got '0'"),
    (["task1", "--direction", "+2"], "--direction: expected +1 or -1, got '+2'"),
    (["robustness", "task3"], "invalid choice: 'task3'"),
    (["robustness", "task1", "--trials", "0"], "--trials: expected an integer in [1, 100000]"),
    (["juggle", "--periods", "0"], "n_periods must be an integer >= 1, got 0"),
    (["juggle", "--period", "1"], "T_r must be <= 0.692 s"),
    (["juggle", "--period", "1e6"], "above the rod"),
    (["juggle", "--layer", "hardware", "--seed", "-1"], "seed must be an integer >= 0, got -1"),
    (["juggle", "--restitution-true", "1.5"], "JugglerParams.e must be in (0, 1]"),
    (["sysid", "--seed", "-1"], "seed must be an integer >= 0, got -1"),
    (["sysid", "--rate", "1e12"], "rate * duration must be <= 1e+06 samples"),
    (["juggle", "--period", "1e154"], "T_r must be <= 0.692 s"),
    (["juggle", "--period", "1e400"], "period must be finite and > 0, got inf"),
    (["drop", "--max-wall-time", "1e9"], "--max-wall-time: expected a number of magnitude <= 3600"),
    (["drop", "--max-wall-time", "0"], "--max-wall-time: expected a number > 0"),
    (["juggle", "--period", "0.05"], "0.1"),
    (["juggle", "--n-periods", "100000"], "--n-periods must be at most"),
    (["juggle", "--periods", "2.5"], "int"),
    (["juggle", "--period", "0.1"], "delta"),
    (["sysid", "--rate", "-3"], "rate"),
], ids=lambda v: " ".join(v) if isinstance(v, list) else None)
def test_cli_bad_input_is_one_line_and_exit_2(tmp_path, run_cli, argv, says):
    code, err = run_cli([*argv, "--out", str(tmp_path)])
    assert code == 2
    assert len(err) == 1, err
    assert says in err[0]


def test_cli_infeasible_plan_is_one_line_and_exit_1(tmp_path, run_cli):
    code, err = run_cli(["task1", "--u-max", "20", "--quick", "--out", str(tmp_path)])
    assert code == 1
    assert len(err) == 1, err
    assert err[0].startswith("drake-hoop task1: error: Task 1 (loop-the-loop): no feasible plan")
    assert "u_max = 20" in err[0] and "Raise u_max" in err[0]
    assert "guard_margin" not in err[0]  # task1 has no such option


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # numpy's overflow on the way to NaN
def test_a_diverging_simulation_stops_at_once_with_a_floating_point_error():
    with pytest.raises(FloatingPointError, match="non-finite state at t =|diverged at t ="):
        H.simulate_hoop([0.0, 0.0, 2.6, 3.0], u=1e300, t_final=1.0)


P = J.JugglerParams()
KAPPA = dict(r1_star=0.0, r2_star=1.0, period=0.2, delta=0.1, a=P.a, b=P.b, g_u=P.g_u, g_d=P.g_d)


@pytest.mark.parametrize("call, says", [
    # the hoop
    (lambda: H.run_balance(psi_offset=NAN), "psi_offset must be finite"),
    (lambda: H.run_balance(psi_dot0=INF), "psi_dot0 must be finite"),
    (lambda: H.run_balance(t_final="x"), "t_final must be a number"),
    (lambda: H.run_balance(Q=np.eye(2)), "Q must be 3x3, got shape (2, 2)"),
    (lambda: H.run_balance(R=[[1.0, 2.0]]), "R must be 1x1"),
    (lambda: H.run_balance(Q=np.full((3, 3), NAN)), "Q must be finite"),
    (lambda: H.simulate_hoop([0, 0, 1, 0], u=[1.0, 2.0]), "u must have 1 entries, got 2"),
    (lambda: H.simulate_hoop([0, 0, 1, 0, 1.0, 0, 0, 0], mode="FREE"), "between the hoops"),
    (lambda: H.simulate_hoop([0, 0, 1, 0, -1.0, 0, 0, 0], mode="FREE"), "between the hoops"),
    (lambda: H.HoopPlant().set_initial_state(H.HoopPlant().CreateDefaultContext(),
                                             [0, 0, NAN, 0]), "x0 must be finite"),
    (lambda: H.HoopPlant().set_initial_state(H.HoopPlant().CreateDefaultContext(), [0, 0, 1]),
     "x0 must have 4 entries"),
    (lambda: H.RigConfig(period=0), "period must be finite and > 0"),
    (lambda: H.RigConfig(period=NAN), "period must be finite and > 0"),
    (lambda: H.RigConfig(latency_periods=1.5), "latency_periods must be an integer >= 0"),
    (lambda: H.RigConfig(dropout_probability=2), "dropout_probability must be in [0, 1)"),
    (lambda: H.RigConfig(outlier_probability=NAN), "outlier_probability must be in [0, 1)"),
    (lambda: H.RigConfig(seed=-1), "seed must be an integer >= 0"),
    (lambda: H.RigConfig(flight_model="x"), "flight_model must be one of"),
    (lambda: H.RigConfig(initial_estimate_error=(NAN, 0.0)), "initial_estimate_error must be finite"),
    (lambda: H.RigConfig(initial_estimate_error=(0.0,)), "must have 2 entries"),
    (lambda: H.RigConfig(controller_u_max=-5), "controller_u_max must be finite and > 0"),
    (lambda: H.RigConfig(plant_params="x"), "plant_params must be a HoopParams"),
    (lambda: H.RigConfig(compensation_substeps=0), "compensation_substeps must be an integer >= 1"),
    (lambda: H.RigConfig().replace(motor_time_constant=0), "motor_time_constant must be"),
    # robustness validates before planning: not 100 "failed" trials after minutes of work
    (lambda: robustness(H.LOOP, dropout_probability=NAN), "dropout_probability must be in [0, 1)"),
    (lambda: robustness(H.LOOP, mismatch="x"), "mismatch must be a number"),
    (lambda: robustness(H.LOOP, config="x"), "config must be a RigConfig"),
    # the juggler
    (lambda: J.kappa_c(0.1, -1.0, 0.0, 0.0, **{**KAPPA, "period": 0.0}), "kappa_c: period must be"),
    (lambda: J.kappa_c(0.1, -1.0, 0.0, 0.0, **{**KAPPA, "period": NAN}), "kappa_c: period must be"),
    (lambda: J.kappa_c(0.1, -1.0, 0.0, 0.0, **{**KAPPA, "b": 0.0}), "kappa_c: b must be"),
    (lambda: J.kappa_c(0.1, -1.0, 0.0, 0.0, **{**KAPPA, "delta": NAN}), "kappa_c: delta must be"),
    (lambda: J.kappa_c("a", -1.0, 0.0, 0.0, **KAPPA), "kappa_c: x11 must be a vector of numbers"),
    (lambda: J.run_juggler(n_periods=0), "n_periods must be an integer >= 1, got 0"),
    (lambda: J.run_juggler(n_periods=2.7), "n_periods must be an integer >= 1, got 2.7"),
    (lambda: J.JugglerSetup(seed=-1), "seed must be an integer >= 0"),
    (lambda: J.BouncingReference(period=1.0), "T_r must be <= 0.692 s"),
    (lambda: J.simulate_mocap(rate=1e12), "rate * duration must be <= 1e+06"),
    (lambda: J.simulate_mocap(duration=1e9), "duration must be <= 60 s"),
    (lambda: J.simulate_mocap(seed=-1), "seed must be an integer >= 0"),
    (lambda: J.simulate_mocap(drop_heights=0.5), "drop_heights must be a sequence"),
    (lambda: J.identify("x"), "data must be a MocapData"),
], ids=lambda v: None)
def test_library_bad_input_raises_a_clear_value_error(call, says):
    with pytest.raises(ValueError) as info:
        call()
    assert says in str(info.value)


@pytest.fixture(scope="module")
def one_drop():
    return J.simulate_mocap(drop_heights=(0.3,), duration=0.6)


def test_identify_refuses_a_single_arc_instead_of_a_nan_spread(one_drop):
    with pytest.raises(ValueError, match="a_fu needs at least 2 usable arcs, found 1"):
        J.identify(one_drop)


@pytest.mark.parametrize("options, says", [(dict(min_samples=0), "min_samples must be an integer >= 3"),
                                           (dict(clearance=NAN), "clearance must be finite")])
def test_fit_options_are_checked(one_drop, options, says):
    with pytest.raises(ValueError, match=says):
        J.identify(one_drop, **options)


def test_the_longest_allowed_period_still_runs():
    longest = math.sqrt(2 * P.g_u * P.x11_max) * P.K
    assert J.BouncingReference(period=longest - 1e-6).period < longest


# -- a Drake failure must not end the caller's process ------------------------------------------------
#: Calls that reached a Drake failure ending Python (no ``except`` could catch it) before their
#: weights and horizons were checked up front; each must now raise a ValueError saying why.
PROCESS_ENDING = {
    "balance Q not PSD": ("H.design_balance_lqr(Q=-np.eye(3))", "Q must be positive semidefinite"),
    "balance R = 0": ("H.design_balance_lqr(R=0.0)", "R must be positive definite"),
    "balance R < 0": ("H.design_balance_lqr(R=[[-1.0]])", "R must be positive definite"),
    "hold Q not symmetric": ("H.design_hold_lqr(PLAN, Q=np.triu(np.ones((3, 3))))",
                             "Q must be symmetric"),
    "TVLQR Q not PSD": ("H.design_tvlqr(PLAN, Q=np.diag([1.0, 1.0, 1.0, -1.0]))",
                        "Q must be positive semidefinite"),
    "TVLQR Qf not PSD": ("H.design_loop_tvlqr(PLAN, Qf=-np.eye(4))",
                         "Qf must be positive semidefinite"),
    "TVLQR R = 0": ("H.design_loop_tvlqr(PLAN, R=0.0)", "R must be positive definite"),
    "sampled TVLQR R < 0": ("H.design_sampled_tvlqr(PLAN, 0.01, R=-1.0)",
                            "R must be positive definite"),
    "loop t_max too short": ("H.plan_loop(t_max=0.004)", "t_max / (knots - 1) must be >="),
    "throw t_max tiny": ("H.plan_throw(t_max=1e-9)", "t_max / (knots - 1) must be >="),
}

_SCRIPT = """
import numpy as np
from drake_hoop import hoop as H
PLAN = H.plan_loop(knots=31)
for name, call in CASES.items():
    try:
        eval(call)
    except ValueError as err:
        print(name, "|", " ".join(str(err).split()), flush=True)
    else:
        print(name, "| no error", flush=True)
print("process still alive", flush=True)
"""


@pytest.fixture(scope="module")
def process_ending_run():
    """All the calls in one child process: its output and exit code (a Drake abort ends it)."""
    import subprocess
    import sys

    cases = {name: call for name, (call, _) in PROCESS_ENDING.items()}
    run = subprocess.run([sys.executable, "-c", f"CASES = {cases!r}\n{_SCRIPT}"],
                         capture_output=True, text=True, timeout=300)
    lines = dict(line.split(" | ", 1) for line in run.stdout.splitlines() if " | " in line)
    return run, lines


@pytest.mark.parametrize("name", PROCESS_ENDING, ids=str)
def test_a_bad_weight_or_horizon_is_a_value_error_not_the_end_of_the_process(process_ending_run,
                                                                           name):
    run, lines = process_ending_run
    assert "process still alive" in run.stdout, (run.returncode, run.stderr[-2000:])
    assert PROCESS_ENDING[name][1] in lines[name]


# -- no silent coercion, no AttributeError from deep inside --------------------------------------------
@pytest.fixture(scope="module")
def plan():
    return H.plan_loop(knots=31)


X0 = [0.0, 0.0, 2.6, 3.0]
WRONG_OBJECTS = {"a string": "HoopParams()", "a bool": True, "an object": object()}


#: (function, argument, what it must be): the argument gets a wrong object.
WRONG_TYPE_CALLS = [
    (H.HoopPlant, "params", "HoopParams"), (partial(H.simulate_hoop, X0), "params", "HoopParams"),
    (H.plan_loop, "params", "HoopParams"), (H.plan_throw, "params", "HoopParams"),
    (H.release_state, "params", "HoopParams"), (H.design_balance_lqr, "params", "HoopParams"),
    (H.run_balance, "params", "HoopParams"), (H.DelayCompensatedEKF, "params", "HoopParams"),
    (partial(H.RollingBall, hoop=H.Hoop.OUTER), "params", "HoopParams"),
    (H.run_loop, "plan", "PlannedTrajectory"), (H.run_throw, "plan", "PlannedTrajectory"),
    (H.build_loop_diagram, "plan", "PlannedTrajectory"),
    (H.build_throw_diagram, "plan", "PlannedTrajectory"),
    (partial(robustness, H.LOOP), "config", "RigConfig"),
    (J.JugglerPlant, "params", "JugglerParams"), (J.BouncingReference, "params", "JugglerParams"),
    (J.simulate_mocap, "params", "JugglerParams"), (J.run_juggler, "setup", "JugglerSetup"),
    (J.build_juggler_diagram, "setup", "JugglerSetup"),
    (J.JugglerSetup, "plant_params", "JugglerParams"),
]


@pytest.mark.parametrize("wrong", WRONG_OBJECTS.values(), ids=list(WRONG_OBJECTS))
@pytest.mark.parametrize("function, argument, allowed", WRONG_TYPE_CALLS,
                         ids=lambda v: getattr(v, "__name__", None))
def test_a_wrong_object_is_a_value_error_naming_the_argument(function, argument, allowed, wrong):
    with pytest.raises(ValueError) as info:
        function(**{argument: wrong})
    assert f"{argument} must be a {allowed}" in str(info.value)
    assert repr(wrong) in str(info.value)


NOT_NUMBERS = {"a numeric string": "0.1", "a bool": True, "a complex": 0.1 + 0j, "NaN": NAN,
               "inf": INF}


#: (function, argument): the argument gets something that is not a finite real number.
NUMBER_CALLS = [
    (H.HoopParams, "Ro"), (H.HoopParams, "b"), (J.JugglerParams, "e"), (H.plan_loop, "u_max"),
    (H.plan_loop, "t_max"), (H.plan_throw, "u_max"), (partial(H.simulate_hoop, X0), "t_final"),
    (partial(H.simulate_hoop, X0), "u"), (partial(H.simulate_hoop, X0), "accuracy"),
    (H.run_balance, "psi_offset"), (H.design_balance_lqr, "R"), (J.BouncingReference, "period"),
    (J.BouncingReference, "r1_star"), (J.BouncingReference, "first_impact_time"),
    (J.JugglerSetup, "period"), (J.JugglerSetup, "r1_star"), (J.JugglerSetup, "delta"),
    (J.JugglerSetup, "omega"), (J.JugglerSetup, "drop_height"), (J.run_juggler, "n_periods"),
    (J.simulate_mocap, "rate"),
]


@pytest.mark.parametrize("bad", NOT_NUMBERS.values(), ids=list(NOT_NUMBERS))
@pytest.mark.parametrize("function, argument", NUMBER_CALLS,
                         ids=lambda v: getattr(v, "__name__", v if isinstance(v, str) else None))
def test_a_value_that_is_not_a_real_number_is_a_value_error_naming_it(function, argument, bad):
    with pytest.raises(ValueError) as info:
        function(**{argument: bad})
    assert argument in str(info.value)


@pytest.mark.parametrize("bad", NOT_NUMBERS.values(), ids=list(NOT_NUMBERS))
def test_an_entry_that_is_not_a_real_number_is_a_value_error(bad):
    with pytest.raises(ValueError, match="x0 must"):
        H.simulate_hoop([0.0, 0.0, bad, 0.0])
    with pytest.raises(ValueError, match="Q must"):
        H.design_balance_lqr(Q=[[bad, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])


@pytest.mark.parametrize("call, says", [
    (lambda: H.simulate_hoop(X0, mode=True), "unknown mode True"),
    (lambda: H.release_state(direction=True), "direction must be +1 or -1, got True"),
    (lambda: J.JugglerSetup(estimate_restitution="no"), "estimate_restitution must be True or False"),
    (lambda: J.JugglerSetup(seed=True), "seed must be an integer"),
    (lambda: H.DelayCompensatedEKF(initial_mode=True), "unknown mode True"),
    (lambda: H.run_rig(H.LOOP, None, config="x"), "config must be"),
], ids=["mode", "direction", "estimate_restitution", "seed", "ekf mode", "rig config"])
def test_a_bool_is_not_a_choice_and_a_string_is_not_a_bool(call, says):
    with pytest.raises(ValueError, match=None) as info:
        call()
    assert says in str(info.value)


def test_the_planner_hint_names_only_options_the_command_has():
    from drake_hoop.app.cli import _options_that_exist

    hint = ("Raise u_max or t_max, lower guard_margin, or try another initial guess or solver. "
            "Increase knots (now 11) or guard_margin")
    trimmed = _options_that_exist(argparse.Namespace(knots=11), hint)
    assert "guard_margin" not in trimmed and "increase knots" in trimmed.lower()
    assert _options_that_exist(argparse.Namespace(guard_margin=1.0), hint) == hint
