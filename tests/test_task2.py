"""Task 2: release state, theta_dot_des, the throw plan, and the closed loop to the inner hoop."""

import math

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from drake_hoop.hoop import (
    HoopParams,
    Mode,
    ModeSupervisor,
    build_throw_diagram,
    design_tvlqr,
    plan_throw,
    release_state,
    run_balance,
    run_throw,
    theta_dot_des,
)
from drake_hoop.hoop.model.dynamics import leave_guard
from drake_hoop.hoop.model.params import Hoop, rolling_coefficients
from drake_hoop.hoop.model.simulate import simulate_hoop
from drake_hoop.hoop.planning.throw import free_flight, free_flight_state, landing_psi_dot
from task_fixtures import task_command_summary, task_fixtures

PARAMS = HoopParams()
OUTER = rolling_coefficients(PARAMS, Hoop.OUTER)


#: ``runs(feedback, psi0)``: closed-loop runs, each 5 s past the predicted landing.
plan, design, runs = task_fixtures(
    "throw_plan", design_tvlqr,
    lambda plan, design, feedback, psi0: run_throw(plan, t_final=plan.landing.time + 5.0,
                                                   x0=[0, 0, psi0, 0], feedback=feedback,
                                                   design=design))


# -- release state and theta_dot_des ---------------------------------------------------------------

@pytest.mark.parametrize("direction", [1, -1])
def test_release_state_is_on_the_boundary_and_its_flight_hits_the_top(direction):
    release = release_state(PARAMS, direction)
    assert leave_guard(release.psi, release.psi_dot, OUTER) == pytest.approx(0.0, abs=1e-9)
    assert np.sign(release.psi_dot) == direction and math.pi / 2 < abs(release.psi) < math.pi
    x, y = free_flight(release.psi, release.psi_dot, PARAMS, release.flight_time)
    assert x == pytest.approx(-(PARAMS.Ri + PARAMS.Rb), abs=1e-12)
    assert y == pytest.approx(0.0, abs=1e-12)
    assert release.landing_psi == pytest.approx(direction * math.pi)


@pytest.mark.parametrize("direction", [1, -1])
def test_the_flight_touches_neither_hoop_before_the_top(direction):
    release = release_state(PARAMS, direction)
    t = np.linspace(0, release.flight_time, 2001)[1:-1]
    r = np.hypot(*free_flight(release.psi, release.psi_dot, PARAMS, t))
    assert np.all(r > PARAMS.Ri + PARAMS.Rb) and np.all(r <= PARAMS.Ro - PARAMS.Rb)


@pytest.mark.parametrize("direction", [1, -1])
def test_theta_dot_des_lands_the_ball_at_rest_and_is_the_minimiser(direction):
    release = release_state(PARAMS, direction)
    rate = theta_dot_des(release, PARAMS)
    assert landing_psi_dot(release, rate, PARAMS) == pytest.approx(0.0, abs=1e-12)
    for other in (rate - 0.5, rate + 0.5, 0.0):
        assert abs(landing_psi_dot(release, other, PARAMS)) > 0.1


@pytest.mark.parametrize("direction", [1, -1])
def test_uncontrolled_hybrid_flight_lands_where_and_when_predicted(direction):
    """The release state's flight in HoopPlant (u = 0, the hoop coasting) lands on the top of the
    inner hoop within 0.02 rad, at the predicted time to 1 ms."""
    release = release_state(PARAMS, direction)
    rate = theta_dot_des(release, PARAMS)
    x8 = free_flight_state(release, 0.0, rate, PARAMS)
    trajectory = simulate_hoop(x8, mode=Mode.FREE, u=0.0, t_final=release.flight_time + 0.05)
    assert trajectory.events[0][1:] == (Mode.FREE, Mode.INNER)
    assert trajectory.events[0][0] == pytest.approx(release.flight_time, abs=1e-3)
    landed = np.flatnonzero(trajectory.mode == Mode.INNER)[0]
    assert abs(trajectory.state[landed, 2] - release.landing_psi) < 0.02
    assert abs(trajectory.state[landed, 3]) < 1e-3  # psi_dot after reset (20): zero by design
    assert set(trajectory.mode[landed:]) == {Mode.INNER}


def test_release_state_rejects_a_bad_direction():
    with pytest.raises(ValueError, match="direction"):
        release_state(PARAMS, 0)


# -- the throw plan -----------------------------------------------------------------------------

def test_plan_ends_exactly_on_the_release_state(plan):
    assert plan.status == "kSolutionFound" and 0 < plan.Tf <= 3.0 + 1e-9
    np.testing.assert_allclose(plan.x_traj.value(0).ravel(), 0, atol=1e-9)
    np.testing.assert_allclose(
        plan.x_final[1:], [plan.theta_dot_des, plan.release.psi, plan.release.psi_dot], atol=1e-6)
    assert plan.landing.time == pytest.approx(plan.Tf + plan.release.flight_time)
    assert plan.landing.psi_dot == pytest.approx(0.0, abs=1e-9)
    assert np.max(np.abs(plan.u_knots)) <= plan.u_max + 1e-6


