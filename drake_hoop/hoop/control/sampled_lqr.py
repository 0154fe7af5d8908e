"""Controller designs on the sampled drive of the rig: the drive balance LQR on the discretised
drive, the sampled TVLQR along a plan, the Task-2 throw TVLQR, and the lead of the nominal input
over one period.

The drive holds each command over the control period T (and, with a motor lag, follows it
through that lag), so these designs are discrete-time: exact discretisations of the rolling
model linearised at each tick (`design_sampled_tvlqr`), or of the drive at the equilibrium
(`design_drive_balance_lqr`). The continuous designs are in `lqr`.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.systems.controllers import DiscreteTimeLinearQuadraticRegulator
from pydrake.trajectories import PiecewisePolynomial

from scipy.linalg import expm

from ...checks import check_choice, check_cost_weight, check_instance, check_positive
from ..model.dynamics import rolling_derivatives
from ..model.params import Hoop, HoopParams, rolling_coefficients
from ..planning.ocp import PlannedTrajectory
from .design_cache import cached_design, plan_key, remembered
from .lqr import (DEFAULT_BALANCE_Q, DEFAULT_Q, DEFAULT_R, TvlqrDesign, check_plan, design_tvlqr,
                  linearize_rolling)

__all__ = [
    "DEFAULT_THROW_QF",
    "TICK_TOLERANCE",
    "DRIVE_SPEED_COMMANDS",
    "DriveBalanceDesign",
    "design_drive_balance_lqr",
    "design_sampled_tvlqr",
    "design_throw_tvlqr",
    "lead_nominal_input",
]


#: How the drive turns u into its speed command, for `design_drive_balance_lqr`: the exact
#: integral ("exact") or the forward-Euler staircase updated every period ("euler").
DRIVE_SPEED_COMMANDS = ("exact", "euler")


@dataclasses.dataclass
class DriveBalanceDesign:
    """A discrete-time balancing LQR on the sampled drive: u_k = -K z_k.

    z_k = [theta_dot, psi - pi, psi_dot, e] at tick k, with e = theta_dot_des - theta_dot the
    motor's lag behind its speed command; for the Euler staircase also p = T u_{k-1}, the step
    the command takes at tick k.

    Parameters
    ----------
    params : HoopParams
    period : float
    motor_time_constant : float
    speed_command : str
    K : ndarray (1, n)
    S : ndarray (n, n)
        The discrete Riccati solution.
    Ad, Bd : ndarray
        The discrete model z_{k+1} = Ad z_k + Bd u_k.
    """

    params: HoopParams
    period: float
    motor_time_constant: float
    speed_command: str
    K: np.ndarray
    S: np.ndarray
    Ad: np.ndarray
    Bd: np.ndarray


def _drive_model(params, period, tau, speed_command):
    """(Ad, Bd) of `DriveBalanceDesign`: (11) linearised at the top of the inner hoop, driven
    through the motor's first-order lag, sampled exactly for the held u."""
    A, B = linearize_rolling(params, Hoop.INNER, [0.0, 0.0, math.pi, 0.0], 0.0)
    # [theta_dot, psi, psi_dot, e]: the hoop accelerates by e / tau, e_dot = u - e / tau.
    Ac = np.zeros((4, 4))
    Ac[:3, :3], Ac[:3, 3], Ac[3, 3] = A[1:, 1:], B[1:, 0] / tau, -1.0 / tau
    if speed_command == "exact":
        M = np.zeros((5, 5))
        M[:4, :4], M[3, 4] = Ac, 1.0
        E = expm(M * period)
        return E[:4, :4], E[:4, 4:]
    # The staircase holds the command over the period (e decays) after its step p at the tick.
    Phi = expm(Ac * period)
    Ad = np.zeros((5, 5))
    Ad[:4, :4], Ad[:4, 4] = Phi, Phi[:, 3]
    Bd = np.zeros((5, 1))
    Bd[4, 0] = period
    return Ad, Bd


