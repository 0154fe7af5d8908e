"""The recorder of `drake_hoop.hybrid.simulate_hybrid`: a run's samples from the ends of the
integrator's steps.

Every step's ends give Hermite nodes (time, state, slope): the end of a step is the context the
monitor sees; its start is the previous end, with the post-jump plant state after a jump and the
slope re-evaluated after any update at that instant. (Drake's dense output
(`IntegratorBase.StartDenseIntegration`) is not used: it evaluates the derivatives at least once
more per step, error control shrinks more steps with it, and it throws "Times must be at least
... apart" at the sub-ulp step left when a periodic event's time k T rounds just past the end of
a step of length T.)

During the run a step only stores its nodes and what cannot be had later: the held signals'
values and, for signals that read it, the discrete state of the step. The grid samples of all
the steps are interpolated and formed after the run, at once (Hermite: quintic over two smoothly
joined steps, else the step's cubic). The jump and end samples are points, formed when they
happen; the record keeps points and runs of grid steps in time order.
"""

from __future__ import annotations

import math

import numpy as np

from .interpolation import VectorisedSignal, hermite

__all__ = ["StepRecorder"]

# Two steps join into one quintic only if the shorter is at least this fraction of the longer
# (the steps that end just short of a jump and cross it are far shorter than their neighbours).
_JOIN_RATIO = 0.125
# A sample this close to a step's end (relative, at least 1 s) is at the end (held signals).
_AT_END = 1e-12


class _GridRun:
    """Consecutive grid steps between two points of the record: steps ``start`` to ``stop - 1``
    of `StepRecorder.steps`; ``last`` is (time, jump counter) of its last sample."""

    def __init__(self, start, last, drop_first):
        self.start, self.stop, self.last, self.drop_first = start, start + 1, last, drop_first


