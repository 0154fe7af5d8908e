"""The rolling OCP (25) on the outer hoop, transcribed by Hermite-Simpson direct collocation.

`solve_rolling_ocp` transcribes

    min  int_0^Tf u^2 dt                                                     (25)
    s.t. x_dot = f_S1(x, u)  (24),  x(0) = x0,  |u| <= u_max,  0 < Tf <= T_max,
         gamma_1(x(t)) <= -margin  (14),  final conditions, optional via-point conditions

with `pydrake.planning.DirectCollocation` on the rolling model of `drake_hoop.hoop.model.dynamics` (the
same `rolling_derivatives` the hybrid plant integrates), for any task given by its boundary and
via-point conditions (docs/modelling.md, "Task 1", "Task 2").

The guard gamma_1 is imposed between the knots too (`guards`: `GUARD_POINTS`, `GuardBlock`), and
a plan is returned only if the proven bound of gamma_1 between its dense grid points
(`guard_upper_bound`, `PlannedTrajectory.guard_bound`) is <= 0.

The solve is warm-started from a coarse solve of the same task (fewer knots, guard at the knots
only), which is cheap and steers SNOPT to the low-cost family of local minima. Solved plans are
cached by the problem's data, so one process never solves the same OCP twice; every call returns
its own copy of the trajectories.
"""

from __future__ import annotations

import copy
import dataclasses
import time

import numpy as np
from pydrake.planning import DirectCollocation
from pydrake.solvers import IpoptSolver, SnoptSolver, SolverOptions
from pydrake.symbolic import Variable
from pydrake.systems.primitives import SymbolicVectorSystem
from pydrake.trajectories import PiecewisePolynomial

from ...checks import (check_choice, check_finite_number, check_instance_or_default, check_integer,
                       check_positive)
from ..model.dynamics import RollingBall_, rolling_derivatives
from ..model.params import Hoop, HoopParams, rolling_coefficients
from .guards import GUARD_POINTS, GuardBlock, dense_guard, guard_upper_bound

__all__ = [
    "PlanningError",
    "PlannedTrajectory",
    "ViaPoint",
    "rolling_model",
    "solve_rolling_ocp",
    "clear_plan_cache",
    "check_horizon",
    "WARM_START_KNOTS",
    "MIN_TIME_STEP",
    "PLAN_CACHE_SIZE",
    "SOLVERS",
    "MODELS",
]


#: Shortest time step the transcription allows, s: t_max / (knots - 1) must not be below it.
MIN_TIME_STEP = 1e-4

#: Solvers `solve_rolling_ocp` accepts.
SOLVERS = ("snopt", "ipopt")

#: Implementations of the S1 model the planner can transcribe (same equations, different speed).
MODELS = ("symbolic", "template")

#: Knots of the coarse warm-start solve.
WARM_START_KNOTS = 31

#: Intervals per `GuardBlock` constraint (a few Python calls per iteration, small dense blocks).
GUARD_BLOCK_INTERVALS = 10

_GUARD_DESCRIPTION = "guard gamma_1"
_STATE_NAMES = {0: "theta", 1: "theta_dot", 2: "psi", 3: "psi_dot"}
#: Plans the cache keeps (the oldest is forgotten first).
PLAN_CACHE_SIZE = 64

_CACHE: dict = {}


class PlanningError(RuntimeError):
    """The OCP could not be solved; the message says which constraint failed and what to change."""


@dataclasses.dataclass(frozen=True)
class ViaPoint:
    """Conditions on the state at an intermediate knot, reached at a free time.

    With equal time steps the knot ``round(fraction (N - 1))`` is reached at
    ``fraction * Tf``, and Tf is free, so the via-point's time is free too.

    Parameters
    ----------
    fraction : float
        Where in the horizon, in (0, 1).
    conditions : tuple of (int, float)
        ``(state index, value)`` pairs: x_i(t_via) = value.
    """

    fraction: float
    conditions: tuple

    def knot(self, knots: int) -> int:
        """The knot index of the via-point for ``knots`` knots."""
        return int(round(self.fraction * (knots - 1)))


