"""Controller designs for the double hoop: the TVLQR (26)-(31) along a plan and stationary LQRs.

Designs are plain data (gains, Riccati solutions, weights); the Drake systems that apply them live
in `controllers`. Weights are on [theta, theta_dot, psi, psi_dot] for the TVLQR and
on the reduced [theta_dot, psi, psi_dot] for the stationary LQRs (theta is a pure integrator that
neither task needs regulated). The designs on the rig's sampled drive are in `sampled_lqr`, the
cache of solved designs in `design_cache`.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.systems.controllers import (
    FiniteHorizonLinearQuadraticRegulator,
    FiniteHorizonLinearQuadraticRegulatorOptions,
    LinearQuadraticRegulator,
)
from pydrake.systems.primitives import Linearize

from ...checks import check_cost_weight, check_instance
from ..model.dynamics import RollingBall_
from ..model.params import Hoop, HoopParams
from ..planning.ocp import PlannedTrajectory
from .design_cache import cached_design, plan_key

__all__ = [
    "check_plan",
    "DEFAULT_Q",
    "LOOP_Q",
    "DEFAULT_R",
    "DEFAULT_HOLD_Q",
    "DEFAULT_BALANCE_Q",
    "StationaryDesign",
    "TvlqrDesign",
    "linearize_rolling",
    "design_stationary_lqr",
    "design_hold_lqr",
    "design_balance_lqr",
    "design_tvlqr",
    "design_loop_tvlqr",
]

#: TVLQR state weight Q of (30) on [theta, theta_dot, psi, psi_dot]. theta is not a task
#: variable, so it is weighted lightly; the ball's angle most.
DEFAULT_Q = np.diag([0.1, 1.0, 100.0, 1.0])
#: Task 1's TVLQR state weight on [theta, theta_dot, psi, psi_dot]: `DEFAULT_Q` with psi weighted
#: 30 times and psi_dot 10 times more. On the rig the controller acts on the EKF's estimate, whose
#: psi_dot lags the truth when the true I, b, Rb and c_o differ from the model's (the filter
#: predicts with the model); psi is measured and its estimate is not biased. The stiffer loop
#: acts on the psi error before the ball reaches the top too slowly or its turning point too
#: high (docs/modelling.md, "Task 1", "The rig").
LOOP_Q = np.diag([0.1, 1.0, 3000.0, 10.0])
#: Input weight R of (29)-(30) (u in rad/s^2).
DEFAULT_R = np.array([[0.01]])
#: Stationary LQR at the bottom of the outer hoop, weights on [theta_dot, psi, psi_dot]
#: (theta is left free: it is an integrator the hold need not regulate).
DEFAULT_HOLD_Q = np.diag([1.0, 100.0, 10.0])
#: Stationary LQR at the top of the inner hoop, weights on [theta_dot, psi, psi_dot].
DEFAULT_BALANCE_Q = np.diag([0.1, 100.0, 1.0])


@dataclasses.dataclass
class StationaryDesign:
    """A stationary LQR at an equilibrium of a rolling mode: u = u_eq - K (x - x_eq).

    Parameters
    ----------
    params : HoopParams
    hoop : Hoop
    x_eq : ndarray (4,)
    u_eq : float
    K : ndarray (1, 4)
        The gain on the full state (zero on theta).
    S : ndarray (3, 3)
        The Riccati solution on the reduced state [theta_dot, psi, psi_dot].
    A, B : ndarray
        The full linearisation (4x4, 4x1).
    """

    params: HoopParams
    hoop: Hoop
    x_eq: np.ndarray
    u_eq: float
    K: np.ndarray
    S: np.ndarray
    A: np.ndarray
    B: np.ndarray


def check_plan(plan):
    """Return ``plan`` if it is a planner's result, else raise `ValueError` naming it."""
    return check_instance("plan", plan, PlannedTrajectory,
                          "a PlannedTrajectory (plan_loop, plan_swing, plan_throw)")


