"""Certified regions of attraction (SOS) of the stationary LQRs, their validation on the hybrid
plant, the Task-1 funnel and the ``roa`` subcommand."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from drake_hoop.app.cli import main
from drake_hoop.hoop import run_balance
from drake_hoop.hoop.model.dynamics import leave_guard, rolling_derivatives
from drake_hoop.hoop.model.params import rolling_coefficients
from drake_hoop.hoop.analysis.falsification import loop_funnel, sample_ellipsoid, validate_region
from drake_hoop.hoop.analysis.regions import STATE_NAMES, balance_region, hold_region

REGIONS = ("balance", "hold")


@pytest.fixture(scope="module")
def regions():
    """The two SOS certificates, solved once for the module."""
    return {"balance": balance_region(), "hold": hold_region()}


@pytest.fixture(scope="module")
def validations(regions):
    """A small simulation validation of each region (module-scoped: the runs are the slow part)."""
    return {name: validate_region(region, inside=4, boundary=6, grid=10, seed=1)
            for name, region in regions.items()}


def _closed_loop_vdot(region, x):
    """dV/dt of the region's LQR with saturation on the exact rolling dynamics at x."""
    coeffs = rolling_coefficients(region.params, region.hoop)
    dx = region.error(x)[0]
    u = float(np.clip(-(region.K @ dx).item(), -region.u_max, region.u_max))
    return 2.0 * dx @ region.S @ rolling_derivatives(x, u, coeffs)


@pytest.mark.parametrize("name", REGIONS)
def test_the_certificate_has_a_positive_level_and_names_its_solver(regions, name):
    region = regions[name]
    assert region.certified and region.rho > 0
    assert region.solver in ("Clarabel", "CSDP", "SCS") and region.solve_time > 0
    assert region.state_names == STATE_NAMES
    assert np.allclose(region.S, region.S.T) and np.all(region.S[0] == 0)
    assert np.all(np.linalg.eigvalsh(region.S[1:, 1:]) > 0)
    assert region.bisection and max(r for r, ok in region.bisection if ok) == region.rho


@pytest.mark.parametrize("name", REGIONS)
def test_the_region_is_a_cylinder_along_theta_with_wrapped_psi(regions, name):
    region = regions[name]
    x = region.x_eq.copy()
    assert region.contains(x) and region.value(x) == 0.0
    assert region.contains(x + [5.0, 0.0, 2 * math.pi, 0.0])
    far = x + [0.0, 0.0, 0.0, 10 * math.sqrt(region.rho / region.S[3, 3])]
    assert not region.contains(far)
    assert region.contains(np.vstack([x, far])).tolist() == [True, False]


@pytest.mark.parametrize("name", REGIONS)
def test_on_the_certified_boundary_v_decreases_and_the_ball_keeps_contact(regions, name):
    # A numerical check of what the SOS program certifies, on 400 boundary states.
    region = regions[name]
    coeffs = rolling_coefficients(region.params, region.hoop)
    states = sample_ellipsoid(region.x_eq, region.S, region.rho, 400, np.random.default_rng(2),
                              boundary=True, free=(0,))
    assert np.allclose(region.value(states), region.rho)
    assert max(_closed_loop_vdot(region, x) for x in states) < 0
    assert max(leave_guard(x[2], x[3], coeffs) for x in states) < 0


@pytest.mark.parametrize("name", REGIONS)
def test_a_level_twice_the_certified_one_is_not_certified_by_the_bisection(regions, name):
    region = regions[name]
    assert all(not ok for r, ok in region.bisection if r > region.rho * (1 + 1e-9))


@pytest.mark.parametrize("call, says", [
    (lambda: balance_region(solver="gurobi"), "solver"),
    (lambda: balance_region(contact_margin=1.5), "contact_margin"),
    (lambda: balance_region(contact_margin="0.1x"), "contact_margin"),
    (lambda: balance_region(period=0.02), "period"),
    (lambda: hold_region(iterations=0), "iterations"),
])
def test_bad_input_is_a_value_error_naming_the_argument(call, says):
    with pytest.raises(ValueError, match=says):
        call()


def test_validation_rejects_a_box_inside_the_ellipse(regions):
    with pytest.raises(ValueError, match="spread"):
        validate_region(regions["hold"], spread=0.5)


def test_run_balance_takes_a_full_initial_state():
    _, by_offset = run_balance(psi_offset=0.1, t_final=0.5)
    _, by_state = run_balance(x0=[0.0, 0.0, math.pi + 0.1, 0.0], t_final=0.5)
    assert by_state == by_offset
    trajectory, _ = run_balance(x0=[1.0, 2.0, math.pi - 0.05, 0.3], t_final=0.1)
    assert np.allclose(trajectory.state[0, :4], [1.0, 2.0, math.pi - 0.05, 0.3])
    with pytest.raises(ValueError, match="x0"):
        run_balance(x0=[0.0, math.pi])


@pytest.mark.slow
@pytest.mark.parametrize("name", REGIONS)
def test_samples_inside_and_on_the_boundary_all_converge(validations, name):
    counts = validations[name]["counts"]
    for kind in ("inside", "boundary"):
        assert counts[kind]["converged"] == counts[kind]["total"] > 0, counts


@pytest.mark.slow
@pytest.mark.parametrize("name", REGIONS)
def test_a_state_just_beyond_a_sampled_failure_is_not_inside(regions, validations, name):
    region = regions[name]
    failures = [s["x0"] for s in validations[name]["samples"] if not s["converged"]]
    for x in failures:
        beyond = region.x_eq + 1.05 * region.error(x)[0]
        assert not region.contains(x) and not region.contains(beyond)
    converged = [s for s in validations[name]["samples"] if s["kind"] == "slice" and s["converged"]]
    assert validations[name]["slice_converged"] == len(converged)
    assert 0.0 <= validations[name]["coverage"] <= 1.0


@pytest.mark.slow
def test_the_funnel_contains_the_plan_and_runs_from_inside_complete_the_loop():
    from drake_hoop.hoop import run_loop
    from drake_hoop.hoop.planning.plans import plan_loop

    plan = plan_loop(knots=31)
    funnel = loop_funnel(plan, samples=2, iterations=2, rho_start=4.0)
    assert funnel.rho0 > 0 and funnel.rho(0.0) == funnel.rho0
    assert funnel.contains(0.0, funnel.x_nominal(0.0))
    assert funnel.contains(1.0, funnel.x_nominal(1.0))
    assert np.all(funnel.levels >= funnel.rho0)
    assert 0 < funnel.confidence["failure_fraction_bound"] < 1
    states = sample_ellipsoid(funnel.x_nominal(0.0), funnel.S(0.0), funnel.rho0, 2,
                              np.random.default_rng(5))
    for x0 in states:
        assert funnel.contains(0.0, x0)
        _, summary = run_loop(plan, x0=x0, design=funnel.design)
        assert summary["completed_loop"], summary


@pytest.mark.slow
def test_roa_hold_writes_its_json_and_picture(tmp_path, capsys):
    assert main(["roa", "hold", "--quick", "--out", str(tmp_path)]) == 0
    record = json.loads((tmp_path / "roa.json").read_text())
    assert record["certified"] and record["rho"] > 0 and record["solver"]
    assert set(record["validation"]["counts"]) == {"inside", "boundary", "slice"}
    assert (tmp_path / "roa_hold.png").stat().st_size > 0
    assert "rho =" in capsys.readouterr().out


def test_roa_rejects_an_unknown_region(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["roa", "elsewhere"])
    assert exit_info.value.code == 2
    assert "invalid choice" in capsys.readouterr().err
