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

Funnel along the Task-1 plan: `loop_funnel` uses ``V(t, x) = (x - x*(t))' S(t) (x - x*(t))`` with
S(t) the TVLQR's Riccati solution and finds rho(t) by a sampling-based falsification search on the
hybrid plant (the hybrid loop with saturation, release guard and hand-over is out of reach of a
small SOS program): the largest rho(0) whose sampled boundary all completes the loop, and rho(t)
the level that contains those runs at each t. Its confidence is the one-sided bound on the
failure fraction of the boundary given all samples succeeded.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
from pydrake.solvers import ClarabelSolver, CsdpSolver, MathematicalProgram, ScsSolver
from pydrake.symbolic import Polynomial, Variables

from ...checks import check_finite_vector, check_integer, check_positive, check_probability
from ..control.controllers import StationaryLqr, make_balance_controller
from ..control.loops import IDEAL_SIMULATION, run_balance, run_loop
from ..control.lqr import design_loop_tvlqr, design_stationary_lqr
from ..model.params import Hoop, HoopParams, rolling_coefficients

__all__ = [
    "STATE_NAMES",
    "RegionOfAttraction",
    "certify_region",
    "balance_region",
    "hold_region",
    "sample_ellipsoid",
    "validate_region",
    "Funnel",
    "loop_funnel",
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

    Attributes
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


def sample_ellipsoid(center, S, rho, count: int, rng, boundary: bool = False,
                     free=()) -> np.ndarray:
    """States uniformly inside (or on) ``{(x - c)' S (x - c) <= rho}``, S positive on the rest.

    Parameters
    ----------
    center : array (n,)
    S : array (n, n)
        Positive definite on the coordinates not in ``free``.
    rho : float
    count : int
    rng : numpy.random.Generator
    boundary : bool
        True: on the surface V = rho (uniform direction); False: uniform in the volume.
    free : tuple of int
        Coordinates S does not weigh (left at the centre's value).

    Returns
    -------
    ndarray (count, n)
    """
    center = np.asarray(center, dtype=float)
    keep = [i for i in range(center.size) if i not in free]
    L = np.linalg.cholesky(np.linalg.inv(np.asarray(S)[np.ix_(keep, keep)]))
    directions = rng.normal(size=(count, len(keep)))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    radii = np.ones(count) if boundary else rng.uniform(size=count) ** (1.0 / len(keep))
    points = np.tile(center, (count, 1))
    points[:, keep] += math.sqrt(rho) * (directions * radii[:, None]) @ L.T
    return points


def _simulate_region(region: RegionOfAttraction, x0, t_final: float):
    """Run the region's LQR on the hybrid plant from ``x0``: (stayed on its hoop, x at the end)."""
    if region.hoop is Hoop.INNER:
        trajectory, summary = run_balance(region.params, x0=x0, t_final=t_final,
                                          **region.lqr_options)
        return summary["stayed_on_inner"], trajectory.state[-1, :4]
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import MatrixGain
    from ...hybrid import simulate_hybrid
    from ..model.plant import HoopPlant, Mode

    options = region.lqr_options
    lqr = StationaryLqr(design_stationary_lqr(region.params, Hoop.OUTER, region.x_eq[2],
                                              options.get("Q"), options.get("R")),
                        u_max=region.u_max)
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("hoop", HoopPlant(region.params))
    rolling = builder.AddNamedSystem("rolling_state", MatrixGain(np.eye(4, 8)))
    builder.AddNamedSystem("hold_controller", lqr)
    builder.Connect(plant.GetOutputPort("state"), rolling.get_input_port(0))
    builder.Connect(rolling.get_output_port(0), lqr.GetInputPort("state"))
    builder.Connect(lqr.GetOutputPort("hoop_acceleration"), plant.GetInputPort("hoop_acceleration"))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant.set_initial_state(plant.GetMyMutableContextFromRoot(context), x0, Mode.OUTER)
    # The ideal loops' integrator; only the jumps and the end state are needed.
    settings = dict(IDEAL_SIMULATION, record="events")
    trajectory = simulate_hybrid(diagram, plant, t_final, context=context, **settings)
    return bool(np.all(trajectory.mode == Mode.OUTER)), trajectory.state[-1, :4]


def validate_region(region: RegionOfAttraction, *, inside: int = 20, boundary: int = 20,
                    grid: int = 40, spread: float = 2.0, t_final: float = 3.0,
                    tolerance: float = 1e-2, seed: int = 0) -> dict:
    """Simulate the hybrid plant from samples inside, on and beyond the certified set.

    A run converged when the ball never left its hoop and ``V(x(t_final)) <= tolerance rho``.
    The "slice" samples are uniform in the (psi, psi_dot) plane at theta_dot = 0 inside the
    certified ellipse's section scaled by ``spread`` (V <= spread^2 rho); their converged ones
    estimate the true region there, and ``coverage`` is the fraction of those that the
    certificate contains.

    Parameters
    ----------
    region : RegionOfAttraction
    inside, boundary, grid : int
        Sample counts: in the volume, on the surface V = rho, in the scaled slice.
    spread : float
        Scale of the slice's sampled ellipse over the certified one (> 1).
    t_final : float
        Length of each run, s.
    tolerance : float
        Convergence level, as a fraction of rho.
    seed : int

    Returns
    -------
    dict
        ``samples``: list of {x0, kind ("inside", "boundary", "slice"), in_region, converged,
        V0}; ``counts``: per kind, total and converged; ``slice_converged``,
        ``slice_converged_in_region`` and ``coverage``.
    """
    for name, value in (("inside", inside), ("boundary", boundary), ("grid", grid)):
        check_integer(name, value, minimum=0)
    spread = check_positive("spread", spread)
    if spread <= 1.0:
        raise ValueError(f"spread must be > 1 (the samples reach beyond the region), got {spread!r}")
    t_final = check_positive("t_final", t_final)
    tolerance = check_positive("tolerance", tolerance)
    if not region.certified:
        raise ValueError(f"region {region.name!r} is not certified (rho = {region.rho}): "
                         "nothing to validate")
    rng = np.random.default_rng(check_integer("seed", seed))
    kinds = {
        "inside": sample_ellipsoid(region.x_eq, region.S, region.rho, inside, rng, free=(0,)),
        "boundary": sample_ellipsoid(region.x_eq, region.S, region.rho, boundary, rng,
                                     boundary=True, free=(0,)),
    }
    # The slice theta_dot = 0: uniform in the ellipse V <= spread^2 rho of (psi, psi_dot).
    kinds["slice"] = sample_ellipsoid(region.x_eq, region.S, spread**2 * region.rho, grid, rng,
                                      free=(0, 1))
    samples, counts = [], {}
    for kind, states in kinds.items():
        converged = 0
        for x0 in states:
            stayed, x_end = _simulate_region(region, x0, t_final)
            ok = bool(stayed and region.value(x_end) <= tolerance * region.rho)
            converged += ok
            samples.append({"x0": x0, "kind": kind, "in_region": region.contains(x0),
                            "converged": ok, "V0": region.value(x0)})
        counts[kind] = {"total": len(states), "converged": converged}
    in_slice = [s for s in samples if s["kind"] == "slice" and s["converged"]]
    covered = sum(s["in_region"] for s in in_slice)
    return {"samples": samples, "counts": counts, "slice_converged": len(in_slice),
            "slice_converged_in_region": covered,
            "coverage": covered / len(in_slice) if in_slice else float("nan"),
            "t_final": t_final, "tolerance": tolerance, "seed": seed}


@dataclasses.dataclass
class Funnel:
    """A time-varying region ``{x : (x - x*(t))' S(t) (x - x*(t)) <= rho(t)}``, 0 <= t <= Tf.

    Attributes
    ----------
    plan : PlannedTrajectory
    design : TvlqrDesign
        The TVLQR whose Riccati solution is S(t).
    times : ndarray
        The grid rho(t) is tabulated on (linear in between).
    levels : ndarray
        rho at ``times``.
    rho0 : float
        The accepted level at t = 0.
    method : str
    confidence : dict
        ``samples`` (boundary runs at rho0, all completed), ``level`` (0.95) and
        ``failure_fraction_bound``: with that confidence, at most this fraction of the t = 0
        boundary fails (one-sided bound for zero failures in ``samples`` runs).
    search : list of dict
        Every level tried: ``rho0``, ``completed`` and ``total`` runs.
    runs : list of ndarray
        (t, psi) of the accepted level's runs over [0, Tf] (for the picture).
    """

    plan: object
    design: object
    times: np.ndarray
    levels: np.ndarray
    rho0: float
    method: str
    confidence: dict
    search: list
    runs: list = dataclasses.field(default_factory=list, repr=False)

    def S(self, t: float) -> np.ndarray:
        """The Riccati solution S(t), (4, 4)."""
        return self.design.S.value(self._clip(t))

    def rho(self, t: float) -> float:
        """The level rho(t)."""
        return float(np.interp(self._clip(t), self.times, self.levels))

    def x_nominal(self, t: float) -> np.ndarray:
        """The plan's state x*(t), (4,)."""
        return self.plan.x_traj.value(self._clip(t)).ravel()

    def value(self, t: float, x) -> float:
        """V(t, x) = (x - x*(t))' S(t) (x - x*(t))."""
        dx = check_finite_vector("x", x, 4) - self.x_nominal(t)
        return float(dx @ self.S(t) @ dx)

    def contains(self, t: float, x) -> bool:
        """True if V(t, x) <= rho(t)."""
        return self.value(t, x) <= self.rho(t)

    def psi_band(self, t: float) -> tuple:
        """(lower, upper) psi of the funnel's section at t (its projection on psi)."""
        half = math.sqrt(self.rho(t) * np.linalg.inv(self.S(t))[2, 2])
        psi = self.x_nominal(t)[2]
        return psi - half, psi + half

    def _clip(self, t) -> float:
        return float(min(max(float(t), 0.0), self.plan.Tf))

    def to_dict(self) -> dict:
        """The funnel as plain data (for ``roa.json``)."""
        return {"method": self.method, "rho0": self.rho0, "times": self.times,
                "levels": self.levels, "S0": self.S(0.0), "x_nominal0": self.x_nominal(0.0),
                "Tf": self.plan.Tf, "confidence": self.confidence, "search": self.search}


def _loop_runs(plan, design, states, grid):
    """run_loop from each state: (completed flags, V(t, x(t)) on ``grid`` per run, (t, psi))."""
    completed, values, traces = [], [], []
    S = [design.S.value(t) for t in grid]
    nominal = [plan.x_traj.value(t).ravel() for t in grid]
    for x0 in states:
        trajectory, summary = run_loop(plan, x0=x0, design=design)
        completed.append(bool(summary["completed_loop"]))
        x = np.column_stack([np.interp(grid, trajectory.t, trajectory.state[:, i])
                             for i in range(4)])
        values.append([(xi - ni) @ Si @ (xi - ni) for xi, ni, Si in zip(x, nominal, S)])
        traces.append(np.column_stack([grid, x[:, 2]]))
    return completed, np.array(values), traces


def loop_funnel(plan, design=None, *, samples: int = 8, iterations: int = 6,
                rho_start: float = 1.0, grid: int = 61, seed: int = 0) -> Funnel:
    """A funnel around Task 1's TVLQR by sampling-based falsification on the hybrid plant.

    Boundary states of ``{V(0, x) <= rho0}`` are simulated with `run_loop` (TVLQR, then the hold
    LQR). rho0 grows by 4x from ``rho_start`` while every sample completes the loop, then is
    bisected (geometrically) between the last success and the first failure; the largest
    all-success level is kept. rho(t) = max(rho0, max_i V(t, x_i(t))) over that level's runs, on
    a grid over [0, Tf] (rho(0) = rho0): where the runs contract, the level is kept at rho0
    rather than shrunk to the few sampled trajectories.

    Parameters
    ----------
    plan : PlannedTrajectory
        A Task-1 loop plan.
    design : TvlqrDesign, optional
        `design_loop_tvlqr(plan)` by default.
    samples : int
        Boundary runs per level tried (>= 1).
    iterations : int
        Levels tried (>= 1).
    rho_start : float
    grid : int
        Points of rho(t)'s grid (>= 2).
    seed : int

    Returns
    -------
    Funnel
    """
    samples = check_integer("samples", samples, minimum=1)
    iterations = check_integer("iterations", iterations, minimum=1)
    rho_start = check_positive("rho_start", rho_start)
    grid = np.linspace(0.0, plan.Tf, check_integer("grid", grid, minimum=2))
    design = design_loop_tvlqr(plan) if design is None else design
    rng = np.random.default_rng(check_integer("seed", seed))
    x_start, S0 = plan.x_traj.value(0.0).ravel(), design.S.value(0.0)
    good, bad, best, search = 0.0, math.inf, None, []
    level = rho_start
    for _ in range(iterations):
        states = sample_ellipsoid(x_start, S0, level, samples, rng, boundary=True)
        completed, values, traces = _loop_runs(plan, design, states, grid)
        search.append({"rho0": level, "completed": int(sum(completed)), "total": samples})
        if all(completed):
            good, best = level, (values, traces)
        else:
            bad = level
        level = level * 4.0 if math.isinf(bad) else math.sqrt(good * bad) if good else bad / 4.0
    if best is None:
        raise ValueError(f"no level from rho_start={rho_start} down to {level * 4.0:.3g} had all "
                         f"{samples} boundary runs complete the loop; lower rho_start")
    values, traces = best
    levels = np.maximum(values.max(axis=0), good)
    levels[0] = good
    bound = 1.0 - 0.05 ** (1.0 / samples)
    return Funnel(plan=plan, design=design, times=grid, levels=levels, rho0=good,
                  method="sampling-based falsification (boundary runs on the hybrid plant)",
                  confidence={"samples": samples, "level": 0.95,
                              "failure_fraction_bound": bound},
                  search=search, runs=traces)
