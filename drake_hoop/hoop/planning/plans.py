"""Trajectory planning on the outer hoop: the rolling tasks of OCP (25).

Every task here is a set of boundary and via-point conditions handed to
`drake_hoop.hoop.planning.ocp.solve_rolling_ocp` (Hermite-Simpson direct collocation with the guard
gamma_1 (14) imposed at the knots and between them, re-checked on a dense grid):

- `plan_loop` (docs/modelling.md, "Task 1"): from rest, ``loops`` times around the outer hoop in
  either direction, ending at rest (theta_dot = 0, psi = direction 2 pi loops, psi_dot = 0).
- `plan_throw` (docs/modelling.md, "Task 2"): from rest to the release state of
  `drake_hoop.hoop.throw`, on the release boundary; the guard is relaxed to ``<= 0`` on the last
  interval, whose end lies on gamma_1 = 0 by construction.
- `plan_swing`: from rest at the bottom up to psi = amplitude (momentarily at rest there, at a
  free time) and back to rest at the bottom.

A failed solve raises `PlanningError`; a solution is never returned unless the solver succeeded and
the dense guard check passed.
"""

from __future__ import annotations

import dataclasses
import math
import numbers

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

from ...checks import check_instance_or_default, check_integer, check_positive
from .ocp import PlannedTrajectory, ViaPoint, check_horizon, solve_rolling_ocp
from ..model.params import HoopParams
from .throw import predict_landing, release_state, theta_dot_des

__all__ = [
    "PlannedThrow",
    "plan_loop",
    "plan_throw",
    "plan_swing",
    "swing_amplitude_limit",
    "initial_guess_loop",
    "initial_guess_swing",
    "LOOP_PSI_FINAL",
    "LOOP_GUARD_MARGIN",
]

#: Final ball angle of Task 1: one loop in the negative direction (docs/modelling.md, "Task 1").
LOOP_PSI_FINAL = -2.0 * math.pi

#: Default guard margin of the loop plans, m/s^2. The cheap loop meets its guard bound three
#: times: at the turning point of the swing that pumps the ball (at rest, so cos psi >= margin / g),
#: over the top ((Ro - Rb) psi_dot^2 >= g + margin) and at the turning point after it. Through the
#: rig loop a plant whose I, b, Rb and c_o differ from the model's carries the ball past these
#: points: a margin of 1 m/s^2 leaves the turning point 0.1 rad below psi = pi/2 and the top pass
#: 0.5 rad/s above the slowest that stays on the hoop; 3.5 m/s^2 leaves 0.36 rad and 1.7 rad/s
#: (docs/modelling.md, "Task 1", "Guards"). README, "The rig loop", has the campaigns.
LOOP_GUARD_MARGIN = 3.5


def _check_direction(direction) -> int:
    if isinstance(direction, bool) or direction not in (1, -1):
        raise ValueError(f"direction must be +1 or -1, got {direction!r}")
    return int(direction)


def _default_t_guess(t_max, knots):
    t_max, _ = check_horizon(t_max, knots)
    return max(t_max - 0.1, 0.5 * t_max)


