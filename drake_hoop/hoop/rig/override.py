"""The rig blocks that sit between the task's command and the drive and, while engaged, replace
the command with a u of their own held between camera ticks (`LandingSpeedMatcher`,
`DriveBalancer`)."""

from __future__ import annotations

from pydrake.systems.framework import BasicVector, LeafSystem

__all__ = ["HeldCommandOverride"]


class HeldCommandOverride(LeafSystem):
    """Passes ``command`` through, or, while its memory says it is engaged, the u it holds.

    The memory is one discrete vector whose first entry is the engaged flag and whose second is
    the held u; a subclass updates it at its ticks. The output reads the memory and the command
    only (the subclass's other inputs are read at the ticks), so the simulator does not
    re-evaluate it between ticks.

    Ports
    -----
    input ``command`` (1): the upstream u, rad/s^2 (input 0).
    output ``hoop_acceleration`` (1): u to the drive, rad/s^2.
    output ``<flag>`` (1): 1.0 while it overrides the command, else 0.0.

    Parameters
    ----------
    flag : str
        Name of the flag output.
    memory : array_like
        Initial memory: [engaged, held u, the subclass's own entries ...].
    """

    def __init__(self, flag: str, memory):
        super().__init__()
        self._command = self.DeclareVectorInputPort("command", 1)
        self._memory = self.DeclareDiscreteState(BasicVector(memory))
        self.DeclareVectorOutputPort("hoop_acceleration", BasicVector(1), self._calc,
                                     prerequisites_of_calc={self.xd_ticket(),
                                                            self._command.ticket()})
        self.DeclareVectorOutputPort(
            flag, BasicVector(1),
            lambda context, out: out.SetAtIndex(0, context.get_discrete_state(self._memory)[0]),
            prerequisites_of_calc={self.xd_ticket()})

    def _calc(self, context, output):
        memory = context.get_discrete_state(self._memory)
        output.SetAtIndex(0, memory[1] if memory[0] > 0.5 else self._command.Eval(context)[0])
