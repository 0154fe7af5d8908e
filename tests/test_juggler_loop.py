"""Closed-loop juggler: Theorem 3.2 in the ideal loop, the implementation layer, restitution mismatch."""

import numpy as np
import pytest
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator

from drake_hoop.juggler import JugglerParams, JugglerSetup, build_juggler_diagram, run_juggler
from drake_hoop.juggler.ballistics import flight_state
from drake_hoop.hybrid import simulate_hybrid
from drake_hoop.juggler.loop import SIMULATION, _add_sample_log, _signal_ports, _with_samples
from drake_hoop.juggler.summary import (STEADY_FROM_IMPACT, TRACKING_BOUNDS, run_summary,
                                        tracking_start)
from drake_hoop.juggler.plant import JugglerMode
from drake_hoop.juggler.piston_plan import POLICIES

N_PERIODS = 6


def _from_third(run):
    rows = run.impacts[2:]
    assert len(rows) >= N_PERIODS - 2, "the loop lost the ball"
    return (np.array([r["timing_error_s"] for r in rows]),
            np.array([r["speed_error_m_s"] for r in rows]))


@pytest.fixture(scope="module")
def ideal_runs():
    return {T: run_juggler(JugglerSetup(period=T), n_periods=N_PERIODS) for T in (0.2, 0.3, 0.4)}


@pytest.mark.slow
@pytest.mark.parametrize("period", [0.2, 0.3, 0.4])
def test_theorem_3_2_tracking_from_the_third_impact(ideal_runs, period):
    run = ideal_runs[period]
    dt, dv = _from_third(run)
    assert np.all(np.abs(dt) <= 2e-3), dt
    assert np.all(np.abs(dv) <= 0.02), dv
    # Impacts land on successive reference impacts, one period apart.
    times = np.array([r["t"] for r in run.impacts[2:]])
    assert np.allclose(np.diff(times), period, atol=2e-3)
    x21 = run.trajectory.column("x21")
    p = run.setup.plant_params
    assert p.x21_min <= x21.min() and x21.max() <= p.x21_max
    assert tracking_start(run.impacts, *TRACKING_BOUNDS["ideal"]) <= 3


@pytest.mark.parametrize("period", [0.2, 0.4])
def test_piston_reference_meets_the_impact_condition_inside_the_stroke(ideal_runs, period):
    run = ideal_runs[period]
    tr = run.trajectory
    ref = tr.signals["piston_reference"]
    ctrl = JugglerSetup().plant_params
    assert ref[:, 0].min() >= ctrl.x21_min and ref[:, 0].max() <= ctrl.x21_max
    # The paper's ramp z1 leaves the stroke by far; the planned reference never does.
    assert tr.signals["z"][:, 0].min() < ctrl.x21_min - 0.02
    # At each planned impact the piston is at r1*.
    for row in run.impacts[2:]:
        assert abs(row["x21"] - run.setup.r1_star) < 2e-4


@pytest.mark.parametrize("period", [0.2, 0.3, 0.4])
def test_recorded_rise_after_each_impact_is_the_closed_form_flight(ideal_runs, period):
    """Closed form of flow (1) while rising: from the post-impact sample (h, w) at t_n the ball is at
    ``(h + w s - g_u s^2 / 2, w - g_u s)``, s = t - t_n, until the apex jump. Every recorded sample
    of each rising arc, also those interpolated in the step that starts at the impact, is on it."""
    run = ideal_runs[period]
    tr, p = run.trajectory, run.setup.plant_params
    checked = 0
    for row in run.impacts:
        start = np.flatnonzero((tr.t == row["t"]) & (tr.state[:, 1] == row["x12_after"]))[-1]
        arc = np.flatnonzero((tr.j == tr.j[start]) & (tr.mode == JugglerMode.RISING))
        # Leave out the pre-jump sample at the apex: Drake isolates it to a time tolerance.
        arc = arc[(arc > start) & ~np.isin(tr.t[arc], [event[0] for event in tr.events])]
        h, w = tr.state[start, 0], tr.state[start, 1]
        for i in arc:
            expected = flight_state(h, w, tr.t[i] - tr.t[start], p.g_u, p.g_d)
            assert tr.state[i, :2] == pytest.approx(expected, abs=1e-9), (row["index"], tr.t[i])
        checked += arc.size
    assert checked >= 10 * len(run.impacts)


