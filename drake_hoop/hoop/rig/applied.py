"""The command applied over each control period, kept in a rig block's own discrete state without
an event of its own (docs/modelling.md, "The rig").

The EKF predicts with u[k], and the drive balancer's drive model steps with it: the command held
over the period from tick k, as it stands just after the updates at the tick. An event just
after each tick would read it, at the cost of one more integration step per period. Here a
per-step update reads it at the first step that starts inside the period instead: the steps end
at every update (the held command changes only there), so nothing has changed the command
between the tick and that step's start. A period that is one step long has no such start: at the
next tick, before the updates there, the command is still the one applied over it.
"""

from __future__ import annotations

from pydrake.systems.framework import BasicVector, EventStatus

from .camera import at_tick, tick_index

__all__ = ["AppliedCommand"]


class AppliedCommand:
    """u[k] of a held command read by a `LeafSystem`, in a discrete state group of that system.

    Parameters
    ----------
    system : LeafSystem
        The system that declares the state (``[k, u[k]]``, ``k = -1`` before the first period)
        and the per-step update; call this from its constructor.
    port : InputPort or OutputPort
        The held command (1), of ``system``.
    period : float
        The control period T, s; the ticks are k T.
    """

    def __init__(self, system, port, period: float):
        self.port, self.period = port, period
        self.index = system.DeclareDiscreteState(BasicVector([-1.0, 0.0]))
        system.DeclarePerStepDiscreteUpdateEvent(self._sample)

    def _sample(self, context, discrete_state):
        t = context.get_time()
        k = tick_index(t, self.period)
        if at_tick(t, self.period) or context.get_discrete_state(self.index).GetAtIndex(0) >= k:
            return EventStatus.DidNothing()  # not counted as an update, nothing written
        discrete_state.get_mutable_vector(self.index).SetFromVector(
            [float(k), float(self.port.Eval(context)[0])])
        return EventStatus.Succeeded()

    def before_tick(self, context, k: int) -> float:
        """u[k - 1], read at tick k before the updates there."""
        index, u = context.get_discrete_state(self.index).CopyToVector()
        return float(u) if int(round(index)) == k - 1 else float(self.port.Eval(context)[0])
