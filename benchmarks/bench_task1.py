"""Benchmark of Task 1's planner against CasADi + IPOPT (exact Hessian) on the same NLP.

Both sides transcribe OCP (25) identically: N knots, equal time steps (CasADi: one step variable h;
Drake: N - 1 steps constrained equal), Hermite-Simpson collocation (the cubic's slope at the
midpoint equals f at the midpoint state and the mean input, Drake's `DirectCollocation`),
first-order-hold input, trapezoidal running cost sum h (u_k^2 + u_{k+1}^2) / 2, the same bounds,
the guard gamma_1 <= -margin at knots 1..N-1 and at `GUARD_POINTS` of every interval, and the same
initial guess (`initial_guess_loop`). The dynamics on the CasADi side are `rolling_derivatives`
evaluated on CasADi symbols, so the equations are the package's.

Prints, for knots = 31, 51, 101: solve wall times (solver call only, and with the problem
construction), costs, Tf, and the ratio ours / CasADi. Variants of ours: the default (SNOPT,
`SymbolicVectorSystem` model, symbolic guard constraints), the Python `RollingBall_` model, and the
`IntervalGuard` numeric guard evaluator. Run: ``python benchmarks/bench_task1.py``
(``make bench`` runs every benchmark). CasADi is in the ``bench`` extra.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from drake_hoop.hoop import HoopParams
from drake_hoop.hoop.dynamics import rolling_derivatives
from drake_hoop.hoop.params import Hoop, rolling_coefficients
from drake_hoop.hoop.planning import (GUARD_POINTS, LOOP_PSI_FINAL, initial_guess_loop,
                                      plan_loop)

KNOTS = (31, 51, 101)
U_MAX, T_MAX, MARGIN = 100.0, 3.0, 1.0


def _guess_at_knots(knots):
    u_guess, x_guess = initial_guess_loop(max(T_MAX - 0.1, 0.5 * T_MAX))
    t = np.linspace(u_guess.start_time(), u_guess.end_time(), knots)
    x = np.array([x_guess.value(ti).ravel() for ti in t])
    u = np.array([u_guess.value(ti)[0, 0] for ti in t])
    return t[1] - t[0], x, u


def solve_casadi(knots, params=None):
    """The same NLP in CasADi, solved by IPOPT with its exact Hessian.

    Returns
    -------
    dict
        ``cost``, ``Tf``, ``solve_s`` (solver call), ``total_s`` (with construction), ``status``.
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
        for s in GUARD_POINTS:
            h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
            h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
            xs = h00 * x0 + h10 * h * f0 + h01 * x1 + h11 * h * f1
            g.append(guard(xs))
            lbg.append(-ca.inf)
            ubg.append(-MARGIN)
        cost += h * (u0**2 + u1**2) / 2
    for k in range(1, n):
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
    for i, value in ((1, 0.0), (2, LOOP_PSI_FINAL), (3, 0.0)):
        x_lb[i, -1] = x_ub[i, -1] = value
    lbx[:4 * n], ubx[:4 * n] = x_lb.ravel(order="F"), x_ub.ravel(order="F")
    lbx[4 * n:5 * n], ubx[4 * n:5 * n] = -U_MAX, U_MAX
    lbx[-1], ubx[-1] = 1e-4, T_MAX / (n - 1)
    solver = ca.nlpsol("loop", "ipopt", {"x": w, "f": cost, "g": ca.vertcat(*g)},
                       {"ipopt.print_level": 0, "print_time": False, "ipopt.tol": 1e-8,
                        "ipopt.max_iter": 3000})
    h0, x_guess, u_guess = _guess_at_knots(n)
    w0 = np.concatenate([x_guess.T.ravel(order="F"), u_guess, [h0]])
    solve_start = time.perf_counter()
    sol = solver(x0=w0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    end = time.perf_counter()
    stats = solver.stats()
    return {"cost": float(sol["f"]), "Tf": float(sol["x"][-1]) * (n - 1),
            "solve_s": end - solve_start, "total_s": end - start,
            "status": stats["return_status"], "success": bool(stats["success"])}


def solve_ours(knots, model="symbolic", guard_evaluator="symbolic"):
    """`plan_loop` with the same settings; ``solve_s`` is the solver call, ``total_s`` all of it."""
    start = time.perf_counter()
    plan = plan_loop(u_max=U_MAX, t_max=T_MAX, knots=knots, guard_margin=MARGIN, model=model,
                     guard_evaluator=guard_evaluator)
    return {"cost": plan.cost, "Tf": plan.Tf, "solve_s": plan.solve_time_s,
            "total_s": time.perf_counter() - start, "status": plan.status, "success": True}


def main() -> int:
    try:
        import casadi  # noqa: F401
    except ImportError:
        print("bench_task1: CasADi is not installed (pip install -e '.[bench]'); skipped")
        return 0
    print(f"Task 1 OCP (25): u_max = {U_MAX}, T_max = {T_MAX}, guard margin = {MARGIN}, "
          f"guard points per interval = {len(GUARD_POINTS)} + knots")
    header = (f"{'knots':>5} {'side':>22} {'solve s':>8} {'total s':>8} {'cost':>9} {'Tf':>6}  "
              f"status")
    print(header)
    for knots in KNOTS:
        rows = {"ours (SNOPT, symbolic)": solve_ours(knots, "symbolic"),
                "ours, template model": solve_ours(knots, "template"),
                "ours, numeric guard": solve_ours(knots, "symbolic", "numeric"),
                "CasADi + IPOPT": solve_casadi(knots)}
        for name, r in rows.items():
            print(f"{knots:>5} {name:>22} {r['solve_s']:8.3f} {r['total_s']:8.3f} "
                  f"{r['cost']:9.1f} {r['Tf']:6.3f}  {r['status']}")
        ours, theirs = rows["ours (SNOPT, symbolic)"], rows["CasADi + IPOPT"]
        print(f"{knots:>5} {'ratio ours/CasADi':>22} {ours['solve_s'] / theirs['solve_s']:8.2f} "
              f"{ours['total_s'] / theirs['total_s']:8.2f} {ours['cost'] / theirs['cost']:9.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
