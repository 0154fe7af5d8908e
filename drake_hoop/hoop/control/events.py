"""Disturbance and operator events of a live run, as data, and the plant that takes the pushes.

An event list is a list of dicts (a JSON array), each with a time ``t`` (s, finite, >= 0), a
``kind`` and that kind's one field (`EVENT_FIELDS`)::

    [{"t": 5.0, "kind": "push", "psi_dot": 2.0},
     {"t": 9.0, "kind": "latency", "seconds": 0.08},
     {"t": 12.0, "kind": "feedback", "on": false},
     {"t": 3.0, "kind": "period", "T_r": 0.3},
     {"t": 20.0, "kind": "stop"}]

- ``push``: an impulse to the ball's rate, psi_dot += ``psi_dot`` (rad/s).
- ``latency``: the feedback delay from then on, ``seconds`` in [0, `MAX_LATENCY`].
- ``feedback``: the controllers' feedback term on or off (``on``, a bool).
- ``period``: the juggler's reference period T_r (s, > 0).
- ``stop``: the run ends there.

`parse_events` validates a list and returns `Event` objects sorted by time. A loop acts on the
kinds it knows and rejects the others (`check_kinds`).

`PushableHoopPlant` is the `HoopPlant` with pushes: a periodic unrestricted update every
``check_period`` seconds applies the pushes that are due (scheduled with `schedule_push`), so a
push is a timed discrete event of the plant, applied at the first check at or after its time.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import EventStatus

from ...checks import check_finite_number, check_positive
from ..model.dynamics import leave_guard
from ..model.plant import HoopPlant, HoopState, Mode

__all__ = ["EVENT_FIELDS", "MAX_LATENCY", "Event", "parse_events", "check_kinds",
           "event_tick", "add_scheduled", "PushableHoopPlant", "DUE_TOLERANCE"]

#: Each kind's field (None: the kind has none).
EVENT_FIELDS = {"push": "psi_dot", "latency": "seconds", "feedback": "on", "period": "T_r",
                "stop": None}
#: The largest feedback delay an event may ask for, s.
MAX_LATENCY = 0.5
#: An event is due at a check when its time is at most this far after the check, s (the checks'
#: times are sums of floats).
DUE_TOLERANCE = 1e-9


@dataclasses.dataclass(frozen=True)
class Event:
    """One event of a run.

    Parameters
    ----------
    t : float
        When it takes effect, s.
    kind : str
        A key of `EVENT_FIELDS`.
    value : float, bool or None
        The kind's field: a float, a bool for ``feedback``, None for ``stop``.
    """

    t: float
    kind: str
    value: float | bool | None = None

    def to_dict(self) -> dict:
        """The event as the dict `parse_events` reads."""
        out = {"t": self.t, "kind": self.kind}
        field = EVENT_FIELDS[self.kind]
        if field is not None:
            out[field] = self.value
        return out


def _check_value(where: str, kind: str, value):
    field = EVENT_FIELDS[kind]
    name = f"{where}.{field}"
    if kind == "feedback":
        if not isinstance(value, (bool, np.bool_)):
            raise ValueError(f"{name} must be true or false, got {value!r}")
        return bool(value)
    if kind == "push":
        return check_finite_number(name, value)
    if kind == "period":
        return check_positive(name, value)
    seconds = check_positive(name, value, allow_zero=True)
    if seconds > MAX_LATENCY:
        raise ValueError(f"{name} must be at most {MAX_LATENCY} s, got {value!r}")
    return seconds


def parse_events(events) -> list[Event]:
    """Validate an event list (dicts, or `Event` objects) and return its events sorted by time.

    Parameters
    ----------
    events : sequence of dict or Event

    Returns
    -------
    list of Event
        Sorted by ``t``; events at the same time keep their order.

    Raises
    ------
    ValueError
        Naming the entry (``events[k]``) and what is wrong: not a dict, an unknown kind, a time
        that is not a finite number >= 0, a missing or unexpected field, a bad value.
    """
    if isinstance(events, (str, bytes, dict)) or not hasattr(events, "__iter__"):
        raise ValueError(f"events must be a list of events, got {events!r}")
    parsed = []
    for k, entry in enumerate(events):
        where = f"events[{k}]"
        if isinstance(entry, Event):
            entry = entry.to_dict()
        if not isinstance(entry, dict):
            raise ValueError(f"{where} must be a dict with t and kind, got {entry!r}")
        kind = entry.get("kind")
        if kind not in EVENT_FIELDS:
            raise ValueError(f"{where}.kind must be one of {sorted(EVENT_FIELDS)}, got {kind!r}")
        if "t" not in entry:
            raise ValueError(f"{where} ({kind}) has no time t")
        t = check_positive(f"{where}.t", entry["t"], allow_zero=True)
        field = EVENT_FIELDS[kind]
        allowed = {"t", "kind"} | ({field} if field else set())
        extra = sorted(set(entry) - allowed)
        if extra:
            raise ValueError(f"{where} ({kind}) has unexpected fields {extra}; a {kind} event "
                             f"has {sorted(allowed)}")
        if field is not None and field not in entry:
            raise ValueError(f"{where} ({kind}) has no field {field!r}")
        value = None if field is None else _check_value(where, kind, entry[field])
        parsed.append(Event(t, kind, value))
    return sorted(parsed, key=lambda event: event.t)


def check_kinds(events, kinds, loop: str) -> list[Event]:
    """`parse_events` of ``events``, with a `ValueError` for a kind ``loop`` does not act on.

    Parameters
    ----------
    events : sequence of dict or Event
    kinds : collection of str
        The kinds the loop knows.
    loop : str
        The loop's name, for the message.
    """
    parsed = parse_events(events)
    for event in parsed:
        if event.kind not in kinds:
            raise ValueError(f"the {loop} takes events of kinds {sorted(kinds)}, got a "
                             f"{event.kind!r} event at t = {event.t:g} s")
    return parsed


def event_tick(t: float, check_period: float) -> float:
    """The time of the first check (a multiple of ``check_period``) at or after ``t``, s.

    Parameters
    ----------
    t : float
    check_period : float
    """
    return math.ceil(t / check_period - 1e-6) * check_period


def add_scheduled(context, state_index, entry: tuple) -> None:
    """Add ``entry`` to the schedule kept in an abstract state of ``context``: a tuple of
    entries ``(t, ...)``, sorted (by time first).

    Parameters
    ----------
    context : Context
        The scheduling system's context.
    state_index : AbstractStateIndex
        The abstract state that holds the schedule.
    entry : tuple
        The new entry, its time (s) first.
    """
    index = int(state_index)
    pending = context.get_abstract_state(index).get_value()
    context.get_mutable_abstract_state(index).set_value(tuple(sorted((*pending, entry))))


class PushableHoopPlant(HoopPlant):
    """The `HoopPlant` with pushes: psi_dot += delta at scheduled times.

    A periodic unrestricted update every ``check_period`` s (from t = 0) applies the pushes that
    are due: rolling, psi_dot += delta (and if the release guard is then positive, nothing holds
    the ball and it takes off at once); in free fall the velocity gets r delta along the
    tangent, the same change of the polar rate. Each push is logged as a jump from the mode to
    itself (`HybridTrajectory.events` holds it as ``(t, mode, mode)``, the jump counter counts
    it). The pending pushes are abstract state (a tuple of (t, delta)).

    Ports: those of `HoopPlant`.

    Parameters
    ----------
    params : HoopParams, optional
    check_period : float
        Seconds between two checks for due pushes.
    """

    def __init__(self, params=None, check_period: float = 0.01):
        super().__init__(params)
        self.check_period = check_positive("check_period", check_period)
        self._pending = self.DeclareAbstractState(AbstractValue.Make(()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(self.check_period, 0.0, self._apply_pushes)

    def schedule_push(self, context, t: float, psi_dot: float) -> None:
        """Add a push of ``psi_dot`` rad/s at time ``t`` to the plant's ``context``.

        Parameters
        ----------
        context : Context
            The plant's context.
        t : float
            The time of the push, s (>= 0).
        psi_dot : float
            The push: the step of the ball's rate psi_dot, rad/s.
        """
        push = (check_positive("t", t, allow_zero=True), check_finite_number("psi_dot", psi_dot))
        add_scheduled(context, self._pending, push)

    def pending_pushes(self, context) -> tuple:
        """The pushes not yet applied, ((t, delta), ...)."""
        return context.get_abstract_state(int(self._pending)).get_value()

    def _apply_pushes(self, context, state):
        pending = context.get_abstract_state(int(self._pending)).get_value()
        now = context.get_time()
        due = [p for p in pending if p[0] <= now + DUE_TOLERANCE]
        if not due:
            return EventStatus.DidNothing()
        state.get_mutable_abstract_state(int(self._pending)).set_value(
            tuple(p for p in pending if p[0] > now + DUE_TOLERANCE))
        delta = sum(p[1] for p in due)
        mode = Mode(self.mode_of(context))
        s = HoopState(context.get_continuous_state_vector().CopyToVector())
        before = self.output_vector(context)
        if mode is Mode.FREE:
            s.vx, s.vy = s.vx - s.py * delta, s.vy + s.px * delta  # r delta along the tangent
        else:
            s.psi_dot = s.psi_dot + delta
        jumps = self._write(context, state, s, mode, mode, before)
        if mode is not Mode.FREE and leave_guard(s.psi, s.psi_dot, self.coeffs[mode]) > 0:
            again = self._takeoff_state(s, mode)
            state.get_mutable_continuous_state().SetFromVector(again[:])
            self.write_mode(state, Mode.FREE, jumps + 1)
            self.record_jump(now, mode, Mode.FREE, self._output_of(s, mode),
                             self._output_of(again, Mode.FREE), state)
        return EventStatus.Succeeded()