def design_stationary_lqr(params: HoopParams, hoop: Hoop, psi_eq: float, Q=None,
                          R=None) -> StationaryDesign:
    """`LinearQuadraticRegulator` on the linearisation of `RollingBall_` at rest at ``psi_eq``.

    The design uses the reduced state [theta_dot, psi, psi_dot]: theta is a pure integrator and
    leaving it out keeps the Riccati equation detectable.

    Parameters
    ----------
    params : HoopParams
    hoop : Hoop
        The hoop the ball rolls on (OUTER for the hold, INNER for balancing).
    psi_eq : float
        Equilibrium angle (0 or -2 pi at the bottom of the outer hoop, pi on top of the inner).
    Q : array (3, 3), optional
        Weights on [theta_dot, psi, psi_dot]; `DEFAULT_HOLD_Q` by default.
    R : array (1, 1), optional
        `DEFAULT_R` by default.

    Returns
    -------
    StationaryDesign
    """
    hoop = Hoop(hoop)
    Q = check_cost_weight("Q", DEFAULT_HOLD_Q if Q is None else Q, 3)
    R = check_cost_weight("R", DEFAULT_R if R is None else R, 1, definite=True)
    x_eq = np.array([0.0, 0.0, float(psi_eq), 0.0])
    A, B = linearize_rolling(params, hoop, x_eq, 0.0)
    K3, S = LinearQuadraticRegulator(A[1:, 1:], B[1:], Q, R)
    return StationaryDesign(params=params, hoop=hoop, x_eq=x_eq, u_eq=0.0,
                            K=np.hstack([[[0.0]], K3]), S=S, A=A, B=B)


def design_hold_lqr(plan: PlannedTrajectory, Q=None, R=None) -> StationaryDesign:
    """The Task-1 hold: `design_stationary_lqr` on the outer hoop at the plan's end angle.

    Parameters
    ----------
    plan : PlannedTrajectory
        The Task-1 plan (its parameters and its end angle psi*(Tf)).
    Q : array (3, 3), optional
        Weights on [theta_dot, psi, psi_dot] (`DEFAULT_HOLD_Q` by default).
    R : array (1, 1), optional
        Input weight (`DEFAULT_R` by default).
    """
    check_plan(plan)
    return design_stationary_lqr(plan.params, Hoop.OUTER, plan.x_final[2], Q, R)


def design_balance_lqr(params: HoopParams | None = None, Q=None, R=None) -> StationaryDesign:
    """The Task-2 balance: `design_stationary_lqr` on top of the inner hoop ((11) at psi = pi).

    Parameters
    ----------
    params : HoopParams, optional
        Table 1 by default.
    Q : array (3, 3), optional
        Weights on [theta_dot, psi, psi_dot] (`DEFAULT_BALANCE_Q` by default).
    R : array (1, 1), optional
        Input weight (`DEFAULT_R` by default).
    """
    params = params if params is not None else HoopParams()
    return design_stationary_lqr(params, Hoop.INNER, math.pi,
                                 DEFAULT_BALANCE_Q if Q is None else Q, R)


def linearize_rolling(params: HoopParams, hoop: Hoop, x, u):
    """A, B of (27)-(28) for `RollingBall_` on ``hoop`` at ``(x, u)``.

    Parameters
    ----------
    params : HoopParams
    hoop : Hoop
        The hoop the ball rolls on.
    x : array_like (4)
        [theta, theta_dot, psi, psi_dot] to linearise at.
    u : float
        Hoop acceleration to linearise at, rad/s^2.

    Returns
    -------
    (ndarray (4, 4), ndarray (4, 1))
    """
    system = RollingBall_[float](params, Hoop(hoop))
    context = system.CreateDefaultContext()
    context.SetContinuousState(np.asarray(x, dtype=float))
    system.get_input_port(0).FixValue(context, [float(u)])
    linear = Linearize(system, context, equilibrium_check_tolerance=1e9)
    return linear.A(), linear.B()



