"""Verified regions of attraction of the hoop's LQRs: the pieces LQR trees are built from.

Stationary regions by sums of squares (SOS). For the stationary LQR at an equilibrium
``x_eq = [0, 0, psi_eq, 0]`` (`make_balance_controller` on top of the inner hoop, or the hold
LQR at the bottom of the outer hoop) the Lyapunov candidate is the LQR's own cost-to-go
``V(x) = (x - x_eq)' S (x - x_eq)``. The LQR leaves theta out (a pure integrator that neither task
regulates), so S is zero on theta and every region is a cylinder along theta; the closed loop of
z = [theta_dot, psi - psi_eq, psi_dot] is autonomous. `balance_region` and `hold_region` certify
the largest level rho (bisection) for which, on ``{V <= rho}``:

- ``dV/dt <= -eps V`` for the exact closed loop. The rolling dynamics
  (docs/modelling.md, "Rolling dynamics") are linear in z and in s = sin(psi - psi_eq) (at an
  equilibrium sin psi = cos(psi_eq) s); s becomes an indeterminate bounded by the sector
  ``(y - s)(s - alpha y) >= 0`` with ``alpha = sin(y_max) / y_max``, which holds for every
  ``|y| <= y_max <= pi``, and y_max is the ellipse's extent in y. No Taylor remainder is dropped.
- the input saturation ``u = sat(-K z, u_max)`` is analysed piecewise: one SOS condition for the
  linear piece ``|K z| <= u_max`` and one for each saturated piece (u = +-u_max on its half space).
- the ball stays on its hoop: the release guard (docs/modelling.md, "Guards") is at most
  ``-contact_margin g`` on the whole ellipse, using ``cos y >= 1 - y^2 / 2``.

Each condition is an S-procedure with SOS multipliers in a small `MathematicalProgram` (quadratic
V, quadratic multipliers, degree-4 SOS) solved by an open-source SDP solver shipped with Drake
(Clarabel, else CSDP or SCS).

The regions are checked by simulation, and the Task-1 funnel found by falsification, in
`falsification`.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
from pydrake.solvers import ClarabelSolver, CsdpSolver, MathematicalProgram, ScsSolver
from pydrake.symbolic import Polynomial, Variables

from ...checks import check_integer, check_positive, check_probability
from ..control.controllers import StationaryLqr, make_balance_controller
from ..control.lqr import design_stationary_lqr
from ..model.params import Hoop, HoopParams, rolling_coefficients

__all__ = [
    "STATE_NAMES",
    "RegionOfAttraction",
    "certify_region",
    "balance_region",
    "hold_region",
]

#: The rolling state the regions live in.
STATE_NAMES = ("theta", "theta_dot", "psi", "psi_dot")
#: SDP solvers tried in this order (open-source, shipped with Drake).
_SOLVERS = (("Clarabel", ClarabelSolver), ("CSDP", CsdpSolver), ("SCS", ScsSolver))


def _wrap(angle):
    return (np.asarray(angle, dtype=float) + math.pi) % (2 * math.pi) - math.pi


@dataclasses.dataclass
class RegionOfAttraction:
    """An inner estimate ``{x : (x - x_eq)' S (x - x_eq) <= rho}`` of a stationary LQR's region.

    Parameters
    ----------
    name : str
        ``"balance"`` or ``"hold"``.
    hoop : Hoop
    state_names : tuple of str
        `STATE_NAMES`.
    x_eq : ndarray (4,)
    S : ndarray (4, 4)
        The LQR's cost-to-go, zero on theta (the region is a cylinder along theta).
    rho : float
        The certified level (0 if nothing was certified).
    certified : bool
        True when the SOS program was feasible at ``rho > 0``.
    solver : str
    solve_time : float
        Wall time of the whole bisection, s.
    K : ndarray (1, 4)
        The LQR gain, u = sat(-K (x - x_eq), u_max).
    u_max : float
    params : HoopParams
    lqr_options : dict
        The options the LQR was designed with (for `run_balance` or the hold simulation).
    bisection : list of (float, bool)
        Every level tried and whether it was certified.
    """

    name: str
    hoop: Hoop
    state_names: tuple
    x_eq: np.ndarray
    S: np.ndarray
    rho: float
    certified: bool
    solver: str
    solve_time: float
    K: np.ndarray
    u_max: float
    params: HoopParams
    lqr_options: dict = dataclasses.field(default_factory=dict)
    bisection: list = dataclasses.field(default_factory=list)

    def error(self, x) -> np.ndarray:
        """``x - x_eq`` with the psi error wrapped to [-pi, pi); x of shape (4,) or (n, 4)."""
        dx = np.atleast_2d(np.asarray(x, dtype=float)) - self.x_eq
        dx[:, 2] = _wrap(dx[:, 2])
        return dx

    def value(self, x) -> np.ndarray:
        """V(x) = (x - x_eq)' S (x - x_eq) for x of shape (4,) (a float) or (n, 4)."""
        dx = self.error(x)
        v = np.einsum("ni,ij,nj->n", dx, self.S, dx)
        return float(v[0]) if np.ndim(x) == 1 else v

    def contains(self, x):
        """True where V(x) <= rho (a bool for one state, a bool array for (n, 4))."""
        inside = np.atleast_1d(self.value(x)) <= self.rho
        return bool(inside[0]) if np.ndim(x) == 1 else inside

    def slice_ellipse(self, theta_dot: float = 0.0, points: int = 200) -> np.ndarray:
        """The boundary V = rho in the (psi, psi_dot) plane at ``theta_dot``: array (points, 2)."""
        P = self.S[2:, 2:]
        gain = np.linalg.solve(P, self.S[2:, 1])  # the section's centre moves by -gain theta_dot
        shift = -gain * theta_dot
        level = self.rho - theta_dot**2 * (self.S[1, 1] - self.S[1, 2:] @ gain)
        if level <= 0:
            return np.empty((0, 2))
        L = np.linalg.cholesky(P / level)
        angles = np.linspace(0.0, 2 * math.pi, points)
        circle = np.vstack([np.cos(angles), np.sin(angles)])
        return (np.linalg.solve(L.T, circle).T + shift) + self.x_eq[2:]

    def to_dict(self) -> dict:
        """The region as plain data (for ``roa.json``)."""
        return {"name": self.name, "hoop": self.hoop.value, "state_names": list(self.state_names),
                "x_eq": self.x_eq, "S": self.S, "rho": self.rho, "certified": self.certified,
                "solver": self.solver, "solve_time": self.solve_time, "K": self.K,
                "u_max": self.u_max,
                "bisection": [{"rho": r, "certified": ok} for r, ok in self.bisection]}


def _closed_loop_parts(lqr: StationaryLqr, params: HoopParams):
    """The reduced closed loop ``z_dot = A z + B u + D s`` of z = [theta_dot, y, psi_dot]."""
    c = rolling_coefficients(params, lqr.hoop)
    sgn = math.cos(lqr.x_eq[2])  # sin(psi_eq + y) = cos(psi_eq) sin y at an equilibrium
    A = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [-c.d / c.a, 0.0, -c.b / c.a]])
    B = np.array([1.0, 0.0, c.e / c.a])
    D = np.array([0.0, 0.0, -c.c * sgn / c.a])
    return A, B, D, c, round(sgn)


