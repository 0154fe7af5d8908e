"""Stabilising the planned trajectories: TVLQR (26)-(31), stationary LQRs, the Task-2 supervisor.

Controllers (Drake systems with named ports, continuous or sampled with a zero-order hold):

- `TrajectoryStabilizer`: u = sat(u*(t) - K(t)(x - x*(t)) - k0(t)) along a plan (the TVLQR of
  (29)-(31) from `FiniteHorizonLinearQuadraticRegulator` on `RollingBall_`, or its sampled
  counterpart `design_sampled_tvlqr` for a zero-order hold), then, after Tf, either
  a `StationaryLqr` at the plan's end state (Task 1: hold the ball at the bottom) or coasting,
  u = 0 (Task 2: the hoop keeps its speed while the ball flies, as the throw was planned).
- `StationaryLqr`: u = sat(u_eq - K (x - x_eq)) at an equilibrium of (24) or (11): the bottom of the
  outer hoop, or the top of the inner hoop (psi = pi, the unstable "disk on a disk").
- `ModeSupervisor`: reads the plant's ``mode`` and passes on the throw command (OUTER), u = 0
  (FREE: the ball cannot be steered in flight, so the hoop coasts) or the balancing command (INNER).

Diagrams and runs: `build_loop_diagram` / `run_loop` (Task 1), `build_throw_diagram` / `run_throw`
(Task 2); the plant is always the hybrid `HoopPlant` and runs go through `simulate_hybrid`.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.systems.controllers import (
    FiniteHorizonLinearQuadraticRegulator,
    FiniteHorizonLinearQuadraticRegulatorOptions,
    LinearQuadraticRegulator,
)
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Linearize, MatrixGain
from pydrake.trajectories import PiecewisePolynomial

from ..hybrid import HybridTrajectory, simulate_hybrid
from ..checks import check_finite_vector, check_positive
from .dynamics import RollingBall_, rolling_derivatives
from .params import Hoop, HoopParams, rolling_coefficients
from .plant import HoopPlant, Mode
from .planning import LOOP_PSI_FINAL, PlannedTrajectory

__all__ = [
    "DEFAULT_Q",
    "DEFAULT_R",
    "DEFAULT_HOLD_Q",
    "DEFAULT_BALANCE_Q",
    "TvlqrDesign",
    "design_tvlqr",
    "design_loop_tvlqr",
    "design_sampled_tvlqr",
    "DEFAULT_THROW_QF",
    "StationaryLqr",
    "TrajectoryStabilizer",
    "ModeSupervisor",
    "make_loop_controller",
    "make_balance_controller",
    "build_loop_diagram",
    "run_loop",
    "loop_summary",
    "add_throw_controllers",
    "build_throw_diagram",
    "throw_summary",
    "run_throw",
    "run_balance",
    "run_task1_outputs",
    "run_task2_outputs",
]

#: TVLQR state weight Q of (30) on [theta, theta_dot, psi, psi_dot]. theta is not a task
#: variable, so it is weighted lightly; the ball's angle most.
DEFAULT_Q = np.diag([0.1, 1.0, 100.0, 1.0])
#: Input weight R of (29)-(30) (u in rad/s^2).
DEFAULT_R = np.array([[0.01]])
#: Stationary LQR at the bottom of the outer hoop, weights on [theta_dot, psi, psi_dot]
#: (theta is left free: it is an integrator the hold need not regulate).
DEFAULT_HOLD_Q = np.diag([1.0, 100.0, 10.0])
#: Stationary LQR at the top of the inner hoop, weights on [theta_dot, psi, psi_dot].
DEFAULT_BALANCE_Q = np.diag([0.1, 100.0, 1.0])


def _weight(name: str, value, size: int) -> np.ndarray:
    """A finite ``size`` x ``size`` cost matrix (a 1 x 1 one also as a number), else `ValueError`."""
    try:
        matrix = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a {size}x{size} matrix of numbers, got {value!r}") from None
    if size == 1 and matrix.size == 1:
        matrix = matrix.reshape(1, 1)
    if matrix.shape != (size, size):
        raise ValueError(f"{name} must be {size}x{size}, got shape {matrix.shape}")
    if not np.all(np.isfinite(matrix)):
        raise ValueError(f"{name} must be finite, got {matrix.tolist()}")
    return matrix


def _saturate(u: float, u_max: float) -> float:
    return float(min(max(u, -u_max), u_max))


def _wrap(angle: float) -> float:
    """``angle`` wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


class _StateFeedback(LeafSystem):
    """Common ports and sampling of the controllers: ``state`` (4) in, ``hoop_acceleration`` out.

    With ``period=None`` the output is ``law(t, x)`` evaluated continuously (direct feedthrough).
    With a ``period`` the law is evaluated every ``period`` seconds from t = 0 and held (zero-order
    hold, one discrete state), so the output depends on the state only.
    """

    def __init__(self, u_max: float, period: float | None):
        super().__init__()
        if not (math.isfinite(u_max) and u_max > 0):
            raise ValueError(f"u_max must be finite and > 0, got {u_max!r}")
        if period is not None and not (math.isfinite(period) and period > 0):
            raise ValueError(f"period must be None (continuous) or > 0 s, got {period!r}")
        self.u_max = float(u_max)
        self.period = period
        self.DeclareVectorInputPort("state", 4)
        if period is None:
            self.DeclareVectorOutputPort("hoop_acceleration", BasicVector(1), self._calc_now)
        else:
            held = self.DeclareDiscreteState(1)
            self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._sample)
            self.DeclareInitializationDiscreteUpdateEvent(self._sample)
            self.DeclareStateOutputPort("hoop_acceleration", held)

    def law(self, t: float, x: np.ndarray) -> float:  # pragma: no cover - abstract
        """The unsaturated command at time ``t`` for state ``x``."""
        raise NotImplementedError

    def command(self, t: float, x) -> float:
        """The saturated command ``sat(law(t, x), u_max)``."""
        return _saturate(self.law(t, np.asarray(x, dtype=float)), self.u_max)

    def _calc_now(self, context, output):
        x = self.get_input_port(0).Eval(context)
        output.SetAtIndex(0, self.command(context.get_time(), x))

    def _sample(self, context, discrete_state):
        x = self.get_input_port(0).Eval(context)
        discrete_state.get_mutable_vector(0).SetAtIndex(0, self.command(context.get_time(), x))