def test_plan_guard_holds_before_the_release(plan):
    """gamma_1 <= -margin (dense) up to the last interval, then rises to 0 at Tf without crossing."""
    assert plan.guard_max <= -0.9 * plan.guard_margin
    assert plan.guard_max_final_interval < 0.0
    final = leave_guard(plan.x_final[2], plan.x_final[3], OUTER)
    assert final == pytest.approx(0.0, abs=1e-6)


def test_plan_summary_has_the_release_block(plan):
    s = plan.summary()
    assert set(s["release"]) >= {"psi", "psi_dot", "theta_dot"}
    assert set(s["predicted_landing"]) >= {"time", "psi", "psi_dot"}


@pytest.mark.parametrize("kwargs, name", [(dict(direction=2), "direction"),
                                          (dict(knots=4), "knots"), (dict(u_max=0), "u_max")])
def test_plan_throw_names_bad_arguments(kwargs, name):
    with pytest.raises(ValueError, match=name):
        plan_throw(**kwargs)


# -- controllers --------------------------------------------------------------------------------

@pytest.mark.parametrize("mode, expected", [(Mode.OUTER, 11.0), (Mode.FREE, 0.0),
                                            (Mode.INNER, -7.0)])
def test_supervisor_selects_by_mode(mode, expected):
    builder = DiagramBuilder()
    supervisor = builder.AddSystem(ModeSupervisor())
    for name, value in (("mode", float(mode)), ("throw", 11.0), ("balance", -7.0)):
        source = builder.AddSystem(ConstantVectorSource([value]))
        builder.Connect(source.get_output_port(0), supervisor.GetInputPort(name))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    sub = supervisor.GetMyContextFromRoot(context)
    assert supervisor.GetOutputPort("hoop_acceleration").Eval(sub)[0] == expected


@pytest.mark.parametrize("period", [None, 0.02])
def test_throw_diagram_parts_and_hook(plan, design, period):
    seen = []
    diagram, parts = build_throw_diagram(plan, period=period, design=design,
                                         builder_hook=lambda b, p: seen.append(sorted(p)))
    assert seen and {"plant", "rolling_state", "throw_controller", "balance_controller",
                     "supervisor"} <= set(parts)
    for name in ("throw_controller", "balance_controller"):
        controller = parts[name]
        assert controller.GetInputPort("state").size() == 4
        assert (controller.num_discrete_state_groups() == 1) == (period is not None)
    assert parts["supervisor"].GetInputPort("mode").size() == 1


@pytest.mark.parametrize("offset", [0.1, -0.1])
def test_balancing_lqr_alone_holds_the_ball_from_01_rad(offset):
    trajectory, summary = run_balance(PARAMS, psi_offset=offset, t_final=3.0)
    assert summary["stayed_on_inner"]
    assert summary["worst_psi_error_last_1s"] < 0.01
    assert np.max(np.abs(trajectory.signals["u"])) <= 100.0 + 1e-9


# -- closed loop ------------------------------------------------------------------------------------

def test_closed_loop_from_rest_throws_lands_and_balances(plan, runs):
    trajectory, summary = runs(True, 0.0)
    assert summary["released"] and summary["landed"] and summary["stayed_on_inner"]
    assert summary["time_on_inner"] >= 5.0 - 1e-6
    assert summary["worst_psi_error_last_2s"] < 0.05
    assert abs(summary["landing_time"] - plan.landing.time) < 1e-3
    assert abs(summary["landing_psi"] - math.pi) < 0.02
    modes = [a for _, a, _ in trajectory.events] + [trajectory.events[-1][2]]
    assert modes == [Mode.OUTER, Mode.FREE, Mode.INNER]
    active = trajectory.signals["active"][:, 0]
    assert set(np.unique(active)) == {1.0, 2.0, 3.0}
    coasting = trajectory.signals["u"][active == 2.0]
    assert np.all(coasting == 0.0)


@pytest.mark.slow
@pytest.mark.parametrize("feedback", [True, False])
def test_from_psi0_003_feedback_succeeds_and_feedforward_does_not(runs, feedback):
    _, summary = runs(feedback, 0.03)
    success = bool(summary["stayed_on_inner"] and summary["worst_psi_error_last_2s"] is not None
                   and summary["worst_psi_error_last_2s"] < 0.05)
    assert success == feedback