class StepRecorder:
    """Collects a run's samples: grid samples interpolated between the step ends, jump and end
    points.

    Parameters
    ----------
    system : System
        The simulated diagram (or the plant).
    plant : HybridLeafSystem
        The plant whose recorded vector is stored.
    root : Context
        The simulator's root context.
    simulator : Simulator
    signals : dict of str to OutputPort or VectorisedSignal
        Signals sampled from the interpolated states after the run.
    sample_period : float or None
        Spacing of the grid samples, s; None for points only.
    held : dict of str to OutputPort, optional
        Signals held between the diagram's updates (`simulate_hybrid`'s ``held_signals``).
    """

    def __init__(self, system, plant, root, simulator, signals, sample_period, held=None):
        self.system, self.plant, self.root, self.simulator = system, plant, root, simulator
        self.plant_context = plant.GetMyContextFromRoot(root) if plant is not system else root
        held = dict(held or {})
        self.vectorised = {name: signal.rows for name, signal in signals.items()
                           if isinstance(signal, VectorisedSignal)}
        self.context_free = {name for name, signal in signals.items()
                             if isinstance(signal, VectorisedSignal) and not signal.reads_context}
        signals = {name: signal.port if isinstance(signal, VectorisedSignal) else signal
                   for name, signal in signals.items()}
        self.signals = {**signals, **held}
        self.held_cache = None  # (update counters, values) of the held signals inside a step
        self.scratch_counters = None  # the update counters when the scratch was last copied
        self.mode_cache = None  # (update counters, mode, jump counter) at the last step's end
        self.snapshot = None  # (update counters, discrete state, abstract state) of the last
        self.period = sample_period
        self.t0 = root.get_time()
        self.next_index = 1
        self.chunks = []  # points [t, row, mode, j, signals] and `_GridRun`s, in time order
        self.pending = []  # post-jump points whose signals wait for the next step
        self.steps = []  # per step: nodes, key, grid indices, held values, snapshot
        self.jumps_since_step = 0
        self.end = None  # (t, x, slope, update counters) at the end of the last step
        self.post_jump_state = None  # the plant's continuous state after this instant's jumps
        self.events = []
        self.tracking = sample_period is not None or bool(self.signals)
        # Rows of a plant whose vector is a function of the state and mode are formed by mode;
        # the others in the discrete state of their step.
        self.deferred = plant.mode_only_record
        self.scratch = root.Clone() if self.tracking else None
        if self.scratch is not None:
            self.scratch_plant = (plant.GetMyContextFromRoot(self.scratch) if plant is not system
                                  else self.scratch)
            self.scratch_ports = [(name, port, _subcontext(system, port, self.scratch))
                                  for name, port in self.signals.items()]
            self.sampled_ports = [p for p in self.scratch_ports if p[0] not in held]
            self.snapshot_ports = [p for p in self.sampled_ports if p[0] not in self.context_free]
            self.held_ports = [p for p in self.scratch_ports if p[0] in held]
            self.scratch.SetContinuousState(np.arange(self.scratch.num_continuous_states(),
                                                      dtype=float))
            self.plant_slice = (self.scratch_plant.get_continuous_state_vector().CopyToVector()
                                .astype(int))
        self.root_ports = [(name, port, _subcontext(system, port, root))
                           for name, port in self.signals.items()]
        self.root_held = [p for p in self.root_ports if p[0] in held]

    # -- hooks -------------------------------------------------------------------------------------
    def on_jump(self, t, from_mode, to_mode, before, after, state=None):
        """Called by `HybridLeafSystem.record_jump` inside a reset (the root is still pre-jump)."""
        self.events.append((t, from_mode, to_mode))
        j = self.plant.jumps_of(self.plant_context) + self.jumps_since_step
        self.jumps_since_step += 1
        if state is not None:
            self.post_jump_state = np.array(state, dtype=float)
        pre = self._point(t, before, from_mode, j, self._eval(self.root_ports))
        self._add(pre)
        post = self._add(self._point(t, after, to_mode, j + 1, None))
        if post is not None:
            self.pending.append(post)

    def on_step(self, ctx, final=False):
        """Called after every step: the step's nodes, pending post-jump signals."""
        t = ctx.get_time()
        self.jumps_since_step = 0
        x = ctx.get_continuous_state_vector().CopyToVector()
        if not math.isfinite(x.sum()):
            # Stop at the first bad step: a reset or witness evaluated on NaN fails obscurely.
            raise FloatingPointError(
                f"the simulation produced a non-finite state at t = {t:.6g} s: "
                f"{np.asarray(self.plant.recorded_vector(self.plant_context)).tolist()}")
        arc = self._last_step(ctx, t, x) if self.tracking else None
        for chunk in self.pending:
            values = (self._eval(self.root_ports) if arc is None else
                      self._eval_state(arc[0], arc[2]))
            chunk[4] = {k: v.reshape(1, -1) for k, v in values.items()}
        self.pending = []
        if self.period is not None and arc is not None:
            self._grid_step(t, arc)
        if final or not self.chunks:
            self._add(self._point(t, self.plant.recorded_vector(self.plant_context),
                                  self.plant.mode_of(self.plant_context),
                                  self.plant.jumps_of(self.plant_context),
                                  self._eval(self.root_ports)))

    # -- during the run ----------------------------------------------------------------------------
    def _last_step(self, ctx, t, x):
        """(start, end, start state, end state, start slope, end slope, updated) of the step just
        taken, or None (no step).

        Also refreshes the scratch context (the discrete state of the step) when it is needed.
        """
        sim = self.simulator
        counters = (sim.get_num_unrestricted_updates(), sim.get_num_discrete_updates())
        due = self.pending or (self.period is not None and
                               self.t0 + self.next_index * self.period <= t)
        # The end slope is the integrator's last (cached) evaluation; the next step starts there.
        slope = self.system.EvalTimeDerivatives(ctx).CopyToVector() if self.period else None
        previous, self.end = self.end, (t, x, slope, counters)
        post, self.post_jump_state = self.post_jump_state, None
        if previous is None or previous[0] == t:
            return None
        start_x, start_slope = previous[1], previous[2]
        updated = previous[3] != counters
        if updated and post is not None:
            start_x = start_x.copy()
            start_x[self.plant_slice] = post
        sampling = self.period is not None
        if (due or (updated and sampling)) and self.scratch_counters != counters:
            # Without an update since the last copy only the time and the continuous state,
            # which every use sets, differ from the root's.
            self.scratch.SetTimeStateAndParametersFrom(self.root)
            self.scratch_counters = counters
        if updated and sampling:  # an update at the step's start may have changed the slope
            self.scratch.SetTime(previous[0])
            self.scratch.SetContinuousState(start_x)
            start_slope = self.system.EvalTimeDerivatives(self.scratch).CopyToVector()
            # Discrete updates alone that left the slope as it was (e.g. a filter sampling its
            # input) leave the flow smooth there: the steps may join.
            updated = previous[3][0] != counters[0] or not np.array_equal(start_slope,
                                                                          previous[2])
        if not (due or sampling):
            return None
        return previous[0], t, start_x, x, start_slope, slope, updated

    def _grid_step(self, t, arc):
        """Store the step's nodes, its grid indices and what its samples need from now: the held
        signals' values, the discrete state (a snapshot) for the signals that read it."""
        counters = self.end[3]
        if self.mode_cache is None or self.mode_cache[0] != counters:  # only updates change them
            self.mode_cache = (counters, self.plant.mode_of(self.plant_context),
                               self.plant.jumps_of(self.plant_context))
        mode, j = self.mode_cache[1:]
        first = self.next_index
        # The tolerance of `last` may admit a grid time a rounding error past t: clipped below.
        last = math.floor((t - self.t0) / self.period * (1 + 1e-12))
        inside = at_end = None
        if last >= first:
            self.next_index = last + 1
            first_time = min(self.t0 + self.period * first, t)
            last_time = min(self.t0 + self.period * last, t)
            if self.held_ports:
                inside, at_end = self._held_values(t, first_time, last_time)
            self._extend_run(first_time, last_time, j)
        snapshot = None
        if (last >= first and self.snapshot_ports) or not self.deferred:
            if self.snapshot is None or self.snapshot[0] != counters:
                self.snapshot = (counters, self.root.get_discrete_state().Clone(),
                                 self.root.get_abstract_state().Clone())
            snapshot = self.snapshot
        self.steps.append((*arc, mode, j, first, last, inside, at_end, snapshot))

    def _extend_run(self, first_time, last_time, j):
        """Add the step just stored to the open run of grid steps, or start one (without its
        first sample if that repeats the record's last (t, j))."""
        last = self.chunks[-1] if self.chunks else None
        if isinstance(last, _GridRun):
            last.stop, last.last = len(self.steps) + 1, (last_time, j)
            return
        repeat = last is not None and _last_row(last) == (first_time, j)
        self.chunks.append(_GridRun(len(self.steps), (last_time, j), repeat))

    def _held_values(self, t, first_time, last_time):
        """The held signals of the step's samples: inside the step their value after the last
        update (kept while no update happens), at its end the root context's; None where the
        step has no sample."""
        threshold = t - _AT_END * max(1.0, abs(t))
        inside = at_end = None
        if first_time < threshold:
            counters = self.end[3]
            if self.held_cache is None or self.held_cache[0] != counters:
                self.scratch.SetTime(float(first_time))  # (the scratch holds the step's end)
                self.held_cache = (counters, self._eval(self.held_ports))
            inside = self.held_cache[1]
        if last_time >= threshold:
            at_end = self._eval(self.root_held)
        return inside, at_end

    def _eval_state(self, t, x):
        self.scratch.SetTime(t)
        self.scratch.SetContinuousState(x)
        return self._eval(self.scratch_ports)

    @staticmethod
    def _eval(ports):
        return {name: np.array(port.Eval(sub), dtype=float).reshape(-1) for name, port, sub in ports}

    # -- storage -----------------------------------------------------------------------------------
    @staticmethod
    def _point(t, vector, mode, j, values):
        row = np.asarray(vector, dtype=float).reshape(1, -1)
        values = None if values is None else {k: v.reshape(1, -1) for k, v in values.items()}
        return [np.array([float(t)]), row, np.array([int(mode)]), np.array([int(j)]), values]

    def _add(self, chunk):
        """Append the point ``chunk`` unless it repeats the last (t, j); the stored chunk, or
        None. A repeated post-jump point still waiting for its signals takes the repeat's."""
        if self.chunks:
            last = self.chunks[-1]
            if _last_row(last) == (chunk[0][0], chunk[3][0]):
                waiting = [k for k, p in enumerate(self.pending) if p is last]
                if waiting and last[4] is None and chunk[4] is not None:
                    last[4] = chunk[4]
                    del self.pending[waiting[0]]
                return None
        self.chunks.append(chunk)
        return chunk

    # -- after the run -----------------------------------------------------------------------------
    def record(self) -> dict:
        """The record's fields (`drake_hoop.hybrid.HybridTrajectory`'s arguments)."""
        grid, parts = None, []
        for chunk in self.chunks:
            if isinstance(chunk, _GridRun):
                grid = grid or _GridSamples(self)  # (formed once, if there is a grid sample)
                chunk = grid.run(chunk)
            parts.append(chunk)
        # Every point has its signals by now: a post-jump point gets them at the next step.
        values = {name: np.concatenate([c[4][name] for c in parts]) for name in self.signals}
        return dict(t=np.concatenate([c[0] for c in parts]),
                    state=np.concatenate([c[1] for c in parts]),
                    mode=np.concatenate([c[2] for c in parts]).astype(int),
                    j=np.concatenate([c[3] for c in parts]).astype(int),
                    events=list(self.events), state_names=self.plant.state_names,
                    signals=values)