class StationaryLqr(_StateFeedback):
    """Stationary LQR at an equilibrium of a rolling mode: u = sat(u_eq - K (x - x_eq), u_max).

    Designed with `LinearQuadraticRegulator` on the linearisation of `RollingBall_` at ``x_eq``
    (A, B of (27)-(28) at a fixed point), on the reduced state [theta_dot, psi, psi_dot]: theta is
    a pure integrator that neither task needs regulated, and leaving it out keeps the Riccati
    equation detectable. The psi error is wrapped to [-pi, pi), so the controller treats psi and
    psi + 2 pi alike.

    Ports
    -----
    input ``state`` (4): [theta, theta_dot, psi, psi_dot].
    output ``hoop_acceleration`` (1): u = theta_ddot, rad/s^2, saturated at u_max.

    Parameters
    ----------
    params : HoopParams
    hoop : Hoop
        The hoop the ball rolls on (OUTER for the hold, INNER for balancing).
    psi_eq : float
        Equilibrium angle (0 or -2 pi at the bottom of the outer hoop, pi on top of the inner).
    Q : array (3, 3)
        Weights on [theta_dot, psi, psi_dot].
    R : array (1, 1)
    u_max : float
    period : float, optional
        None for a continuous controller, else the sampling period (zero-order hold).

    Attributes
    ----------
    K : ndarray (1, 4)
        The gain on the full state (zero on theta).
    S : ndarray (3, 3)
        The Riccati solution on the reduced state.
    A, B : ndarray
        The full linearisation (4x4, 4x1).
    x_eq : ndarray (4,)
    """

    def __init__(self, params: HoopParams, hoop: Hoop, psi_eq: float, Q=None, R=None,
                 u_max: float = 100.0, period: float | None = None):
        super().__init__(u_max, period)
        self.hoop = Hoop(hoop)
        self.x_eq = np.array([0.0, 0.0, float(psi_eq), 0.0])
        self.u_eq = 0.0
        Q = _weight("Q", DEFAULT_HOLD_Q if Q is None else Q, 3)
        R = _weight("R", DEFAULT_R if R is None else R, 1)
        self.A, self.B = linearize_rolling(params, self.hoop, self.x_eq, self.u_eq)
        K3, self.S = LinearQuadraticRegulator(self.A[1:, 1:], self.B[1:], Q, R)
        self.K = np.hstack([[[0.0]], K3])

    def law(self, t, x):
        dx = x - self.x_eq
        dx[2] = _wrap(dx[2])
        return self.u_eq - (self.K @ dx).item()


def linearize_rolling(params: HoopParams, hoop: Hoop, x, u):
    """A, B of (27)-(28) for `RollingBall_` on ``hoop`` at ``(x, u)``.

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

    Attributes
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
    u_samples : ndarray or None
        The sampled design's nominal input at the ticks t_k = k T <= Tf: the mean of u* over
        [t_k, min(t_k + T, Tf)] (the held input that gives the plan's theta_dot at the next tick).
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
    """
    Q = _weight("Q", DEFAULT_Q if Q is None else Q, 4)
    R = _weight("R", DEFAULT_R if R is None else R, 1)
    Qf = _weight("Qf", Q.copy() if Qf is None else Qf, 4)
    system = RollingBall_[float](plan.params, Hoop.OUTER)
    context = system.CreateDefaultContext()
    options = FiniteHorizonLinearQuadraticRegulatorOptions()
    options.x0 = plan.x_traj
    options.u0 = plan.u_traj
    options.Qf = Qf
    result = FiniteHorizonLinearQuadraticRegulator(system, context, 0.0, plan.Tf, Q, R, options)
    return TvlqrDesign(plan=plan, K=result.K, k0=result.k0, S=result.S, Q=Q, R=R, Qf=Qf)


#: Default final cost at Tf of the sampled Task-2 throw TVLQR on [theta, theta_dot, psi,
#: psi_dot]: the release state decides the landing and the flight cannot correct it, so psi,
#: psi_dot and theta_dot weigh 10x (100x psi_dot, theta_dot) the running Q. Measured (20 ms
#: ideal loop, landing psi / psi_dot error; hardware robustness, 20 trials of seed 0):
#: Qf = Q 1.4e-3 rad / 0.014 rad/s, 10/20; this Qf 1e-4 / 1e-3, 16/20; 10x heavier 1e-5 /
#: 1e-4 but 11/20: its end gains (psi 2600 rad/s^2 per rad) chase the EKF's errors. (These
#: robustness counts were measured before the EKF's motor model; with it, 18/20.)
DEFAULT_THROW_QF = np.diag([0.1, 100.0, 1000.0, 100.0])