def _guard_bound(c, sgn: int):
    """Quadratic form G on z with guard <= -side g sgn + z' G z (from cos y >= 1 - y^2/2)."""
    G = np.zeros((3, 3))
    G[1, 1] = c.side * sgn * c.g / 2.0
    G[2, 2] = -c.side * c.rho
    return G


def _level_bound(S3, c, sgn: int, contact_margin: float) -> float:
    """Closed-form upper bound on rho: the contact condition on the ellipse and y_max <= pi/2."""
    G = _guard_bound(c, sgn)
    Sinv = np.linalg.inv(S3)
    free = c.side * sgn * c.g - contact_margin * c.g  # needs z' G z <= free on the ellipse
    L = np.linalg.cholesky(Sinv)
    g_max = np.max(np.linalg.eigvalsh(L.T @ G @ L))
    contact = free / g_max if g_max > 0 else np.inf
    extent = (math.pi / 2) ** 2 / Sinv[1, 1]
    return float(min(contact, extent))


def _sos_feasible(S3, K3, u_max, parts, rho, eps, contact_margin, solver_class):
    """One SOS feasibility program at level rho in scaled variables (V = rho |zh|^2)."""
    # numpy checks the FP flags after an object-array matmul; the symbolic arithmetic can leave
    # an "invalid" flag set although every coefficient is finite.
    with np.errstate(invalid="ignore"):
        prog = _sos_program(S3, K3, u_max, parts, rho, eps, contact_margin)
    return solver_class().Solve(prog).is_success()