@dataclasses.dataclass
class PlannedTrajectory:
    """A solved OCP (25): the nominal trajectory x*(t), u*(t), t in [0, Tf].

    Parameters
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
        Wall time of the solver calls (warm start included), s.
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
        The system transcribed by DirectCollocation: the reconstructed trajectories came from a
        program that keeps a bare pointer to it, so the plan keeps it alive.
    guard_bound : float
        A proven upper bound of gamma_1 on the whole reconstructed trajectory (every t, not a
        grid; Task 2: but its last interval), see `guard_upper_bound`; <= 0 for every plan.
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
    guard_bound: float = float("nan")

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
        return dense_guard(self.x_traj, self.params, per_interval)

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

    def copy(self):
        """A copy whose trajectories are independent of this plan's (the model is shared)."""
        return dataclasses.replace(self, x_traj=copy.deepcopy(self.x_traj),
                                   u_traj=copy.deepcopy(self.u_traj))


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
    params = check_instance_or_default("params", params, HoopParams)
    if model not in MODELS:
        raise ValueError(f"model must be one of {MODELS}, got {model!r}")
    if model == "template":
        return RollingBall_[float](params, Hoop.OUTER)
    x = [Variable(name) for name in ("theta", "theta_dot", "psi", "psi_dot")]
    u = Variable("u")
    f = rolling_derivatives(np.array(x), u, rolling_coefficients(params, Hoop.OUTER))
    return SymbolicVectorSystem(state=x, input=[u], dynamics=f, output=x)


def check_horizon(t_max, knots) -> tuple[float, int]:
    """Validate T_max and N together: ``t_max / (knots - 1) >= MIN_TIME_STEP``.

    Parameters
    ----------
    t_max : float
        Longest horizon T_max, s (> 0).
    knots : int
        Number of collocation knots N (>= 5).

    Returns
    -------
    (float, int)
        ``(t_max, knots)``.
    """
    t_max = check_positive("t_max", t_max)
    knots = check_integer("knots", knots, minimum=5)
    if t_max / (knots - 1) < MIN_TIME_STEP:
        raise ValueError(
            f"t_max / (knots - 1) must be >= {MIN_TIME_STEP:g} s (the shortest collocation "
            f"step), got t_max = {t_max!r} with knots = {knots} (step {t_max / (knots - 1):.3g} s)"
            f"; raise t_max to at least {MIN_TIME_STEP * (knots - 1):.3g} s or use fewer knots")
    return t_max, knots


def _check_conditions(name, conditions) -> tuple:
    checked = []
    for index, value in dict(conditions).items():
        if isinstance(index, bool) or index not in _STATE_NAMES:
            raise ValueError(f"{name}: state index must be one of {sorted(_STATE_NAMES)}, got "
                             f"{index!r}")
        checked.append((int(index), float(check_finite_number(f"{name}[{index}]", value))))
    return tuple(sorted(checked))


def _check_state(x_initial):
    values = list(np.ravel(np.asarray(x_initial, dtype=object)))
    if len(values) != 4:
        raise ValueError(f"x_initial must have 4 entries [theta, theta_dot, psi, psi_dot], got "
                         f"{x_initial!r}")
    return values


def _check_warm_start(warm_start, knots) -> int:
    """The coarse solve's knots (0: no warm start)."""
    if isinstance(warm_start, bool):
        return min(WARM_START_KNOTS, knots) if warm_start else 0
    return min(check_integer("warm_start", warm_start, minimum=5), knots)


def _check_via_points(via_points, knots) -> tuple:
    checked, used = [], set()
    for via in via_points:
        if not isinstance(via, ViaPoint):
            raise ValueError(f"via_points must hold ViaPoint objects, got {via!r}")
        fraction = check_finite_number("ViaPoint.fraction", via.fraction)
        knot = ViaPoint(fraction, ()).knot(knots)
        if not 0 < knot < knots - 1 or knot in used:
            raise ValueError(f"ViaPoint.fraction must fall on distinct interior knots in (0, 1), "
                             f"got {via.fraction!r} (knot {knot} of {knots})")
        used.add(knot)
        checked.append(ViaPoint(fraction, _check_conditions("ViaPoint.conditions",
                                                            via.conditions)))
    return tuple(checked)


def _guess_key(initial_guess):
    """Hashable samples of an initial guess (at its breaks and inside every segment)."""
    if initial_guess is None:
        return None
    key = []
    for traj in initial_guess:
        breaks = np.asarray(traj.get_segment_times())
        t = np.concatenate([breaks, (breaks[:-1, None] + np.diff(breaks)[:, None]
                                     * np.array([0.25, 0.5, 0.75])).ravel()])
        key.append(np.asarray(traj.vector_values(t)).tobytes() + t.tobytes())
    return tuple(key)