#: Ticks closer than this to Tf count as at Tf (s).
_TICK_TOLERANCE = 1e-9
#: Period of the one-shot hand-over event at Tf (longer than any run), s.
_ONE_SHOT_PERIOD = 1e6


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
        With ``period`` set; K, k0, S as zero-order-hold trajectories at the ticks.
    """
    if not (math.isfinite(period) and period > 0):
        raise ValueError(f"period must be > 0 s, got {period!r}")
    Q = _weight("Q", DEFAULT_Q if Q is None else Q, 4)
    R = _weight("R", DEFAULT_R if R is None else R, 1)
    Qf = _weight("Qf", Q.copy() if Qf is None else Qf, 4)
    coeffs = rolling_coefficients(plan.params, Hoop.OUTER)
    T, Tf = float(period), plan.Tf
    # Ticks t_k < Tf; the last hold ends at Tf (see `TrajectoryStabilizer`).
    ticks = np.arange(max(int(math.ceil((Tf - _TICK_TOLERANCE) / T)), 1)) * T
    ends = np.minimum(ticks + T, Tf)
    breaks = np.array(plan.u_traj.get_segment_times())
    stages = []
    for tk, te in zip(ticks, ends):
        dt = te - tk
        # u* is first-order hold: the trapezoid over its breaks in the interval is exact.
        s = np.unique(np.concatenate([[tk, te], breaks[(breaks > tk) & (breaks < te)]]))
        u_ff = np.trapezoid([plan.u_traj.value(si)[0, 0] for si in s], s) / dt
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


class TrajectoryStabilizer(_StateFeedback):
    """Stabilise a plan with TVLQR, then hand over to a final controller (or coast) after Tf.

    For t <= Tf: u = sat(u*(t) - K(t)(x - x*(t)) - k0(t)) (29), (31); with ``feedback=False`` the
    nominal u*(t) alone (the paper's FF run). For t > Tf: the ``after`` controller's law (Task 1:
    the stationary LQR at the end state), or u = 0 if ``after`` is None or feedback is off.

    Ports
    -----
    input ``state`` (4): [theta, theta_dot, psi, psi_dot] (the first 4 entries of the plant's
    ``state`` output).
    output ``hoop_acceleration`` (1): u = theta_ddot, rad/s^2, saturated at u_max.

    Parameters
    ----------
    design : TvlqrDesign
    after : StationaryLqr, optional
        The law used after Tf (its own ports are not used; only its gains).
    feedback : bool
    u_max : float, optional
        The plan's u_max by default.
    period : float, optional
        None (continuous) or the sampling period, s (zero-order hold).
    """

    def __init__(self, design: TvlqrDesign, after: StationaryLqr | None = None,
                 feedback: bool = True, u_max: float | None = None,
                 period: float | None = None):
        plan = design.plan
        super().__init__(plan.u_max if u_max is None else u_max, period)
        if design.period is not None and (period is None or
                                          not math.isclose(period, design.period, rel_tol=1e-9)):
            raise ValueError(f"a sampled TVLQR designed for period {design.period} s needs a "
                             f"controller with that period, got period={period!r}")
        self.design, self.after, self.feedback = design, after, bool(feedback)
        self.Tf = plan.Tf
        if design.period is not None:
            # The sampled design's last hold ends at Tf, not at the next tick: one more update
            # at Tf hands over (coasting for Task 2). Held to the next tick instead, u_N kept
            # accelerating the hoop for up to a period after the release (0.5 rad/s more hoop
            # speed, 0.8 rad/s of psi_dot at the landing in a noise-free loop). The period is
            # only there to make the event fire once in any run.
            self.DeclarePeriodicDiscreteUpdateEvent(_ONE_SHOT_PERIOD, self.Tf, self._sample)

    def law(self, t, x):
        plan = self.design.plan
        sampled = self.design.period is not None
        if sampled and t < self.Tf - _TICK_TOLERANCE:
            return (self.design.sample_law(t, x) if self.feedback
                    else self.design.u_samples[min(int(round(t / self.design.period)),
                                                   len(self.design.u_samples) - 1)])
        if not sampled and t <= self.Tf:
            u = plan.u_traj.value(t)[0, 0]
            if self.feedback:
                dx = x - plan.x_traj.value(t).ravel()
                u -= (self.design.K.value(t) @ dx).item() + self.design.k0.value(t).item()
            return u
        if self.after is None or not self.feedback:
            return 0.0
        return self.after.law(t, x)


class ModeSupervisor(LeafSystem):
    """Task 2's switch: which command reaches the hoop, chosen from the plant's mode.

    OUTER (1) -> ``throw`` (the trajectory stabiliser); FREE (2) -> 0 (the ball cannot be steered
    in flight, and the throw was planned with the hoop coasting at its release speed);
    INNER (3) -> ``balance`` (the stationary LQR on top of the inner hoop). Once the ball has been
    on the inner hoop, a later flight (a fall from it) also coasts: the throw plan is over.

    Ports
    -----
    input ``mode`` (1): the plant's mode output.
    input ``throw`` (1): command of the throw controller, rad/s^2.
    input ``balance`` (1): command of the balancing controller, rad/s^2.
    output ``hoop_acceleration`` (1): the selected command.
    output ``active`` (1): 1 throw, 2 coast, 3 balance (for plots).
    """

    def __init__(self):
        super().__init__()
        self.DeclareVectorInputPort("mode", 1)
        self.DeclareVectorInputPort("throw", 1)
        self.DeclareVectorInputPort("balance", 1)
        self.DeclareVectorOutputPort("hoop_acceleration", BasicVector(1), self._calc)
        self.DeclareVectorOutputPort("active", BasicVector(1), self._calc_active)

    def _mode(self, context) -> Mode:
        return Mode(int(round(self.get_input_port(0).Eval(context)[0])))

    def _calc(self, context, output):
        mode = self._mode(context)
        if mode is Mode.OUTER:
            u = self.GetInputPort("throw").Eval(context)[0]
        elif mode is Mode.INNER:
            u = self.GetInputPort("balance").Eval(context)[0]
        else:
            u = 0.0
        output.SetAtIndex(0, u)

    def _calc_active(self, context, output):
        output.SetAtIndex(0, float(self._mode(context)))


def make_loop_controller(plan: PlannedTrajectory, feedback: bool = True, *, Q=None, R=None,
                         Qf=None, hold_Q=None, hold_R=None, period: float | None = None,
                         u_max: float | None = None,
                         design: TvlqrDesign | None = None) -> TrajectoryStabilizer:
    """The Task-1 controller: TVLQR along ``plan``, then the stationary LQR at its end state.

    Parameters
    ----------
    plan : PlannedTrajectory
        A loop plan (ends at rest at psi = -2 pi).
    feedback : bool
        False: nominal input u*(t) only (FF), zero after Tf.
    Q, R, Qf : array, optional
        TVLQR weights (see `design_tvlqr`); Qf defaults to Q plus the hold LQR's cost-to-go.
    hold_Q, hold_R : array, optional
        Weights of the hold LQR on [theta_dot, psi, psi_dot] (`DEFAULT_HOLD_Q`, `DEFAULT_R`).
    period : float, optional
        None (continuous) or the sampling period, s.
    u_max : float, optional
        Saturation, the plan's u_max by default.
    design : TvlqrDesign, optional
        A TVLQR already designed along ``plan`` (from `design_loop_tvlqr`), reused instead of
        solving the Riccati equation again (Q, R, Qf are then ignored).

    Returns
    -------
    TrajectoryStabilizer
    """
    u_max = plan.u_max if u_max is None else u_max
    psi_end = plan.x_final[2]
    hold = StationaryLqr(plan.params, Hoop.OUTER, psi_end, hold_Q, hold_R, u_max=u_max)
    if design is None:
        design = design_loop_tvlqr(plan, Q, R, Qf, hold)
    return TrajectoryStabilizer(design, after=hold, feedback=feedback, u_max=u_max,
                                period=period)


def design_loop_tvlqr(plan: PlannedTrajectory, Q=None, R=None, Qf=None,
                      hold: StationaryLqr | None = None) -> TvlqrDesign:
    """The Task-1 TVLQR: `design_tvlqr` with Qf = Q + the hold LQR's cost-to-go by default.

    Parameters
    ----------
    plan : PlannedTrajectory
    Q, R, Qf : array, optional
    hold : StationaryLqr, optional
        The hold LQR at the end state (designed with the defaults if omitted).

    Returns
    -------
    TvlqrDesign
    """
    if Qf is None:
        if hold is None:
            hold = StationaryLqr(plan.params, Hoop.OUTER, plan.x_final[2], u_max=plan.u_max)
        Qf = np.asarray(DEFAULT_Q if Q is None else Q, dtype=float).copy()
        Qf[1:, 1:] += hold.S
    return design_tvlqr(plan, Q, R, Qf)


def make_balance_controller(params: HoopParams | None = None, Q=None, R=None,
                            u_max: float = 100.0, period: float | None = None) -> StationaryLqr:
    """The stationary LQR balancing the ball on top of the inner hoop ((11) linearised at psi = pi).

    Parameters
    ----------
    params : HoopParams, optional
    Q : array (3, 3), optional
        Weights on [theta_dot, psi, psi_dot], `DEFAULT_BALANCE_Q` by default.
    R : array (1, 1), optional
    u_max : float
    period : float, optional

    Returns
    -------
    StationaryLqr
    """
    params = params if params is not None else HoopParams()
    return StationaryLqr(params, Hoop.INNER, math.pi,
                         DEFAULT_BALANCE_Q if Q is None else Q, R, u_max=u_max, period=period)


def _add_plant_and_selector(builder, params):
    plant = builder.AddNamedSystem("hoop", HoopPlant(params))
    # The controllers see the rolling state [theta, theta_dot, psi, psi_dot]: the first 4 outputs.
    selector = builder.AddNamedSystem("rolling_state", MatrixGain(np.eye(4, 8)))
    builder.Connect(plant.GetOutputPort("state"), selector.get_input_port(0))
    return plant, selector


def build_loop_diagram(plan: PlannedTrajectory, feedback: bool = True, *, period=None,
                       builder_hook=None, **controller_options):
    """The Task-1 closed loop: `HoopPlant` -> state selector -> `TrajectoryStabilizer` -> plant.

    Parameters
    ----------
    plan : PlannedTrajectory
    feedback : bool
        False for the feedforward (nominal input) run.
    period : float, optional
        Sampling period of the controller, s (None: continuous).
    builder_hook : callable, optional
        ``builder_hook(builder, parts)`` is called before ``Build`` (e.g. to attach a Meshcat
        visualiser to ``parts["plant"]``'s ``state`` and ``mode`` ports); it may add entries to
        ``parts``.
    **controller_options
        Passed to `make_loop_controller` (Q, R, Qf, hold_Q, hold_R, u_max).

    Returns
    -------
    (Diagram, dict)
        The diagram and its named parts: ``plant`` (`HoopPlant`), ``rolling_state`` (the 4-of-8
        selector), ``controller`` (`TrajectoryStabilizer`).
    """
    builder = DiagramBuilder()
    plant, selector = _add_plant_and_selector(builder, plan.params)
    controller = builder.AddNamedSystem(
        "controller", make_loop_controller(plan, feedback, period=period, **controller_options))
    builder.Connect(selector.get_output_port(0), controller.GetInputPort("state"))
    builder.Connect(controller.GetOutputPort("hoop_acceleration"),
                    plant.GetInputPort("hoop_acceleration"))
    parts = {"plant": plant, "rolling_state": selector, "controller": controller}
    if builder_hook is not None:
        builder_hook(builder, parts)
    diagram = builder.Build()
    diagram.set_name("task1_loop" + ("" if feedback else "_feedforward"))
    return diagram, parts


def _simulate(diagram, parts, x0, t_final):
    context = diagram.CreateDefaultContext()
    plant = parts["plant"]
    plant.set_initial_state(plant.GetMyMutableContextFromRoot(context), x0, Mode.OUTER)
    # An input port cannot be sampled; sample the output that drives the plant.
    source = parts.get("supervisor", parts["controller"])
    signals = {"u": source.GetOutputPort("hoop_acceleration")}
    return simulate_hybrid(diagram, plant, t_final, context=context, signals=signals)


def loop_summary(trajectory: HybridTrajectory, psi_target: float = LOOP_PSI_FINAL) -> dict:
    """Summary of a Task-1 run.

    Returns
    -------
    dict
        ``completed_loop`` (never left the outer hoop, passed the top at psi = -pi and ended within
        0.1 rad of ``psi_target``), ``left_hoop`` (the release witness of gamma_1 fired),
        ``left_hoop_time`` (s or None), ``final_error`` (``psi``, ``psi_dot``, ``theta_dot`` at the
        end, rad and rad/s; psi relative to ``psi_target``), ``t_final``.
    """
    leaves = [t for t, a, b in trajectory.events if a == Mode.OUTER and b == Mode.FREE]
    x_end = trajectory.state[-1]
    psi = trajectory.column("psi")
    final_error = {"psi": float(x_end[2] - psi_target), "psi_dot": float(x_end[3]),
                   "theta_dot": float(x_end[1])}
    completed = (not leaves and float(np.min(psi)) <= -math.pi
                 and abs(final_error["psi"]) < 0.1)
    return {"completed_loop": bool(completed), "left_hoop": bool(leaves),
            "left_hoop_time": float(leaves[0]) if leaves else None,
            "final_error": final_error, "t_final": float(trajectory.t[-1])}


def run_loop(plan: PlannedTrajectory, feedback: bool = True, x0=None, t_final=None,
             **diagram_options):
    """Simulate Task 1's closed loop on the hybrid plant.

    Parameters
    ----------
    plan : PlannedTrajectory
    feedback : bool
        True: TVLQR then hold LQR; False: the nominal input alone (FF).
    x0 : array_like (4,), optional
        Initial [theta, theta_dot, psi, psi_dot]; the plan's x*(0) (rest at the bottom) by default.
    t_final : float, optional
        End time, s; Tf + 2 s by default (time for the hold LQR to settle the ball).
    **diagram_options
        Passed to `build_loop_diagram` (period, builder_hook, Q, R, Qf, ...).

    Returns
    -------
    (HybridTrajectory, dict)
        The run (with signal ``u``) and its `loop_summary`.
    """
    x0 = plan.x_traj.value(0.0).ravel() if x0 is None else check_finite_vector("x0", x0, 4)
    t_final = plan.Tf + 2.0 if t_final is None else check_positive("t_final", t_final,
                                                                    allow_zero=True)
    diagram, parts = build_loop_diagram(plan, feedback, **diagram_options)
    trajectory = _simulate(diagram, parts, x0, t_final)
    return trajectory, loop_summary(trajectory, plan.x_final[2])


# -- Task 2 ---------------------------------------------------------------------------------------

def add_throw_controllers(builder, plan, *, period: float | None = None, Q=None, R=None, Qf=None,
                          balance_Q=None, balance_R=None, u_max: float | None = None,
                          design: TvlqrDesign | None = None) -> dict:
    """Add Task 2's controllers to ``builder``: throw TVLQR, balancing LQR and the supervisor.

    The throw controller is a `TrajectoryStabilizer` along the throw plan that coasts (u = 0)
    after Tf; the balancing controller is `make_balance_controller`; the `ModeSupervisor` picks
    one of them, or coasting, from the plant's mode. Nothing is connected to the controllers'
    ``state`` inputs or to the supervisor's ``mode`` input: the caller feeds them (the true state
    and mode here, the estimates in the hardware loop).

    Parameters
    ----------
    builder : DiagramBuilder
    plan : PlannedThrow
    period : float, optional
        Sampling period of both controllers (None: continuous).
    Q, R, Qf : array, optional
        Throw TVLQR weights. Continuous (``period=None``): `design_tvlqr`, Qf = Q by default,
        as in (30). Sampled: `design_sampled_tvlqr` for that period, Qf = `DEFAULT_THROW_QF`
        by default (the continuous design held for 20 ms landed 0.095 rad and 1.5 rad/s off
        the top of the inner hoop; this one 1e-4 rad and 1.5e-3 rad/s).
    balance_Q, balance_R : array, optional
        Weights of the balancing LQR on [theta_dot, psi, psi_dot].
    u_max : float, optional
        Saturation, the plan's u_max by default.
    design : TvlqrDesign, optional
        A TVLQR already designed along ``plan`` (a continuous one may also be sampled).

    Returns
    -------
    dict
        Systems ``throw_controller``, ``balance_controller``, ``supervisor`` (also as
        ``controller``); ``command`` (the supervisor's ``hoop_acceleration`` port),
        ``state_inputs`` (the two ``state`` input ports) and ``mode_inputs`` (the supervisor's).
    """
    u_max = plan.u_max if u_max is None else u_max
    if design is None and period is None:
        design = design_tvlqr(plan, Q, R, Qf)
    elif design is None:
        design = design_sampled_tvlqr(plan, period, Q, R,
                                      DEFAULT_THROW_QF if Qf is None else Qf)
    throw = builder.AddNamedSystem("throw_controller", TrajectoryStabilizer(
        design, after=None, u_max=u_max, period=period))
    balance = builder.AddNamedSystem("balance_controller", make_balance_controller(
        plan.params, balance_Q, balance_R, u_max=u_max, period=period))
    supervisor = builder.AddNamedSystem("supervisor", ModeSupervisor())
    builder.Connect(throw.GetOutputPort("hoop_acceleration"), supervisor.GetInputPort("throw"))
    builder.Connect(balance.GetOutputPort("hoop_acceleration"), supervisor.GetInputPort("balance"))
    return {"throw_controller": throw, "balance_controller": balance, "supervisor": supervisor,
            "controller": supervisor, "command": supervisor.GetOutputPort("hoop_acceleration"),
            "state_inputs": [throw.GetInputPort("state"), balance.GetInputPort("state")],
            "mode_inputs": [supervisor.GetInputPort("mode")]}


def build_throw_diagram(plan, *, period: float | None = None, builder_hook=None,
                        **controller_options):
    """The Task-2 closed loop: `HoopPlant` with the throw / balance controllers and the supervisor.

    The plant's rolling state (first 4 outputs) feeds both controllers, its ``mode`` output the
    `ModeSupervisor`, whose ``hoop_acceleration`` drives the plant.

    Parameters
    ----------
    plan : PlannedThrow
    period : float, optional
        Sampling period of the controllers, s (None: continuous).
    builder_hook : callable, optional
        ``builder_hook(builder, parts)`` called before ``Build`` (e.g. `drake_hoop.viz.attach_meshcat`).
    **controller_options
        Passed to `add_throw_controllers`.

    Returns
    -------
    (Diagram, dict)
        The diagram and its named systems: ``plant``, ``rolling_state``, ``throw_controller``,
        ``balance_controller``, ``supervisor`` (also ``controller``).
    """
    builder = DiagramBuilder()
    plant, selector = _add_plant_and_selector(builder, plan.params)
    added = add_throw_controllers(builder, plan, period=period, **controller_options)
    for port in added.pop("state_inputs"):
        builder.Connect(selector.get_output_port(0), port)
    for port in added.pop("mode_inputs"):
        builder.Connect(plant.GetOutputPort("mode"), port)
    builder.Connect(added.pop("command"), plant.GetInputPort("hoop_acceleration"))
    parts = {"plant": plant, "rolling_state": selector, **added}
    if builder_hook is not None:
        builder_hook(builder, parts)
    diagram = builder.Build()
    diagram.set_name("task2_throw")
    return diagram, parts


def throw_summary(trajectory: HybridTrajectory, plan=None, window: float = 2.0) -> dict:
    """Summary of a Task-2 run.

    Returns
    -------
    dict
        ``released`` / ``release_time`` (first OUTER -> FREE), ``landed`` (a FREE -> INNER jump),
        ``landing_time``, ``landing_psi``, ``landing_psi_dot`` (just after the reset),
        ``stayed_on_inner`` (no INNER -> FREE after landing and still on the inner hoop at the
        end), ``time_on_inner`` (s), ``worst_psi_error_last_2s`` (max |psi - pi| over the last
        ``window`` seconds, psi wrapped, only if the ball was on the inner hoop all that time,
        else None), and, with ``plan``, the ``landing_time_error`` against the prediction.
    """
    events = trajectory.events
    releases = [t for t, a, b in events if a == Mode.OUTER and b == Mode.FREE]
    landings = [t for t, a, b in events if a == Mode.FREE and b == Mode.INNER]
    out = {"released": bool(releases), "release_time": releases[0] if releases else None,
           "landed": bool(landings), "landing_time": None, "landing_psi": None,
           "landing_psi_dot": None, "stayed_on_inner": False, "time_on_inner": 0.0,
           "worst_psi_error_last_2s": None, "t_final": float(trajectory.t[-1])}
    if landings:
        t_land = landings[0]
        k = int(np.flatnonzero((trajectory.t == t_land) & (trajectory.mode == Mode.INNER))[0])
        out.update(landing_time=float(t_land), landing_psi=float(trajectory.state[k, 2]),
                   landing_psi_dot=float(trajectory.state[k, 3]))
        falls = [t for t, a, b in events if a == Mode.INNER and b == Mode.FREE and t >= t_land]
        out["stayed_on_inner"] = not falls and int(trajectory.mode[-1]) == Mode.INNER
        out["time_on_inner"] = float((falls[0] if falls else trajectory.t[-1]) - t_land)
        last = trajectory.t >= trajectory.t[-1] - window
        if out["stayed_on_inner"] and t_land <= trajectory.t[-1] - window:
            error = np.array([_wrap(p - math.pi) for p in trajectory.column("psi")[last]])
            out["worst_psi_error_last_2s"] = float(np.max(np.abs(error)))
        if plan is not None and getattr(plan, "landing", None) is not None:
            out["landing_time_error"] = float(t_land - plan.landing.time)
    return out


def run_throw(plan, t_final: float = 6.0, x0=None, feedback: bool = True, **diagram_options):
    """Simulate Task 2's closed loop (throw, flight, landing, balancing) on the hybrid plant.

    Parameters
    ----------
    plan : PlannedThrow
    t_final : float
        End time, s.
    x0 : array_like (4,), optional
        Initial rolling state; rest at the bottom (the plan's x*(0)) by default.
    feedback : bool
        False: the nominal throw input alone until the ball leaves (FF), then coasting; the
        balancing LQR still takes over on landing.
    **diagram_options
        Passed to `build_throw_diagram` (period, builder_hook, Q, R, Qf, balance_Q, design...).

    Returns
    -------
    (HybridTrajectory, dict)
        The run (signals ``u`` and ``active``: 1 throw, 2 coast, 3 balance) and its
        `throw_summary`.
    """
    x0 = plan.x_traj.value(0.0).ravel() if x0 is None else check_finite_vector("x0", x0, 4)
    t_final = check_positive("t_final", t_final, allow_zero=True)
    diagram, parts = build_throw_diagram(plan, **diagram_options)
    parts["throw_controller"].feedback = bool(feedback)
    context = diagram.CreateDefaultContext()
    plant = parts["plant"]
    plant.set_initial_state(plant.GetMyMutableContextFromRoot(context), x0, Mode.OUTER)
    supervisor = parts["supervisor"]
    trajectory = simulate_hybrid(
        diagram, plant, t_final, context=context,
        signals={"u": supervisor.GetOutputPort("hoop_acceleration"),
                 "active": supervisor.GetOutputPort("active")})
    return trajectory, throw_summary(trajectory, plan)


def run_balance(params: HoopParams | None = None, psi_offset: float = 0.1, t_final: float = 3.0,
                psi_dot0: float = 0.0, x0=None, **lqr_options):
    """The balancing LQR alone: the ball starts on the inner hoop ``psi_offset`` from its top.

    Parameters
    ----------
    params : HoopParams, optional
    psi_offset : float
        Initial psi - pi, rad.
    t_final : float
        Duration, s.
    psi_dot0 : float
        Initial ball rate, rad/s.
    x0 : array_like (4,), optional
        The full initial state [theta, theta_dot, psi, psi_dot] on the inner hoop; when given,
        ``psi_offset`` and ``psi_dot0`` are ignored.
    **lqr_options
        Passed to `make_balance_controller` (Q, R, u_max, period).

    Returns
    -------
    (HybridTrajectory, dict)
        The run and ``{"stayed_on_inner", "final_psi_error", "worst_psi_error_last_1s"}``.
    """
    params = params if params is not None else HoopParams()
    if x0 is None:
        psi_offset = check_finite_vector("psi_offset", psi_offset, 1)[0]
        psi_dot0 = check_finite_vector("psi_dot0", psi_dot0, 1)[0]
        x0 = [0.0, 0.0, math.pi + psi_offset, psi_dot0]
    else:
        x0 = check_finite_vector("x0", x0, 4)
    t_final = check_positive("t_final", t_final, allow_zero=True)
    builder = DiagramBuilder()
    plant, selector = _add_plant_and_selector(builder, params)
    lqr = builder.AddNamedSystem("balance_controller", make_balance_controller(params, **lqr_options))
    builder.Connect(selector.get_output_port(0), lqr.GetInputPort("state"))
    builder.Connect(lqr.GetOutputPort("hoop_acceleration"), plant.GetInputPort("hoop_acceleration"))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant.set_initial_state(plant.GetMyMutableContextFromRoot(context),
                            x0, Mode.INNER)
    trajectory = simulate_hybrid(diagram, plant, t_final, context=context,
                                 signals={"u": lqr.GetOutputPort("hoop_acceleration")})
    error = np.array([_wrap(p - math.pi) for p in trajectory.column("psi")])
    last = trajectory.t >= trajectory.t[-1] - 1.0
    return trajectory, {"stayed_on_inner": bool(np.all(trajectory.mode == Mode.INNER)),
                        "final_psi_error": float(error[-1]),
                        "worst_psi_error_last_1s": float(np.max(np.abs(error[last])))}


# -- task outputs (shared by the CLI and the demo) --------------------------------------------------

def _meshcat_hook(enabled: bool):
    """The builder hook attaching Meshcat, or None when it is off or not available."""
    if not enabled:
        return None
    try:
        from ..viz import attach_meshcat  # the visualisation engineer's builder hook
    except ImportError:
        print("--meshcat: drake_hoop.viz.attach_meshcat is not available; running without it")
        return None
    return attach_meshcat


def _write_json(path, data):
    import json

    with open(path, "w") as f:
        json.dump(data, f, indent=2)


def _hardware_block(task, plan, opts, out):
    from .hardware import run_task_hardware  # written by the hardware-loop engineer (issue 5)

    return run_task_hardware(task, plan, opts.get("args"), out)


def run_task1_outputs(out_dir, quick: bool = False, **opts) -> dict:
    """Task 1 end to end: plan, TVLQR, FB and FF runs, and the files of issue 3.

    Writes ``task1.json``, ``task1_plan.npz``, ``task1_feedback.npz``, ``task1_feedforward.npz`` and
    ``task1.png`` (the figure-6 analogue) into ``out_dir``, printing a progress line per stage.

    Parameters
    ----------
    out_dir : str or Path
        Output directory (created).
    quick : bool
        Fewer knots (31) for a fast run (notebooks, smoke tests).
    **opts
        ``u_max`` (100), ``t_max`` (3), ``knots`` (51, 31 if quick), ``psi0`` (0.05 rad: the initial ball
        angle of both runs, the paper's perturbed start), ``loop`` ("ideal" or "hardware"),
        ``meshcat`` (bool), ``args`` (the parsed CLI arguments, handed to the hardware loop).

    Returns
    -------
    dict
        ``summary`` (the content of task1.json) and ``files`` (name -> path).
    """
    import pathlib

    from ..app.cli import stage
    from .figures import plot_task1
    from .planning import plan_loop

    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    psi0 = float(opts.get("psi0", 0.05))
    x0 = [0.0, 0.0, psi0, 0.0]
    with stage("planning"):
        plan = plan_loop(u_max=opts.get("u_max", 100.0), t_max=opts.get("t_max", 3.0),
                         knots=opts.get("knots") or (31 if quick else 51))
    with stage("TVLQR"):
        design = design_loop_tvlqr(plan)
    hook = _meshcat_hook(opts.get("meshcat", False))
    with stage("simulation (feedback)"):
        fb, fb_summary = run_loop(plan, True, x0=x0, builder_hook=hook, design=design)
    with stage("simulation (feedforward)"):
        ff, ff_summary = run_loop(plan, False, x0=x0, design=design)
    summary = {"plan": plan.summary(), "psi0": psi0, "feedback": fb_summary,
               "feedforward": ff_summary}
    if opts.get("loop", "ideal") == "hardware":
        with stage("hardware loop"):
            summary["hardware"] = _hardware_block("task1", plan, opts, out)
    files = {"json": out / "task1.json", "plan": out / "task1_plan.npz",
             "feedback": out / "task1_feedback.npz", "feedforward": out / "task1_feedforward.npz",
             "figure": out / "task1.png"}
    np.savez(files["plan"], **plan.npz_arrays())
    fb.save_npz(files["feedback"])
    ff.save_npz(files["feedforward"])
    with stage("figure"):
        plot_task1(plan, fb, ff, files["figure"])
    _write_json(files["json"], summary)
    return {"summary": summary, "files": {k: str(v) for k, v in files.items()}}


def run_task2_outputs(out_dir, quick: bool = False, **opts) -> dict:
    """Task 2 end to end: release state, throw plan, closed loop, and the files of issue 4.

    Writes ``task2.json``, ``task2_plan.npz``, ``task2_closed_loop.npz`` and ``task2.png`` (the
    figure-7 analogue) into ``out_dir``, printing a progress line per stage.

    Parameters
    ----------
    out_dir : str or Path
    quick : bool
        Fewer knots (31).
    **opts
        ``u_max`` (100), ``t_max`` (3), ``knots`` (51, 31 if quick), ``psi0`` (0: initial ball
        angle), ``t_after_landing`` (5 s of balancing after the predicted landing; 2.5 if quick),
        ``direction`` (+1), ``loop``, ``meshcat``, ``args`` as in `run_task1_outputs`.

    Returns
    -------
    dict
        ``summary`` (the content of task2.json) and ``files`` (name -> path).
    """
    import pathlib

    from ..app.cli import stage
    from .figures import plot_task2
    from .planning import plan_throw

    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    psi0 = float(opts.get("psi0", 0.0))
    with stage("planning"):
        plan = plan_throw(u_max=opts.get("u_max", 100.0), t_max=opts.get("t_max", 3.0),
                          knots=opts.get("knots") or (31 if quick else 51),
                          direction=opts.get("direction", 1))
    with stage("TVLQR"):
        design = design_tvlqr(plan)
    hook = _meshcat_hook(opts.get("meshcat", False))
    t_after = float(opts.get("t_after_landing", 2.5 if quick else 5.0))
    with stage("simulation (closed loop)"):
        closed, closed_summary = run_throw(plan, t_final=plan.landing.time + t_after,
                                           x0=[0.0, 0.0, psi0, 0.0], design=design,
                                           builder_hook=hook)
    plan_block = plan.summary()
    summary = {"plan": {k: plan_block[k] for k in plan_block
                        if k not in ("release", "theta_dot_des", "predicted_landing")},
               "release": plan_block["release"], "theta_dot_des": plan.theta_dot_des,
               "predicted_landing": plan_block["predicted_landing"], "psi0": psi0,
               "closed_loop": closed_summary}
    if opts.get("loop", "ideal") == "hardware":
        with stage("hardware loop"):
            summary["hardware"] = _hardware_block("task2", plan, opts, out)
    files = {"json": out / "task2.json", "plan": out / "task2_plan.npz",
             "closed_loop": out / "task2_closed_loop.npz", "figure": out / "task2.png"}
    np.savez(files["plan"], **plan.npz_arrays())
    closed.save_npz(files["closed_loop"])
    with stage("figure"):
        plot_task2(plan, closed, files["figure"])
    _write_json(files["json"], summary)
    return {"summary": summary, "files": {k: str(v) for k, v in files.items()}}
