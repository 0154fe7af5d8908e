"""Task 2's balancing on the rig: the discrete-time LQR of the sampled drive
(docs/modelling.md, "Task 2" and "The rig").

The task's balancing LQR is designed in continuous time and sampled every T. On the rig its u is
held for T, the motor follows its speed command with a first-order lag, and the Euler staircase
steps the command only at the next tick. `DriveBalancer` applies
`drake_hoop.hoop.control.sampled_lqr.design_drive_balance_lqr`, designed on exactly that sampled drive: it keeps
the drive's states the design feeds back (the motor's lag e behind its command and, for the
staircase, the pending step p = T u_{k-1}) as a model driven by the commands actually sent, and
takes the ball's state from the EKF's delay-compensated estimate.
"""

from __future__ import annotations

import math

import numpy as np

from ...checks import check_instance, check_positive
from ..model.dynamics import wrap_angle
from ..control.sampled_lqr import DriveBalanceDesign
from ..model.plant import Mode
from .applied import AppliedCommand
from .camera import tick_index
from .override import HeldCommandOverride

__all__ = ["DriveBalancer", "drive_lag_step"]


def drive_lag_step(lag: float, pending: float, u: float, period: float, tau: float,
                   staircase: bool) -> tuple[float, float]:
    """The drive's (e, p) at the next tick after the command u was sent for one period.

    Exact integral: e' = u tau + (e - u tau) exp(-T / tau) (the first-order lag under a ramp),
    p' = 0. Euler staircase: the command steps by p at the tick and is then held,
    e' = (e + p) exp(-T / tau), and the next step is p' = T u.

    Parameters
    ----------
    lag : float
        The motor's lag e = theta_dot_des - theta_dot behind its speed command at this tick, rad/s.
    pending : float
        The staircase's pending step p = T u_{k-1} at this tick, rad/s (0 for the exact integral).
    u : float
        The command sent over the period, rad/s^2.
    period : float
        The tick period T, s.
    tau : float
        The motor's time constant, s.
    staircase : bool
        True for the Euler staircase speed command, False for the exact integral.
    """
    decay = math.exp(-period / tau)
    if staircase:
        return (lag + pending) * decay, period * u
    return u * tau + (lag - u * tau) * decay, 0.0


class DriveBalancer(HeldCommandOverride):
    """Between the command and the drive: on the inner hoop, u = sat(-K z) of a
    `DriveBalanceDesign`; elsewhere the command passes through.

    z = [theta_dot, psi - pi (wrapped), psi_dot, e (, p)], the first three from the EKF's
    ``state_estimate``, e and p from the drive model `drive_lag_step` driven by the command sent
    (sampled just after each tick). It balances from the first tick the EKF's mode is INNER
    while that mode lasts; a later flight (a fall) passes the command (the supervisor's coast)
    through.

    Ports
    -----
    input ``command`` (1): the upstream u, rad/s^2.
    input ``mode`` (1): the EKF's ``mode_estimate``.
    input ``state`` (4): the EKF's ``state_estimate``.
    output ``hoop_acceleration`` (1): u to the drive, rad/s^2.
    output ``balancing`` (1): 1.0 while it balances, else 0.0.

    Parameters
    ----------
    design : DriveBalanceDesign
    u_max : float
        Saturation, rad/s^2.
    command_changes : sequence of float
        Times between the ticks at which the upstream command changes, s (`AppliedCommand`:
        the u sent over a period is read at its end, or before such a change).
    """

    def __init__(self, design: DriveBalanceDesign, u_max: float = 300.0, command_changes=()):
        # [balancing, u held, e, p]
        super().__init__("balancing", np.zeros(4))
        self.design = check_instance("design", design, DriveBalanceDesign,
                                     "a DriveBalanceDesign")
        self.u_max = check_positive("u_max", u_max)
        self.period = design.period
        self._staircase = design.speed_command == "euler"
        self._gain = np.asarray(design.K, dtype=float).ravel()
        self._mode = self.DeclareVectorInputPort("mode", 1)
        self._state_in = self.DeclareVectorInputPort("state", 4)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._tick)
        self._sent = AppliedCommand(self, self.get_output_port(0), self.period, command_changes)

    def law(self, x, lag: float, pending: float) -> float:
        """sat(-K z) for the estimate ``x`` = [theta, theta_dot, psi, psi_dot] and the drive's
        (e, p)."""
        z = [x[1], wrap_angle(x[2] - math.pi), x[3], lag, pending]
        u = -float(self._gain @ np.asarray(z[:self._gain.size]))
        return min(max(u, -self.u_max), self.u_max)

    def _tick(self, context, discrete_state):
        _, u, lag, pending = context.get_discrete_state(self._memory).CopyToVector()
        t = context.get_time()
        if t > 0.0:  # the drive over the period that ends here, under the u sent over it
            sent = self._sent.before_tick(context, tick_index(t, self.period))
            lag, pending = drive_lag_step(lag, pending, sent, self.period,
                                          self.design.motor_time_constant, self._staircase)
        balancing = Mode(int(round(self._mode.Eval(context)[0]))) is Mode.INNER
        u = self.law(self._state_in.Eval(context), lag, pending) if balancing else 0.0
        discrete_state.get_mutable_vector(self._memory).SetFromVector(
            [float(balancing), u, lag, pending])