def clear_plan_cache() -> None:
    """Forget every cached plan."""
    _CACHE.clear()


def _default_guess(x_initial, final, via_points, t_guess, samples=41):
    """Piecewise-linear through x(0), the via-point and the final conditions (per component)."""
    s = np.linspace(0.0, 1.0, samples)
    x = np.empty((4, samples))
    for index in range(4):
        known = {0.0: x_initial[index]}
        known.update({via.fraction: value for via in via_points
                      for i, value in via.conditions if i == index})
        known.update({1.0: value for i, value in final if i == index})
        where = sorted(known)
        x[index] = np.interp(s, where, [known[w] for w in where])
    return (PiecewisePolynomial.FirstOrderHold(s * t_guess, np.zeros((1, samples))),
            PiecewisePolynomial.FirstOrderHold(s * t_guess, x))


@dataclasses.dataclass(frozen=True)
class _Problem:
    """The validated data of one OCP (hashable: the cache key without the guess)."""

    x_initial: tuple
    final: tuple
    via_points: tuple
    params: HoopParams
    u_max: float
    t_max: float
    knots: int
    guard_margin: float
    solver: str
    release_at_end: bool
    model: str
    solver_options: tuple
    task: str


def _transcribe(problem: _Problem, system, knots: int, guard_points):
    """DirectCollocation of ``problem`` with ``knots`` knots and the guard at ``guard_points``."""
    coeffs = rolling_coefficients(problem.params, Hoop.OUTER)
    dircol = DirectCollocation(system, system.CreateDefaultContext(), knots, MIN_TIME_STEP,
                               problem.t_max / (knots - 1))
    prog = dircol.prog()
    dircol.AddEqualTimeIntervalsConstraints()
    dircol.AddDurationBounds(0.0, problem.t_max)
    u = dircol.input()
    dircol.AddConstraintToAllKnotPoints(u[0] <= problem.u_max)
    dircol.AddConstraintToAllKnotPoints(-u[0] <= problem.u_max)
    dircol.AddRunningCost(u[0] ** 2)
    x0 = np.array(problem.x_initial)
    prog.AddBoundingBoxConstraint(x0, x0, dircol.initial_state())
    for index, value in problem.final:
        prog.AddBoundingBoxConstraint(value, value, dircol.final_state()[index])
    for via in problem.via_points:
        state = dircol.state(via.knot(knots))
        for index, value in via.conditions:
            prog.AddBoundingBoxConstraint(value, value, state[index])
    # gamma_1 <= -margin at the knots 1..N-1 and at the points of every interval; the throw's
    # final knot lies on gamma_1 = 0 by its final conditions and its last interval needs <= 0.
    for first in range(0, knots - 1, GUARD_BLOCK_INTERVALS):
        last = min(first + GUARD_BLOCK_INTERVALS, knots - 1)
        block = GuardBlock(coeffs, last - first, guard_points)
        upper = np.full(block.size, -problem.guard_margin)
        if problem.release_at_end and last == knots - 1:
            upper[(last - first) * block.points - block.points:(last - first) * block.points] = 0.0
            upper[-1] = np.inf
        variables = np.concatenate(
            [np.concatenate([dircol.time_step(k) for k in range(first, last)])]
            + [np.append(dircol.state(k)[1:], dircol.input(k)) for k in range(first, last + 1)])
        binding = prog.AddConstraint(block, np.full(block.size, -np.inf), upper, variables)
        binding.evaluator().SetGradientSparsityPattern(block.pattern)
        binding.evaluator().set_description(_GUARD_DESCRIPTION)
    return dircol, prog


def _solver_and_options(problem: _Problem):
    chosen = SnoptSolver() if problem.solver == "snopt" else IpoptSolver()
    options = SolverOptions()
    if problem.solver == "snopt":
        options.SetOption(chosen.solver_id(), "Major optimality tolerance", 1e-6)
        options.SetOption(chosen.solver_id(), "Major feasibility tolerance", 1e-8)
    else:
        options.SetOption(chosen.solver_id(), "tol", 1e-8)
        options.SetOption(chosen.solver_id(), "print_level", 0)
    for name, value in problem.solver_options:
        options.SetOption(chosen.solver_id(), name, value)
    return chosen, options