def design_drive_balance_lqr(params: HoopParams | None = None, period: float = 0.02,
                             motor_time_constant: float = 0.01, speed_command: str = "exact",
                             Q=None, R=None) -> DriveBalanceDesign:
    """The Task-2 balance for the rig: `DiscreteTimeLinearQuadraticRegulator` on the sampled
    drive (docs/modelling.md, "The rig").

    The continuous `design_balance_lqr`, sampled every T, ignores that u is held for T, that
    the motor follows its speed command with a lag, and (``speed_command="euler"``) that the
    command steps only at the next tick. Here the model is (11) at psi = pi on [theta_dot,
    psi, psi_dot] with the hoop driven through the motor's first-order lag (the lag e as a
    fourth state, and for the staircase the pending step p = T u_{k-1} as a fifth), discretised
    exactly for the held u. The stage costs are Q T and R T (the sampled analogue of the
    continuous weights); e and p are not weighted.

    Parameters
    ----------
    params : HoopParams, optional
    period : float
        Control period T, s.
    motor_time_constant : float
        The motor's speed-lag time constant tau, s (> 0).
    speed_command : {"exact", "euler"}
    Q : array (3, 3), optional
        Weights on [theta_dot, psi, psi_dot], `DEFAULT_BALANCE_Q` by default.
    R : array (1, 1), optional
        `DEFAULT_R` by default.

    Returns
    -------
    DriveBalanceDesign
        Solved once per parameters, period, time constant, command and weights in a process
        (cached, as the TVLQR designs: every rig run of Task 2 asks for it; a copy is returned).
    """
    params = params if params is not None else HoopParams()
    period = check_positive("period", period)
    tau = check_positive("motor_time_constant", motor_time_constant)
    check_choice("speed_command", speed_command, DRIVE_SPEED_COMMANDS)
    Q = check_cost_weight("Q", DEFAULT_BALANCE_Q if Q is None else Q, 3)
    R = check_cost_weight("R", DEFAULT_R if R is None else R, 1, definite=True)

    def solve():
        Ad, Bd = _drive_model(params, period, tau, speed_command)
        Qd = np.zeros_like(Ad)
        Qd[:3, :3] = Q * period
        K, S = DiscreteTimeLinearQuadraticRegulator(Ad, Bd, Qd, R * period)
        return DriveBalanceDesign(params=params, period=period, motor_time_constant=tau,
                                  speed_command=speed_command, K=K, S=S, Ad=Ad, Bd=Bd)

    key = ("drive", params, float(period), float(tau), speed_command, Q.tobytes(), R.tobytes())
    design = remembered(key, solve)
    return dataclasses.replace(design, **{name: getattr(design, name).copy()
                                          for name in ("K", "S", "Ad", "Bd")})


def design_throw_tvlqr(plan, period: float | None = None, Q=None, R=None,
                       Qf=None) -> TvlqrDesign:
    """The Task-2 throw TVLQR: continuous (`design_tvlqr`, Qf = Q) or sampled every ``period``
    (`design_sampled_tvlqr`, Qf = `DEFAULT_THROW_QF`).

    Parameters
    ----------
    plan : PlannedThrow
    period : float, optional
        None for the continuous design, else the controller's sampling period, s.
    Q, R, Qf : array, optional

    Returns
    -------
    TvlqrDesign
    """
    check_plan(plan)
    if period is None:
        return design_tvlqr(plan, Q, R, Qf)
    return design_sampled_tvlqr(plan, period, Q, R, DEFAULT_THROW_QF if Qf is None else Qf)


#: Default final cost at Tf of the sampled Task-2 throw TVLQR on [theta, theta_dot, psi,
#: psi_dot]: the release state decides the landing and the flight cannot correct it, so psi,
#: psi_dot and theta_dot weigh 10x to 100x the running Q. Much heavier end weights make the end
#: gains chase the estimator's errors in the rig loop (docs/modelling.md, "Task 2").
DEFAULT_THROW_QF = np.diag([0.1, 100.0, 1000.0, 100.0])


#: Ticks closer than this to Tf count as at Tf (s).
TICK_TOLERANCE = 1e-9


