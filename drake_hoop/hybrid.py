"""The record of a hybrid run and the simulation conventions shared by every plant.

A hybrid trajectory lives on a hybrid time domain: ordinary time ``t`` for the flows and the jump
counter ``j`` for the discrete transitions. `HybridTrajectory` stores samples of both, with the
instants just before and just after every jump, so that plots show the jumps as jumps.

Plants derive from `HybridLeafSystem`: the discrete mode and the jump counter are discrete state
of the system, and each reset calls `HybridLeafSystem.record_jump` so that the simulation helper
can see the post-jump state at the jump instant (Drake's monitor sees only the state at the end of
each integration step). `simulate_hybrid` runs any diagram containing such a plant with witness
isolation enabled and returns the record.
"""

from __future__ import annotations

import dataclasses
from typing import Callable, Sequence

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from .checks import check_positive

__all__ = [
    "HybridTrajectory",
    "HybridLeafSystem",
    "simulate_hybrid",
]


@dataclasses.dataclass
class HybridTrajectory:
    """Samples of a hybrid arc on its hybrid time domain.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Sample times, non-decreasing; a jump instant appears twice (before and after).
    state : ndarray, shape (n, k)
        The plant's recorded vector (for the hoop the 8-vector of its ``state`` port).
    mode : ndarray of int, shape (n,)
        The discrete mode at each sample.
    j : ndarray of int, shape (n,)
        The jump counter: the number of jumps before the sample.
    events : list of (float, int, int)
        Every jump as ``(t, from_mode, to_mode)``.
    state_names : tuple of str
        Names of the columns of ``state``.
    signals : dict of str to ndarray
        Further signals of the diagram sampled at the same times (shape (n, m)).
    termination : str or None
        Why the run stopped before its final time (a system reported termination), else None.
    """

    t: np.ndarray
    state: np.ndarray
    mode: np.ndarray
    j: np.ndarray
    events: list
    state_names: tuple = ()
    signals: dict = dataclasses.field(default_factory=dict)
    termination: str | None = None

    def __len__(self) -> int:
        return len(self.t)

    def column(self, name: str) -> np.ndarray:
        """The column of ``state`` called ``name``."""
        try:
            return self.state[:, self.state_names.index(name)]
        except ValueError:
            raise KeyError(f"no state column {name!r}; columns are {self.state_names}") from None

    def arrays(self) -> dict:
        """The record as a dict of arrays, ready for `numpy.savez`."""
        events = np.array(self.events, dtype=float).reshape(-1, 3)
        out = dict(t=self.t, state=self.state, mode=self.mode, j=self.j, events=events,
                   state_names=np.array(self.state_names))
        out.update({f"signal_{k}": v for k, v in self.signals.items()})
        return out

    def save_npz(self, path, **extra) -> None:
        """Write the arrays of `arrays` (and ``extra``) to an ``.npz`` file."""
        np.savez(path, **self.arrays(), **extra)

    @classmethod
    def load_npz(cls, path) -> "HybridTrajectory":
        """Read a record written by `save_npz`."""
        with np.load(path) as data:
            signals = {k[len("signal_"):]: data[k] for k in data.files if k.startswith("signal_")}
            events = [(float(t), int(a), int(b)) for t, a, b in data["events"]]
            return cls(t=data["t"], state=data["state"], mode=data["mode"].astype(int),
                       j=data["j"].astype(int), events=events,
                       state_names=tuple(str(s) for s in data["state_names"]), signals=signals)


