"""The stroke-respecting piston reference of the juggler's tracking controller: a plan of
polynomial segments that meets the virtual piston's impact condition inside the stroke, its
evaluation, and the paper's ramp and clipped ramp as plans of the same form.

Piston reference (not in the paper; docs/modelling.md, "Juggler choices"). The paper's virtual piston is the ramp
``z1(t) = z1* + z2* (t - T0)`` of (11)-(13); it starts several centimetres below the impact height,
far outside the +-10 mm stroke. The controller keeps z (it is the paper's state and an output) but by
default the piston tracks a *planned* reference that meets the same impact condition
``(p, p_dot)(T_n) = (r1*, z2*) = (z1(T_n), z2(T_n))`` inside the stroke:

1. ``brake``: from the post-impact piston state, a constant deceleration to rest;
2. ``reposition``: a cubic with zero end speeds to a parking point behind the impact height;
3. ``strike``: a constant acceleration from rest up to the speed z2*;
4. ``cruise``: constant speed z2* through r1* at T_n, a few milliseconds on each side, so that a ball
   a little early or late meets the piston at the planned speed;
5. ``follow_through``: a constant deceleration to rest inside the stroke;
6. ``hold``.

Every segment stays inside the stroke less a margin. Policies ``"ramp"`` (the paper literally) and
``"clipped_ramp"`` (the ramp clipped to the stroke) are kept for comparison.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "POLICIES",
    "N_SEGMENTS",
    "plan_piston_reference",
    "ramp_plan",
    "clipped_ramp_plan",
    "hold_plan",
    "evaluate_plan",
    "plan_rows",
    "evaluate_rows",
]

POLICIES = ("planned", "clipped_ramp", "ramp")
#: Segments of a piston plan; a plan is an array (N_SEGMENTS, 5) of rows [t_start, c0, c1, c2, c3]
#: holding ``p(t) = c0 + c1 s + c2 s^2 + c3 s^3`` with ``s = t - t_start`` until the next row's start.
N_SEGMENTS = 7
_UNUSED = 1e30


def _plan(rows) -> np.ndarray:
    out = np.zeros((N_SEGMENTS, 5))
    out[:, 0] = _UNUSED
    for i, row in enumerate(rows):
        out[i] = row
    return out


def hold_plan(position: float, t: float = -_UNUSED) -> np.ndarray:
    """A plan that holds the piston at ``position`` (m) from time ``t``.

    Parameters
    ----------
    position : float
        The held piston position, m.
    t : float
        Start of the hold, s (from the start of time by default).
    """
    return _plan([[t, position, 0.0, 0.0, 0.0]])


def ramp_plan(t0: float, z1: float, z2: float) -> np.ndarray:
    """The paper's virtual piston (11): ``z1 + z2 (t - t0)``.

    Parameters
    ----------
    t0 : float
        The ramp's start (the impact), s.
    z1, z2 : float
        The virtual piston's position (m) and speed (m/s) at ``t0``.
    """
    return _plan([[t0, z1, z2, 0.0, 0.0]])


def clipped_ramp_plan(t0: float, z1: float, z2: float, lower: float, upper: float) -> np.ndarray:
    """The ramp of `ramp_plan` clipped to ``[lower, upper]`` as segments: held at the end it starts
    behind until it enters the range, the ramp, then held at the far end once it leaves.

    Parameters
    ----------
    t0, z1, z2 : float
        The ramp of `ramp_plan`: its start (s), position (m) and speed (m/s) there.
    lower, upper : float
        The allowed range (the stroke less a margin), m.
    """
    if z2 == 0:
        return hold_plan(min(max(z1, lower), upper), t0)
    first, last = (lower, upper) if z2 > 0 else (upper, lower)
    enter, leave = t0 + (first - z1) / z2, t0 + (last - z1) / z2
    rows = []
    if enter > t0:
        rows += [[t0, first, 0.0, 0.0, 0.0], [enter, first, z2, 0.0, 0.0]]
    elif leave > t0:
        rows.append([t0, z1, z2, 0.0, 0.0])
    rows.append([max(leave, t0), last, 0.0, 0.0, 0.0])
    return _plan(rows)


def _hermite(t0, p0, v0, p1, v1, duration):
    d = duration
    delta = p1 - p0
    return [t0, p0, v0, (3 * delta - (2 * v0 + v1) * d) / d**2, (-2 * delta + (v0 + v1) * d) / d**3]


def plan_piston_reference(t0: float, p0: float, v0: float, t_hit: float, p_hit: float, v_hit: float,
                          lower: float, upper: float, max_cruise: float = 6e-3) -> np.ndarray:
    """Plan a piston reference inside ``[lower, upper]`` that is at ``(p_hit, v_hit)`` at ``t_hit``.

    Segments brake / reposition / strike / follow-through / hold (module docstring). The strike uses
    at most the room behind the impact point and at most 40 % of the time available, the brake at most
    30 %; when the time is too short for that a single cubic joins the two states directly.

    Parameters
    ----------
    t0 : float
        Planning time (the impact), s.
    p0, v0 : float
        Piston reference state at ``t0`` (m, m/s).
    t_hit : float
        Planned impact time T_n, s (> t0).
    p_hit, v_hit : float
        Required piston state at T_n: (z1(T_n), z2(T_n)) = (r1*, z2*) of (13)-(14).
    lower, upper : float
        Allowed range (the stroke less a margin), m; ``lower < p_hit < upper``.
    max_cruise : float
        Longest stretch of constant speed v_hit before and after T_n, s (less if the room is short).

    Returns
    -------
    ndarray, shape (N_SEGMENTS, 5)
    """
    vals = dict(t0=t0, p0=p0, v0=v0, t_hit=t_hit, p_hit=p_hit, v_hit=v_hit)
    for k, v in vals.items():
        if not math.isfinite(v):
            raise ValueError(f"plan_piston_reference: {k} must be finite, got {v!r}")
    if not lower < p_hit < upper:
        raise ValueError(f"plan_piston_reference: p_hit = {p_hit!r} must be inside ({lower}, {upper})")
    if not t_hit > t0:
        raise ValueError(f"plan_piston_reference: t_hit = {t_hit!r} must be after t0 = {t0!r}")
    p0 = min(max(p0, lower), upper)
    span = t_hit - t0
    side = 1.0 if v_hit >= 0 else -1.0
    speed = abs(v_hit)
    room_behind = (p_hit - lower) if side > 0 else (upper - p_hit)
    room_after = max((upper - p_hit) if side > 0 else (p_hit - lower), 1e-6)
    # Cruise at v_hit on both sides of T_n: a ball a little early or late meets the piston at the
    # planned speed (no acceleration reverses at the impact).
    cruise = 0.0
    if speed > 0:
        cruise = min(max_cruise, 0.3 * room_behind / speed, 0.3 * room_after / speed, 0.1 * span)
    # Strike: from rest at park with constant acceleration side A3 up to the cruise.
    d3 = min(room_behind - speed * cruise, 0.5 * speed * 0.4 * span)
    tau3 = 2.0 * d3 / speed if speed > 0 else 0.0
    park = p_hit - side * (d3 + speed * cruise)
    # Brake: constant deceleration to rest within the room ahead and 30 % of the time.
    if abs(v0) > 0:
        room_ahead = max((upper - p0) if v0 > 0 else (p0 - lower), 1e-6)
        dec = max(v0 * v0 / (2.0 * room_ahead), abs(v0) / (0.3 * span))
        tau1 = abs(v0) / dec
    else:
        dec, tau1 = 0.0, 0.0
    p1 = p0 + 0.5 * v0 * tau1
    tau2 = span - tau1 - tau3 - cruise
    rows = []
    if tau2 >= 0.1 * span:
        if tau1 > 0:
            rows.append([t0, p0, v0, -0.5 * math.copysign(dec, v0), 0.0])
        rows.append(_hermite(t0 + tau1, p1, 0.0, park, 0.0, tau2))
        if tau3 > 0:
            rows.append([t_hit - cruise - tau3, park, 0.0, 0.5 * side * speed / tau3, 0.0])
        if cruise > 0:
            rows.append([t_hit - cruise, p_hit - v_hit * cruise, v_hit, 0.0, 0.0])
    else:
        cruise = 0.0
        rows.append(_hermite(t0, p0, v0, p_hit, v_hit, span))
    # Follow-through: decelerate to rest within the room ahead of the impact point.
    if speed > 0:
        t_end = t_hit + cruise
        left = room_after - speed * cruise
        dec4 = speed * speed / (2.0 * left)
        tau4 = speed / dec4
        rows.append([t_end, p_hit + v_hit * cruise, v_hit, -0.5 * side * dec4, 0.0])
        rows.append([t_end + tau4, p_hit + side * room_after, 0.0, 0.0, 0.0])
    else:
        rows.append([t_hit, p_hit, 0.0, 0.0, 0.0])
    return _plan(rows)


def plan_rows(plan) -> tuple:
    """The used rows of a plan as tuples of floats (for `evaluate_rows`)."""
    rows = np.asarray(plan, dtype=float).reshape(N_SEGMENTS, 5)
    return tuple(tuple(float(v) for v in row) for row in rows if row[0] < _UNUSED)


def evaluate_rows(rows: tuple, t: float, lower: float | None = None,
                  upper: float | None = None) -> tuple:
    """`evaluate_plan` on the rows of `plan_rows`: ``(p, p_dot, p_ddot)`` at ``t``.

    Parameters
    ----------
    rows : tuple
        The used rows of a plan (`plan_rows`).
    t : float
        Time, s.
    lower, upper : float, optional
        Clip the position to this range, m (as `evaluate_plan` does).
    """
    row = rows[0]
    for candidate in rows[1:]:
        if candidate[0] <= t:
            row = candidate
    t_start, c0, c1, c2, c3 = row
    s = t - t_start if t_start > -_UNUSED else 0.0
    p = c0 + s * (c1 + s * (c2 + s * c3))
    if lower is not None and p < lower:
        return lower, 0.0, 0.0
    if upper is not None and p > upper:
        return upper, 0.0, 0.0
    return p, c1 + s * (2 * c2 + 3 * c3 * s), 2 * c2 + 6 * c3 * s


def evaluate_plan(plan: np.ndarray, t: float, lower: float | None = None,
                  upper: float | None = None) -> np.ndarray:
    """Position, velocity and acceleration ``[p, p_dot, p_ddot]`` of a plan at time ``t``.

    With ``lower``/``upper`` the position is clipped to that range (velocity and acceleration are then
    zero): the ``clipped_ramp`` policy, and a last safety net for the planned one.

    Parameters
    ----------
    plan : ndarray (N_SEGMENTS, 5)
        The plan's rows [t_start, c0, c1, c2, c3].
    t : float
        Time, s.
    lower, upper : float, optional
        Clip the position to this range, m.
    """
    plan = np.asarray(plan).reshape(N_SEGMENTS, 5)
    i = 0
    for k in range(1, N_SEGMENTS):
        if plan[k, 0] <= t:
            i = k
    t_start, c0, c1, c2, c3 = plan[i]
    s = t - t_start if t_start > -_UNUSED else 0.0
    p = c0 + s * (c1 + s * (c2 + s * c3))
    v = c1 + s * (2 * c2 + 3 * c3 * s)
    a = 2 * c2 + 6 * c3 * s
    if lower is not None and p < lower:
        return np.array([lower, 0.0, 0.0])
    if upper is not None and p > upper:
        return np.array([upper, 0.0, 0.0])
    return np.array([p, v, a])
