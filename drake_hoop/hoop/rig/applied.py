"""The command applied over each control period, kept in a rig block's own discrete state without
an event after every tick (docs/modelling.md, "The rig").

The EKF predicts with u[k], and the drive balancer's drive model steps with it: the held command
as it stands just after the updates at tick k. An event just after each tick would read it, at
the cost of one more integration step per period. The command is held: it changes only at the
ticks and at a few known times between them (a sampled controller's extra sample at the end of
its plan). So u[k] is read at tick k + 1 before the updates there, unless such a change came in
between: then it is read just before the change, by an update at that time.
"""

from __future__ import annotations

from pydrake.systems.framework import BasicVector

from ...checks import check_finite_vector
from .camera import at_tick, tick_index

__all__ = ["AppliedCommand"]

#: Period of the one-shot reads before the changes (longer than any run), s.
_ONE_SHOT_PERIOD = 1e6


class AppliedCommand:
    """u[k] of a held command read by a `LeafSystem`, in a discrete state group of that system.

    Parameters
    ----------
    system : LeafSystem
        The system that declares the state (``[k, u[k]]`` read before a change, ``k = -1``
        before any) and the updates; call this from its constructor.
    port : InputPort or OutputPort
        The held command (1), of ``system``.
    period : float
        The control period T, s; the ticks are k T.
    command_changes : sequence of float
        The times between ticks at which the command changes, s (times at a tick are ignored:
        the reading at the next tick sees their command, as it sees the tick's).
    """

    def __init__(self, system, port, period: float, command_changes=()):
        self.port, self.period = port, period
        self.index = system.DeclareDiscreteState(BasicVector([-1.0, 0.0]))
        times = check_finite_vector("command_changes", command_changes)
        for t in sorted(set(float(t) for t in times if t > 0.0 and not at_tick(t, period))):
            system.DeclarePeriodicDiscreteUpdateEvent(_ONE_SHOT_PERIOD, t, self._read)

    def _read(self, context, discrete_state):
        k = tick_index(context.get_time(), self.period)
        if context.get_discrete_state(self.index).GetAtIndex(0) < k:  # the first change since k
            discrete_state.get_mutable_vector(self.index).SetFromVector(
                [float(k), float(self.port.Eval(context)[0])])

    def before_tick(self, context, k: int) -> float:
        """u[k - 1], read at tick k before the updates there."""
        index, u = context.get_discrete_state(self.index).CopyToVector()
        return float(u) if int(round(index)) == k - 1 else float(self.port.Eval(context)[0])