@dataclasses.dataclass
class TvlqrDesign:
    """The TVLQR of (26)-(31) along a plan: u = u*(t) - K(t) (x - x*(t)) - k0(t).

    Parameters
    ----------
    plan : PlannedTrajectory
    K : Trajectory
        Gain K(t) = R^-1 B(t)^T S(t) of (29).
    k0 : Trajectory
        Affine correction for the plan's small dynamics defect (zero for an exact plan).
    S : Trajectory
        Riccati solution S(t) of (30).
    Q, R, Qf : ndarray
    period : float or None
        None for the continuous design of (30); the sampling period T for a `design_sampled_tvlqr`
        design, whose K, k0 and S are then held from tick to tick and whose nominal input is
        ``u_samples`` instead of u*(t).
    hold : StationaryDesign or None
        The stationary LQR that takes over after Tf (the Task-1 hold), or None (coast).
    u_samples : ndarray or None
        The sampled design's nominal input at the ticks t_k = k T <= Tf: the mean of u* over
        [t_k, min(t_k + T, Tf)] (the held input that gives the plan's theta_dot at the next tick).
    K_samples : ndarray or None
        The sampled design's gains K_k at those ticks, (ticks, 4).
    k0_samples : ndarray or None
        The sampled design's affine corrections k0_k at those ticks, (ticks,).
    """

    plan: PlannedTrajectory
    K: object
    k0: object
    S: object
    Q: np.ndarray
    R: np.ndarray
    Qf: np.ndarray
    period: float | None = None
    u_samples: np.ndarray | None = None
    K_samples: np.ndarray | None = dataclasses.field(default=None, repr=False)
    k0_samples: np.ndarray | None = dataclasses.field(default=None, repr=False)
    hold: StationaryDesign | None = None

    def sample_law(self, t: float, x) -> float:
        """The sampled design's unsaturated command at the tick nearest ``t`` (t <= Tf)."""
        k = min(int(round(t / self.period)), len(self.u_samples) - 1)
        dx = np.asarray(x, dtype=float) - self.plan.x_traj.value(k * self.period).ravel()
        return float(self.u_samples[k] - self.K_samples[k] @ dx - self.k0_samples[k])


def design_tvlqr(plan: PlannedTrajectory, Q=None, R=None, Qf=None) -> TvlqrDesign:
    """Solve the differential Riccati equation (30) along ``plan`` on `RollingBall_` (OUTER).

    Uses `FiniteHorizonLinearQuadraticRegulator` with x0 = x*(t), u0 = u*(t).

    Parameters
    ----------
    plan : PlannedTrajectory
    Q : array (4, 4), optional
        `DEFAULT_Q` by default.
    R : array (1, 1), optional
        `DEFAULT_R` by default.
    Qf : array (4, 4), optional
        Final cost S(Tf). The paper uses Q; the default here is Q plus the cost-to-go of the
        hold LQR at the end state when the plan ends at rest (Task 1), so the hand-over is smooth,
        and Q otherwise.

    Returns
    -------
    TvlqrDesign
        Solved once per plan data and weights in a process (cached; `clear_design_cache`).
    """
    check_plan(plan)
    Q = check_cost_weight("Q", DEFAULT_Q if Q is None else Q, 4)
    R = check_cost_weight("R", DEFAULT_R if R is None else R, 1, definite=True)
    Qf = check_cost_weight("Qf", Q.copy() if Qf is None else Qf, 4)

    def solve():
        system = RollingBall_[float](plan.params, Hoop.OUTER)
        context = system.CreateDefaultContext()
        options = FiniteHorizonLinearQuadraticRegulatorOptions()
        options.x0 = plan.x_traj
        options.u0 = plan.u_traj
        options.Qf = Qf
        result = FiniteHorizonLinearQuadraticRegulator(system, context, 0.0, plan.Tf, Q, R,
                                                       options)
        return TvlqrDesign(plan=plan, K=result.K, k0=result.k0, S=result.S, Q=Q, R=R, Qf=Qf)

    return cached_design(("continuous", plan_key(plan), Q.tobytes(), R.tobytes(), Qf.tobytes()),
                   plan, solve)


def design_loop_tvlqr(plan: PlannedTrajectory, Q=None, R=None, Qf=None,
                      hold: StationaryDesign | None = None) -> TvlqrDesign:
    """The Task-1 TVLQR: `design_tvlqr` with Q = `LOOP_Q` and Qf = Q + the hold LQR's cost-to-go
    by default.

    The hold's cost-to-go as final cost makes the hand-over at Tf smooth (the hoop paper uses
    Qf = Q).

    Parameters
    ----------
    plan : PlannedTrajectory
    Q : array (4, 4), optional
        `LOOP_Q` by default.
    R, Qf : array, optional
    hold : StationaryDesign, optional
        The hold LQR at the end state (`design_hold_lqr` with its defaults if omitted).

    Returns
    -------
    TvlqrDesign
        With ``hold`` set.
    """
    check_plan(plan)
    hold = hold if hold is not None else design_hold_lqr(plan)
    Q = LOOP_Q if Q is None else Q
    if Qf is None:
        Qf = np.asarray(Q, dtype=float).copy()
        Qf[1:, 1:] += hold.S
    design = design_tvlqr(plan, Q, R, Qf)
    design.hold = hold
    return design