@pytest.mark.parametrize("period", [0.2, 0.4])
def test_ideal_loop_epsilon_is_set_by_the_grid(ideal_runs, period):
    """Definition 3.1 in the ideal loop. Its impacts are microseconds from the reference's, far
    inside one grid step (`epsilon_tracking`'s resolution, 1e-4 s), so the grid point between the
    two jumps is matched one step later, where the reference has moved on by its own flow just after
    a jump: ``resolution * hypot(g_u, r2*)`` (closed form). Add the speed error at the impacts and
    the record's linear interpolation of the height, ``g_d dt^2 / 8`` for samples dt apart."""
    run = ideal_runs[period]
    summary = run_summary(run)
    p, resolution = run.setup.plant_params, 1e-4
    dt = SIMULATION["ideal"]["sample_period"]
    bound = (resolution * np.hypot(p.g_u, run.r2_star) + p.g_d * dt**2 / 8
             + summary["max_abs_speed_error_from_impact_5_m_s"])
    assert summary["max_abs_timing_error_from_impact_5_s"] < 0.1 * resolution
    assert 0 < summary["epsilon_tracking"]["epsilon"] <= bound, (summary["epsilon_tracking"], bound)


@pytest.mark.parametrize("policy", POLICIES)
def test_flowing_piston_reference_stays_on_the_plan(policy):
    """The ideal loop's tracked (p, p_dot, p_ddot) is `PistonTracking`'s q plus the offsets the
    controller set when the plan segment in force began; q integrates the segment's jerk, so in
    exact arithmetic it is the segment (closed form: the cubic rows of the plan, read through
    ``piston_reference``). Checked at every step, to the integrator's error."""
    from drake_hoop.hybrid import simulate_hybrid

    setup = JugglerSetup(period=0.2, policy=policy)
    diagram, parts = build_juggler_diagram("ideal", setup)
    plant, ctrl = parts["plant"], parts["controller"]
    context = diagram.CreateDefaultContext()
    plant.set_initial_state(plant.GetMyMutableContextFromRoot(context), [0.3, 0.0, 0.0, 0.0])
    worst = np.zeros(3)

    def check(root):
        sub = ctrl.GetMyContextFromRoot(root)
        q = ctrl.GetInputPort("flowing_reference").Eval(sub)
        _, dp, dv, da = ctrl.GetOutputPort("reference_segment").Eval(sub)
        p, v, a = ctrl.GetOutputPort("piston_reference").Eval(sub)
        worst[:] = np.maximum(worst, np.abs([q[0] + dp - p, q[1] + dv - v, q[2] + da - a]))

    settings = {k: v for k, v in SIMULATION["ideal"].items() if k != "sample_period"}
    simulate_hybrid(diagram, plant, 1.3, context=context, record="events", on_step=check,
                    **settings)
    assert worst[0] < 1e-9 and worst[1] < 1e-8 and worst[2] < 1e-7, worst


def test_clipped_ramp_is_worse_than_the_planned_reference_at_0_4(ideal_runs):
    ramp = run_juggler(JugglerSetup(period=0.4, policy="clipped_ramp"), n_periods=N_PERIODS)
    dt_ramp, dv_ramp = _from_third(ramp)
    dt_plan, dv_plan = _from_third(ideal_runs[0.4])
    assert np.abs(dt_ramp).max() > 2e-3  # at 0.4 s the clipped ramp does not settle
    assert np.abs(dt_ramp).max() > 10 * np.abs(dt_plan).max()


#: Implementation layer: periods and seeds of the tracking tests, and the bounds from impact 5 on.
HW_PERIODS = (0.15, 0.3, 0.5)
HW_SEEDS = (0, 1, 2)
HW_TIMING_BOUND_S, HW_SPEED_BOUND_M_S = 3e-3, 0.03


@pytest.fixture(scope="module")
def implementation_runs():
    return {(T, seed): run_juggler(JugglerSetup(period=T, layer="hardware", seed=seed), n_periods=10)
            for T in HW_PERIODS for seed in HW_SEEDS}


@pytest.mark.slow
@pytest.mark.parametrize("period", HW_PERIODS)
def test_implementation_layer_tracks_from_impact_5_at_every_seed(implementation_runs, period):
    """Worst case over the seeds: every impact from the fifth within 3 ms and 0.03 m/s."""
    worst_t = worst_v = 0.0
    for seed in HW_SEEDS:
        run = implementation_runs[period, seed]
        rows = run.impacts[STEADY_FROM_IMPACT - 1:]
        assert len(rows) >= 6, f"seed {seed}: the loop lost the ball"
        worst_t = max(worst_t, max(abs(r["timing_error_s"]) for r in rows))
        worst_v = max(worst_v, max(abs(r["speed_error_m_s"]) for r in rows))
        assert run_summary(run)["piston_inside_stroke"]
    assert worst_t <= HW_TIMING_BOUND_S, worst_t
    assert worst_v <= HW_SPEED_BOUND_M_S, worst_v


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
def test_implementation_layer_at_the_shortest_period(seed):
    """T_r = 0.1 s with delta = 0.05 s and the detector's peak length below the period."""
    run = run_juggler(JugglerSetup(period=0.1, layer="hardware", seed=seed, delta=0.05,
                                   peak_length=0.08), n_periods=12)
    rows = run.impacts[STEADY_FROM_IMPACT - 1:]
    assert len(rows) >= 6
    assert max(abs(r["timing_error_s"]) for r in rows) <= HW_TIMING_BOUND_S
    assert max(abs(r["speed_error_m_s"]) for r in rows) <= HW_SPEED_BOUND_M_S