class HybridLeafSystem(LeafSystem):
    """A `LeafSystem` whose discrete mode and jump counter are discrete state.

    The discrete state group ``mode_and_jumps`` holds ``[mode, j]``. Subclasses implement
    `recorded_vector` (the vector a `HybridTrajectory` stores) and call `record_jump` from every
    unrestricted-update reset, after writing the new state.

    Parameters
    ----------
    initial_mode : int
        The default mode.
    state_names : sequence of str
        Names of the entries of `recorded_vector`.
    """

    def __init__(self, initial_mode: int, state_names: Sequence[str]):
        super().__init__()
        self.state_names = tuple(state_names)
        self._mode_index = self.DeclareDiscreteState(BasicVector([float(initial_mode), 0.0]))
        self._jump_log: list | None = None

    # -- mode bookkeeping ------------------------------------------------------------------------
    def mode_of(self, context) -> int:
        """The current mode stored in ``context``."""
        return int(round(context.get_discrete_state(self._mode_index).GetAtIndex(0)))

    def jumps_of(self, context) -> int:
        """The jump counter stored in ``context``."""
        return int(round(context.get_discrete_state(self._mode_index).GetAtIndex(1)))

    def set_mode(self, context, mode: int, jumps: int = 0) -> None:
        """Set the mode (and the jump counter) in a context before a run."""
        context.get_mutable_discrete_state(self._mode_index).SetFromVector([float(mode), float(jumps)])

    def write_mode(self, state, mode: int, jumps: int) -> None:
        """Set mode and jump counter in ``state`` (the argument of a reset callback)."""
        state.get_mutable_discrete_state(self._mode_index).SetFromVector([float(mode), float(jumps)])

    def recorded_vector(self, context) -> np.ndarray:  # pragma: no cover - abstract
        """The vector that a `HybridTrajectory` stores for this plant."""
        raise NotImplementedError

    def record_jump(self, t: float, from_mode: int, to_mode: int, before, after) -> None:
        """Log a jump for `simulate_hybrid`; does nothing when no run is recording."""
        if self._jump_log is not None:
            self._jump_log.append((float(t), int(from_mode), int(to_mode),
                                   np.array(before, dtype=float), np.array(after, dtype=float)))


def simulate_hybrid(
    system,
    plant: HybridLeafSystem,
    t_final: float,
    *,
    context=None,
    accuracy: float = 1e-8,
    max_step: float = 1e-3,
    signals: dict | None = None,
    simulator: Simulator | None = None,
    on_step: Callable | None = None,
) -> HybridTrajectory:
    """Simulate ``system`` (a diagram holding ``plant``, or the plant itself) and record it.

    The integrator's accuracy is set so that witness functions isolate their events (Drake throws
    at the first trigger otherwise), and its step is capped at ``max_step`` so that samples are at
    most that far apart without forcing extra step boundaries the way a periodic logger would.

    Parameters
    ----------
    system : System
        The diagram to simulate (or ``plant``).
    plant : HybridLeafSystem
        The hybrid plant inside ``system`` whose `recorded_vector` is stored.
    t_final : float
        End time, s (> current context time).
    context : Context, optional
        A root context of ``system`` with the initial conditions; a default one if omitted.
    accuracy : float
        Integrator accuracy (relative), also the witness isolation accuracy.
    max_step : float
        Maximum integration step, s; the sample spacing.
    signals : dict of str to OutputPort, optional
        Further output ports (of systems in ``system``) to sample at the same times.
    simulator : Simulator, optional
        A simulator to reuse (its context is then used).
    on_step : callable, optional
        Called as ``on_step(root_context)`` after each step (for progress output).

    Returns
    -------
    HybridTrajectory

    Raises
    ------
    ValueError
        For a non-finite or negative ``t_final``, ``accuracy`` or ``max_step``.
    FloatingPointError
        At the first step whose recorded state is not finite (the run diverged).
    """
    t_final = check_positive("t_final", t_final, allow_zero=True)
    accuracy = check_positive("accuracy", accuracy)
    max_step = check_positive("max_step", max_step)
    if simulator is None:
        simulator = Simulator(system, context) if context is not None else Simulator(system)
    root = simulator.get_mutable_context()
    root.SetAccuracy(accuracy)
    integrator = simulator.get_mutable_integrator()
    integrator.set_maximum_step_size(max_step)
    integrator.set_target_accuracy(accuracy)
    plant_context = plant.GetMyContextFromRoot(root) if plant is not system else root
    signals = dict(signals or {})

    times, rows, modes, jumps, extra = [], [], [], [], {k: [] for k in signals}

    def sample(ctx):
        times.append(ctx.get_time())
        rows.append(np.array(plant.recorded_vector(plant_context), dtype=float))
        modes.append(plant.mode_of(plant_context))
        jumps.append(plant.jumps_of(plant_context))
        for name, port in signals.items():
            sys = port.get_system()
            sub = sys.GetMyContextFromRoot(ctx) if sys is not system else ctx
            extra[name].append(np.array(port.Eval(sub), dtype=float).reshape(-1))

    def monitor(ctx):
        sample(ctx)
        if not np.all(np.isfinite(rows[-1])):
            # Stop at the first bad step: a reset or witness evaluated on NaN fails obscurely.
            raise FloatingPointError(
                f"the simulation produced a non-finite state at t = {times[-1]:.6g} s: "
                f"{rows[-1].tolist()}")
        if on_step is not None:
            on_step(ctx)
        return EventStatus.DidNothing()

    plant._jump_log = []
    try:
        simulator.set_monitor(monitor)
        simulator.Initialize()
        if not times:  # Initialize calls the monitor once; make sure of the initial sample anyway
            sample(root)
        j0 = plant.jumps_of(plant_context) - len(plant._jump_log)
        status = simulator.AdvanceTo(t_final)
        log = list(plant._jump_log)
    finally:
        plant._jump_log = None
        simulator.clear_monitor()

    record = _merge(times, rows, modes, jumps, extra, log, j0, plant.state_names)
    bad = ~np.all(np.isfinite(record.state), axis=1)
    if bad.any():
        raise FloatingPointError(
            f"the simulation produced a non-finite state at t = {record.t[bad][0]:.6g} s: "
            f"{record.state[bad][0].tolist()}")
    if status.reason() == status.ReturnReason.kReachedTerminationCondition:
        record.termination = status.FormatMessage()
    return record


