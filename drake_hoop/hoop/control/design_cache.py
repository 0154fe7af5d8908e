"""The process's cache of controller designs: a design (a TVLQR along a plan, the drive balance
LQR) is solved once per process for the same data, and every call gets its own copy.
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["DESIGN_CACHE_SIZE", "clear_design_cache", "plan_key", "remembered", "cached_design"]

#: Designs the cache keeps (TVLQR and drive balance; the oldest is forgotten first).
DESIGN_CACHE_SIZE = 16
_DESIGNS: dict = {}


def clear_design_cache() -> None:
    """Forget every cached design (TVLQR and drive balance)."""
    _DESIGNS.clear()


def plan_key(plan) -> tuple:
    """Hashable data of a plan: its parameters, Tf and its trajectories sampled at their breaks
    and segment midpoints (plans are copied from the planner's cache, so identity is no key)."""
    key = [plan.params, float(plan.Tf)]
    for trajectory in (plan.x_traj, plan.u_traj):
        breaks = np.asarray(trajectory.get_segment_times())
        times = np.concatenate([breaks, 0.5 * (breaks[:-1] + breaks[1:])])
        key.append(times.tobytes() + np.asarray(trajectory.vector_values(times)).tobytes())
    return tuple(key)


def remembered(key, solve):
    """The design for ``key``, computed by ``solve()`` once per process.

    Parameters
    ----------
    key : hashable
        The design's data (its kind, `plan_key` of its plan, its weights, ...).
    solve : callable
        ``solve()`` computes the design.
    """
    if key not in _DESIGNS:
        _DESIGNS[key] = solve()
        while len(_DESIGNS) > DESIGN_CACHE_SIZE:
            del _DESIGNS[next(iter(_DESIGNS))]
    return _DESIGNS[key]


def cached_design(key, plan, solve):
    """The design for ``key`` (computed by ``solve()`` once), as a new `TvlqrDesign` of ``plan``
    (the trajectories are shared: designs are never modified in place, only replaced).

    Parameters
    ----------
    key : hashable
        The design's data, as for `remembered`.
    plan : PlannedTrajectory
        The plan the returned design is of.
    solve : callable
        ``solve()`` computes the design.
    """
    return dataclasses.replace(remembered(key, solve), plan=plan)
