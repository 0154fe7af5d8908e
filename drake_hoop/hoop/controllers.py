"""Controller systems of the double hoop: Drake LeafSystems that apply the designs of
`drake_hoop.hoop.lqr`.

- `TrajectoryStabilizer`: u = sat(u*(t) - K(t)(x - x*(t)) - k0(t)) along a plan, then after Tf
  either the design's stationary hold (Task 1) or coasting, u = 0 (Task 2: the hoop keeps its
  speed while the ball flies, as the throw was planned).
- `StationaryLqr`: u = sat(u_eq - K (x - x_eq)) at an equilibrium of (24) or (11).
- `ModeSupervisor`: reads the plant's ``mode`` and passes on the throw command (OUTER), u = 0
  (FREE) or the balancing command (INNER).

Each controller is continuous, or sampled every ``period`` seconds with a zero-order hold.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from ..checks import check_positive
from .dynamics import wrap_angle
from .lqr import (TICK_TOLERANCE, StationaryDesign, TvlqrDesign, design_balance_lqr,
                  design_hold_lqr, design_loop_tvlqr)
from .params import HoopParams
from .plant import Mode

__all__ = [
    "StationaryLqr",
    "TrajectoryStabilizer",
    "ModeSupervisor",
    "make_loop_controller",
    "make_balance_controller",
]

#: Period of the one-shot hand-over event at Tf (longer than any run), s.
_ONE_SHOT_PERIOD = 1e6


def _saturate(u: float, u_max: float) -> float:
    return float(min(max(u, -u_max), u_max))


def _stationary_law(design: StationaryDesign, x) -> float:
    """u_eq - K (x - x_eq) with the psi error wrapped (psi and psi + 2 pi alike)."""
    dx = np.asarray(x, dtype=float) - design.x_eq
    dx[2] = wrap_angle(dx[2])
    return design.u_eq - (design.K @ dx).item()


class _StateFeedback(LeafSystem):
    """Common ports and sampling of the controllers: ``state`` (4) in, ``hoop_acceleration`` out.

    With ``period=None`` the output is ``law(t, x)`` evaluated continuously (direct feedthrough).
    With a ``period`` the law is evaluated every ``period`` seconds from t = 0 and held (zero-order
    hold, one discrete state), so the output depends on the state only.
    """

    def __init__(self, u_max: float, period: float | None):
        super().__init__()
        self.u_max = check_positive("u_max", u_max)
        self.period = None if period is None else check_positive("period", period)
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

    Applies a `StationaryDesign` (`drake_hoop.hoop.lqr.design_stationary_lqr`). The psi error is
    wrapped to [-pi, pi), so the controller treats psi and psi + 2 pi alike.

    Ports
    -----
    input ``state`` (4): [theta, theta_dot, psi, psi_dot].
    output ``hoop_acceleration`` (1): u = theta_ddot, rad/s^2, saturated at u_max.

    Parameters
    ----------
    design : StationaryDesign
    u_max : float
    period : float, optional
        None for a continuous controller, else the sampling period (zero-order hold).
    """

    def __init__(self, design: StationaryDesign, u_max: float = 100.0,
                 period: float | None = None):
        super().__init__(u_max, period)
        self.design = design
        self.hoop, self.x_eq, self.u_eq = design.hoop, design.x_eq, design.u_eq
        self.K, self.S, self.A, self.B = design.K, design.S, design.A, design.B

    def law(self, t, x):
        return _stationary_law(self.design, x)


class TrajectoryStabilizer(_StateFeedback):
    """Stabilise a plan with TVLQR, then hand over to a final controller (or coast) after Tf.

    For t <= Tf: u = sat(u*(t) - K(t)(x - x*(t)) - k0(t)) (29), (31); with ``feedback=False`` the
    nominal u*(t) alone (the hoop paper's FF run). For t > Tf: the design's ``hold`` (Task 1:
    the stationary LQR at the end state), or u = 0 if it has none or feedback is off.

    Ports
    -----
    input ``state`` (4): [theta, theta_dot, psi, psi_dot] (the first 4 entries of the plant's
    ``state`` output).
    output ``hoop_acceleration`` (1): u = theta_ddot, rad/s^2, saturated at u_max.

    Parameters
    ----------
    design : TvlqrDesign
        Its ``hold`` (a `StationaryDesign` or None) is the law after Tf.
    feedback : bool
    u_max : float, optional
        The plan's u_max by default.
    period : float, optional
        None (continuous) or the sampling period, s (zero-order hold).
    """

    def __init__(self, design: TvlqrDesign, feedback: bool = True, u_max: float | None = None,
                 period: float | None = None):
        plan = design.plan
        super().__init__(plan.u_max if u_max is None else u_max, period)
        if design.period is not None and (period is None or
                                          not math.isclose(period, design.period, rel_tol=1e-9)):
            raise ValueError(f"a sampled TVLQR designed for period {design.period} s needs a "
                             f"controller with that period, got period={period!r}")
        self.design, self.feedback = design, bool(feedback)
        self.Tf = plan.Tf
        if design.period is not None:
            # The sampled design's last hold ends at Tf, not at the next tick: one more update
            # at Tf hands over (coasting for Task 2); held to the next tick, u_N would keep
            # accelerating the hoop after the release. The period only makes the event fire
            # once in any run.
            self.DeclarePeriodicDiscreteUpdateEvent(_ONE_SHOT_PERIOD, self.Tf, self._sample)

    def law(self, t, x):
        plan = self.design.plan
        sampled = self.design.period is not None
        if sampled and t < self.Tf - TICK_TOLERANCE:
            return (self.design.sample_law(t, x) if self.feedback
                    else self.design.u_samples[min(int(round(t / self.design.period)),
                                                   len(self.design.u_samples) - 1)])
        if not sampled and t <= self.Tf:
            u = plan.u_traj.value(t)[0, 0]
            if self.feedback:
                dx = x - plan.x_traj.value(t).ravel()
                u -= (self.design.K.value(t) @ dx).item() + self.design.k0.value(t).item()
            return u
        if self.design.hold is None or not self.feedback:
            return 0.0
        return _stationary_law(self.design.hold, x)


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


def make_loop_controller(plan, feedback: bool = True, *, design: TvlqrDesign | None = None,
                         period: float | None = None,
                         u_max: float | None = None) -> TrajectoryStabilizer:
    """The Task-1 controller: TVLQR along ``plan``, then the stationary hold at its end state.

    Parameters
    ----------
    plan : PlannedTrajectory
        A loop plan (ends at rest at psi = -2 pi).
    feedback : bool
        False: nominal input u*(t) only (FF), zero after Tf.
    design : TvlqrDesign, optional
        `drake_hoop.hoop.lqr.design_loop_tvlqr` of ``plan`` by default. A design without a
        ``hold`` gets the default hold.
    period : float, optional
        None (continuous) or the sampling period, s.
    u_max : float, optional
        Saturation, the plan's u_max by default.

    Returns
    -------
    TrajectoryStabilizer
    """
    design = design if design is not None else design_loop_tvlqr(plan)
    if design.hold is None:
        design = dataclasses.replace(design, hold=design_hold_lqr(plan))
    return TrajectoryStabilizer(design, feedback=feedback,
                                u_max=plan.u_max if u_max is None else u_max, period=period)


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
    return StationaryLqr(design_balance_lqr(params, Q, R), u_max=u_max, period=period)