def test_sampled_throw_lands_on_the_top_within_a_milliradian(plan):
    """The ideal 20 ms loop (true state, zero-order hold) with the default sampled TVLQR lands
    within 1e-3 rad and 0.01 rad/s of the top (the continuous design held for 20 ms: 0.095 rad,
    1.5 rad/s) and keeps the ball there."""
    _, summary = run_throw(plan, t_final=plan.landing.time + 2.5, period=0.02)
    assert summary["landed"] and summary["stayed_on_inner"]
    assert abs(summary["landing_psi"] - math.pi) < 1e-3
    assert abs(summary["landing_psi_dot"]) < 0.01
    assert summary["worst_psi_error_last_2s"] < 0.01


def test_sampled_design_needs_its_own_period(plan):
    from drake_hoop.hoop import TrajectoryStabilizer, design_sampled_tvlqr

    design = design_sampled_tvlqr(plan, 0.02)
    assert design.period == 0.02 and design.u_samples.size == math.ceil(plan.Tf / 0.02)
    for period in (None, 0.01):
        with pytest.raises(ValueError, match="period"):
            TrajectoryStabilizer(design, period=period)


def test_sampled_controller_applies_the_held_gains_at_the_ticks_and_coasts_from_tf(plan):
    from drake_hoop.hoop import TrajectoryStabilizer, design_sampled_tvlqr

    design = design_sampled_tvlqr(plan, 0.02)
    controller = TrajectoryStabilizer(design, period=0.02, u_max=1e3)
    for k in (0, 7, len(design.u_samples) - 1):
        t = k * 0.02
        x = plan.x_traj.value(t).ravel() + [0.0, 0.1, 0.01, -0.2]
        assert controller.command(t, x) == pytest.approx(design.sample_law(t, x), abs=1e-9)
    assert controller.command(plan.Tf, plan.x_final) == 0.0


@pytest.mark.parametrize("turns", [0, 1, -1, 2])
def test_balancing_lqr_treats_psi_and_psi_plus_2pi_alike(turns):
    from drake_hoop.hoop import make_balance_controller

    controller = make_balance_controller(PARAMS)
    x = np.array([0.0, 0.3, math.pi + 0.05, -0.2])
    expected = -(controller.K @ (x - controller.x_eq)).item()
    shifted = x + [0.0, 0.0, 2 * math.pi * turns, 0.0]
    assert controller.command(0.0, shifted) == pytest.approx(expected, abs=1e-9)


# -- command line ---------------------------------------------------------------------------------

@pytest.mark.slow
def test_task2_command_writes_the_files(tmp_path):
    summary = task_command_summary("task2", tmp_path)
    assert set(summary["release"]) >= {"psi", "psi_dot", "theta_dot"}
    assert {"theta_dot_des", "predicted_landing", "closed_loop"} <= set(summary)
    assert summary["closed_loop"]["landed"] and summary["closed_loop"]["stayed_on_inner"]
    with np.load(tmp_path / "task2_plan.npz") as arrays:
        assert arrays["x_knots"].shape == (31, 4)
    for name in ("task2_closed_loop.npz", "task2.png"):
        assert (tmp_path / name).stat().st_size > 0


@pytest.mark.slow
@pytest.mark.parametrize("psi0", [0.0, 0.05])
def test_ideal_throw_matches_a_run_at_accuracy_1e_10(plan, design, psi0, monkeypatch):
    """`throw_simulation` (`THROW_RELEASE_ACCURACY` over the release window) against the whole run at
    1e-10: the release and landing times within 1e-6 s and the final state, theta and the
    spin angle phi included, within 1e-5 (the accuracy bounds the loops promise)."""
    import drake_hoop.hoop.control.loops as loops

    run, _ = run_throw(plan, x0=[0, 0, psi0, 0], t_final=6.0, design=design)
    monkeypatch.setitem(loops.THROW_SIMULATION, "accuracy", 1e-10)
    reference, _ = run_throw(plan, x0=[0, 0, psi0, 0], t_final=6.0, design=design)
    assert [e[1:] for e in run.events] == [e[1:] for e in reference.events]
    assert (Mode.FREE, Mode.INNER) in [e[1:] for e in run.events]
    np.testing.assert_allclose([e[0] for e in run.events], [e[0] for e in reference.events],
                               rtol=0, atol=1e-6)
    np.testing.assert_allclose(run.state[-1], reference.state[-1], rtol=0, atol=1e-5)


def test_throw_simulation_tightens_the_release_window(plan):
    from drake_hoop.hoop.control.loops import (THROW_RELEASE_ACCURACY, THROW_RELEASE_WINDOW,
                                               THROW_SIMULATION, throw_simulation)

    settings = throw_simulation(plan)
    (start, end, accuracy), = settings["accuracy_windows"]
    assert start == pytest.approx(plan.Tf - THROW_RELEASE_WINDOW) and end > plan.Tf
    assert accuracy == THROW_RELEASE_ACCURACY < settings["accuracy"] == THROW_SIMULATION["accuracy"]
