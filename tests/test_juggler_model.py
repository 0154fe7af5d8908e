"""Juggler parameters, impact law, closed forms against Drake's integration, plant events."""


import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from drake_hoop.hybrid import simulate_hybrid
from drake_hoop.juggler import (BouncingReference, JugglerMode, JugglerParams, JugglerPlant,
                                consistent_post_impact_speed, impact_map, kappa_c)
from drake_hoop.juggler.ballistics import (descending_speed_at, flight_state,
                                           launch_speed_for_flight_time, next_reference_impact,
                                           time_to_descend_to, time_to_reference_impact)

P = JugglerParams()


# -- parameters ------------------------------------------------------------------------------------
@pytest.mark.parametrize("field, value, rule", [
    ("m_b", 0.0, "> 0"), ("m_p", -1.0, "> 0"), ("a_fu", 0.1, "< 0"), ("a_fd", -0.1, "> 0"),
    ("e", 1.5, "(0, 1]"), ("e", 0.0, "(0, 1]"), ("gamma", float("nan"), "finite"),
    ("x21_max", -0.02, "> x21_min"), ("m_b", "heavy", "number"), ("a_fd", 20.0, "< gamma"),
])
def test_params_reject_bad_values_naming_field_value_and_rule(field, value, rule):
    with pytest.raises(ValueError) as err:
        JugglerParams(**{field: value})
    msg = str(err.value)
    assert field in msg and rule in msg and repr(value)[:4] in msg


@pytest.mark.parametrize("period, expected", [(0.2, 1.0264), (0.3, 1.5396), (0.4, 2.0529)])
def test_consistent_r2_star_matches_the_modelling_notes(period, expected):
    assert consistent_post_impact_speed(P, period) == pytest.approx(expected, abs=1e-4)
    # Its flight lasts exactly the period.
    r2 = consistent_post_impact_speed(P, period)
    assert time_to_descend_to(0.0, r2, 0.0, P.g_u, P.g_d) == pytest.approx(period, rel=1e-12)


@pytest.mark.parametrize("bad", [0.0, -0.2, float("inf"), "x"])
def test_consistent_r2_star_rejects_bad_period(bad):
    with pytest.raises(ValueError, match="period"):
        consistent_post_impact_speed(P, bad)


# -- impact law (6)-(9) ----------------------------------------------------------------------------
@pytest.mark.parametrize("m_p", [0.05, 0.3, 3.0, 1e4])
@pytest.mark.parametrize("e", [0.3, 0.742, 1.0])
def test_impact_law_coefficients_and_conservation(m_p, e):
    p = JugglerParams(m_p=m_p, e=e)
    assert p.a + p.b == pytest.approx(1.0, abs=1e-14)
    for x12, x22 in [(-2.0, 0.0), (-1.0, 0.3), (-0.5, -0.2)]:
        y12, y22 = impact_map(x12, x22, p)
        assert p.m_b * y12 + p.m_p * y22 == pytest.approx(p.m_b * x12 + p.m_p * x22, abs=1e-12)  # (7)
        assert y12 - y22 == pytest.approx(-e * (x12 - x22), abs=1e-12)  # (6)
        assert y12 == pytest.approx(p.a * x12 + p.b * x22, abs=1e-12)


def test_heavy_piston_limit_of_a():
    assert JugglerParams(m_p=1e9).a == pytest.approx(-0.742, abs=1e-6)
    assert -0.63 < P.a < -0.61  # "about -0.62" for 0.3 kg (docs/modelling.md, "Juggler choices")


# -- closed forms against Drake's integration of the plant ------------------------------------------
def _free_plant_run(x0, t_final):
    builder = DiagramBuilder()
    plant = builder.AddSystem(JugglerPlant(P))
    zero = builder.AddSystem(ConstantVectorSource([0.0]))
    builder.Connect(zero.get_output_port(), plant.get_input_port(0))
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    plant.set_initial_state(plant.GetMyMutableContextFromRoot(ctx), x0)
    return plant, simulate_hybrid(diagram, plant, t_final, context=ctx, accuracy=1e-10)