def _sos_program(S3, K3, u_max, parts, rho, eps, contact_margin):
    """The `MathematicalProgram` of `_sos_feasible`."""
    A, B, D, c, sgn = parts
    prog = MathematicalProgram()
    zh = prog.NewIndeterminates(3, "z")
    sh = prog.NewIndeterminates(1, "s")[0]
    T = math.sqrt(rho) * np.linalg.inv(np.linalg.cholesky(S3)).T  # z = T zh
    Sinv = np.linalg.inv(S3)
    y_max = math.sqrt(rho * Sinv[1, 1])
    alpha = math.sin(y_max) / y_max
    z = T @ zh
    s = y_max * sh
    indets = Variables(np.append(zh, sh))
    one_minus_v = 1.0 - zh @ zh
    sector = ((z[1] - s) * (s - alpha * z[1])) / y_max**2
    command = -(K3 @ z)
    pieces = [(command, 1.0 - (command / u_max) ** 2),  # linear: |K z| <= u_max
              (u_max, (command - u_max) / u_max),  # saturated high
              (-u_max, (-command - u_max) / u_max)]  # saturated low
    for u, region in pieces:
        vdot = 2.0 * z @ S3 @ (A @ z + B * u + D * s) / rho
        lam, mu, sig = (prog.NewSosPolynomial(indets, 2)[0] for _ in range(3))
        condition = (Polynomial(-vdot - eps * (zh @ zh), indets)
                     - lam * Polynomial(one_minus_v, indets)
                     - mu * Polynomial(region, indets) - sig * Polynomial(sector, indets))
        prog.AddSosConstraint(condition)
    # Contact: guard <= -margin g on the ellipse (S-lemma, exact for quadratics).
    G = _guard_bound(c, sgn)
    lam_c = prog.NewContinuousVariables(1, "lam_contact")[0]
    prog.AddBoundingBoxConstraint(0.0, np.inf, lam_c)
    free = c.side * sgn * c.g - contact_margin * c.g
    contact = Polynomial((free - z @ G @ z) / c.g, indets) - lam_c * Polynomial(one_minus_v, indets)
    prog.AddSosConstraint(contact)
    return prog


def _pick_solver(solver):
    for name, cls in _SOLVERS:
        if (solver is None or solver.lower() == name.lower()) and cls().available():
            return name, cls
    allowed = [name for name, cls in _SOLVERS if cls().available()]
    raise ValueError(f"solver must be one of {allowed} (or None), got {solver!r}")