class _GridSamples:
    """All the grid samples of a `StepRecorder`'s steps, formed at once after the run.

    A step joins the previous one (quintic over both) when neither a jump nor an update that
    changed the slope happened between them, their arc (mode, jump counter) is the same and their
    lengths are alike; a step that does not join the previous one takes the quintic with the next
    if that one joins it, else its own cubic.
    """

    def __init__(self, recorder):
        r = self.recorder = recorder
        (start, end, start_x, end_x, start_slope, end_slope, updated, mode, j, first, last,
         self.inside, self.at_end, self.snapshots) = zip(*r.steps)
        a, b = np.array(start), np.array(end)
        xa, xb, da, db = (np.array(v) for v in (start_x, end_x, start_slope, end_slope))
        self.mode, self.j = np.array(mode), np.array(j)
        first, last = np.array(first), np.array(last)
        lengths = b - a
        joined = np.zeros(len(a), dtype=bool)
        joined[1:] = (~np.array(updated[1:], dtype=bool) & (self.mode[1:] == self.mode[:-1])
                      & (self.j[1:] == self.j[:-1]) & (b[:-1] == a[1:])
                      & ~(np.minimum(lengths[:-1], lengths[1:])
                          < _JOIN_RATIO * np.maximum(lengths[:-1], lengths[1:])))
        counts = np.maximum(last - first + 1, 0)
        self.offsets = np.concatenate([[0], np.cumsum(counts)])
        owner = self.owner = np.repeat(np.arange(len(a)), counts)
        index = first[owner] + (np.arange(len(owner)) - self.offsets[owner])
        # Clip the grid times that the tolerance of `last` admitted a rounding error past t.
        self.times = times = np.minimum(r.t0 + r.period * index, b[owner])
        # A step that does not join the previous one takes the next one's quintic if that joins
        # it (the plant's rows; the sampled signals keep the step's cubic).
        refined = ~joined & np.append(joined[1:], False)
        self.row_step = owner + refined[owner]  # the step whose discrete state forms the rows
        quintic, cubic = joined[owner] | refined[owner], ~joined[owner]
        base = owner[quintic] - joined[owner[quintic]]  # the quintic's first node's step
        own = owner[cubic]
        self.states = np.empty((len(owner), xa.shape[1]))
        self.states[quintic] = hermite(np.array([a[base], a[base + 1], b[base + 1]])[..., None],
                                       np.array([xa[base], xa[base + 1], xb[base + 1]]),
                                       np.array([da[base], da[base + 1], db[base + 1]]),
                                       times[quintic])
        cubic_states = hermite(np.array([a[own], b[own]])[..., None], np.array([xa[own], xb[own]]),
                               np.array([da[own], db[own]]), times[cubic])
        self.signal_states = self.states.copy()
        self.signal_states[cubic] = cubic_states
        self.states[cubic & ~quintic] = cubic_states[~quintic[cubic]]
        self.rows = self._plant_rows()
        self.values = self._signal_values(b) if r.signals else None

    def _plant_rows(self):
        """The plant's recorded vectors of the samples: per mode at once when they are a function
        of the state and the mode, else per run of steps in one discrete state."""
        r = self.recorder
        states = self.states if r.plant is r.system else self.states[:, r.plant_slice]
        parts = []
        if r.deferred:
            sample_modes, sample_jumps = self.mode[self.owner], self.j[self.owner]
            for mode in np.unique(sample_modes).tolist():
                group = np.flatnonzero(sample_modes == mode)
                r.plant.set_mode(r.scratch_plant, mode, int(sample_jumps[group[0]]))
                parts.append((group, r.plant.recorded_vectors(r.scratch_plant, self.times[group],
                                                              states[group])))
        else:
            for group in self._by_snapshot(self.row_step):
                parts.append((group, r.plant.recorded_vectors(r.scratch_plant, self.times[group],
                                                              states[group])))
        rows = None
        for group, part in parts:
            part = np.asarray(part, dtype=float).reshape(len(group), -1)
            if rows is None:
                rows = np.empty((len(states), part.shape[1]))
            rows[group] = part
        return rows

    def _by_snapshot(self, steps):
        """The sample indices of each run of samples whose ``steps`` share a snapshot, with the
        recorder's scratch context in that snapshot's discrete and abstract state."""
        scratch = self.recorder.scratch
        keys = np.array([id(self.snapshots[s]) for s in range(len(self.snapshots))])[steps]
        edges = np.flatnonzero(keys[1:] != keys[:-1]) + 1
        for group in np.split(np.arange(len(steps)), edges):
            if len(group):
                _, discrete, abstract = self.snapshots[steps[group[0]]]
                scratch.get_mutable_discrete_state().SetFrom(discrete)
                scratch.get_mutable_abstract_state().SetFrom(abstract)
                yield group

    def _signal_values(self, ends):
        """The signals of every sample: the held ones from the values stored per step, the
        sampled ones from the interpolated states (in their step's discrete state if they read
        it)."""
        r = self.recorder
        values = {}
        if r.held_ports:
            at_end = self.times >= (ends - _AT_END * np.maximum(1.0, np.abs(ends)))[self.owner]
            table = [v for pair in zip(self.inside, self.at_end) for v in pair]
            choice = 2 * self.owner + at_end
            for name, port, _ in r.held_ports:
                filler = np.zeros(port.size())  # (no sample takes it)
                values[name] = np.array([filler if v is None else v[name] for v in table])[choice]
        for name, port, sub in r.sampled_ports:
            if name in r.context_free:
                values[name] = self._formed(r.vectorised[name](None, self.signal_states))
                continue
            out = []
            for group in self._by_snapshot(self.owner):
                if name in r.vectorised:
                    rows = r.vectorised[name](r.scratch, self.signal_states[group])
                    out.append(self._formed(rows))
                    continue
                for t, x in zip(self.times[group].tolist(), self.signal_states[group]):
                    r.scratch.SetTime(t)
                    r.scratch.SetContinuousState(x)
                    out.append(np.array(port.Eval(sub), dtype=float).reshape(1, -1))
            values[name] = np.concatenate(out)
        return values

    def _formed(self, rows):
        return np.asarray(rows, dtype=float).reshape(len(rows), -1)

    def run(self, run):
        """The point-like chunk [t, rows, mode, j, signals] of the samples of ``run``."""
        lo, hi = self.offsets[run.start] + run.drop_first, self.offsets[run.stop]
        owner = self.owner[lo:hi]
        values = (None if self.values is None else
                  {name: v[lo:hi] for name, v in self.values.items()})
        return [self.times[lo:hi], self.rows[lo:hi], self.mode[owner], self.j[owner], values]


def _last_row(chunk):
    """(t, j) of the last sample of a point or a `_GridRun`."""
    if isinstance(chunk, _GridRun):
        return chunk.last
    return chunk[0][-1], chunk[3][-1]


def _subcontext(system, port, root):
    owner = port.get_system()
    return owner.GetMyContextFromRoot(root) if owner is not system else root
