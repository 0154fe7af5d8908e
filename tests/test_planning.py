"""The rolling-task planner: the guard evaluator, more tasks (loops, direction, swing), the plan
cache and inputs that would end the process inside Drake if unchecked."""

import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff

from drake_hoop.hoop.model.dynamics import leave_guard
from pydrake.trajectories import PiecewisePolynomial

from drake_hoop.hoop.planning.guards import GUARD_POINTS, GuardBlock, guard_upper_bound, hermite_state
from drake_hoop.hoop.planning.ocp import ViaPoint, solve_rolling_ocp
from drake_hoop.hoop.model.params import Hoop, HoopParams, rolling_coefficients
from drake_hoop.hoop.planning.plans import plan_loop, plan_swing, swing_amplitude_limit

OUTER = rolling_coefficients(HoopParams(), Hoop.OUTER)


def _random_block_input(rng, intervals):
    h = rng.uniform(0.02, 0.1, intervals)
    knots = rng.normal(size=(intervals + 1, 4)) * [5.0, 3.0, 8.0, 50.0]
    return np.concatenate([h, knots.ravel()])


def _full_state(q):
    """Knot data (theta_dot, psi, psi_dot, u) -> (x, u) with an arbitrary theta."""
    return np.array([0.7, q[0], q[1], q[2]]), q[3]


# -- GuardBlock --------------------------------------------------------------------------------

@pytest.mark.parametrize("intervals", [1, 3, 10])
@pytest.mark.parametrize("points", [GUARD_POINTS, (0.5,), ()])
def test_guard_block_values_are_the_guard_on_the_hermite_interpolant(intervals, points):
    rng = np.random.default_rng(intervals)
    block = GuardBlock(OUTER, intervals, points)
    z = _random_block_input(rng, intervals)
    values = block(z)
    q = z[intervals:].reshape(intervals + 1, 4)
    expected = []
    for k in range(intervals):
        (x0, u0), (x1, u1) = _full_state(q[k]), _full_state(q[k + 1])
        for s in points:
            xs = hermite_state(s, z[k], x0, u0, x1, u1, OUTER)
            expected.append(leave_guard(xs[2], xs[3], OUTER))
    expected += [leave_guard(q[k, 1], q[k, 2], OUTER) for k in range(1, intervals + 1)]
    np.testing.assert_allclose(values, expected, rtol=1e-12, atol=1e-9)
    assert block.size == len(expected)


@pytest.mark.parametrize("intervals, with_knots", [(1, True), (4, True), (4, False)])
def test_guard_block_jacobian_matches_central_differences(intervals, with_knots):
    rng = np.random.default_rng(7)
    block = GuardBlock(OUTER, intervals, GUARD_POINTS, with_knots)
    z = _random_block_input(rng, intervals)
    step = 1e-6 * np.maximum(1.0, np.abs(z))
    numeric = np.stack([(block(z + e) - block(z - e)) / (2 * e.sum())
                        for e in np.diag(step)], axis=1)
    np.testing.assert_allclose(block.jacobian(z), numeric, rtol=1e-5, atol=1e-5)
    # the declared sparsity pattern covers every nonzero
    outside = np.ones_like(numeric, bool)
    outside[block.rows, block.cols] = False
    assert np.all(np.abs(numeric[outside]) < 1e-7)


def test_guard_block_on_autodiff_chains_the_input_gradient():
    rng = np.random.default_rng(3)
    block = GuardBlock(OUTER, 2, GUARD_POINTS)
    z = _random_block_input(rng, 2)
    chain = rng.normal(size=(z.size, 3))
    out = block(InitializeAutoDiff(z, chain).ravel())
    np.testing.assert_allclose(ExtractValue(out).ravel(), block(z), rtol=1e-12)
    np.testing.assert_allclose(ExtractGradient(out), block.jacobian(z) @ chain, rtol=1e-10,
                               atol=1e-10)


# -- the proven bound between grid points ---------------------------------------------------------

@pytest.mark.parametrize("seed", range(8))
def test_guard_upper_bound_is_above_the_guard_everywhere_and_close_to_it(seed):
    """Random cubic Hermite trajectories (fast, curving ones included): the bound is never below
    gamma_1 sampled 20 000 times per segment. Its gap to the true maximum M lies between
    C d^2 / 8 and C d^2 / 4 (C its curvature bound, d the grid spacing: the sampled maximum is
    within C d^2 / 8 of M), so 10 times finer grids shrink the gap at least 50 times."""
    rng = np.random.default_rng(seed)
    t = np.cumsum(np.r_[0.0, rng.uniform(0.03, 0.15, 6)])
    x = rng.normal(size=(4, t.size)) * [[1.0], [5.0], [3.0], [12.0]]
    slopes = rng.normal(size=(4, t.size)) * [[5.0], [80.0], [12.0], [120.0]]
    traj = PiecewisePolynomial.CubicHermite(t, x, slopes)
    coarse, fine = (guard_upper_bound(traj, HoopParams(), n) for n in (4, 40))
    for k in range(t.size - 1):
        values = traj.vector_values(np.linspace(t[k], t[k + 1], 20001))
        true_max = max(leave_guard(p, v, OUTER) for p, v in values[2:].T)
        assert fine[k] >= true_max - 1e-12 and coarse[k] >= true_max - 1e-12
        assert fine[k] - true_max <= (coarse[k] - true_max) / 50 + 1e-9


# -- more rolling tasks -------------------------------------------------------------------------