def _solve(problem: _Problem, system, knots, guard_points, guess):
    """One transcription and solver call: ``(dircol, prog, result, seconds)``."""
    dircol, prog = _transcribe(problem, system, knots, guard_points)
    dircol.SetInitialTrajectory(*guess)
    chosen, options = _solver_and_options(problem)
    start = time.perf_counter()
    result = chosen.Solve(prog, None, options)
    return dircol, prog, result, time.perf_counter() - start


def solve_rolling_ocp(x_initial, final_conditions: dict, *, params: HoopParams | None = None,
                      u_max: float = 100.0, t_max: float = 3.0, knots: int = 51,
                      guard_margin: float = 1.0, solver: str = "snopt", initial_guess=None,
                      release_at_end: bool = False, model: str = "symbolic",
                      solver_options: dict | None = None, via_points=(),
                      warm_start: bool | int = True, warm_start_guard: bool = False,
                      cache: bool = True,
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
        0 < Tf <= T_max, s; ``t_max / (knots - 1) >= MIN_TIME_STEP``.
    knots : int
        Number of knots N (>= 5); the time step is Tf / (N - 1), equal intervals.
    guard_margin : float
        gamma_1 (14) <= -guard_margin at every knot and at `GUARD_POINTS` of every interval,
        m/s^2 (> 0).
    solver : {"snopt", "ipopt"}
    initial_guess : (PiecewisePolynomial, PiecewisePolynomial), optional
        ``(u_guess, x_guess)``; by default piecewise-linear through x(0), the via-points and
        the final conditions.
    release_at_end : bool
        Task 2: the final state is on the release boundary gamma_1 = 0, so the last knot is
        unconstrained and the points of the last interval only need gamma_1 <= 0.
    model : {"symbolic", "template"}
        See `rolling_model`.
    solver_options : dict, optional
        Extra solver options (name -> value) for the chosen solver.
    via_points : sequence of ViaPoint
        Conditions at interior knots (reached at free times).
    warm_start : bool or int
        Start from a coarse solve of the same task (the guard at the knots only) when it
        succeeds: with `WARM_START_KNOTS` knots for True, with that many knots (>= 5) for an
        int, none for False.
    warm_start_guard : bool
        Impose the guard at `GUARD_POINTS` in the coarse solve too (not only at its knots).
    cache : bool
        Return a copy of the plan of an identical earlier call instead of solving again (the
        last `PLAN_CACHE_SIZE` plans are kept).
    task : str
        Name used in error messages.

    Returns
    -------
    PlannedTrajectory
        The solved plan (a copy of the cached one when ``cache`` finds it).

    Raises
    ------
    ValueError
        For an invalid argument (the message names it and what is allowed).
    PlanningError
        If the solver does not find a feasible solution or the dense guard check fails.
    """
    params = check_instance_or_default("params", params, HoopParams)
    t_max, knots = check_horizon(t_max, knots)
    problem = _Problem(
        x_initial=tuple(check_finite_number(f"x_initial[{i}]", v)
                        for i, v in enumerate(_check_state(x_initial))),
        final=_check_conditions("final_conditions", final_conditions),
        via_points=_check_via_points(via_points, knots), params=params,
        u_max=check_positive("u_max", u_max), t_max=t_max, knots=knots,
        guard_margin=check_positive("guard_margin", guard_margin),
        solver=check_choice("solver", solver, SOLVERS), release_at_end=bool(release_at_end),
        model=check_choice("model", model, MODELS),
        solver_options=tuple(sorted((solver_options or {}).items())), task=str(task))
    coarse_knots = _check_warm_start(warm_start, knots)
    coarse_points = GUARD_POINTS if warm_start_guard else ()
    key = (problem, _guess_key(initial_guess), coarse_knots, coarse_points)
    if cache and key in _CACHE:
        return _CACHE[key].copy()
    guess = initial_guess if initial_guess is not None else _default_guess(
        np.array(problem.x_initial), problem.final, problem.via_points,
        max(t_max - 0.1, 0.5 * t_max))
    system = rolling_model(params, model)
    solve_time = 0.0
    if coarse_knots:
        try:
            coarse_problem = dataclasses.replace(
                problem, via_points=_check_via_points(problem.via_points, coarse_knots))
        except ValueError:  # a via-point has no knot of its own at the coarse resolution
            coarse_problem = None
        if coarse_problem is not None:
            dircol, _, result, seconds = _solve(coarse_problem, system, coarse_knots,
                                                coarse_points, guess)
            solve_time += seconds
            if result.is_success():
                guess = (dircol.ReconstructInputTrajectory(result),
                         dircol.ReconstructStateTrajectory(result))
    dircol, prog, result, seconds = _solve(problem, system, knots, GUARD_POINTS, guess)
    solve_time += seconds
    if not result.is_success():
        raise PlanningError(_failure_message(problem, result, prog, dircol))
    plan = _plan_from_result(problem, system, dircol, result, solve_time)
    if cache:
        _CACHE[key] = plan.copy()
        while len(_CACHE) > PLAN_CACHE_SIZE:
            del _CACHE[next(iter(_CACHE))]
    return plan


def _plan_from_result(problem: _Problem, system, dircol, result, solve_time):
    """The PlannedTrajectory of a successful solve, after the dense guard check."""
    x_traj = dircol.ReconstructStateTrajectory(result)
    u_traj = dircol.ReconstructInputTrajectory(result)
    t_dense, gamma = dense_guard(x_traj, problem.params, 40)
    tf = float(dircol.GetSampleTimes(result)[-1])
    h = tf / (problem.knots - 1)
    last = (t_dense >= tf - h - 1e-12 if problem.release_at_end
            else np.zeros_like(t_dense, bool))
    guard_max = float(np.max(gamma[~last]))
    guard_last = float(np.max(gamma[last][:-1])) if problem.release_at_end else guard_max
    margin = problem.guard_margin
    bounds = guard_upper_bound(x_traj, problem.params)
    guard_bound = float(np.max(bounds[:-1] if problem.release_at_end else bounds))
    # A cubic interpolant can bulge between the guarded points; tolerate a tenth of the margin.
    if guard_max > -0.9 * margin or guard_last > 0.1 * margin or guard_bound > 0.0:
        raise PlanningError(
            f"{problem.task}: the solver converged but the guard gamma_1 (14) reaches "
            f"{guard_max:.3g} m/s^2 between knots (required <= -{margin:g}); increase knots "
            f"(now {problem.knots}) or guard_margin")
    return PlannedTrajectory(
        x_traj=x_traj, u_traj=u_traj, Tf=tf, cost=float(result.get_optimal_cost()),
        solver=result.get_solver_id().name(), status=result.get_solution_result().name,
        solve_time_s=solve_time, knots=problem.knots, u_max=problem.u_max,
        guard_margin=margin, guard_max=guard_max, guard_max_final_interval=guard_last,
        params=problem.params, model=system, guard_bound=guard_bound)


def _failure_message(problem: _Problem, result, prog, dircol):
    """Say which constraints the solver's last iterate violates and what to change."""
    infeasible = result.GetInfeasibleConstraintNames(prog, 1e-5)
    dynamics = sum("collocation" in n for n in infeasible)
    guard = sum(n.startswith(_GUARD_DESCRIPTION) for n in infeasible)
    violated = []
    if dynamics:
        violated.append(f"the dynamics (24) on {dynamics} collocation segments")
    if guard:
        violated.append(f"gamma_1 <= -{problem.guard_margin:g} on {guard} blocks of intervals")
    xf = result.GetSolution(dircol.final_state())
    for index, value in problem.final:
        if abs(xf[index] - value) > 1e-4:
            violated.append(f"{_STATE_NAMES[index]}(Tf) = {value:.4g} (reached {xf[index]:.4g})")
    if not violated:
        violated.append("the final conditions together with the guard and |u| <= u_max")
    return (f"{problem.task}: no feasible plan ({result.get_solver_id().name()}: "
            f"{result.get_solution_result().name}); with |u| <= u_max = {problem.u_max:g} "
            f"rad/s^2 and Tf <= t_max = {problem.t_max:g} s it could not meet "
            f"{'; '.join(violated)}. Raise u_max (the loop needs roughly 60-75 rad/s^2) or "
            f"t_max, lower guard_margin, or try another initial guess or solver.")
