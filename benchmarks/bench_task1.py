"""Benchmark of the planner (Tasks 1 and 2) against CasADi + IPOPT (exact Hessian) on the same NLP.

Both sides transcribe OCP (25) identically: N knots, equal time steps (CasADi: one step variable h;
Drake: N - 1 steps constrained equal), Hermite-Simpson collocation (the cubic's slope at the
midpoint equals f at the midpoint state and the mean input, Drake's `DirectCollocation`),
first-order-hold input, trapezoidal running cost sum h (u_k^2 + u_{k+1}^2) / 2, the same bounds,
the guard gamma_1 <= -margin at knots 1..N-1 and at `GUARD_POINTS` of every interval (Task 2: the
points of the last interval <= 0 and no guard at the final knot, which lies on gamma_1 = 0), the
same final conditions and the same initial guess (the one `plan_loop` / `plan_throw` hand to the
solver). The dynamics on the CasADi side are `rolling_derivatives` evaluated on CasADi symbols, so
the equations are the package's.

Prints, for Task 1 at knots = 31, 51, 101 and for Task 2 at 51 knots: ours (`plan_loop` /
`plan_throw` with ``cache=False``) and CasADi's wall times (solver calls, and total with the
problem's construction; each the fastest of `REPEATS` calls), their ratios, both costs, and the
maximum of gamma_1 on a dense grid (40 points per interval) of each side's reconstructed cubic
Hermite trajectory, and our plan's proven bound of gamma_1 between those points
(`PlannedTrajectory.guard_bound`). The target is a total-time ratio <= 1 with a cost no higher
than CasADi's (to 1e-6 relative) and a dense guard <= 0; the exit code is the number of rows that
miss it. Run: ``python benchmarks/bench_task1.py`` (``make bench`` runs every benchmark). CasADi
is in the ``bench`` extra.
"""

from __future__ import annotations

import sys
import time

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

from drake_hoop.hoop import HoopParams
from drake_hoop.hoop.model.dynamics import rolling_derivatives
from drake_hoop.hoop.planning.guards import GUARD_POINTS, dense_guard
from drake_hoop.hoop.model.params import Hoop, rolling_coefficients
from drake_hoop.hoop.planning.plans import LOOP_PSI_FINAL, initial_guess_loop, plan_loop, plan_throw
from drake_hoop.hoop.planning.throw import release_state, theta_dot_des

KNOTS = (31, 51, 101)
THROW_KNOTS = 51
#: Each side's time is the fastest of this many calls.
REPEATS = 3
U_MAX, T_MAX, MARGIN = 100.0, 3.0, 1.0


def _guess_at_knots(knots, psi_final):
    u_guess, x_guess = initial_guess_loop(max(T_MAX - 0.1, 0.5 * T_MAX), psi_final=psi_final)
    t = np.linspace(u_guess.start_time(), u_guess.end_time(), knots)
    x = np.array([x_guess.value(ti).ravel() for ti in t])
    u = np.array([u_guess.value(ti)[0, 0] for ti in t])
    return t[1] - t[0], x, u


