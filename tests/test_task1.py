"""Task 1: the loop-the-loop plan, its TVLQR and the closed loop on the hybrid plant."""

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from drake_hoop.app.cli import main
from drake_hoop.hoop import (
    LOOP,
    HoopParams,
    Mode,
    PlanningError,
    build_loop_diagram,
    design_loop_tvlqr,
    plan_loop,
    run_loop,
)
from drake_hoop.hoop.model.dynamics import leave_guard, rolling_derivatives
from drake_hoop.hoop.model.params import Hoop, rolling_coefficients
from drake_hoop.hoop.planning.guards import GUARD_POINTS, hermite_state
from drake_hoop.hoop.planning.ocp import MODELS, rolling_model
from drake_hoop.hoop.planning.plans import LOOP_GUARD_MARGIN
from drake_hoop.hoop.rig import RigConfig
from drake_hoop.hoop.control.tasks import LOOP_REST_RATE
from task_fixtures import task_command_summary, task_fixtures

OUTER = rolling_coefficients(HoopParams(), Hoop.OUTER)


#: ``runs(feedback, psi0)``: closed-loop runs shared by several tests.
plan, design, runs = task_fixtures(
    "loop_plan", design_loop_tvlqr,
    lambda plan, design, feedback, psi0: run_loop(plan, feedback=feedback, x0=[0, 0, psi0, 0],
                                                  design=design))


# -- the plan ---------------------------------------------------------------------------------------

def test_plan_meets_the_boundary_conditions_and_bounds(plan):
    assert plan.status == "kSolutionFound"
    assert 0 < plan.Tf <= 3.0 + 1e-9
    np.testing.assert_allclose(plan.x_traj.value(0).ravel(), 0, atol=1e-9)
    np.testing.assert_allclose(plan.x_final[1:], [0, -2 * math.pi, 0], atol=1e-6)
    assert np.max(np.abs(plan.u_knots)) <= plan.u_max + 1e-6
    assert plan.cost > 0 and plan.solve_time_s > 0


def test_guard_holds_on_a_dense_grid(plan):
    t, gamma = plan.dense_guard(per_interval=100)
    assert t.size > 100 * (plan.knots - 1)
    assert np.max(gamma) <= -0.9 * plan.guard_margin
    assert plan.guard_max == pytest.approx(np.max(plan.dense_guard()[1]))


def test_the_default_plan_keeps_the_loop_margin_at_its_turning_points_and_over_the_top(plan):
    """Closed forms of gamma_1 (14) <= -margin: where psi_dot = 0, cos psi >= margin / g (the
    ball turns at least arccos(margin / g) below the horizontal); at psi = -pi,
    (Ro - Rb) psi_dot^2 >= g + margin. Checked to the tolerance the planner allows (0.9 margin)."""
    assert plan.guard_margin == LOOP_GUARD_MARGIN
    t, _ = plan.dense_guard(per_interval=100)
    _, _, psi, rate = plan.x_traj.vector_values(t)
    margin = 0.9 * LOOP_GUARD_MARGIN
    turning = np.flatnonzero(np.sign(rate[1:-1]) != np.sign(rate[2:])) + 1
    assert turning.size >= 2  # the swing that pumps the ball, and the one after the top
    assert np.all(np.cos(psi[turning]) >= margin / OUTER.g - 1e-3)
    top = np.argmin(np.abs(psi + math.pi))
    assert abs(psi[top] + math.pi) < 1e-2
    assert OUTER.rho * rate[top] ** 2 >= OUTER.g + margin


