"""Validators shared by every layer: one function per rule, one message style.

Each returns the checked value (converted where the rule says so) or raises a `ValueError` that
names the argument, the bad value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = [
    "check_finite_vector",
    "check_positive",
    "check_integer",
    "check_probability",
    "check_choice",
    "coerce_float_fields",
]


def check_finite_vector(name: str, value, size: int | None = None) -> np.ndarray:
    """Return ``value`` as a float vector, or raise a `ValueError` naming what is wrong.

    Parameters
    ----------
    name : str
        The argument's name, used in the message.
    value : array_like
        The value to check.
    size : int, optional
        The required length.
    """
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a vector of numbers, got {value!r}") from None
    if size is not None and arr.size != size:
        raise ValueError(f"{name} must have {size} entries, got {arr.size}: {value!r}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def check_positive(name: str, value, allow_zero: bool = False) -> float:
    """Return ``value`` as a float if it is finite and positive (or zero), else raise `ValueError`."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    ok = math.isfinite(v) and (v >= 0.0 if allow_zero else v > 0.0)
    if not ok:
        rule = "finite and >= 0" if allow_zero else "finite and > 0"
        raise ValueError(f"{name} must be {rule}, got {value!r}")
    return v


def check_integer(name: str, value, minimum: int = 0) -> int:
    """Return ``value`` as an int if it is an integer >= ``minimum`` (not a bool), else raise
    `ValueError`."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def check_probability(name: str, value) -> float:
    """Return ``value`` as a float if it is a probability in [0, 1), else raise `ValueError`."""
    try:
        p = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number in [0, 1), got {value!r}") from None
    if not (0.0 <= p < 1.0):
        raise ValueError(f"{name} must be in [0, 1), got {value!r}")
    return p


def check_choice(name: str, value, allowed) -> str:
    """Return ``value`` if it is one of the strings ``allowed``, else raise `ValueError`."""
    allowed = tuple(allowed)
    if not isinstance(value, str) or value not in allowed:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, allowed))}, got {value!r}")
    return value


def coerce_float_fields(params) -> None:
    """Make every field of a frozen parameter dataclass a finite float, or raise `ValueError`.

    The message names the class, the field and the value, e.g. ``HoopParams.Ro must be finite``.
    Range rules (positivity and the like) stay with each class.
    """
    owner = type(params).__name__
    for f in dataclasses.fields(params):
        value = getattr(params, f.name)
        try:
            if isinstance(value, bool):
                raise TypeError
            v = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"{owner}.{f.name} must be a number, got {value!r}") from None
        if not math.isfinite(v):
            raise ValueError(f"{owner}.{f.name} must be finite, got {value!r}")
        object.__setattr__(params, f.name, v)
