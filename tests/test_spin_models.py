"""The two spin models: the rolling coefficients against a Lagrangian derived here, the energy of
frictionless runs in every mode, the no-slip resets, and every consumer accepting either model."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.symbolic import Variable, cos, sin

from drake_hoop.hoop import (DelayCompensatedEKF, Hoop, HoopParams, HoopPlant, Mode,
                             design_loop_tvlqr, plan_loop, plan_throw, rolling_coefficients,
                             simulate_hoop)
from drake_hoop.hoop.analysis.regions import balance_region
from drake_hoop.hoop.model.dynamics import (spin_rate, takeoff, touchdown_psi_dot_no_slip,
                                            touchdown_rate)

SPINS = ("paper", "physical")
HOOPS = (Hoop.OUTER, Hoop.INNER)


def _lagrangian_coefficients(params: HoopParams, hoop: Hoop) -> dict:
    """a, e and the rest of ``a psi_ddot + c sin psi - e theta_ddot = 0`` from the Lagrangian.

    Derived here with pydrake.symbolic, independently of `rolling_coefficients`: the ball's
    centre at radius ``rho`` on a hoop of contact radius ``R_c`` turning at ``theta_dot``. The
    paper's spin is ``phi_dot + theta_dot`` with phi of (15c)/(21c); the physical spin solves
    the no-slip condition (the ball's material point at the contact moves with the hoop).
    """
    p = params
    psi, psi_dot, psi_ddot = Variable("psi"), Variable("psi_dot"), Variable("psi_ddot")
    theta_dot, theta_ddot, omega = Variable("theta_dot"), Variable("theta_ddot"), Variable("w")
    outer = hoop is Hoop.OUTER
    rho, contact = (p.Ro - p.Rb, p.Ro) if outer else (p.Ri + p.Rb, p.Ri)
    # 2-vectors as tuples (numpy arrays of Expressions warn on every product)
    radial, tangent = (cos(psi), sin(psi)), (-sin(psi), cos(psi))
    centre_velocity = tuple(rho * psi_dot * t for t in tangent)
    if p.spin == "paper":
        side = 1 if outer else -1
        spin = side * contact / p.Rb * (theta_dot - psi_dot) + theta_dot  # phi_dot + theta_dot
    else:
        # the ball's point at the contact: centre + Rb * (outward radial if outer, inward if not)
        arm = tuple((1.0 if outer else -1.0) * p.Rb * r for r in radial)
        ball_point = (centre_velocity[0] - omega * arm[1], centre_velocity[1] + omega * arm[0])
        slip = sum((b - contact * theta_dot * t) * t for b, t in zip(ball_point, tangent))
        # slip is affine in omega: solve slip = 0
        spin = -slip.Substitute({omega: 0.0}) / slip.Differentiate(omega)
    speed_squared = centre_velocity[0] ** 2 + centre_velocity[1] ** 2
    kinetic = 0.5 * p.m * speed_squared + 0.5 * p.I * spin * spin
    lagrangian = kinetic + p.m * p.g * rho * cos(psi)
    momentum = lagrangian.Differentiate(psi_dot)
    # d/dt of the momentum along (psi, psi_dot, theta_dot) -> (psi_dot, psi_ddot, theta_ddot)
    ddt = (momentum.Differentiate(psi) * psi_dot + momentum.Differentiate(psi_dot) * psi_ddot
           + momentum.Differentiate(theta_dot) * theta_ddot)
    motion = ddt - lagrangian.Differentiate(psi)  # = 0 without friction
    at = {psi: 0.3, psi_dot: 0.7, theta_dot: 1.1, psi_ddot: 0.0, theta_ddot: 0.0}
    return {"a": motion.Differentiate(psi_ddot).Evaluate(at),
            "e": -motion.Differentiate(theta_ddot).Evaluate(at),
            "rest": motion.Evaluate(at)}


@pytest.mark.parametrize("hoop", HOOPS)
@pytest.mark.parametrize("spin", SPINS)
@pytest.mark.parametrize("params", [HoopParams(), HoopParams.identified()], ids=["table1", "rig"])
def test_coefficients_match_the_lagrangian_derived_here(params, spin, hoop):
    params = params.replace(spin=spin, c_o=None)
    derived = _lagrangian_coefficients(params, hoop)
    coeffs = rolling_coefficients(params, hoop)
    assert coeffs.a == pytest.approx(derived["a"], rel=1e-12)
    assert coeffs.e == pytest.approx(derived["e"], rel=1e-12)
    # what is left with psi_ddot = theta_ddot = 0 is the gravity term c sin psi
    assert derived["rest"] == pytest.approx(coeffs.c * math.sin(0.3), rel=1e-9)


@pytest.mark.parametrize("hoop, a_change, e_change", [(Hoop.OUTER, -0.068, -0.149),
                                                      (Hoop.INNER, +0.125, +0.427)])
def test_the_physical_coefficients_differ_from_the_papers_by_the_documented_fractions(
        hoop, a_change, e_change):
    # docs/modelling.md, "Spin models": Table 1's numbers (the rig's give +0.425 for e inner)
    paper = rolling_coefficients(HoopParams(), hoop)
    physical = rolling_coefficients(HoopParams(spin="physical"), hoop)
    assert physical.a / paper.a - 1 == pytest.approx(a_change, abs=5e-4)
    assert physical.e / paper.e - 1 == pytest.approx(e_change, abs=5e-4)


def test_spin_is_validated():
    with pytest.raises(ValueError, match="HoopParams.spin must be one of paper, physical"):
        HoopParams(spin="sticky")


def _ball_energy(trajectory, params: HoopParams) -> np.ndarray:
    """The ball's energy from the plant's 8-vector (hoop at rest, so it is conserved)."""
    names = list(trajectory.state_names)
    col = {n: trajectory.state[:, names.index(n)] for n in names}
    r, r_dot, psi_dot = col["r"], col["r_dot"], col["psi_dot"]
    return (0.5 * params.m * (r_dot**2 + (r * psi_dot)**2) + 0.5 * params.I * col["phi_dot"]**2
            - params.m * params.g * r * np.cos(col["psi"]))


@pytest.mark.parametrize("spin", SPINS)
@pytest.mark.parametrize("x0, mode", [([0.0, 0.0, 0.0, 17.0], Mode.OUTER),
                                      ([0.0, 0.0, math.pi - 0.05, 0.0], Mode.INNER)],
                         ids=["from-outer", "from-inner"])
def test_frictionless_energy_is_kept_in_every_mode_and_at_every_take_off(spin, x0, mode):
    params = HoopParams(b=0.0, spin=spin)
    trajectory = simulate_hoop(x0, mode=mode, t_final=0.6, params=params)
    energy = _ball_energy(trajectory, params)
    scale = params.m * params.g * params.Ro
    visited = set()
    for j in np.unique(trajectory.j):
        segment = energy[trajectory.j == j]
        visited.add(int(trajectory.mode[trajectory.j == j][0]))
        assert np.ptp(segment) < 1e-7 * scale, (j, np.ptp(segment) / scale)
    assert visited == {1, 2, 3}, visited
    # take-offs (rolling -> FREE) keep the energy: the flight's spin is the rolling spin (to
    # the plant's nudge off the hoop, m g times a few nm)
    for k in np.nonzero(np.diff(trajectory.j) == 1)[0]:
        before, after = trajectory.mode[k], trajectory.mode[k + 1]
        if after == Mode.FREE and before != Mode.FREE:
            assert energy[k + 1] == pytest.approx(energy[k], abs=1e-7 * scale)
        elif spin == "physical":  # a no-slip landing dissipates
            assert energy[k + 1] <= energy[k] + 1e-9 * scale


@pytest.mark.parametrize("hoop", HOOPS)
@pytest.mark.parametrize("spin", SPINS)
def test_a_no_slip_landing_right_after_take_off_is_the_identity(spin, hoop):
    coeffs = rolling_coefficients(HoopParams(spin=spin), hoop)
    x = [0.2, 3.0, 2.5, -4.0]
    flight = takeoff(x, coeffs)
    assert flight[5] == spin_rate(x[1], x[3], coeffs)
    assert touchdown_psi_dot_no_slip(x[3], x[1], flight[5], coeffs) == pytest.approx(x[3])
    if spin == "physical":  # the physical model lands by the no-slip map
        assert touchdown_rate(x[3], x[1], flight[5], coeffs) == pytest.approx(x[3])


@pytest.mark.parametrize("spin", SPINS)
def test_the_physical_plant_takes_off_with_the_no_slip_spin(spin):
    params = HoopParams(spin=spin)
    plant = HoopPlant(params)
    context = plant.CreateDefaultContext()
    plant.set_initial_state(context, [0.0, 2.0, 0.4, -1.5])
    plant.get_input_port(0).FixValue(context, [0.0])
    phi_dot = plant.output_vector(context)[7]
    k = (params.Ro / params.Rb)
    expected = {"paper": (k + 1) * 2.0 + k * 1.5, "physical": k * 2.0 + (k - 1) * 1.5}[spin]
    assert phi_dot == pytest.approx(expected, rel=1e-12)


@pytest.fixture(scope="module", params=SPINS)
def loop_plan(request):
    return plan_loop(HoopParams(spin=request.param), knots=21, cache=False)


def test_the_planner_and_the_tvlqr_accept_either_spin(loop_plan):
    design = design_loop_tvlqr(loop_plan)
    assert loop_plan.params.spin in SPINS
    tf = loop_plan.x_traj.end_time()
    assert np.isfinite(design.K.value(0.5 * tf)).all()
    psi_final = loop_plan.x_traj.value(tf)[2, 0]
    assert psi_final == pytest.approx(-2 * math.pi, abs=1e-6)


@pytest.mark.parametrize("spin", SPINS)
def test_the_throw_planner_lands_at_rest_in_its_own_model(spin):
    plan = plan_throw(HoopParams(spin=spin), knots=21, cache=False)
    landing = plan.landing
    assert abs(landing.psi_dot) < 1e-6


@pytest.mark.parametrize("spin", SPINS)
def test_the_ekf_and_the_regions_accept_either_spin(spin):
    params = HoopParams(spin=spin)
    ekf = DelayCompensatedEKF(params)
    assert ekf.coeffs[Mode.OUTER].spin == spin
    region = balance_region(params, iterations=4)
    assert region.rho > 0