@pytest.mark.parametrize("s", GUARD_POINTS)
def test_guard_points_are_points_of_the_reconstructed_trajectory(plan, s):
    """The constrained in-between points are the cubic interpolant that the plan returns."""
    tk, xk, uk = plan.t_knots, plan.x_knots, plan.u_knots
    for k in (0, plan.knots // 2, plan.knots - 2):
        h = tk[k + 1] - tk[k]
        x = hermite_state(s, h, xk[k], uk[k], xk[k + 1], uk[k + 1], OUTER)
        np.testing.assert_allclose(x, plan.x_traj.value(tk[k] + s * h).ravel(), atol=1e-9)
        assert leave_guard(x[2], x[3], OUTER) <= -plan.guard_margin + 1e-6


def test_plan_satisfies_its_own_dynamics(plan):
    """Re-integrating (24) under the planned (first-order-hold) input from each knot to the next."""
    tk, xk = plan.t_knots, plan.x_knots
    worst = 0.0
    for k in range(plan.knots - 1):
        sol = solve_ivp(lambda t, x: rolling_derivatives(x, plan.u_traj.value(t)[0, 0], OUTER),
                        (tk[k], tk[k + 1]), xk[k], rtol=1e-10, atol=1e-12)
        worst = max(worst, np.max(np.abs(sol.y[[0, 2], -1] - xk[k + 1][[0, 2]])))
    assert worst < 1e-3


@pytest.mark.parametrize("x, u", [([0, 0, 0, 0], 0.0), ([0.3, -2.0, 2.5, 7.0], 60.0),
                                  ([-1.0, 4.0, -4.0, -11.0], -100.0)])
def test_symbolic_and_template_models_have_the_same_equations(x, u):
    derivatives = []
    for model in MODELS:
        system = rolling_model(HoopParams(), model)
        context = system.CreateDefaultContext()
        context.SetContinuousState(x)
        system.get_input_port(0).FixValue(context, [u])
        derivatives.append(system.EvalTimeDerivatives(context).CopyToVector())
    np.testing.assert_allclose(derivatives[0], derivatives[1], rtol=1e-12)
    np.testing.assert_allclose(derivatives[0], rolling_derivatives(x, u, OUTER), rtol=1e-12)


def test_template_model_plan_is_a_valid_plan():
    """The Python TemplateSystem transcribes the same OCP (it may end in another local minimum)."""
    other = plan_loop(knots=31, model="template")
    np.testing.assert_allclose(other.x_final[1:], [0, -2 * math.pi, 0], atol=1e-6)
    assert other.guard_max <= -0.9 * other.guard_margin


def test_infeasible_bound_raises_planning_error():
    with pytest.raises(PlanningError, match=r"u_max = 20"):
        plan_loop(u_max=20.0, knots=31)


@pytest.mark.parametrize("kwargs, name", [
    (dict(knots=3), "knots"), (dict(knots=20.5), "knots"), (dict(u_max=-1.0), "u_max"),
    (dict(u_max=float("nan")), "u_max"), (dict(t_max=0.0), "t_max"),
    (dict(guard_margin=0.0), "guard_margin"), (dict(solver="cplex"), "solver"),
    (dict(model="casadi"), "model"),
])
def test_bad_arguments_are_named(kwargs, name):
    with pytest.raises(ValueError, match=name):
        plan_loop(**kwargs)


# -- the controller -----------------------------------------------------------------------------

@pytest.mark.parametrize("period", [None, 0.02])
def test_controller_ports_and_saturation(plan, design, period):
    diagram, parts = build_loop_diagram(plan, period=period, design=design)
    controller = parts["controller"]
    assert controller.GetInputPort("state").size() == 4
    assert controller.GetOutputPort("hoop_acceleration").size() == 1
    assert (controller.num_discrete_state_groups() == 1) == (period is not None)
    far_off = plan.x_traj.value(0.5).ravel() + [0, 0, 1.0, 5.0]
    assert abs(controller.command(0.5, far_off)) == pytest.approx(plan.u_max)
    assert {"plant", "rolling_state", "controller"} <= set(parts)


@pytest.mark.parametrize("t", [0.0, 0.37, 1.5, 2.99])
def test_controller_applies_the_tvlqr_law_of_the_design(plan, design, t):
    """The Drake-system controller computes (29)/(31): u*(t) - K(t)(x - x*(t)) - k0(t)."""
    controller = build_loop_diagram(plan, design=design)[1]["controller"]
    x = plan.x_traj.value(t).ravel() + [0.0, 0.1, -0.02, 0.05]
    expected = (plan.u_traj.value(t)[0, 0] - (design.K.value(t) @ (x - plan.x_traj.value(t).ravel())
                                              ).item() - design.k0.value(t).item())
    assert controller.command(t, x) == pytest.approx(np.clip(expected, -100, 100), abs=1e-9)


@pytest.mark.parametrize("turns", [0, 1, -1])
def test_hold_after_tf_is_the_stationary_lqr_with_psi_wrapped(plan, design, turns):
    controller = build_loop_diagram(plan, design=design)[1]["controller"]
    hold = design.hold
    x = hold.x_eq + [0.0, 0.2, 0.03, -0.1]
    expected = hold.u_eq - (hold.K @ (x - hold.x_eq)).item()
    shifted = x + [0.0, 0.0, 2 * math.pi * turns, 0.0]
    assert controller.command(plan.Tf + 0.5, shifted) == pytest.approx(expected, abs=1e-9)


def test_designs_are_cached_per_plan_data_and_weights(plan, design):
    again = design_loop_tvlqr(plan_loop())  # an equal plan, another object
    assert again.K is design.K and again.hold is not None
    other = design_loop_tvlqr(plan, Q=np.diag([0.1, 1.0, 50.0, 1.0]))
    assert other.K is not design.K
    assert not np.allclose(other.K.value(1.0), design.K.value(1.0))


def test_builder_hook_sees_the_parts_before_build(plan, design):
    seen = {}

    def hook(builder, parts):
        seen.update(parts)
        parts["extra"] = "added"

    _, parts = build_loop_diagram(plan, builder_hook=hook, design=design)
    assert "plant" in seen and parts["extra"] == "added"


# -- closed loop ---------------------------------------------------------------------------------

@pytest.mark.parametrize("psi0", [0.0, 0.05, 0.1])
def test_feedback_goes_round_and_settles_at_the_bottom(runs, psi0):
    trajectory, summary = runs(True, psi0)
    assert summary["completed_loop"] and not summary["left_hoop"]
    assert set(trajectory.mode) == {Mode.OUTER}
    assert abs(summary["final_error"]["psi"]) < 0.01
    assert abs(summary["final_error"]["psi_dot"]) < 0.05
    assert np.max(np.abs(trajectory.signals["u"])) <= 100.0 + 1e-9


@pytest.fixture(scope="module")
def fast_plan():
    """A 2-s loop (t_max = 2, 31 knots, guard margin 1 m/s^2): a local minimum whose open loop is
    fragile (with the default, larger margin the planned input alone completes it)."""
    return plan_loop(t_max=2.0, knots=31, guard_margin=1.0)


@pytest.mark.parametrize("feedback", [False, True])
def test_from_psi0_005_feedforward_drops_the_fast_loop_and_feedback_completes(fast_plan, feedback):
    trajectory, summary = run_loop(fast_plan, feedback=feedback, x0=[0, 0, 0.05, 0])
    if feedback:
        assert summary["completed_loop"] and not summary["left_hoop"]
        assert abs(summary["final_error"]["psi"]) < 0.01
    else:
        assert summary["left_hoop"] and not summary["completed_loop"]
        assert (Mode.OUTER, Mode.FREE) in [(a, b) for _, a, b in trajectory.events]
        assert 0.0 < summary["left_hoop_time"] < fast_plan.Tf


def test_from_psi0_005_feedforward_strays_far_more_than_feedback(plan, runs):
    """The default (cheapest) plan: FF from psi0 = 0.05 does not drop the ball in this ideal model
    (see the report), but over the second half of the plan it strays from psi* 20 times as far."""
    def worst_psi_error(trajectory):
        sel = (trajectory.t >= plan.Tf / 2) & (trajectory.t <= plan.Tf)
        nominal = np.array([plan.x_traj.value(t)[2, 0] for t in trajectory.t[sel]])
        return np.max(np.abs(trajectory.column("psi")[sel] - nominal))

    ff, _ = runs(False, 0.05)
    fb, _ = runs(True, 0.05)
    assert worst_psi_error(ff) > 20 * worst_psi_error(fb)


@pytest.mark.parametrize("rate", [0.0, 0.29, -0.29, 0.31, -0.5, 2.0])
def test_the_loop_judge_asks_for_the_ball_at_rest_at_the_end(plan, runs, rate):
    """The same completed run with its last psi_dot replaced: success iff |psi_dot| <= 0.3."""
    trajectory, _ = runs(True, 0.05)
    state = trajectory.state.copy()
    state[-1, trajectory.state_names.index("psi_dot")] = rate
    ok, reason, summary = LOOP.judge(dataclasses.replace(trajectory, state=state), plan)
    assert summary["completed_loop"]
    assert ok is (abs(rate) <= LOOP_REST_RATE)
    assert (reason == "") if ok else ("did not come to rest" in reason and f"{rate:+.3f}" in reason)


@pytest.mark.parametrize("u_max, expected", [(None, RigConfig().motor_max_acceleration),
                                             (80.0, 80.0)])
def test_the_loop_controllers_on_the_rig_saturate_at_the_motor_limit_unless_told(u_max, expected):
    assert RigConfig(controller_u_max=u_max).controller_saturation == expected


def test_sampled_controller_at_50_hz_still_completes(plan, design):
    trajectory, summary = run_loop(plan, feedback=True, period=0.02, design=design)
    assert summary["completed_loop"] and not summary["left_hoop"]
    u = trajectory.signals["u"][:, 0]
    sel = (trajectory.t > 0.011) & (trajectory.t < 0.019)
    assert np.ptp(u[sel]) == 0.0  # held between samples


# -- command line ---------------------------------------------------------------------------------

@pytest.mark.slow
def test_task1_command_writes_the_files(tmp_path):
    summary = task_command_summary("task1", tmp_path)
    for run in ("feedback", "feedforward"):
        assert set(summary[run]) >= {"completed_loop", "left_hoop", "final_error"}
    assert summary["feedback"]["completed_loop"]
    with np.load(tmp_path / "task1_plan.npz") as plan_arrays:
        assert plan_arrays["x"].shape[1] == 4
        assert np.allclose(np.diff(plan_arrays["t"])[:-1], 1e-3)
        assert plan_arrays["x_knots"].shape == (31, 4)
    for name in ("task1_feedback.npz", "task1_feedforward.npz", "task1.png"):
        assert (tmp_path / name).stat().st_size > 0


@pytest.mark.parametrize("argv", [["--knots", "2"], ["--u-max", "-5"], ["--loop", "real"]])
def test_task1_command_rejects_bad_options(tmp_path, argv, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["task1", "--out", str(tmp_path), *argv])
    assert exit_info.value.code == 2
    assert "error" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.parametrize("x0", [[0, 0, 0.05, 0], None])
def test_ideal_loop_matches_a_run_at_accuracy_1e_10(plan, x0, monkeypatch):
    """`LOOP_SIMULATION` against the same run at accuracy 1e-10: event times within 1e-6 s,
    the final state within 1e-5 (the accuracy bounds the loops promise)."""
    import drake_hoop.hoop.control.loops as loops

    run, _ = run_loop(plan, feedback=True, x0=x0, t_final=plan.Tf + 2.0)
    monkeypatch.setitem(loops.LOOP_SIMULATION, "accuracy", 1e-10)
    reference, _ = run_loop(plan, feedback=True, x0=x0, t_final=plan.Tf + 2.0)
    assert [e[1:] for e in run.events] == [e[1:] for e in reference.events]
    np.testing.assert_allclose([e[0] for e in run.events], [e[0] for e in reference.events],
                               rtol=0, atol=1e-6)
    np.testing.assert_allclose(run.state[-1], reference.state[-1], rtol=0, atol=1e-5)
