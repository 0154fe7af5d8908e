"""Plans as plain picklable data, for the campaign's worker processes.

Drake trajectories do not pickle, so a plan travels to the workers as its knot data
(`portable_plan`) and is rebuilt there (`restore_plan`).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

__all__ = ["portable_plan", "restore_plan"]


def portable_plan(value):
    """A plan (or any value holding trajectories) as plain picklable data: Drake trajectories do
    not pickle. `restore_plan` inverts it."""
    if isinstance(value, PiecewisePolynomial):
        breaks = np.array(value.get_segment_times())
        degree = max(value.getSegmentPolynomialDegree(i) for i in range(value.get_number_of_segments()))
        values = np.hstack([value.value(t) for t in breaks])
        if degree <= 1:
            return ("__pp_foh__", breaks, values)
        if degree == 3:
            slopes = np.hstack([value.derivative(1).value(t) for t in breaks])
            return ("__pp_hermite__", breaks, values, slopes)
        raise TypeError(f"cannot ship a PiecewisePolynomial of degree {degree}")
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        fields = {}
        for f in dataclasses.fields(value):
            v = getattr(value, f.name)
            fields[f.name] = None if f.name == "model" else portable_plan(v)
        return ("__dataclass__", type(value), fields)
    if isinstance(value, dict):
        return {k: portable_plan(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)) and not isinstance(value, str):
        return type(value)(portable_plan(v) for v in value)
    return value


def restore_plan(value):
    """The value `portable_plan` made, with its trajectories rebuilt."""
    if isinstance(value, tuple) and value and isinstance(value[0], str):
        tag = value[0]
        if tag == "__pp_foh__":
            return PiecewisePolynomial.FirstOrderHold(value[1], value[2])
        if tag == "__pp_hermite__":
            return PiecewisePolynomial.CubicHermite(value[1], value[2], value[3])
        if tag == "__dataclass__":
            cls, fields = value[1], value[2]
            return cls(**{k: restore_plan(v) for k, v in fields.items()})
    if isinstance(value, dict):
        return {k: restore_plan(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)) and not isinstance(value, str):
        return type(value)(restore_plan(v) for v in value)
    return value