@pytest.mark.slow
@pytest.mark.parametrize("period", HW_PERIODS)
def test_detector_counts_every_impact_once(implementation_runs, period):
    for seed in HW_SEEDS:
        run = implementation_runs[period, seed]
        counted = run.trajectory.signals["bounce_count"][-1, 0]
        # The last impact may be too recent for its detection to have reached the output.
        late = run.impacts and run.trajectory.t[-1] - run.impacts[-1]["t"] < 3e-3
        assert counted in ((len(run.impacts), len(run.impacts) - 1) if late
                           else (len(run.impacts),)), (seed, counted, len(run.impacts))


@pytest.mark.slow
def test_epsilon_of_definition_3_1_is_small_on_the_implementation_layer(implementation_runs):
    """Worst case over periods and seeds: epsilon after impact 5 below 0.05 (m and m/s together:
    a timing error of a few ms moves the velocity by g_d times it at a jump)."""
    worst = max(run_summary(run)["epsilon_tracking"]["epsilon"] for run in implementation_runs.values())
    assert 0 < worst < 0.05, worst


@pytest.mark.slow
def test_restitution_mismatch_offset_and_its_removal_by_estimation():
    truth, believed = JugglerParams(e=0.70), JugglerParams()
    runs = {est: run_juggler(JugglerSetup(period=0.2, plant_params=truth, controller_params=believed,
                                          estimate_restitution=est), n_periods=8)
            for est in (False, True)}
    fixed = run_summary(runs[False])["steady_timing_offset_s"]
    estimated = run_summary(runs[True])["steady_timing_offset_s"]
    assert abs(fixed) > 0.010  # an offset of tens of ms
    assert abs(estimated) < 0.1 * abs(fixed)
    assert runs[True].trajectory.signals["restitution"][-1, 0] == pytest.approx(0.70, abs=0.01)


@pytest.mark.parametrize("seed, period", [(0, 0.2), (3, 0.3)])
def test_implementation_layer_log_is_the_sampled_record(seed, period):
    """`run_juggler` records the implementation layer from a Drake log at its samples; the record
    equals `simulate_hybrid`'s own 1 ms samples of the same run (states up to the rounding of its
    interpolation at the step ends)."""
    setup = JugglerSetup(period=period, layer="hardware", seed=seed)
    t_final = 0.45 + period
    logged = run_juggler(setup, t_final).trajectory
    diagram, parts = build_juggler_diagram("hardware", setup)
    context = diagram.CreateDefaultContext()
    parts["plant"].set_initial_state(parts["plant"].GetMyMutableContextFromRoot(context),
                                     [setup.drop_height, 0.0, setup.r1_star, 0.0])
    sampled = simulate_hybrid(diagram, parts["plant"], t_final, context=context,
                              signals=_signal_ports(parts), **SIMULATION["hardware"])
    assert len(sampled.events) >= 2  # the record holds impacts
    np.testing.assert_array_equal(logged.t, sampled.t)
    np.testing.assert_array_equal(logged.mode, sampled.mode)
    np.testing.assert_array_equal(logged.j, sampled.j)
    np.testing.assert_allclose(logged.state, sampled.state, rtol=0, atol=1e-14)
    assert logged.signals.keys() == sampled.signals.keys()
    for name, values in sampled.signals.items():
        np.testing.assert_array_equal(logged.signals[name], values, err_msg=name)