def initial_guess_loop(t_guess: float, psi_final: float = LOOP_PSI_FINAL, amplitude: float = 1.5,
                       half_swings: int = 2, samples: int = 81):
    """The default initial guess of Task 1: the ball pumped up by swings, then once around.

    ``psi(t) = psi_final S(s) + amplitude sin(half_swings pi s) sin(pi s)``, ``s = t / t_guess``,
    with the smoothstep ``S(s) = 3 s^2 - 2 s^3``; psi_dot its derivative; theta, theta_dot and u
    zero. The swing matters: with u_max = 100 rad/s^2 the hoop drives psi_ddot less than gravity
    does, so the ball must be pumped, and the problem has many local minima (docs/modelling.md,
    "Task 1"); the default (2 half-swings of 1.5 rad over T_max - 0.1 s) leads to a cheap one.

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


def plan_loop(params: HoopParams | None = None, u_max: float = 100.0, t_max: float = 3.0,
              knots: int = 51, guard_margin: float = LOOP_GUARD_MARGIN, solver: str = "snopt",
              initial_guess=None, model: str = "symbolic",
              solver_options: dict | None = None, *, loops: int = 1, direction: int = -1,
              warm_start: bool = True, cache: bool = True) -> PlannedTrajectory:
    """Task 1: plan the loop-the-loop, OCP (25) from rest around the outer hoop and back to rest.

    x(0) = 0; theta_dot(Tf) = 0, psi(Tf) = direction 2 pi loops, psi_dot(Tf) = 0; |u| <= u_max;
    Tf <= T_max; gamma_1 (14) <= -guard_margin at the knots and between them; minimise int u^2.
    The defaults are Task 1 (one loop, direction -1; docs/modelling.md, "Task 1").

    Parameters
    ----------
    params : HoopParams, optional
        Table 1 by default.
    u_max : float
        Input bound, rad/s^2 (too small a bound makes the loop infeasible).
    t_max : float
        Upper bound T_max on the free final time, s.
    knots : int
        Collocation knots N (>= 5), with ``t_max / (knots - 1) >= 1e-4`` s.
    guard_margin : float
        Margin of the guard, m/s^2 (`LOOP_GUARD_MARGIN`: the contact force the plan keeps in
        reserve for the rig's model errors).
    solver : {"snopt", "ipopt"}
    initial_guess : (PiecewisePolynomial, PiecewisePolynomial), optional
        ``(u_guess, x_guess)``; `initial_guess_loop` to the final angle by default (its swing
        mirrored for direction +1).
    model : {"symbolic", "template"}
        Implementation of the S1 model (see `rolling_model`).
    solver_options : dict, optional
    loops : int
        Number of loops (>= 1).
    direction : {-1, +1}
        Sense of the loops (psi decreasing or increasing).
    warm_start : bool or int
        See `solve_rolling_ocp`.
    cache : bool
        See `solve_rolling_ocp`.

    Returns
    -------
    PlannedTrajectory
        The loop plan.

    Raises
    ------
    ValueError
        Invalid argument.
    PlanningError
        Infeasible (e.g. u_max = 20) or solver failure.
    """
    loops = check_integer("loops", loops, minimum=1)
    direction = _check_direction(direction)
    psi_final = direction * 2.0 * math.pi * loops
    if initial_guess is None:
        initial_guess = initial_guess_loop(_default_t_guess(t_max, knots), psi_final=psi_final,
                                           amplitude=-1.5 * direction)
    name = "Task 1 (loop-the-loop)" if (loops, direction) == (1, -1) else \
        f"loop task ({loops} loop{'s' if loops > 1 else ''}, direction {direction:+d})"
    return solve_rolling_ocp(
        np.zeros(4), {1: 0.0, 2: psi_final, 3: 0.0}, params=params, u_max=u_max,
        t_max=t_max, knots=knots, guard_margin=guard_margin, solver=solver,
        initial_guess=initial_guess, model=model, solver_options=solver_options,
        warm_start=warm_start, cache=cache, task=name)


@dataclasses.dataclass
class PlannedThrow(PlannedTrajectory):
    """A Task-2 plan: the `PlannedTrajectory` to the release state plus the throw's target.

    Parameters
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
               solver_options: dict | None = None, *, warm_start: bool | int = True,
               warm_start_guard: bool = False, cache: bool = True) -> PlannedThrow:
    """Task 2: plan the throw onto the top of the inner hoop, OCP (25) with final conditions (32).

    The release state comes from `drake_hoop.hoop.throw.release_state` and theta_dot_des from
    `drake_hoop.hoop.throw.theta_dot_des` (coasting hoop, psi_dot = 0 after landing). The OCP
    is the Task-1 one from rest with x2(Tf) = theta_dot_des, x3(Tf) = psi_des,
    x4(Tf) = psi_dot_des (docs/modelling.md, "Task 2"); the guard holds with the margin up to
    the last interval, where it may only approach the release boundary (gamma_1 <= 0).

    Parameters
    ----------
    params : HoopParams, optional
    u_max, t_max, knots, guard_margin, solver, model, solver_options, cache
        As in `plan_loop`.
    warm_start, warm_start_guard
        See `solve_rolling_ocp`.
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
    params = check_instance_or_default("params", params, HoopParams)
    release = release_state(params, direction)
    rate = theta_dot_des(release, params)
    if initial_guess is None:
        initial_guess = initial_guess_loop(_default_t_guess(t_max, knots), psi_final=release.psi)
    plan = solve_rolling_ocp(
        np.zeros(4), {1: rate, 2: release.psi, 3: release.psi_dot}, params=params, u_max=u_max,
        t_max=t_max, knots=knots, guard_margin=guard_margin, solver=solver,
        initial_guess=initial_guess, release_at_end=True, model=model,
        solver_options=solver_options, warm_start=warm_start,
        warm_start_guard=warm_start_guard, cache=cache,
        task="Task 2 (throw onto the inner hoop)")
    fields = {f.name: getattr(plan, f.name) for f in dataclasses.fields(PlannedTrajectory)}
    return PlannedThrow(**fields, release=release, theta_dot_des=rate,
                        landing=predict_landing(release, rate, params, release_time=plan.Tf))


def swing_amplitude_limit(params: HoopParams | None = None, guard_margin: float = 1.0) -> float:
    """The largest swing amplitude the guard allows: ``arccos(guard_margin / g)``, rad.

    At the top of the swing the ball is at rest, so gamma_1 (14) = -g cos psi must stay
    <= -guard_margin there (docs/modelling.md, "Guards").

    Parameters
    ----------
    params : HoopParams, optional
        Table 1 by default (its gravitational acceleration ``g`` is used).
    guard_margin : float, optional
        Margin of the guard, m/s^2 (> 0 and < g); 1.0 by default, as in `plan_swing`.
    """
    params = check_instance_or_default("params", params, HoopParams)
    ratio = check_positive("guard_margin", guard_margin) / params.g
    if ratio >= 1.0:
        raise ValueError(f"guard_margin must be < g = {params.g:g} m/s^2 for a swing, got "
                         f"{guard_margin!r}")
    return math.acos(ratio)


def initial_guess_swing(t_guess: float, amplitude: float, samples: int = 81):
    """A guess for `plan_swing`: ``psi(t) = amplitude sin(pi s)^2``, ``s = t / t_guess``.

    Parameters
    ----------
    t_guess : float
        Duration of the guessed swing, s.
    amplitude : float
        Peak angle psi of the guess, rad, reached at ``t_guess / 2``.
    samples : int, optional
        Number of equally spaced sample times from 0 to ``t_guess`` (81 by default); both guesses
        are first-order holds through them, ``u_guess`` zero.

    Returns
    -------
    (PiecewisePolynomial, PiecewisePolynomial)
        ``(u_guess, x_guess)``.
    """
    t = np.linspace(0.0, t_guess, samples)
    s = t / t_guess
    psi = amplitude * np.sin(np.pi * s) ** 2
    psi_dot = amplitude * np.pi / t_guess * np.sin(2 * np.pi * s)
    x = np.vstack([np.zeros_like(t), np.zeros_like(t), psi, psi_dot])
    return (PiecewisePolynomial.FirstOrderHold(t, np.zeros((1, t.size))),
            PiecewisePolynomial.FirstOrderHold(t, x))


def plan_swing(amplitude: float, params: HoopParams | None = None, u_max: float = 100.0,
               t_max: float = 3.0, knots: int = 51, guard_margin: float = 1.0,
               solver: str = "snopt", initial_guess=None, solver_options: dict | None = None,
               *, warm_start: bool = True, cache: bool = True) -> PlannedTrajectory:
    """Swing the ball from rest at the bottom up to psi = amplitude and back to rest.

    x(0) = 0; at the middle knot (a free time, the steps being equal) psi = amplitude and
    psi_dot = 0; at Tf theta_dot = 0, psi = 0, psi_dot = 0; |u| <= u_max, Tf <= T_max, the guard
    as in `plan_loop`; minimise int u^2.

    Parameters
    ----------
    amplitude : float
        The swing's peak angle, rad: ``0 < |amplitude| <= swing_amplitude_limit(params,
        guard_margin)`` (the ball is at rest there, so the guard bounds it).
    params, u_max, t_max, knots, guard_margin, solver, solver_options, warm_start, cache
        As in `plan_loop`.
    initial_guess : (PiecewisePolynomial, PiecewisePolynomial), optional
        `initial_guess_swing` by default.

    Returns
    -------
    PlannedTrajectory
        The swing plan; its via-point is the middle knot.

    Raises
    ------
    ValueError
        Invalid argument (the amplitude's message gives the allowed range).
    PlanningError
        Infeasible or solver failure.
    """
    params = check_instance_or_default("params", params, HoopParams)
    limit = swing_amplitude_limit(params, guard_margin)
    numeric = isinstance(amplitude, numbers.Real) and not isinstance(amplitude, bool)
    value = float(amplitude) if numeric else float("nan")
    if not 0.0 < abs(value) <= limit:
        raise ValueError(f"amplitude must be a number with 0 < |amplitude| <= "
                         f"{limit:.4f} rad (arccos(guard_margin / g)), got {amplitude!r}")
    if initial_guess is None:
        initial_guess = initial_guess_swing(_default_t_guess(t_max, knots), value)
    return solve_rolling_ocp(
        np.zeros(4), {1: 0.0, 2: 0.0, 3: 0.0}, params=params, u_max=u_max, t_max=t_max,
        knots=knots, guard_margin=guard_margin, solver=solver, initial_guess=initial_guess,
        solver_options=solver_options, via_points=(ViaPoint(0.5, ((2, value), (3, 0.0))),),
        warm_start=warm_start, cache=cache, task=f"swing to psi = {value:.4g} rad")
