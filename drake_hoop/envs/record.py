"""The record of an environment's episode: the plant's state at each step's end and just before and
after each jump, as the tasks' judges read it (a `HybridTrajectory`)."""

from __future__ import annotations

import numpy as np

from ..hybrid import HybridTrajectory

__all__ = ["EpisodeRecord"]


class EpisodeRecord:
    """Rows (t, recorded vector, mode, jump count) of one episode, and the jumps of the last step.

    `attach` makes the plant report its jumps here (the hook `simulate_hybrid` also uses: the
    plant calls it from each reset with the vectors before and after the jump).

    Parameters
    ----------
    state_names : sequence of str
        Names of the recorded vector's entries.
    """

    def __init__(self, state_names):
        self.state_names = tuple(state_names)
        self.clear()

    def attach(self, plant) -> None:
        """Receive ``plant``'s jumps (a `HybridLeafSystem`)."""
        plant.set_jump_log(self.on_jump)

    def clear(self) -> None:
        """Start a new episode."""
        self.rows, self.step_events, self.jumps = [], [], 0

    def on_jump(self, t, from_mode, to_mode, before, after, state=None) -> None:
        """Log a jump: its instant twice, before and after (the plant's jump-log signature)."""
        self.step_events.append((t, from_mode, to_mode))
        self.rows.append((t, before, from_mode, self.jumps))
        self.jumps += 1
        self.rows.append((t, after, to_mode, self.jumps))

    def sample(self, t: float, vector, mode: int) -> None:
        """Log the state at a step's end."""
        self.rows.append((t, vector, mode, self.jumps))

    @property
    def last(self):
        """The latest row (t, vector, mode, jumps)."""
        return self.rows[-1]

    def trajectory(self) -> HybridTrajectory:
        """The episode so far as a `HybridTrajectory`, with its events."""
        t, x, mode, j = zip(*self.rows)
        events = [(t[i], mode[i], mode[i + 1]) for i in range(len(t) - 1)
                  if t[i] == t[i + 1] and j[i + 1] == j[i] + 1]
        return HybridTrajectory(t=np.array(t), state=np.array(x), mode=np.array(mode),
                                j=np.array(j), events=events, state_names=self.state_names)
