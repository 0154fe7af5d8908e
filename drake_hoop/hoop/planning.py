"""Trajectory planning on the outer hoop: OCP (25) by Hermite-Simpson direct collocation.

One builder, `solve_rolling_ocp`, serves both tasks of paper section 3. It transcribes

    min  int_0^Tf u^2 dt                                                     (25)
    s.t. x_dot = f_S1(x, u)  (24),  x(0) = x0,  |u| <= u_max,  0 < Tf <= T_max,
         gamma_1(x(t)) <= -margin  (14),  and the final conditions

with `pydrake.planning.DirectCollocation` on the rolling model of `drake_hoop.hoop.dynamics` (the
same `rolling_derivatives` the hybrid plant integrates). The guard is imposed at every knot *and*
at every collocation midpoint (ERRATA.md, (25)), and `PlannedTrajectory.guard_max` re-checks it on
a dense grid of the reconstructed cubic-Hermite state trajectory.

- `plan_loop` (Task 1): final conditions theta_dot = 0, psi = -2 pi, psi_dot = 0.
- `plan_throw` (Task 2, in `drake_hoop.hoop.throw`): final conditions (32) as corrected, ending on
  the release state; the guard is relaxed to ``<= 0`` on the last interval, whose end lies on the
  release boundary gamma_1 = 0 by construction.

A failed solve raises `PlanningError`; a solution is never returned unless the solver succeeded and
the dense guard check passed.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.planning import DirectCollocation
from pydrake.solvers import IpoptSolver, SnoptSolver, SolverOptions
from pydrake.symbolic import Variable
from pydrake.systems.primitives import SymbolicVectorSystem
from pydrake.trajectories import PiecewisePolynomial

from ..checks import check_integer
from .dynamics import RollingBall_, leave_guard, rolling_derivatives
from .params import Hoop, HoopParams, rolling_coefficients
from .throw import predict_landing, release_state, theta_dot_des

__all__ = [
    "PlanningError",
    "PlannedTrajectory",
    "rolling_model",
    "solve_rolling_ocp",
    "plan_loop",
    "PlannedThrow",
    "plan_throw",
    "initial_guess_loop",
    "LOOP_PSI_FINAL",
    "GUARD_POINTS",
    "hermite_state",
    "IntervalGuard",
    "GUARD_EVALUATORS",
    "SOLVERS",
    "MODELS",
]

#: Final ball angle of Task 1: the loop goes in the negative direction (ERRATA.md).
LOOP_PSI_FINAL = -2.0 * math.pi

#: Fractions of each knot interval where gamma_1 is enforced besides the knots: the collocation
#: midpoint and four more points of the cubic interpolant (sixths). With the midpoint alone the
#: dense maximum reached -0.64 (31 knots) and -0.88 (51 knots) against a margin of 1; with the
#: sixths it stays below -0.93 at 31 knots and -0.98 at 51.
GUARD_POINTS = (1 / 6, 1 / 3, 1 / 2, 2 / 3, 5 / 6)

#: How the guard constraints are evaluated (see `solve_rolling_ocp`).
GUARD_EVALUATORS = ("numeric", "symbolic")

#: Solvers `solve_rolling_ocp` accepts.
SOLVERS = ("snopt", "ipopt")

#: Implementations of the S1 model the planner can transcribe (same equations, different speed).
MODELS = ("symbolic", "template")

# Systems handed to DirectCollocation must outlive every trajectory reconstructed from it
# (pydrake-pitfalls.md: the program keeps a bare pointer); plans keep theirs, this keeps the rest.
_KEEP_ALIVE: list = []

_GUARD_DESCRIPTION = "guard gamma_1"


class PlanningError(RuntimeError):
    """The OCP could not be solved; the message says which constraint failed and what to change."""


@dataclasses.dataclass
class PlannedTrajectory:
    """A solved OCP (25): the nominal trajectory x*(t), u*(t), t in [0, Tf].

    Attributes
    ----------
    x_traj : PiecewisePolynomial
        The state [theta, theta_dot, psi, psi_dot] (cubic Hermite through the knots, the
        interpolant of the Hermite-Simpson transcription).
    u_traj : PiecewisePolynomial
        The input u* = theta_ddot (first-order hold), rad/s^2.
    Tf : float
        Final time T_f*, s.
    cost : float
        The objective of (25), the trapezoidal integral of u^2 over the knots, rad^2/s^3.
    solver : str
        Solver name.
    status : str
        The solver's result (``"kSolutionFound"`` for every returned plan).
    solve_time_s : float
        Wall time of the solve, s.
    knots : int
        Number of collocation knots N.
    u_max : float
        Input bound, rad/s^2.
    guard_margin : float
        Required margin of gamma_1 (14), m/s^2.
    guard_max : float
        Maximum of gamma_1 over a dense grid of the reconstructed trajectory (over the whole plan
        for Task 1; excluding the last interval for Task 2, see `guard_max_final_interval`).
    guard_max_final_interval : float
        Maximum of gamma_1 over the open last interval (Task 2 ends on gamma_1 = 0).
    params : HoopParams
    model : object
        The system transcribed by DirectCollocation (kept alive with the plan).
    """

    x_traj: PiecewisePolynomial
    u_traj: PiecewisePolynomial
    Tf: float
    cost: float
    solver: str
    status: str
    solve_time_s: float
    knots: int
    u_max: float
    guard_margin: float
    guard_max: float
    guard_max_final_interval: float
    params: HoopParams
    model: object = dataclasses.field(repr=False, default=None)

    @property
    def t_knots(self) -> np.ndarray:
        """Knot times, s (N,)."""
        return np.array(self.x_traj.get_segment_times())

    @property
    def x_knots(self) -> np.ndarray:
        """States at the knots, (N, 4)."""
        return np.array([self.x_traj.value(t).ravel() for t in self.t_knots])

    @property
    def u_knots(self) -> np.ndarray:
        """Inputs at the knots, (N,)."""
        return np.array([self.u_traj.value(t)[0, 0] for t in self.t_knots])

    @property
    def x_final(self) -> np.ndarray:
        """x*(Tf)."""
        return self.x_traj.value(self.Tf).ravel()

    def sample(self, dt: float = 1e-3):
        """The plan sampled every ``dt`` seconds: ``t`` (n,), ``x`` (n, 4), ``u`` (n,)."""
        t = np.append(np.arange(0.0, self.Tf, dt), self.Tf)
        x = np.array([self.x_traj.value(ti).ravel() for ti in t])
        u = np.array([self.u_traj.value(ti)[0, 0] for ti in t])
        return t, x, u

    def dense_guard(self, per_interval: int = 40):
        """gamma_1 (14) on ``per_interval`` points per knot interval: ``t``, ``gamma``."""
        return _dense_guard(self.x_traj, self.params, per_interval)

    def summary(self) -> dict:
        """The ``plan`` block of the task JSON files."""
        return {"Tf": self.Tf, "cost": self.cost, "u_max": self.u_max, "knots": self.knots,
                "solver": self.solver, "solve_time_s": self.solve_time_s,
                "guard_max": self.guard_max}

    def npz_arrays(self, dt: float = 1e-3) -> dict:
        """``t``, ``x``, ``u`` every ``dt`` and ``t_knots``, ``x_knots``, ``u_knots``."""
        t, x, u = self.sample(dt)
        return dict(t=t, x=x, u=u, t_knots=self.t_knots, x_knots=self.x_knots,
                    u_knots=self.u_knots)


def _dense_guard(x_traj, params, per_interval):
    coeffs = rolling_coefficients(params, Hoop.OUTER)
    breaks = np.array(x_traj.get_segment_times())
    s = np.linspace(0.0, 1.0, per_interval, endpoint=False)
    t = np.append((breaks[:-1, None] + np.diff(breaks)[:, None] * s).ravel(), breaks[-1])
    x = np.array([x_traj.value(ti).ravel() for ti in t])
    return t, np.array([leave_guard(psi, psi_dot, coeffs) for psi, psi_dot in x[:, 2:]])


def rolling_model(params: HoopParams | None = None, model: str = "symbolic"):
    """The S1 model (23)-(24) as a Drake system DirectCollocation can convert to AutoDiff.

    Parameters
    ----------
    params : HoopParams, optional
    model : {"symbolic", "template"}
        ``"symbolic"``: a `SymbolicVectorSystem` whose dynamics are `rolling_derivatives`
        evaluated on symbolic variables (C++ evaluation, no Python callbacks during the solve);
        ``"template"``: the Python `RollingBall_` TemplateSystem. Same equations either way.

    Returns
    -------
    System
        Input ``hoop_acceleration``/``u0`` (1), state [theta, theta_dot, psi, psi_dot].
    """
    params = params if params is not None else HoopParams()
    if model not in MODELS:
        raise ValueError(f"model must be one of {MODELS}, got {model!r}")
    if model == "template":
        return RollingBall_[float](params, Hoop.OUTER)
    x = [Variable(name) for name in ("theta", "theta_dot", "psi", "psi_dot")]
    u = Variable("u")
    f = rolling_derivatives(np.array(x), u, rolling_coefficients(params, Hoop.OUTER))
    return SymbolicVectorSystem(state=x, input=[u], dynamics=f, output=x)


def _check_positive(name, value, rule="> 0"):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number {rule}, got {value!r}") from None
    if not math.isfinite(v) or not v > 0:
        raise ValueError(f"{name} must be a finite number {rule}, got {value!r}")
    return v


def _check_solver(solver):
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {SOLVERS}, got {solver!r}")
    return solver


def hermite_state(s, h, x0, u0, x1, u1, coeffs):
    """The cubic Hermite interpolant between two knots at fraction ``s`` of the interval.

    The interpolant of the Hermite-Simpson transcription (what ``ReconstructStateTrajectory``
    returns); at ``s = 1/2`` it is the collocation point ``x_c = (x0 + x1)/2 + h (f0 - f1)/8``.
    Works on floats, AutoDiff and symbolic Expressions.
    """
    f0 = rolling_derivatives(x0, u0, coeffs)
    f1 = rolling_derivatives(x1, u1, coeffs)
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    # numpy raises spurious floating-point flags on object (symbolic) arrays
    with np.errstate(invalid="ignore"):
        return np.array([h00 * x0[i] + h10 * h * f0[i] + h01 * x1[i] + h11 * h * f1[i]
                         for i in range(4)])


class IntervalGuard:
    """gamma_1 (14) at points of one knot interval of the cubic Hermite interpolant, and at its
    right knot: a constraint function of z = [h, x_k, u_k, x_k+1, u_k+1] (11 values).

    The points' states are ``hermite_state``; f and its Jacobian at the two knots, and gamma_1 and
    its gradient at each point, come from `rolling_derivatives` and `leave_guard` evaluated on
    AutoDiff (the package's one copy of the equations); numpy only chains them. One call costs
    about 0.2 ms, half of what the six symbolic ExpressionConstraints of an interval cost.

    Parameters
    ----------
    coeffs : RollingCoefficients
    points : sequence of float
        Fractions s in (0, 1) of the interval.
    with_knot : bool
        Also return gamma_1 at the right knot (last entry).
    """

    def __init__(self, coeffs, points, with_knot: bool = True):
        self.coeffs = coeffs
        s = np.asarray(points, dtype=float)
        self.weights = np.stack([2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s,
                                 -2 * s**3 + 3 * s**2, s**3 - s**2])
        self.with_knot = bool(with_knot)
        self.size = s.size + int(self.with_knot)

    def _f(self, x, u):
        """f(x, u) and its Jacobian d f / d(x, u) (4 x 5)."""
        ad = InitializeAutoDiff(np.append(x, u)).ravel()
        f = rolling_derivatives(ad[:4], ad[4], self.coeffs)
        return ExtractValue(f).ravel(), ExtractGradient(f)

    def _guard(self, psi, psi_dot):
        """gamma_1 and its gradient with respect to (psi, psi_dot)."""
        ad = InitializeAutoDiff(np.array([psi, psi_dot])).ravel()
        g = leave_guard(ad[0], ad[1], self.coeffs)
        return g.value(), g.derivatives()

    def values_and_jacobian(self, z):
        """gamma_1 at the points (and knot) and its Jacobian with respect to z (size x 11)."""
        z = np.asarray(z, dtype=float)
        h, x0, u0, x1, u1 = z[0], z[1:5], z[5], z[6:10], z[10]
        (f0, J0), (f1, J1) = self._f(x0, u0), self._f(x1, u1)
        w00, w10, w01, w11 = self.weights
        xs = np.outer(w00, x0) + np.outer(w10 * h, f0) + np.outer(w01, x1) + np.outer(w11 * h, f1)
        select = np.hstack([np.eye(4), np.zeros((4, 1))])
        dxs = np.zeros((w00.size, 4, 11))
        dxs[:, :, 0] = np.outer(w10, f0) + np.outer(w11, f1)
        dxs[:, :, 1:6] = w00[:, None, None] * select + (w10 * h)[:, None, None] * J0
        dxs[:, :, 6:11] = w01[:, None, None] * select + (w11 * h)[:, None, None] * J1
        values = np.empty(self.size)
        jacobian = np.zeros((self.size, 11))
        for p in range(w00.size):
            values[p], grad = self._guard(xs[p, 2], xs[p, 3])
            jacobian[p] = grad @ dxs[p, 2:4, :]
        if self.with_knot:
            values[-1], grad = self._guard(x1[2], x1[3])
            jacobian[-1, 8:10] = grad
        return values, jacobian

    def __call__(self, z):
        if z.dtype != object:
            return self.values_and_jacobian(z)[0]
        values, jacobian = self.values_and_jacobian(ExtractValue(z).ravel())
        return InitializeAutoDiff(values, jacobian @ ExtractGradient(z))


def initial_guess_loop(t_guess: float, psi_final: float = LOOP_PSI_FINAL, amplitude: float = 1.5,
                       half_swings: int = 2, samples: int = 81):
    """The default initial guess of Task 1: the ball pumped up by swings, then once around.

    ``psi(t) = psi_final S(s) + amplitude sin(half_swings pi s) sin(pi s)``, ``s = t / t_guess``,
    with the smoothstep ``S(s) = 3 s^2 - 2 s^3``; psi_dot its derivative; theta, theta_dot and u
    zero. The swing matters: u_max = 100 rad/s^2 drives psi_ddot by only about 48 rad/s^2 against
    gravity's 62, so the ball must be pumped, and the problem has many local minima (ERRATA.md).
    A survey of 39 guesses at 51 knots (durations 1.8-2.9 s, amplitudes 0-2.5 rad, 1-5 half-swings)
    found local minima of cost 4878 to 7445; the default (2 half-swings of 1.5 rad over
    T_max - 0.1 s) reaches the cheapest of them, 4878 (Tf = T_max = 3 s). The landscape is rough:
    guesses of 2.8-2.9 s reach it, 2.91 s lands in another minimum (5242, Tf = 2.55 s).

    Parameters
    ----------
    t_guess : float
        Duration of the guess, s.
    psi_final : float
        Final ball angle, rad.
    amplitude : float
        Amplitude of the swing, rad.
    half_swings : int
        Number of half-periods of the swing.
    samples : int
        Number of samples of the guess.

    Returns
    -------
    (PiecewisePolynomial, PiecewisePolynomial)
        ``(u_guess, x_guess)`` in the order of ``DirectCollocation.SetInitialTrajectory``.
    """
    t = np.linspace(0.0, t_guess, samples)
    s = t / t_guess
    psi = psi_final * s * s * (3 - 2 * s) + amplitude * np.sin(half_swings * np.pi * s) * np.sin(np.pi * s)
    x = np.vstack([np.zeros_like(t), np.zeros_like(t), psi, np.gradient(psi, t)])
    return (PiecewisePolynomial.FirstOrderHold(t, np.zeros((1, t.size))),
            PiecewisePolynomial.FirstOrderHold(t, x))


def solve_rolling_ocp(x_initial, final_conditions: dict, *, params: HoopParams | None = None,
                      u_max: float = 100.0, t_max: float = 3.0, knots: int = 51,
                      guard_margin: float = 1.0, solver: str = "snopt", initial_guess=None,
                      release_at_end: bool = False, model: str = "symbolic",
                      solver_options: dict | None = None, guard_points=GUARD_POINTS,
                      guard_evaluator: str = "symbolic",
                      task: str = "OCP (25)") -> PlannedTrajectory:
    """Solve OCP (25) on the outer hoop with Hermite-Simpson direct collocation.

    Parameters
    ----------
    x_initial : array_like (4,)
        x(0) = [theta, theta_dot, psi, psi_dot].
    final_conditions : dict of int to float
        Equality constraints x_i(Tf) = value by state index (1 = theta_dot, 2 = psi, 3 = psi_dot).
    params : HoopParams, optional
    u_max : float
        |u| <= u_max, rad/s^2.
    t_max : float
        0 < Tf <= T_max, s.
    knots : int
        Number of knots N (>= 5); the time step is Tf / (N - 1), equal intervals.
    guard_margin : float
        gamma_1 (14) <= -guard_margin at every knot and collocation midpoint, m/s^2 (> 0).
    solver : {"snopt", "ipopt"}
    initial_guess : (PiecewisePolynomial, PiecewisePolynomial), optional
        ``(u_guess, x_guess)``; `initial_guess_loop` over ``T_max - 0.1 s`` by default.
    release_at_end : bool
        Task 2: the final state is on the release boundary gamma_1 = 0, so the last knot is
        unconstrained and the last midpoint only needs gamma_1 <= 0.
    model : {"symbolic", "template"}
        See `rolling_model`.
    solver_options : dict, optional
        Extra solver options (name -> value) for the chosen solver.
    guard_points : sequence of float
        Fractions of each interval where the guard is imposed besides the knots.
    guard_evaluator : {"symbolic", "numeric"}
        ``"symbolic"``: one symbolic ExpressionConstraint per point (the default);
        ``"numeric"``: one `IntervalGuard` Python constraint per interval (values and gradients
        from `rolling_derivatives` and `leave_guard` on AutoDiff, chained in numpy). The same
        constraints; numeric evaluates about 2x faster per iteration, but SNOPT takes another
        path and neither is faster at every knot count (see benchmarks/bench_task1.py).
    task : str
        Name used in error messages.

    Returns
    -------
    PlannedTrajectory

    Raises
    ------
    ValueError
        For an invalid argument (the message names it and what is allowed).
    PlanningError
        If the solver does not find a feasible solution or the dense guard check fails.
    """
    params = params if params is not None else HoopParams()
    u_max = _check_positive("u_max", u_max, "> 0 (rad/s^2)")
    t_max = _check_positive("t_max", t_max, "> 0 (s)")
    guard_margin = _check_positive("guard_margin", guard_margin, "> 0 (m/s^2)")
    knots = check_integer("knots", knots, minimum=5)
    solver = _check_solver(solver)
    if guard_evaluator not in GUARD_EVALUATORS:
        raise ValueError(f"guard_evaluator must be one of {GUARD_EVALUATORS}, got "
                         f"{guard_evaluator!r}")
    x_initial = np.asarray(x_initial, dtype=float).reshape(4)
    coeffs = rolling_coefficients(params, Hoop.OUTER)

    system = rolling_model(params, model)
    _KEEP_ALIVE.append(system)
    context = system.CreateDefaultContext()
    dircol = DirectCollocation(system, context, knots, 1e-4, t_max / (knots - 1))
    prog = dircol.prog()
    dircol.AddEqualTimeIntervalsConstraints()
    dircol.AddDurationBounds(0.0, t_max)
    u = dircol.input()
    dircol.AddConstraintToAllKnotPoints(u[0] <= u_max)
    dircol.AddConstraintToAllKnotPoints(-u[0] <= u_max)
    dircol.AddRunningCost(u[0] ** 2)
    prog.AddBoundingBoxConstraint(x_initial, x_initial, dircol.initial_state())
    xf = dircol.final_state()
    for index, value in final_conditions.items():
        prog.AddBoundingBoxConstraint(value, value, xf[index])

    # gamma_1 <= -margin at the knots and at points inside every interval (ERRATA (25)). The
    # throw's final knot lies on gamma_1 = 0 by its final conditions, and the points of its last
    # interval need only gamma_1 <= 0.
    last_guarded_knot = knots - 1 if release_at_end else knots
    if guard_evaluator == "symbolic":
        for k in range(1, last_guarded_knot):
            xk = dircol.state(k)
            prog.AddConstraint(leave_guard(xk[2], xk[3], coeffs) <= -guard_margin
                               ).evaluator().set_description(_GUARD_DESCRIPTION)
    for k in range(knots - 1):
        bound = 0.0 if (release_at_end and k == knots - 2) else -guard_margin
        if guard_evaluator == "numeric":
            with_knot = k + 1 < last_guarded_knot
            evaluator = IntervalGuard(coeffs, guard_points, with_knot)
            upper = np.full(evaluator.size, bound)
            if with_knot:
                upper[-1] = -guard_margin
            variables = np.concatenate([dircol.time_step(k), dircol.state(k), dircol.input(k),
                                        dircol.state(k + 1), dircol.input(k + 1)])
            prog.AddConstraint(evaluator, np.full(evaluator.size, -np.inf), upper, variables
                               ).evaluator().set_description(_GUARD_DESCRIPTION)
            continue
        for s in guard_points:
            xs = hermite_state(s, dircol.time_step(k)[0], dircol.state(k), dircol.input(k)[0],
                               dircol.state(k + 1), dircol.input(k + 1)[0], coeffs)
            prog.AddConstraint(leave_guard(xs[2], xs[3], coeffs) <= bound
                               ).evaluator().set_description(_GUARD_DESCRIPTION)

    u_guess, x_guess = initial_guess if initial_guess is not None else initial_guess_loop(max(t_max - 0.1, 0.5 * t_max))
    dircol.SetInitialTrajectory(u_guess, x_guess)

    chosen = SnoptSolver() if solver == "snopt" else IpoptSolver()
    options = SolverOptions()
    if solver == "snopt":
        options.SetOption(chosen.solver_id(), "Major optimality tolerance", 1e-6)
        options.SetOption(chosen.solver_id(), "Major feasibility tolerance", 1e-8)
    else:
        options.SetOption(chosen.solver_id(), "tol", 1e-8)
        options.SetOption(chosen.solver_id(), "print_level", 0)
    for name, value in (solver_options or {}).items():
        options.SetOption(chosen.solver_id(), name, value)
    start = time.perf_counter()
    result = chosen.Solve(prog, None, options)
    solve_time = time.perf_counter() - start

    if not result.is_success():
        raise PlanningError(_failure_message(task, result, prog, dircol, u_max, t_max,
                                             guard_margin, final_conditions))
    x_traj = dircol.ReconstructStateTrajectory(result)
    u_traj = dircol.ReconstructInputTrajectory(result)
    t_dense, gamma = _dense_guard(x_traj, params, 40)
    tf = float(dircol.GetSampleTimes(result)[-1])
    h = tf / (knots - 1)
    last = t_dense >= tf - h - 1e-12 if release_at_end else np.zeros_like(t_dense, bool)
    guard_max = float(np.max(gamma[~last]))
    guard_last = float(np.max(gamma[last][:-1])) if release_at_end else guard_max
    # A cubic interpolant can bulge between the guarded points; tolerate a tenth of the margin.
    if guard_max > -0.9 * guard_margin or guard_last > 0.1 * guard_margin:
        raise PlanningError(
            f"{task}: the solver converged but the guard gamma_1 (14) reaches {guard_max:.3g} "
            f"m/s^2 between knots (required <= -{guard_margin:g}); increase knots (now {knots}) "
            f"or guard_margin")
    cost = float(result.get_optimal_cost())
    return PlannedTrajectory(
        x_traj=x_traj, u_traj=u_traj, Tf=tf, cost=cost, solver=chosen.solver_id().name(),
        status=result.get_solution_result().name, solve_time_s=solve_time, knots=knots,
        u_max=u_max, guard_margin=guard_margin, guard_max=guard_max,
        guard_max_final_interval=guard_last, params=params, model=system)


def _failure_message(task, result, prog, dircol, u_max, t_max, guard_margin, final_conditions):
    """Say which constraints the solver's last iterate violates and what to change."""
    names = {1: "theta_dot(Tf)", 2: "psi(Tf)", 3: "psi_dot(Tf)"}
    infeasible = result.GetInfeasibleConstraintNames(prog, 1e-5)
    dynamics = sum("collocation" in n for n in infeasible)
    guard = sum(n.startswith(_GUARD_DESCRIPTION) for n in infeasible)
    violated = []
    if dynamics:
        violated.append(f"the dynamics (24) on {dynamics} collocation segments")
    if guard:
        violated.append(f"gamma_1 <= -{guard_margin:g} at {guard} guard points")
    xf = result.GetSolution(dircol.final_state())
    for index, value in final_conditions.items():
        if abs(xf[index] - value) > 1e-4:
            violated.append(f"{names.get(index, index)} = {value:.4g} (reached {xf[index]:.4g})")
    if not violated:
        violated.append("the final conditions together with the guard and |u| <= u_max")
    return (f"{task}: no feasible plan ({result.get_solver_id().name()}: "
            f"{result.get_solution_result().name}); with |u| <= u_max = {u_max:g} rad/s^2 and "
            f"Tf <= t_max = {t_max:g} s it could not meet {'; '.join(violated)}. Raise u_max "
            f"(the loop needs roughly 60-75 rad/s^2) or t_max, lower guard_margin, or try "
            f"another initial guess or solver.")


def plan_loop(params: HoopParams | None = None, u_max: float = 100.0, t_max: float = 3.0,
              knots: int = 51, guard_margin: float = 1.0, solver: str = "snopt",
              initial_guess=None, model: str = "symbolic",
              solver_options: dict | None = None,
              guard_evaluator: str = "symbolic") -> PlannedTrajectory:
    """Task 1: plan the loop-the-loop, OCP (25) from rest once around the outer hoop.

    x(0) = 0; theta_dot(Tf) = 0, psi(Tf) = -2 pi, psi_dot(Tf) = 0; |u| <= u_max; Tf <= T_max;
    gamma_1 (14) <= -guard_margin at the knots and collocation midpoints; minimise int u^2.

    Parameters
    ----------
    params : HoopParams, optional
        Table 1 by default.
    u_max : float
        Input bound, rad/s^2 (ERRATA: infeasible below about 60-75 rad/s^2).
    t_max : float
        Upper bound T_max on the free final time, s.
    knots : int
        Collocation knots N (>= 5).
    guard_margin : float
        Margin of the guard, m/s^2.
    solver : {"snopt", "ipopt"}
    initial_guess : (PiecewisePolynomial, PiecewisePolynomial), optional
        ``(u_guess, x_guess)``; `initial_guess_loop` by default.
    model : {"symbolic", "template"}
        Implementation of the S1 model (see `rolling_model`).
    solver_options : dict, optional
    guard_evaluator : {"numeric", "symbolic"}
        See `solve_rolling_ocp`.

    Returns
    -------
    PlannedTrajectory

    Raises
    ------
    ValueError
        Invalid argument.
    PlanningError
        Infeasible (e.g. u_max = 20) or solver failure.
    """
    return solve_rolling_ocp(
        np.zeros(4), {1: 0.0, 2: LOOP_PSI_FINAL, 3: 0.0}, params=params, u_max=u_max,
        t_max=t_max, knots=knots, guard_margin=guard_margin, solver=solver,
        initial_guess=initial_guess, model=model, solver_options=solver_options,
        guard_evaluator=guard_evaluator, task="Task 1 (loop-the-loop)")


@dataclasses.dataclass
class PlannedThrow(PlannedTrajectory):
    """A Task-2 plan: the `PlannedTrajectory` to the release state plus the throw's target.

    Attributes
    ----------
    release : ReleaseState
        The release state (psi_des, psi_dot_des) of (32b)-(32c).
    theta_dot_des : float
        The hoop speed at release of (32a), rad/s (the hoop then coasts).
    landing : PredictedLanding
        Predicted touchdown on the inner hoop: time (absolute, Tf + flight), psi, psi_dot after
        the reset (20).
    """

    release: object = None
    theta_dot_des: float = float("nan")
    landing: object = None

    def summary(self) -> dict:
        """The ``plan`` block plus ``release``, ``theta_dot_des`` and ``predicted_landing``."""
        return {**super().summary(),
                "release": {"psi": self.release.psi, "psi_dot": self.release.psi_dot,
                            "theta_dot": self.theta_dot_des,
                            "flight_time": self.release.flight_time},
                "theta_dot_des": self.theta_dot_des,
                "predicted_landing": self.landing.as_dict()}


def plan_throw(params: HoopParams | None = None, u_max: float = 100.0, t_max: float = 3.0,
               knots: int = 51, guard_margin: float = 1.0, solver: str = "snopt",
               direction: int = 1, initial_guess=None, model: str = "symbolic",
               solver_options: dict | None = None) -> PlannedThrow:
    """Task 2: plan the throw onto the top of the inner hoop, OCP (25) with final conditions (32).

    The release state comes from `drake_hoop.hoop.throw.release_state` and theta_dot_des from
    `drake_hoop.hoop.throw.theta_dot_des` (coasting hoop, psi_dot = 0 after landing). The OCP
    is the Task-1 one from rest with x2(Tf) = theta_dot_des, x3(Tf) = psi_des,
    x4(Tf) = psi_dot_des (32a-c as corrected in ERRATA.md); the guard holds with the margin up to
    the last interval, where it may only approach the release boundary (gamma_1 <= 0).

    Parameters
    ----------
    params : HoopParams, optional
    u_max, t_max, knots, guard_margin, solver, model, solver_options
        As in `plan_loop`.
    direction : {+1, -1}
        Direction of travel at release.
    initial_guess : (PiecewisePolynomial, PiecewisePolynomial), optional
        ``(u_guess, x_guess)``; by default `initial_guess_loop` ending at psi_des.

    Returns
    -------
    PlannedThrow

    Raises
    ------
    ValueError
        Invalid argument.
    PlanningError
        Infeasible or solver failure.
    """
    params = params if params is not None else HoopParams()
    release = release_state(params, direction)
    rate = theta_dot_des(release, params)
    if initial_guess is None:
        t_max_checked = _check_positive("t_max", t_max, "> 0 (s)")
        initial_guess = initial_guess_loop(max(t_max_checked - 0.1, 0.5 * t_max_checked),
                                           psi_final=release.psi)
    plan = solve_rolling_ocp(
        np.zeros(4), {1: rate, 2: release.psi, 3: release.psi_dot}, params=params, u_max=u_max,
        t_max=t_max, knots=knots, guard_margin=guard_margin, solver=solver,
        initial_guess=initial_guess, release_at_end=True, model=model,
        solver_options=solver_options, task="Task 2 (throw onto the inner hoop)")
    fields = {f.name: getattr(plan, f.name) for f in dataclasses.fields(PlannedTrajectory)}
    return PlannedThrow(**fields, release=release, theta_dot_des=rate,
                        landing=predict_landing(release, rate, params, release_time=plan.Tf))