def _first_impact(traj):
    for i in range(1, len(traj.t)):
        if traj.t[i] == traj.t[i - 1] and traj.state[i, 1] != traj.state[i - 1, 1] \
                and traj.state[i, 0] == traj.state[i, 2]:
            return traj.t[i], traj.state[i - 1], traj.state[i]
    raise AssertionError("no impact")


@pytest.mark.slow
@pytest.mark.parametrize("h0, v0, h1", [(0.3, 0.0, 0.0), (0.0, 1.5, 0.0), (0.05, 0.8, -0.008),
                                        (0.2, -0.5, 0.005), (0.009, 2.05, 0.0)])
def test_time_and_speed_of_descent_match_integration(h0, v0, h1):
    # Piston at rest with no force: it stays where it is until the ball arrives.
    plant, traj = _free_plant_run([h0, v0, h1, 0.0], 1.0)
    t_imp, before, after = _first_impact(traj)
    assert t_imp == pytest.approx(time_to_descend_to(h0, v0, h1, P.g_u, P.g_d), abs=1e-7)
    assert before[1] == pytest.approx(descending_speed_at(h0, v0, h1, P.g_u, P.g_d), abs=1e-6)
    assert tuple(after[[1, 3]]) == pytest.approx(impact_map(before[1], before[3], P), abs=1e-12)
    # And the whole recorded flight is the closed-form flight.
    keep = traj.t < t_imp - 1e-9
    closed = np.array([flight_state(h0, v0, t, P.g_u, P.g_d)[0] for t in traj.t[keep]])
    assert np.max(np.abs(closed - traj.state[keep, 0])) < 1e-7


@pytest.mark.parametrize("duration, h0, h1", [(0.2, 0.0, 0.0), (0.35, 0.004, -0.006), (0.1, -0.009, 0.0)])
def test_launch_speed_inverts_the_flight_time(duration, h0, h1):
    w = launch_speed_for_flight_time(duration, h0, h1, P.g_u, P.g_d)
    assert time_to_descend_to(h0, w, h1, P.g_u, P.g_d) == pytest.approx(duration, abs=1e-12)
    if h0 == h1:
        assert w == pytest.approx(duration / P.K, rel=1e-10)


