"""The rig's state estimator as a Drake system: `DelayCompensatedEKF`, a discrete `LeafSystem` at
the control period T that runs the delay-compensated EKF of `ekf` (`DelayCompensatedFilter`)
on the camera's frames and the applied command (Gurtner & Zemanek, sec. 4.2).

The system owns the ports, the periodic update and the filter's memory in its discrete state
(`EstimatorMemory` packed); the filter's scheme and its choices are in `ekf`'s docstring.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from .applied import AppliedCommand
from .camera import tick_index
from .ekf import DelayCompensatedFilter
from .ekf_memory import EstimatorMemory
from ..model.plant import Mode

__all__ = ["DelayCompensatedEKF"]


class DelayCompensatedEKF(LeafSystem, DelayCompensatedFilter):
    """Discrete, mode-aware EKF of the ball and hoop with L-step delay compensation (33)-(34).

    Runs `DelayCompensatedFilter` (whose settings and steps it has) at the control period T;
    see `ekf`'s module docstring for the scheme and its choices.

    Ports
    -----
    input ``psi_measured`` (1): the camera frame's psi, rad.
    input ``r_measured`` (1): the camera frame's ball radius, m (mode check, flight position).
    input ``frame_valid`` (1): 1 if the frame exists (not dropped), else 0.
    input ``hoop_acceleration`` (1): the commanded u (held by the sampled controller), rad/s^2;
    u[k] is its value just after tick k (`AppliedCommand`: read at tick k + 1, or before a
    change in ``command_changes``).
    output ``state_estimate`` (4): x[k] = [theta, theta_dot, psi, psi_dot], after compensation.
    output ``mode_estimate`` (1): the predicted mode at step k (1 OUTER, 2 FREE, 3 INNER).
    output ``delayed_estimate`` (4): the filtered x[k-L] (the time the frame was taken).
    output ``flight_estimate`` (5): [px, py, vx, vy, phi_dot] of the ball's flight at step k
    (x down; meaningful when ``mode_estimate`` is FREE).
    output ``frame_counts`` (4): frames used, missing (dropped), rejected (gate), used in flight.
    output ``innovation`` (2): the last psi innovation and its predicted standard deviation, rad.
    output ``estimates`` (13): ``state_estimate``, ``delayed_estimate``, ``mode_estimate`` and
    ``frame_counts`` in one vector (for a recorder: one evaluation per sample).
    output ``held_mode_estimate`` (1): the mode estimate of the last tick processed, from the
    discrete state alone: between ticks the same as ``mode_estimate``, at a tick before the
    update the previous tick's (for a command held between ticks, such as the supervisor's).

    At a tick the outputs already hold that tick's result (computed from the camera inputs if
    the discrete update has not run yet), so a controller sampling at the same tick gets x[k],
    not x[k-1]. At a tick they read ``hoop_acceleration`` (u[k-1]): the command must be held
    (a sampled controller, or a switch of sampled ones, whose outputs depend on their state
    only; else the loop is algebraic), changing only at the ticks and at ``command_changes``.

    Parameters
    ----------
    *settings, **named_settings
        The filter's settings, as `DelayCompensatedFilter` takes them (``params``, ``period``,
        ``latency_periods``, ...).
    command_changes : sequence of float
        Times between the ticks at which the command changes, s (none by default; the hardware
        loop passes the plan's Tf, where the sampled controller hands over).
    """

    def __init__(self, *settings, command_changes=(), **named_settings):
        LeafSystem.__init__(self)
        DelayCompensatedFilter.__init__(self, *settings, **named_settings)

        self._psi_in = self.DeclareVectorInputPort("psi_measured", 1)
        self._r_in = self.DeclareVectorInputPort("r_measured", 1)
        self._valid_in = self.DeclareVectorInputPort("frame_valid", 1)
        self._u_in = self.DeclareVectorInputPort("hoop_acceleration", 1)
        self._memory = self.DeclareDiscreteState(BasicVector(self.initial_memory().pack()))
        self._unpacked = None  # (packed bytes, EstimatorMemory) of the last up-to-date read
        # ((packed bytes, step inputs), packed EstimatorMemory) of the last step
        self._stepped = None
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)
        # u[k] as it stands just after tick k, where the sampled controller has set it.
        self._applied = AppliedCommand(self, self._u_in, self.period, command_changes)
        self._declare_outputs()

    def _declare_outputs(self):
        """The outputs, all read from the packed memory as of the latest tick."""
        deps = {self.time_ticket(), self.xd_ticket()} | {
            self.input_port_ticket(port.get_index())
            for port in (self._psi_in, self._r_in, self._valid_in, self._u_in)}
        # The packed memory as of the latest tick, once per context and change of its sources
        # (the outputs read it; at a tick several blocks read them before the update).
        size = len(self.initial_memory().pack())
        self._packed = self.DeclareCacheEntry(
            description="packed memory as of the latest tick", value_producer=ValueProducer(
                allocate=lambda: AbstractValue.Make(np.zeros(size)),
                calc=lambda context, value: value.set_value(self._packed_now(context))),
            prerequisites_of_calc=deps)

        def port(name, size, entries):
            # Read from the packed memory: no unpacking when the outputs are read between ticks.
            self.DeclareVectorOutputPort(
                name, BasicVector(size),
                lambda context, out: out.SetFromVector(self.current_packed(context)[entries]),
                prerequisites_of_calc={self._packed.ticket()})

        M = EstimatorMemory
        port("state_estimate", 4, M.X_HAT_SLICE)
        port("mode_estimate", 1, slice(M.MODE_HAT_INDEX, M.MODE_HAT_INDEX + 1))
        port("delayed_estimate", 4, M.X_SLICE)
        port("flight_estimate", 5, M.FLIGHT_HAT_SLICE)
        port("frame_counts", 4, M.COUNTS_SLICE)
        port("innovation", 2, M.INNOVATION_SLICE)
        # What a recorder samples, in one vector: one evaluation of the filter per sample.
        port("estimates", 13, np.r_[M.X_HAT_SLICE, M.X_SLICE, M.MODE_HAT_INDEX, M.COUNTS_SLICE])
        # The mode of the last processed tick, from the discrete state alone: for a command that
        # is held between ticks (the supervisor's), which then is not re-evaluated at every
        # derivative evaluation of the plant.
        self.DeclareVectorOutputPort(
            "held_mode_estimate", BasicVector(1),
            lambda context, out: out.SetAtIndex(0, context.get_discrete_state(
                self._memory).GetAtIndex(EstimatorMemory.MODE_HAT_INDEX)),
            prerequisites_of_calc={self.xd_ticket()})

    # -- the memory in the context ---------------------------------------------------------------
    def set_initial_estimate(self, context, x0, mode=Mode.OUTER) -> None:
        """Write the initial estimate (e.g. the nominal initial state) into this system's context."""
        context.get_mutable_discrete_state(self._memory).SetFromVector(
            self.initial_memory(x0, mode).pack())

    def current_memory(self, context) -> EstimatorMemory:
        """The memory as of the latest tick, computing that tick's step if it has not run yet."""
        packed = self.current_packed(context)
        key = packed.tobytes()
        if self._unpacked is None or self._unpacked[0] != key:
            self._unpacked = (key, EstimatorMemory.unpack(packed))
        return self._unpacked[1]

    def current_packed(self, context) -> np.ndarray:
        """`current_memory` packed (`EstimatorMemory.pack`; do not modify it)."""
        return self._packed.Eval(context)

    def _packed_now(self, context) -> np.ndarray:
        stored = context.get_discrete_state(self._memory).get_value()
        k = tick_index(context.get_time(), self.period)
        if int(stored[0]) >= k:
            return stored.copy()  # up to date: the outputs are read far more often than it changes
        # No command was applied before the first step.
        u_prev = 0.0 if int(stored[0]) < 0 else self._applied.before_tick(context, k)
        inputs = (k, float(self._psi_in.Eval(context)[0]), float(self._r_in.Eval(context)[0]),
                  bool(self._valid_in.Eval(context)[0] > 0.5), float(u_prev))
        # Until the update runs, every evaluation at the tick asks for the same step.
        key = (stored.tobytes(), inputs)
        if self._stepped is None or self._stepped[0] != key:
            self._stepped = (key, self.step(EstimatorMemory.unpack(stored), *inputs).pack())
        return self._stepped[1]

    def _update(self, context, discrete_state):
        discrete_state.get_mutable_vector(self._memory).SetFromVector(self.current_packed(context))