def _rk4_with_jacobians(x, u, coeffs, dt, substeps):
    """x(dt) from x under the held u by RK4 (``substeps`` steps), and dx(dt)/dx, dx(dt)/du.

    The Jacobians come from AutoDiff evaluation of `rolling_derivatives` through the steps (the
    ZOH discretisation of (27)-(28) along the plan, never written by hand).
    """
    z = InitializeAutoDiff(np.append(np.asarray(x, dtype=float), float(u))).ravel()
    xs, uu = z[:4], z[4]
    h = dt / substeps
    for _ in range(substeps):
        k1 = rolling_derivatives(xs, uu, coeffs)
        k2 = rolling_derivatives(xs + h / 2 * k1, uu, coeffs)
        k3 = rolling_derivatives(xs + h / 2 * k2, uu, coeffs)
        k4 = rolling_derivatives(xs + h * k3, uu, coeffs)
        xs = xs + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    G = ExtractGradient(xs)
    return ExtractValue(xs).ravel(), G[:, :4], G[:, 4:5]


def design_sampled_tvlqr(plan: PlannedTrajectory, period: float, Q=None, R=None, Qf=None,
                         substeps: int = 10) -> TvlqrDesign:
    """TVLQR for a controller sampled every ``period`` with a zero-order hold, along ``plan``.

    The continuous TVLQR of (29)-(31) assumes u changes continuously; held for T = 20 ms its
    gains and the held nominal u*(t_k) leave the ball 0.2 rad/s off the plan in psi_dot late in
    the throw. Here the plan's linearisation is discretised exactly for the hold: for each tick
    t_k = k T <= Tf,

        x_{k+1} - x*(t_{k+1}) = A_k (x_k - x*(t_k)) + B_k (u_k - u_k^ff) + d_k,

    with A_k, B_k the sensitivities of an RK4 integration of the rolling model from x*(t_k) under
    the held u_k^ff = mean of u* over the interval (the hold that keeps theta_dot on the plan),
    and d_k the small defect of that nominal. The last interval [t_N, Tf] is shorter: the final
    cost sits at Tf, the release. The discrete Riccati recursion with stage costs Q T, R T
    (the sampled analogue of (30)) gives u_k = u_k^ff - K_k (x_k - x*(t_k)) - k0_k, k0_k the
    affine correction of d_k.

    Parameters
    ----------
    plan : PlannedTrajectory
    period : float
        Sampling period T, s.
    Q, R : array, optional
        `DEFAULT_Q`, `DEFAULT_R` by default (continuous-time weights; scaled by T per stage).
    Qf : array (4, 4), optional
        Final cost at Tf; Q by default.
    substeps : int
        RK4 steps per period for the discretisation.

    Returns
    -------
    TvlqrDesign
        With ``period`` set; K, k0, S as zero-order-hold trajectories at the ticks. Solved once
        per plan data, period and weights in a process (cached; `clear_design_cache`).
    """
    check_plan(plan)
    period = check_positive("period", period)
    Q = check_cost_weight("Q", DEFAULT_Q if Q is None else Q, 4)
    R = check_cost_weight("R", DEFAULT_R if R is None else R, 1, definite=True)
    Qf = check_cost_weight("Qf", Q.copy() if Qf is None else Qf, 4)
    key = ("sampled", plan_key(plan), float(period), substeps, Q.tobytes(), R.tobytes(),
           Qf.tobytes())
    return cached_design(key, plan, lambda: _solve_sampled(plan, period, Q, R, Qf, substeps))


def _mean_nominal_input(plan, breaks, t_start: float, t_end: float) -> float:
    """The mean of u* over [t_start, t_end], u* = 0 after Tf (the throw coasts); ``breaks``
    are u*'s knots. u* is first-order hold: the trapezoid over its knots in the interval is
    exact."""
    inside = min(t_end, plan.Tf)
    if inside <= t_start:
        return 0.0
    s = np.unique(np.concatenate([[t_start, inside],
                                  breaks[(breaks > t_start) & (breaks < inside)]]))
    return float(np.trapezoid([plan.u_traj.value(si)[0, 0] for si in s], s) / (t_end - t_start))


