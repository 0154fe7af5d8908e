"""A feedback delay that can change during a run: the latency of the ideal loop's "camera".

`FeedbackDelay` passes the rolling state and the mode on unchanged while its latency is zero,
and otherwise, from the sample at t_k on, the sample taken ``latency`` seconds before t_k (so the
delivered value is between ``latency`` and ``latency + period`` old). The samples are taken every
``period`` seconds from t = 0 into a ring buffer (discrete state), so a latency is a whole number
of periods (rounded to the nearest). Without delay it takes no samples (each update costs the
integrator a fresh start): a change from zero latency starts with every sample equal to the
state at the change. A ``latency`` event (scheduled with
`FeedbackDelay.schedule_latency`) changes it from the first sample at or after its time.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from ...checks import check_positive
from .events import DUE_TOLERANCE, MAX_LATENCY, add_scheduled

__all__ = ["FeedbackDelay"]


class FeedbackDelay(LeafSystem):
    """The state and mode as a camera with a settable latency delivers them.

    Ports
    -----
    input ``state`` (4): [theta, theta_dot, psi, psi_dot].
    input ``mode`` (1): the plant's mode.
    output ``state`` (4): the input (latency 0) or its sample ``latency`` s old.
    output ``mode`` (1): likewise.
    output ``latency`` (1): the latency in force, s.

    Parameters
    ----------
    period : float
        Seconds between two samples.
    latency : float
        The latency at the start, s, in [0, `MAX_LATENCY`].
    """

    def __init__(self, period: float = 0.01, latency: float = 0.0):
        super().__init__()
        self.period = check_positive("period", period)
        self.size = int(round(MAX_LATENCY / self.period)) + 1
        self._state_in = self.DeclareVectorInputPort("state", 4)
        self._mode_in = self.DeclareVectorInputPort("mode", 1)
        # [latency in periods, index of the newest sample, samples (size x 5) row by row]
        initial = np.zeros(2 + 5 * self.size)
        initial[0] = self._periods(latency)
        self._buffer = self.DeclareDiscreteState(BasicVector(initial))
        self._pending = self.DeclareAbstractState(AbstractValue.Make(()))
        self.DeclareInitializationUnrestrictedUpdateEvent(self._fill)
        self.DeclarePeriodicUnrestrictedUpdateEvent(self.period, 0.0, self._sample)
        needs = {self.xd_ticket(), self._state_in.ticket(), self._mode_in.ticket()}
        self.DeclareVectorOutputPort("state", 4, lambda c, o: o.SetFromVector(
            self._delivered(c)[:4]), prerequisites_of_calc=needs)
        self.DeclareVectorOutputPort("mode", 1, lambda c, o: o.SetAtIndex(
            0, self._delivered(c)[4]), prerequisites_of_calc=needs)
        self.DeclareVectorOutputPort("latency", 1, lambda c, o: o.SetAtIndex(
            0, self._buffer_of(c)[0] * self.period), prerequisites_of_calc={self.xd_ticket()})

    def _periods(self, latency) -> int:
        latency = check_positive("latency", latency, allow_zero=True)
        if latency > MAX_LATENCY:
            raise ValueError(f"latency must be at most {MAX_LATENCY} s, got {latency!r}")
        return int(round(latency / self.period))

    def schedule_latency(self, context, t: float, seconds: float) -> None:
        """Set the latency to ``seconds`` from the first sample at or after ``t``.

        Parameters
        ----------
        context, t : Context, float
            The delay's context, and the time from which the new latency holds, s.
        seconds : float
            The new latency, s (at most `MAX_LATENCY`).
        """
        periods = self._periods(seconds)
        add_scheduled(context, self._pending, (float(t), periods))

    def _buffer_of(self, context) -> np.ndarray:
        return context.get_discrete_state(int(self._buffer)).get_value()

    def _input(self, context) -> np.ndarray:
        return np.concatenate([self._state_in.Eval(context), self._mode_in.Eval(context)])

    def _delivered(self, context) -> np.ndarray:
        buffer = self._buffer_of(context)
        periods = int(buffer[0])
        if periods == 0:
            return self._input(context)
        row = (int(buffer[1]) - periods) % self.size
        return buffer[2 + 5 * row: 7 + 5 * row]

    def _fill(self, context, state):
        buffer = np.array(self._buffer_of(context))
        buffer[2:] = np.tile(self._input(context), self.size)
        state.get_mutable_discrete_state(int(self._buffer)).set_value(buffer)
        return EventStatus.Succeeded()

    def _sample(self, context, state):
        buffer = np.array(self._buffer_of(context))
        pending = context.get_abstract_state(int(self._pending)).get_value()
        now = context.get_time()
        due = [p for p in pending if p[0] <= now + DUE_TOLERANCE]
        if due:
            if buffer[0] == 0:  # nothing sampled while undelayed: start from the present
                buffer[2:] = np.tile(self._input(context), self.size)
            buffer[0] = due[-1][1]
            state.get_mutable_abstract_state(int(self._pending)).set_value(
                tuple(p for p in pending if p[0] > now + DUE_TOLERANCE))
        elif buffer[0] == 0:
            return EventStatus.DidNothing()  # undelayed: no samples needed (cheaper steps)
        newest = (int(buffer[1]) + 1) % self.size
        buffer[1] = newest
        buffer[2 + 5 * newest: 7 + 5 * newest] = self._input(context)
        state.get_mutable_discrete_state(int(self._buffer)).set_value(buffer)
        return EventStatus.Succeeded()