@pytest.mark.parametrize("period", [0.2, 0.35])
def test_ideal_samples_from_the_step_ends_are_the_flow(period):
    """The ideal loop's 5 ms samples are formed from its step ends: between two of them the flow
    is a polynomial of degree at most three (ball under constant acceleration, piston on the
    plan's cubic), so the cubic Hermite interpolant is exact. Checked against a Drake log that
    ends a step at every sample, both at accuracy 1e-10."""
    setup = JugglerSetup(period=period)
    t_final = 0.45 + 2 * period
    formed = run_juggler(setup, t_final, accuracy=1e-10).trajectory
    logged = {}
    diagram, parts = build_juggler_diagram("ideal", setup, builder_hook=lambda builder, parts:
                                           logged.update(sink=_add_sample_log(builder, parts, 5e-3)))
    context = diagram.CreateDefaultContext()
    parts["plant"].set_initial_state(parts["plant"].GetMyMutableContextFromRoot(context),
                                     [setup.drop_height, 0.0, setup.r1_star, 0.0])
    settings = {k: v for k, v in SIMULATION["ideal"].items() if k != "sample_period"}
    settings.update(accuracy=1e-10, event_tolerance=1e-12, record="events")
    signals = _signal_ports(parts)
    sampled = simulate_hybrid(diagram, parts["plant"], t_final, context=context, signals=signals,
                              **settings)
    log = logged["sink"].FindLog(context)
    sampled = _with_samples(sampled, log.sample_times(), log.data(),
                            {name: port.size() for name, port in signals.items()})
    assert len(formed.events) >= 4 and len(formed.t) == len(sampled.t)
    grid = ~np.isin(formed.t, [event[0] for event in formed.events])
    assert grid.sum() >= (t_final - 0.1) / 5e-3
    np.testing.assert_allclose(formed.t[grid], sampled.t[grid], rtol=0, atol=1e-13)
    np.testing.assert_allclose(formed.state[grid], sampled.state[grid], rtol=0, atol=1e-9)
    for name, atol in (("reference", 1e-10), ("z", 1e-9), ("restitution", 0.0),
                       ("piston_reference", [1e-9, 1e-8, 1e-6])):
        error = np.abs(formed.signals[name][grid] - sampled.signals[name][grid]).max(axis=0)
        assert np.all(error <= atol), (name, error)


@pytest.mark.parametrize("bounce", [1, 2])
def test_servo_samples_the_re_plan_of_its_own_sample(bounce):
    """The controller's sample is a discrete update like the servo's: at the sample that handles
    a bounce, ``piston_reference`` is already the new plan's, the plan the sample then stores."""
    setup = JugglerSetup(period=0.2, layer="hardware")
    record = run_juggler(setup, 0.9).trajectory
    count = record.signals["bounce_count"][:, 0]
    handled = record.t[1:][np.diff(count) > 0][bounce]  # the sample after the detector counted
    diagram, parts = build_juggler_diagram("hardware", setup)
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    parts["plant"].set_initial_state(parts["plant"].GetMyMutableContextFromRoot(root),
                                     [setup.drop_height, 0.0, setup.r1_star, 0.0])
    ResetIntegratorFromFlags(simulator, "runge_kutta5", 2e-3)
    root.SetAccuracy(1e-6)
    ctrl = parts["controller"]
    simulator.AdvanceTo(handled)  # the sample's updates wait for the next step
    context = ctrl.GetMyContextFromRoot(root)
    assert ctrl._bounce_pending(context)
    old = ctrl.plan_value(context, handled)
    sampled = ctrl.GetOutputPort("piston_reference").Eval(context).copy()
    simulator.AdvanceTo(handled + 0.5 * SIMULATION["hardware"]["sample_period"])
    new = ctrl.plan_value(ctrl.GetMyContextFromRoot(root), handled)
    assert not ctrl._bounce_pending(ctrl.GetMyContextFromRoot(root))
    np.testing.assert_array_equal(sampled[:2], new[:2])
    assert abs(sampled[0] - old[0]) > 1e-6  # the re-plan moved the reference


@pytest.mark.parametrize("layer", ["ideal", "hardware"])
def test_diagram_ports_are_named_for_visualisers(layer):
    diagram, parts = build_juggler_diagram(layer)
    state = parts["plant"].GetOutputPort("state")
    ref = parts["reference"].GetOutputPort("reference")
    assert state.size() == 4 and ref.size() == 2
    ctx = diagram.CreateDefaultContext()
    # State-only outputs: evaluating them needs no input (no algebraic loop through them).
    assert state.Eval(parts["plant"].GetMyContextFromRoot(ctx)).shape == (4,)
    expected = {"ideal": {"plant", "reference", "controller", "piston_tracking"},
                "hardware": {"plant", "reference", "controller", "bounce_sensor", "bounce_detector",
                             "piston_encoder", "savitzky_golay", "pid", "actuator"}}[layer]
    assert set(parts) == expected


@pytest.mark.parametrize("kwargs, word", [(dict(layer="quantum"), "layer"),
                                          (dict(drop_height=2.0), "drop_height"),
                                          (dict(policy="magic"), "policy"),
                                          (dict(delta=0.5), "delta")])
def test_bad_setups_raise_clear_errors(kwargs, word):
    with pytest.raises(ValueError, match=word):
        build_juggler_diagram(kwargs.pop("layer", "ideal"), JugglerSetup(**kwargs))