@pytest.mark.slow
@pytest.mark.parametrize("period", [0.2, 0.3, 0.4])
def test_reference_period_and_t_prime_match_integration(period):
    ref = BouncingReference(P, period=period, first_impact_time=0.137)
    traj = simulate_hybrid(ref, ref, 1.5, accuracy=1e-10)
    impacts = np.array([t for t, a, b in traj.events if a == 1 and b == 0])
    assert np.allclose(np.diff(impacts), period, atol=1e-8)
    assert impacts[0] == pytest.approx(0.137, abs=1e-8)
    for i in range(0, len(traj.t), 97):
        t, r2 = traj.t[i], traj.state[i][1]
        if np.min(np.abs(impacts - t)) < 1e-6:
            continue  # at a jump instant T' is 0 before and T_r after
        nxt = impacts[impacts > t]
        if nxt.size:
            assert time_to_reference_impact(r2, ref.r2_star, P.g_u, P.g_d) == pytest.approx(
                nxt[0] - t, abs=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("x12, z2, r2, period", [(-2.39, 0.0, -0.9, 0.2), (-1.1, 0.3, 0.5, 0.3),
                                                 (-0.8, 0.2, 1.2, 0.4), (-1.95, 0.52, 2.0, 0.4)])
def test_kappa_c_plan_is_realised_by_the_flow(x12, z2, r2, period):
    p = P
    r2_star = consistent_post_impact_speed(p, period)
    kc = kappa_c(0.0, x12, z2, r2, r1_star=0.0, r2_star=r2_star, period=period, delta=0.1,
                 a=p.a, b=p.b, g_u=p.g_u, g_d=p.g_d)
    assert kc.z1_star == pytest.approx(-kc.z2_star * kc.t1)  # (13)
    assert kc.t2 >= kc.t1 + 0.1 - 1e-12 and kc.t2 < kc.t1 + 0.1 + period
    assert ((kc.t2 - kc.t_prime) / period) == pytest.approx(round((kc.t2 - kc.t_prime) / period))
    # Flight after this impact (integrated): it comes down through r1* after t1~.
    w0, _ = impact_map(x12, z2, p)
    _, traj = _free_plant_run([0.0, w0, -0.01, 0.0], 1.0)
    keep = traj.t < 0.99
    crossing = [traj.t[i] for i in range(1, keep.sum())
                if traj.state[i - 1, 0] > 0 >= traj.state[i, 0] and traj.state[i, 1] < 0]
    assert crossing and crossing[0] == pytest.approx(kc.t1, abs=2e-3)  # sample spacing
    # The impact there with the piston at z2* sends the ball on a flight of t2~ - t1~ (14).
    v_in = descending_speed_at(0.0, w0, 0.0, p.g_u, p.g_d)
    w1, _ = impact_map(v_in, kc.z2_star, p)
    plant, traj2 = _free_plant_run([0.0, w1, 0.0, 0.0], 1.0)
    t_next, _, _ = _first_impact(traj2)
    assert t_next == pytest.approx(kc.t2 - kc.t1, abs=1e-7)


def test_next_reference_impact_rule_16():
    assert next_reference_impact(0.05, 0.2, 0.3, 0.1) == pytest.approx(0.45)
    assert next_reference_impact(0.05, 0.2, 0.35, 0.1) == pytest.approx(0.45)  # equality
    assert next_reference_impact(0.05, 0.2, 0.36, 0.1) == pytest.approx(0.65)


# -- plant events ----------------------------------------------------------------------------------
@pytest.mark.slow
def test_zeno_ends_in_resting_mode_and_the_run_completes():
    plant, traj = _free_plant_run([0.3, 0.0, 0.0, 0.0], 3.0)
    assert traj.t[-1] == pytest.approx(3.0)
    assert traj.mode[-1] == JugglerMode.RESTING
    assert traj.state[-1, 0] == traj.state[-1, 2]
    impacts = [e for e in traj.events if e[1] == JugglerMode.FALLING]
    assert 5 < len(impacts) < 200


@pytest.mark.slow
def test_piston_stops_are_hard():
    # The first impact kicks the free piston down: it must stop dead at x21_min.
    plant, traj = _free_plant_run([0.3, 0.0, 0.0, 0.0], 0.5)
    x21 = traj.column("x21")
    assert x21.min() >= P.x21_min - 1e-12
    assert np.any(np.isclose(x21, P.x21_min)) and traj.state[-1, 3] == 0.0


def test_friction_switch_is_an_event_at_the_apex():
    plant, traj = _free_plant_run([0.0, 1.0, -0.01, 0.0], 0.15)
    apex = [t for t, a, b in traj.events if a == JugglerMode.RISING and b == JugglerMode.FALLING]
    assert len(apex) == 1 and apex[0] == pytest.approx(1.0 / P.g_u, abs=1e-8)


@pytest.mark.parametrize("x0, word", [([0.3, 0, 0.02, 0], "stroke"), ([0.7, 0, 0, 0], "rod"),
                                      ([0.0, 0, 0.005, 0], "below"), ([0.3, 0, 0], "4 entries"),
                                      ([0.3, np.nan, 0, 0], "finite")])
def test_plant_rejects_bad_initial_state(x0, word):
    plant = JugglerPlant()
    with pytest.raises(ValueError, match=word):
        plant.set_initial_state(plant.CreateDefaultContext(), x0)


@pytest.mark.parametrize("kwargs, word", [(dict(period=0.05), "0.1"), (dict(r1_star=0.05), "stroke"),
                                          (dict(period=-1), "period")])
def test_reference_rejects_bad_settings(kwargs, word):
    with pytest.raises(ValueError, match=word):
        BouncingReference(P, **kwargs)