def certify_region(lqr: StationaryLqr, params: HoopParams, name: str, *, lqr_options=None,
                   contact_margin: float = 0.05, eps: float = 1e-3, iterations: int = 12,
                   solver: str | None = None) -> RegionOfAttraction:
    """Bisect on rho for the largest SOS-certified level of ``lqr``'s cost-to-go.

    Parameters
    ----------
    lqr : StationaryLqr
    params : HoopParams
    name : str
        Label of the region.
    lqr_options : dict, optional
        Kept on the result (how the LQR was designed).
    contact_margin : float
        The release guard must stay below ``-contact_margin g`` on the region (0 <= margin < 1).
    eps : float
        Decrease rate: dV/dt <= -eps V on the region.
    iterations : int
        Bisection steps after the closed-form upper bound was tried.
    solver : {"Clarabel", "CSDP", "SCS"}, optional
        The first available by default.

    Returns
    -------
    RegionOfAttraction
    """
    contact_margin = check_probability("contact_margin", contact_margin)
    eps = check_positive("eps", eps)
    iterations = check_integer("iterations", iterations, minimum=1)
    solver_name, solver_class = _pick_solver(solver)
    S3, K3, u_max = np.asarray(lqr.S), np.asarray(lqr.K)[0, 1:], lqr.u_max
    parts = _closed_loop_parts(lqr, params)
    start = time.perf_counter()
    upper = _level_bound(S3, parts[3], parts[4], contact_margin)
    tried = []
    lo, hi = 0.0, upper
    if _sos_feasible(S3, K3, u_max, parts, hi, eps, contact_margin, solver_class):
        lo = hi
        tried.append((hi, True))
    else:
        tried.append((hi, False))
        for _ in range(iterations):
            mid = math.sqrt(lo * hi) if lo > 0 else hi / 4.0
            ok = _sos_feasible(S3, K3, u_max, parts, mid, eps, contact_margin, solver_class)
            tried.append((mid, ok))
            lo, hi = (mid, hi) if ok else (lo, mid)
    S = np.zeros((4, 4))
    S[1:, 1:] = S3
    return RegionOfAttraction(
        name=name, hoop=lqr.hoop, state_names=STATE_NAMES, x_eq=lqr.x_eq.copy(), S=S,
        rho=float(lo), certified=lo > 0, solver=solver_name,
        solve_time=time.perf_counter() - start, K=np.asarray(lqr.K, dtype=float), u_max=u_max,
        params=params, lqr_options=dict(lqr_options or {}), bisection=tried)


def balance_region(params: HoopParams | None = None, *, contact_margin: float = 0.05,
                   solver: str | None = None, iterations: int = 12,
                   **lqr_options) -> RegionOfAttraction:
    """The certified region of the balancing LQR on top of the inner hoop.

    The LQR is `make_balance_controller`'s.

    Parameters
    ----------
    params : HoopParams, optional
    contact_margin, solver, iterations
        See `certify_region`.
    **lqr_options
        Passed to `make_balance_controller` (Q, R, u_max; a continuous controller is certified,
        so ``period`` is not allowed).

    Returns
    -------
    RegionOfAttraction
    """
    if lqr_options.get("period") is not None:
        raise ValueError(f"period must be None (the certificate is for the continuous LQR), "
                         f"got {lqr_options['period']!r}")
    params = params if params is not None else HoopParams()
    lqr = make_balance_controller(params, **lqr_options)
    return certify_region(lqr, params, "balance", lqr_options=lqr_options,
                          contact_margin=contact_margin, solver=solver, iterations=iterations)


def hold_region(params: HoopParams | None = None, *, contact_margin: float = 0.05,
                solver: str | None = None, iterations: int = 12, Q=None, R=None,
                u_max: float = 100.0) -> RegionOfAttraction:
    """The certified region of the hold LQR at the bottom of the outer hoop (psi = 0).

    Parameters
    ----------
    params : HoopParams, optional
    contact_margin, solver, iterations
        See `certify_region`.
    Q, R, u_max
        The `StationaryLqr` design (its default hold weights), as in Task 1's hold.

    Returns
    -------
    RegionOfAttraction
    """
    params = params if params is not None else HoopParams()
    lqr = StationaryLqr(design_stationary_lqr(params, Hoop.OUTER, 0.0, Q, R), u_max=u_max)
    return certify_region(lqr, params, "hold", lqr_options={"Q": Q, "R": R, "u_max": u_max},
                          contact_margin=contact_margin, solver=solver, iterations=iterations)