@pytest.mark.parametrize("loops, direction", [(2, -1), (1, 1)])
def test_loops_either_way_reach_their_final_conditions_and_keep_the_dense_guard(loops, direction):
    plan = plan_loop(knots=31, loops=loops, direction=direction)
    np.testing.assert_allclose(plan.x_traj.value(0).ravel(), 0, atol=1e-9)
    np.testing.assert_allclose(plan.x_final[1:], [0, direction * 2 * math.pi * loops, 0],
                               atol=1e-6)
    _, gamma = plan.dense_guard(per_interval=100)
    assert np.max(gamma) <= -0.9 * plan.guard_margin
    assert np.max(gamma) <= plan.guard_bound < 0.0  # and the proven bound holds between
    assert np.max(np.abs(plan.u_knots)) <= plan.u_max + 1e-6


def test_the_loop_in_the_positive_direction_is_the_mirror_of_task_1():
    """The dynamics are odd in (theta, psi, u), and so is the default guess: same cost."""
    assert plan_loop(knots=31, direction=1).cost == pytest.approx(plan_loop(knots=31).cost,
                                                                  rel=1e-6)


@pytest.mark.parametrize("amplitude", [0.5, -1.0, 1.4])
def test_swing_reaches_its_amplitude_at_rest_and_ends_at_rest(amplitude):
    plan = plan_swing(amplitude, knots=31)
    via = plan.x_traj.value(plan.t_knots[15]).ravel()
    assert via[2] == pytest.approx(amplitude, abs=1e-6)
    assert via[3] == pytest.approx(0.0, abs=1e-6)
    assert plan.t_knots[15] == pytest.approx(plan.Tf / 2)
    np.testing.assert_allclose(plan.x_final[1:], 0.0, atol=1e-6)
    psi = plan.dense_guard(per_interval=20)[0]
    assert np.max(np.abs([plan.x_traj.value(t)[2, 0] for t in psi])) <= abs(amplitude) + 0.05
    assert plan.guard_max <= -0.9 * plan.guard_margin


def test_via_points_make_a_new_task_in_a_few_lines():
    """Through psi = 1 at a third and psi = -0.8 at two thirds of the (free) horizon, at any
    speed, then to rest at the bottom."""
    plan = solve_rolling_ocp(np.zeros(4), {1: 0.0, 2: 0.0, 3: 0.0}, knots=31,
                             via_points=[ViaPoint(1 / 3, ((2, 1.0),)),
                                         ViaPoint(2 / 3, ((2, -0.8),))])
    assert plan.x_knots[10, 2] == pytest.approx(1.0, abs=1e-6)
    assert plan.x_knots[20, 2] == pytest.approx(-0.8, abs=1e-6)
    np.testing.assert_allclose(plan.x_final[1:], 0.0, atol=1e-6)


@pytest.mark.parametrize("kwargs, name", [
    (dict(loops=0), "loops"), (dict(loops=1.5), "loops"), (dict(loops=True), "loops"),
    (dict(direction=0), "direction"), (dict(direction=2), "direction"),
    (dict(direction=True), "direction"), (dict(direction="-1"), "direction"),
])
def test_bad_loops_or_direction_are_named(kwargs, name):
    with pytest.raises(ValueError, match=name):
        plan_loop(**kwargs)


@pytest.mark.parametrize("amplitude", [0.0, 1.5, -2.0, math.pi, float("nan"), "1", True])
def test_bad_swing_amplitudes_are_named_with_the_allowed_range(amplitude):
    with pytest.raises(ValueError, match=r"amplitude.*arccos"):
        plan_swing(amplitude)


def test_swing_amplitude_limit_is_where_the_resting_ball_meets_the_margin():
    limit = swing_amplitude_limit(HoopParams(), 1.0)
    assert leave_guard(limit, 0.0, OUTER) == pytest.approx(-1.0)


@pytest.mark.parametrize("fraction", [0.0, 1.0, 1.5, float("nan")])
def test_bad_via_points_are_named(fraction):
    with pytest.raises(ValueError, match="fraction"):
        solve_rolling_ocp(np.zeros(4), {2: 0.0}, knots=11,
                          via_points=[ViaPoint(fraction, ((2, 1.0),))])


# -- cache -----------------------------------------------------------------------------------------

def test_cached_plans_are_equal_but_independent_copies():
    first = plan_loop(knots=31, t_max=2.9)
    again = plan_loop(knots=31, t_max=2.9)
    assert again is not first and again.x_traj is not first.x_traj
    assert again.cost == first.cost and again.solve_time_s == first.solve_time_s
    np.testing.assert_array_equal(again.x_knots, first.x_knots)
    first.x_traj.shiftRight(1.0)  # a caller mutating its plan does not touch the cache
    assert plan_loop(knots=31, t_max=2.9).x_traj.start_time() == 0.0
    other = plan_loop(knots=31, t_max=2.9, u_max=90.0)
    assert other.u_max == 90.0 and np.max(np.abs(other.u_knots)) <= 90.0 + 1e-6


@pytest.mark.slow
def test_cache_false_solves_again():
    cached = plan_loop(knots=31, t_max=2.9)
    fresh = plan_loop(knots=31, t_max=2.9, cache=False)
    assert fresh.solve_time_s != cached.solve_time_s
    assert fresh.cost == pytest.approx(cached.cost, rel=1e-9)


# -- inputs that would end the process inside Drake ----------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("call, name", [
    ("plan_loop(t_max=0.004)", "t_max"),
    ("plan_loop(t_max=0.01, knots=200)", "t_max"),
    ("plan_throw(t_max=1e-9)", "t_max"),
    ("plan_swing(0.5, t_max=1e-6)", "t_max"),
])
def test_too_short_horizons_raise_value_error_and_the_process_survives(call, name):
    script = textwrap.dedent(f"""
        from drake_hoop.hoop.planning.plans import plan_loop, plan_swing, plan_throw
        try:
            {call}
        except ValueError as error:
            print("ValueError:", error)
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("ValueError:") and name in done.stdout
    assert "knots" in done.stdout  # it says what is allowed