def _merge(times, rows, modes, jumps, extra, log, j0, names) -> HybridTrajectory:
    """Insert the logged pre- and post-jump samples among the step samples."""
    t = np.asarray(times, dtype=float)
    state = np.asarray(rows, dtype=float)
    mode = np.asarray(modes, dtype=int)
    j = np.asarray(jumps, dtype=int)
    ext = {k: np.asarray(v, dtype=float) for k, v in extra.items()}
    events = [(tj, a, b) for tj, a, b, _, _ in log]
    if not log:
        return HybridTrajectory(t, state, mode, j, events, names, ext)
    # Build the final sample list: step samples with counter jj, then for jump number k (counter
    # j0+k -> j0+k+1) a pre and a post sample at its instant, placed after every step sample of
    # counter <= j0+k taken at or before that instant.
    out_t, out_x, out_m, out_j, out_e = [], [], [], [], {k: [] for k in ext}
    i, n = 0, len(t)
    for k, (tj, a, b, before, after) in enumerate(log):
        counter = j0 + k
        while i < n and (j[i] < counter + 1) and not (j[i] == counter and t[i] > tj):
            _append(out_t, out_x, out_m, out_j, out_e, t[i], state[i], mode[i], j[i], ext, i)
            i += 1
        _append(out_t, out_x, out_m, out_j, out_e, tj, before, a, counter, ext, max(i - 1, 0))
        _append(out_t, out_x, out_m, out_j, out_e, tj, after, b, counter + 1, ext, min(i, n - 1))
    while i < n:
        _append(out_t, out_x, out_m, out_j, out_e, t[i], state[i], mode[i], j[i], ext, i)
        i += 1
    return HybridTrajectory(np.array(out_t), np.array(out_x), np.array(out_m, dtype=int),
                            np.array(out_j, dtype=int), events, names,
                            {k: np.array(v) for k, v in out_e.items()})


def _append(ts, xs, ms, js, es, t, x, m, jj, ext, src):
    if ts and ts[-1] == t and js[-1] == jj:
        return  # the same instant of the same arc is already recorded
    ts.append(float(t))
    xs.append(np.asarray(x, dtype=float))
    ms.append(int(m))
    js.append(int(jj))
    for k, v in ext.items():
        es[k].append(v[src])