def lead_nominal_input(design: TvlqrDesign, lead: float) -> TvlqrDesign:
    """A sampled design whose nominal input at tick k is u* read ``lead`` seconds ahead.

    ``u_samples[k]`` becomes the mean of u* over [t_k + lead, t_k + lead + dt_k] (dt_k the
    stage's hold, u* = 0 after Tf); the gains, k0 and the state reference stay. A drive that
    delivers the held u with a mean lag of ``lead`` (the 50 Hz Euler staircase of the speed
    command and the motor's speed lag, which the design's model does not hold) then gives the
    planned hoop acceleration on average (docs/modelling.md, "The rig").

    Parameters
    ----------
    design : TvlqrDesign
        A sampled design (`design_sampled_tvlqr`).
    lead : float
        s, >= 0 (0: the design itself).

    Returns
    -------
    TvlqrDesign
    """
    check_instance("design", design, TvlqrDesign, "a TvlqrDesign")
    if design.period is None:
        raise ValueError("design must be a sampled TvlqrDesign (period set), got a continuous one")
    lead = check_positive("lead", lead, allow_zero=True)
    if lead == 0.0:
        return design
    plan, T = design.plan, design.period
    breaks = np.array(plan.u_traj.get_segment_times())
    ticks = np.arange(len(design.u_samples)) * T
    ends = np.minimum(ticks + T, plan.Tf)
    u = [_mean_nominal_input(plan, breaks, tk + lead, te + lead) for tk, te in zip(ticks, ends)]
    return dataclasses.replace(design, u_samples=np.array(u))


def _solve_sampled(plan, period, Q, R, Qf, substeps) -> TvlqrDesign:
    """The discretisation and the Riccati recursion of `design_sampled_tvlqr`."""
    coeffs = rolling_coefficients(plan.params, Hoop.OUTER)
    T, Tf = float(period), plan.Tf
    # Ticks t_k < Tf; the last hold ends at Tf (see `TrajectoryStabilizer`).
    ticks = np.arange(max(int(math.ceil((Tf - TICK_TOLERANCE) / T)), 1)) * T
    ends = np.minimum(ticks + T, Tf)
    breaks = np.array(plan.u_traj.get_segment_times())
    stages = []
    for tk, te in zip(ticks, ends):
        dt = te - tk
        u_ff = _mean_nominal_input(plan, breaks, tk, te)
        n = max(1, int(math.ceil(substeps * dt / T)))
        x_end, A, B = _rk4_with_jacobians(plan.x_traj.value(tk).ravel(), u_ff, coeffs, dt, n)
        stages.append((A, B, x_end - plan.x_traj.value(te).ravel(), u_ff, dt / T))
    count = len(ticks)
    K, k0, S_list = np.zeros((count, 4)), np.zeros(count), [None] * count
    S, s_lin = Qf.copy(), np.zeros(4)
    for k in range(count - 1, -1, -1):
        A, B, d, _, w = stages[k]
        H = R * T * w + B.T @ S @ B
        K[k] = np.linalg.solve(H, B.T @ S @ A).ravel()
        k0[k] = np.linalg.solve(H, B.T @ (S @ d + s_lin)).item()
        closed = A - B @ K[k][None, :]
        s_lin = closed.T @ (S @ (d - B.ravel() * k0[k]) + s_lin) + T * w * K[k] * R.item() * k0[k]
        S = Q * T * w + A.T @ S @ closed
        S = (S + S.T) / 2
        S_list[k] = S
    # The held gains as trajectories too (for plots); the law itself indexes the tick.
    t_hold = np.append(ticks, Tf)
    hold = PiecewisePolynomial.ZeroOrderHold
    return TvlqrDesign(
        plan=plan, K=hold(t_hold, np.vstack([K, K[-1]]).T),
        k0=hold(t_hold, np.append(k0, k0[-1])[None]), S=hold(t_hold, [*S_list, S_list[-1]]),
        Q=Q, R=R, Qf=Qf, period=T,
        u_samples=np.array([st[3] for st in stages]), K_samples=K, k0_samples=k0)
