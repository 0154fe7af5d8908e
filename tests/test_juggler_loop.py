"""Closed-loop juggler: Theorem 3.2 in the ideal loop, the implementation layer, restitution mismatch."""

import numpy as np
import pytest

from drake_hoop.juggler import JugglerParams, JugglerSetup, build_juggler_diagram, run_juggler
from drake_hoop.juggler.loop import TRACKING_BOUNDS, run_summary, tracking_start

N_PERIODS = 6


def _from_third(run):
    rows = run.impacts[2:]
    assert len(rows) >= N_PERIODS - 2, "the loop lost the ball"
    return (np.array([r["timing_error_s"] for r in rows]),
            np.array([r["speed_error_m_s"] for r in rows]))


@pytest.fixture(scope="module")
def ideal_runs():
    return {T: run_juggler(JugglerSetup(period=T), n_periods=N_PERIODS) for T in (0.2, 0.3, 0.4)}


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


def test_clipped_ramp_is_worse_than_the_planned_reference_at_0_4(ideal_runs):
    ramp = run_juggler(JugglerSetup(period=0.4, policy="clipped_ramp"), n_periods=N_PERIODS)
    dt_ramp, dv_ramp = _from_third(ramp)
    dt_plan, dv_plan = _from_third(ideal_runs[0.4])
    assert np.abs(dt_ramp).max() > 2e-3  # at 0.4 s the clipped ramp does not settle
    assert np.abs(dt_ramp).max() > 10 * np.abs(dt_plan).max()


def test_implementation_layer_tracks_at_0_2_within_looser_bounds():
    run = run_juggler(JugglerSetup(period=0.2, layer="hardware"), n_periods=8)
    dt, dv = _from_third(run)
    tol_t, tol_v = TRACKING_BOUNDS["hardware"]
    assert np.all(np.abs(dt) <= tol_t), dt
    assert np.all(np.abs(dv) <= tol_v), dv
    assert np.sqrt(np.mean(dt**2)) < tol_t / 2
    s = run_summary(run)
    assert s["piston_inside_stroke"]
    # The detector saw every impact and no more.
    count = run.trajectory.signals["bounce_detected"]
    assert count.max() == 1.0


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


@pytest.mark.parametrize("layer", ["ideal", "hardware"])
def test_diagram_ports_are_named_for_visualisers(layer):
    diagram, parts = build_juggler_diagram(layer)
    state = parts["plant"].GetOutputPort("state")
    ref = parts["reference"].GetOutputPort("reference")
    assert state.size() == 4 and ref.size() == 2
    ctx = diagram.CreateDefaultContext()
    # State-only outputs: evaluating them needs no input (no algebraic loop through them).
    assert state.Eval(parts["plant"].GetMyContextFromRoot(ctx)).shape == (4,)
    expected = {"ideal": {"plant", "reference", "controller"},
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