def solve_casadi(knots, final, release_at_end=False, params=None):
    """The same NLP in CasADi, solved by IPOPT with its exact Hessian.

    Parameters
    ----------
    knots : int
    final : dict of int to float
        Final conditions x_i(Tf) = value.
    release_at_end : bool
        Task 2's relaxed guard on the last interval.

    Returns
    -------
    dict
        ``cost``, ``Tf``, ``solve_s`` (solver call), ``total_s`` (with construction), ``status``,
        ``guard_max`` (dense, over the whole plan but Task 2's last interval).
    """
    import casadi as ca

    start = time.perf_counter()
    params = params if params is not None else HoopParams()
    c = rolling_coefficients(params, Hoop.OUTER)
    n = knots
    X = ca.SX.sym("x", 4, n)
    U = ca.SX.sym("u", n)
    h = ca.SX.sym("h")

    def f(x, u):
        psi_ddot = (-c.b * x[3] - c.c * ca.sin(x[2]) - c.d * x[1] + c.e * u) / c.a
        return ca.vertcat(x[1], u, x[3], psi_ddot)

    # Same equations as the package (checked, not assumed):
    probe = np.array([0.3, -2.0, 2.5, 7.0])
    assert np.allclose(np.array(ca.DM(f(probe, 60.0))).ravel(),
                       rolling_derivatives(probe, 60.0, c), rtol=1e-12)

    def guard(x):
        return -c.g * ca.cos(x[2]) - c.rho * x[3] ** 2

    g, lbg, ubg = [], [], []
    cost = 0
    for k in range(n - 1):
        x0, x1, u0, u1 = X[:, k], X[:, k + 1], U[k], U[k + 1]
        f0, f1 = f(x0, u0), f(x1, u1)
        xc = (x0 + x1) / 2 + h / 8 * (f0 - f1)
        slope_c = -3 / (2 * h) * (x0 - x1) - (f0 + f1) / 4
        g.append(slope_c - f(xc, (u0 + u1) / 2))
        lbg += [0.0] * 4
        ubg += [0.0] * 4
        bound = 0.0 if (release_at_end and k == n - 2) else -MARGIN
        for s in GUARD_POINTS:
            h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
            h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
            xs = h00 * x0 + h10 * h * f0 + h01 * x1 + h11 * h * f1
            g.append(guard(xs))
            lbg.append(-ca.inf)
            ubg.append(bound)
        cost += h * (u0**2 + u1**2) / 2
    for k in range(1, n - 1 if release_at_end else n):
        g.append(guard(X[:, k]))
        lbg.append(-ca.inf)
        ubg.append(-MARGIN)
    w = ca.vertcat(ca.vec(X), U, h)
    lbx = np.full(w.shape[0], -np.inf)
    ubx = np.full(w.shape[0], np.inf)
    # x(0) = 0 and final conditions as bounds, as Drake's bounding-box constraints.
    x_lb = np.full((4, n), -np.inf)
    x_ub = np.full((4, n), np.inf)
    x_lb[:, 0] = x_ub[:, 0] = 0.0
    for i, value in final.items():
        x_lb[i, -1] = x_ub[i, -1] = value
    lbx[:4 * n], ubx[:4 * n] = x_lb.ravel(order="F"), x_ub.ravel(order="F")
    lbx[4 * n:5 * n], ubx[4 * n:5 * n] = -U_MAX, U_MAX
    lbx[-1], ubx[-1] = 1e-4, T_MAX / (n - 1)
    solver = ca.nlpsol("ocp", "ipopt", {"x": w, "f": cost, "g": ca.vertcat(*g)},
                       {"ipopt.print_level": 0, "print_time": False, "ipopt.tol": 1e-8,
                        "ipopt.max_iter": 3000})
    h0, x_guess, u_guess = _guess_at_knots(n, final[2])
    w0 = np.concatenate([x_guess.T.ravel(order="F"), u_guess, [h0]])
    solve_start = time.perf_counter()
    sol = solver(x0=w0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    end = time.perf_counter()
    stats = solver.stats()
    w_opt = np.array(sol["x"]).ravel()
    x_opt, u_opt, h_opt = w_opt[:4 * n].reshape(n, 4), w_opt[4 * n:5 * n], w_opt[-1]
    t = h_opt * np.arange(n)
    slopes = np.array([rolling_derivatives(x, u, c) for x, u in zip(x_opt, u_opt)])
    x_traj = PiecewisePolynomial.CubicHermite(t, x_opt.T, slopes.T)
    t_dense, gamma = dense_guard(x_traj, params, 40)
    keep = t_dense < t[-2] - 1e-12 if release_at_end else np.ones_like(t_dense, bool)
    return {"cost": float(sol["f"]), "Tf": float(t[-1]), "solve_s": end - solve_start,
            "total_s": end - start, "status": stats["return_status"],
            "guard_max": float(np.max(gamma[keep]))}


def solve_ours(task, knots):
    """`plan_loop` or `plan_throw` with the same settings, uncached."""
    start = time.perf_counter()
    planner = plan_loop if task == "loop" else plan_throw
    plan = planner(u_max=U_MAX, t_max=T_MAX, knots=knots, guard_margin=MARGIN, cache=False)
    return {"cost": plan.cost, "Tf": plan.Tf, "solve_s": plan.solve_time_s,
            "total_s": time.perf_counter() - start, "status": plan.status,
            "guard_max": plan.guard_max, "guard_bound": plan.guard_bound}


def _fastest(solve, repeats: int = REPEATS):
    """The fastest (by total time) of ``repeats`` calls of ``solve``: one slow call on a shared
    machine does not decide a row."""
    return min((solve() for _ in range(repeats)), key=lambda run: run["total_s"])


def _rows():
    throw = release_state(HoopParams(), 1)
    throw_final = {1: theta_dot_des(throw, HoopParams()), 2: throw.psi, 3: throw.psi_dot}
    for knots in KNOTS:
        final = {1: 0.0, 2: LOOP_PSI_FINAL, 3: 0.0}
        yield "Task 1", knots, _fastest(lambda: solve_ours("loop", knots)), _fastest(
            lambda: solve_casadi(knots, final))
    yield "Task 2", THROW_KNOTS, _fastest(lambda: solve_ours("throw", THROW_KNOTS)), _fastest(
        lambda: solve_casadi(THROW_KNOTS, throw_final, release_at_end=True))


def main() -> int:
    try:
        import casadi  # noqa: F401
    except ImportError:
        print("bench_task1: CasADi is not installed (pip install -e '.[bench]'); skipped")
        return 0
    print(f"OCP (25): u_max = {U_MAX}, T_max = {T_MAX}, guard margin = {MARGIN}, guard points per "
          f"interval = {len(GUARD_POINTS)} + knots; ours = SNOPT (warm-started), CasADi = IPOPT")
    print(f"{'task':>6} {'knots':>5} | {'ours solve':>10} {'ours total':>10} | {'CasADi solve':>12} "
          f"{'CasADi total':>12} | {'ratio solve':>11} {'ratio total':>11} | {'cost ours':>9} "
          f"{'cost CasADi':>11} | {'guard ours':>10} {'guard CasADi':>12} {'bound ours':>10}")
    missed = 0
    for task, knots, ours, theirs in _rows():
        ok = (ours["total_s"] <= theirs["total_s"] and ours["guard_bound"] <= 0.0
              and ours["cost"] <= theirs["cost"] * (1 + 1e-6))
        missed += not ok
        print(f"{task:>6} {knots:>5} | {ours['solve_s']:10.3f} {ours['total_s']:10.3f} | "
              f"{theirs['solve_s']:12.3f} {theirs['total_s']:12.3f} | "
              f"{ours['solve_s'] / theirs['solve_s']:11.2f} "
              f"{ours['total_s'] / theirs['total_s']:11.2f} | {ours['cost']:9.1f} "
              f"{theirs['cost']:11.1f} | {ours['guard_max']:10.3f} {theirs['guard_max']:12.3f} "
              f"{ours['guard_bound']:10.3f}"
              f"{'' if ok else '  target missed'}", flush=True)
    return missed


if __name__ == "__main__":
    sys.exit(main())
