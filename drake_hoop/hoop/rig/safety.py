"""The rig's lost-ball stop: the motor halts when the camera has not seen the ball for a while
(docs/modelling.md, "The rig").

A real rig stops the hoop when its image processing loses the ball, rather than spin on an
estimate that no measurement corrects. `LostBallStop` sits between the speed command and the
motor: it counts consecutive frames delivered without a valid measurement, and once
``lost_ball_frames`` of them have come in a row it sets the speed command to zero for the rest of
the run (the motor then brakes with its own lag and acceleration limit).
"""

from __future__ import annotations

from pydrake.systems.framework import BasicVector, LeafSystem

from ...checks import check_integer, check_positive

__all__ = ["LostBallStop", "check_lost_ball_frames"]


def check_lost_ball_frames(name: str, value):
    """Return ``value`` as an int >= 1, or None (no stop); else raise `ValueError`.

    Parameters
    ----------
    name, value : str, int or None
        The name for the error message, and the count of consecutive frames without a valid
        measurement that stop the motor (>= 1), or None for no stop.
    """
    return None if value is None else check_integer(name, value, minimum=1)


class LostBallStop(LeafSystem):
    """Zero speed command, latched, after ``lost_ball_frames`` consecutive frames without the ball.

    Frames captured before the run started (the camera's start-up, ``frame_time < 0``) do not
    count. The count runs at the camera's ticks.

    Ports
    -----
    input ``speed_command`` (1): theta_dot_des from the speed command, rad/s.
    input ``frame_valid`` (1): the camera's ``frame_valid``.
    input ``frame_time`` (1): the camera's ``frame_time``, s.
    output ``speed_command`` (1): the input, or 0 once stopped, rad/s.
    output ``stopped`` (1): 1.0 once stopped, else 0.0 (depends on the state only).
    output ``stop_time`` (1): the tick at which it stopped, s (-1 while running).

    Parameters
    ----------
    lost_ball_frames : int
        Consecutive frames without a valid measurement that stop the motor (>= 1).
    period : float
        The camera's frame period, s (0.02).
    """

    def __init__(self, lost_ball_frames: int, period: float = 0.02):
        super().__init__()
        self.lost_ball_frames = check_integer("lost_ball_frames", lost_ball_frames, minimum=1)
        self.period = check_positive("period", period)
        self.DeclareVectorInputPort("speed_command", 1)
        self.DeclareVectorInputPort("frame_valid", 1)
        self.DeclareVectorInputPort("frame_time", 1)
        # [consecutive frames lost, stopped, stop time]
        self._state = self.DeclareDiscreteState(BasicVector([0.0, 0.0, -1.0]))
        # At the camera's ticks: the camera's outputs there are the frame delivered at that tick.
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._count)
        state_only = {self.xd_ticket()}
        # The camera inputs count at the ticks only: the command depends on them through the
        # state, so the motor's input chain is not re-evaluated with the camera's time-dependent
        # outputs.
        self.DeclareVectorOutputPort(
            "speed_command", BasicVector(1), self._calc_command,
            prerequisites_of_calc=state_only | {self.GetInputPort("speed_command").ticket()})
        self.DeclareVectorOutputPort("stopped", BasicVector(1), lambda context, out: out.SetAtIndex(
            0, context.get_discrete_state(self._state).GetAtIndex(1)),
            prerequisites_of_calc=state_only)
        self.DeclareVectorOutputPort("stop_time", BasicVector(1), lambda context, out: out.SetAtIndex(
            0, context.get_discrete_state(self._state).GetAtIndex(2)),
            prerequisites_of_calc=state_only)

    def _count(self, context, discrete_state):
        lost, stopped, stop_time = context.get_discrete_state(self._state).CopyToVector()
        if not stopped and self.GetInputPort("frame_time").Eval(context)[0] >= 0.0:
            valid = self.GetInputPort("frame_valid").Eval(context)[0] > 0.5
            lost = 0.0 if valid else lost + 1.0
            if lost >= self.lost_ball_frames:
                stopped = 1.0
                stop_time = context.get_time()
        discrete_state.get_mutable_vector(self._state).SetFromVector([lost, stopped, stop_time])

    def _calc_command(self, context, output):
        stopped = context.get_discrete_state(self._state).GetAtIndex(1) > 0.5
        output.SetAtIndex(0, 0.0 if stopped else self.GetInputPort("speed_command").Eval(context)[0])
