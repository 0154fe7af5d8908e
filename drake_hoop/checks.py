"""Validators shared by every layer: one function per rule, one message style.

Each returns the checked value (converted where the rule says so) or raises a `ValueError` that
names the argument, the bad value and what is allowed. Nothing is coerced silently: a string is
not a number, a bool is neither a number nor an integer, ``"no"`` is not a bool, and a complex
value is not a real one.

Every count, size and duration of the public API has an upper bound, checked before the work
starts: `check_integer`'s ``maximum`` for counts (e.g. `MAX_SAMPLES`, `MAX_ITERATIONS`), and
`check_duration` for simulated times (at most `MAX_SIMULATED_TIME`). On the command line a number
is read by `parse_real` / `parse_integer`: plain decimal words, no underscores (Python's ``1_0``).
"""

from __future__ import annotations

import dataclasses
import math
import numbers

import numpy as np

__all__ = [
    "MAX_GRID",
    "MAX_ITERATIONS",
    "MAX_PERIODS",
    "MAX_SAMPLES",
    "MAX_SIMULATED_TIME",
    "check_bool",
    "check_choice",
    "check_cost_weight",
    "check_duration",
    "check_finite_number",
    "check_finite_vector",
    "check_instance",
    "check_instance_or_default",
    "check_integer",
    "check_matrix",
    "check_positive",
    "check_probability",
    "check_sign",
    "coerce_float_fields",
    "parse_integer",
    "parse_real",
]

#: Upper bound of a simulated duration, s (an hour: the rig's tasks last seconds, the juggler's
#: longest run a few minutes).
MAX_SIMULATED_TIME = 3600.0
#: Upper bound of a count of simulated samples or runs (each a simulation of seconds).
MAX_SAMPLES = 10_000
#: Upper bound of a count of search or bisection iterations.
MAX_ITERATIONS = 1_000
#: Upper bound of the points of a grid (a slice, a time grid).
MAX_GRID = 100_000
#: Upper bound of a count of periods to simulate (the juggler's).
MAX_PERIODS = 10_000


def _real(name: str, value, what: str = "a number") -> float:
    """``value`` as a float if it is a real number (not a bool, string or complex)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be {what}, got {value!r}")
    return float(value)


def check_finite_number(name: str, value) -> float:
    """Return ``value`` as a float if it is a finite real number, else raise `ValueError`.

    Parameters
    ----------
    name : str
        The value's name, used in the error message.
    value : object
        The value to check: a real number (int, float or numpy scalar; not a bool).
    """
    v = _real(name, value, "a finite number")
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


def check_finite_vector(name: str, value, size: int | None = None) -> np.ndarray:
    """Return ``value`` as a float vector, or raise a `ValueError` naming what is wrong.

    Parameters
    ----------
    name, value : str, array_like
        As in `check_finite_number`, with ``value`` real numbers only (no strings, bools or
        complex values).
    size : int, optional
        The required length.
    """
    arr = _real_array(name, value, "a vector of numbers").reshape(-1)
    if size is not None and arr.size != size:
        raise ValueError(f"{name} must have {size} entries, got {arr.size}: {value!r}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def _real_array(name: str, value, what: str) -> np.ndarray:
    """``value`` as a float array if every entry is a real number (no strings, bools or complex)."""
    try:
        raw = np.asarray(value, dtype=object)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {what}, got {value!r}") from None
    if any(isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real)
           for v in raw.reshape(-1)):
        raise ValueError(f"{name} must be {what}, got {value!r}")
    return raw.astype(float)


def check_matrix(name: str, value, size: int) -> np.ndarray:
    """Return ``value`` as a finite ``size`` x ``size`` float matrix (a 1 x 1 one also from a
    number), else raise `ValueError`.

    Parameters
    ----------
    name, value : str, array_like
        As in `check_finite_number`, with ``value`` the matrix; a single number is accepted
        when ``size`` is 1.
    size : int
        The number of rows and columns required.
    """
    matrix = _real_array(name, value, f"a {size}x{size} matrix of numbers")
    if size == 1 and matrix.size == 1:
        matrix = matrix.reshape(1, 1)
    if matrix.shape != (size, size):
        raise ValueError(f"{name} must be {size}x{size}, got shape {matrix.shape}")
    if not np.all(np.isfinite(matrix)):
        raise ValueError(f"{name} must be finite, got {matrix.tolist()}")
    return matrix


def check_cost_weight(name: str, value, size: int, definite: bool = False) -> np.ndarray:
    """Return ``value`` as a symmetric ``size`` x ``size`` cost weight, positive semidefinite (or,
    with ``definite``, positive definite), else raise `ValueError`.

    A Riccati solver given an indefinite Q or an R <= 0 may end the process instead of raising,
    so the LQR designs check their weights with this first.

    Parameters
    ----------
    name, value : str, array_like
        The weight's name (e.g. ``"Q"``) for the error message, and the weight matrix; a
        single number is accepted when ``size`` is 1.
    size : int
        The number of rows and columns required.
    definite : bool, optional
        Require positive definite (every eigenvalue > 0), as for an input weight R; by default
        (False) positive semidefinite is enough. Symmetry is checked to an absolute tolerance of
        ``1e-12`` times the largest entry (at least 1).
    """
    matrix = check_matrix(name, value, size)
    scale = max(1.0, float(np.max(np.abs(matrix))))
    if not np.allclose(matrix, matrix.T, rtol=0.0, atol=1e-12 * scale):
        raise ValueError(f"{name} must be symmetric, got {matrix.tolist()}")
    lowest = float(np.min(np.linalg.eigvalsh(0.5 * (matrix + matrix.T))))
    if definite and lowest <= 0.0:
        raise ValueError(f"{name} must be positive definite (every eigenvalue > 0), got "
                         f"{matrix.tolist()} with smallest eigenvalue {lowest:.3g}")
    if lowest < -1e-12 * scale:
        raise ValueError(f"{name} must be positive semidefinite (every eigenvalue >= 0), got "
                         f"{matrix.tolist()} with smallest eigenvalue {lowest:.3g}")
    return matrix


def check_positive(name: str, value, allow_zero: bool = False) -> float:
    """Return ``value`` as a float if it is finite and positive (or zero), else raise `ValueError`.

    Parameters
    ----------
    name, value : str, object
        As in `check_finite_number`, with ``value`` a real number (not a bool).
    allow_zero : bool, optional
        Accept 0 too (the rule ``>= 0`` instead of ``> 0``); False by default.
    """
    rule = "finite and >= 0" if allow_zero else "finite and > 0"
    v = _real(name, value, f"a number, {rule}")
    if not (math.isfinite(v) and (v >= 0.0 if allow_zero else v > 0.0)):
        raise ValueError(f"{name} must be {rule}, got {value!r}")
    return v


def check_probability(name: str, value) -> float:
    """Return ``value`` as a float if it is a probability in [0, 1), else raise `ValueError`.

    Parameters
    ----------
    name, value : str, object
        As in `check_finite_number`, with ``value`` a real number in [0, 1) (not a bool).
    """
    p = _real(name, value, "a number in [0, 1)")
    if not (0.0 <= p < 1.0):
        raise ValueError(f"{name} must be in [0, 1), got {value!r}")
    return p


def check_integer(name: str, value, minimum: int = 0, maximum: int | None = None) -> int:
    """Return ``value`` as an int if it is an integer in [``minimum``, ``maximum``] (not a bool),
    else raise `ValueError`.

    Parameters
    ----------
    name, value : str, object
        As in `check_finite_number`, with ``value`` an int or numpy integer (a bool or a float
        such as 2.0 is refused).
    minimum : int, optional
        The smallest allowed value; 0 by default.
    maximum : int or None, optional
        The largest allowed value; None (the default) means no upper bound.
    """
    allowed = f"an integer >= {minimum}" if maximum is None else f"an integer in [{minimum}, {maximum}]"
    if (isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer))
            or value < minimum or (maximum is not None and value > maximum)):
        raise ValueError(f"{name} must be {allowed}, got {value!r}")
    return int(value)


def check_duration(name: str, value, maximum: float = MAX_SIMULATED_TIME,
                   allow_zero: bool = False) -> float:
    """Return ``value`` as a float if it is a duration in (0, ``maximum``] (or [0, ...] with
    ``allow_zero``), s, else raise `ValueError`.

    Parameters
    ----------
    name, value : str, float
        As in `check_finite_number`, with ``value`` the duration, s.
    maximum : float
        Its upper bound (`MAX_SIMULATED_TIME` by default).
    allow_zero : bool
        Whether 0 is allowed.
    """
    maximum = check_positive("maximum", maximum)
    v = check_positive(name, value, allow_zero=allow_zero)
    if v > maximum:
        raise ValueError(f"{name} must be <= {maximum:g} s, got {value!r}")
    return v


def parse_real(text: str) -> float:
    """A command-line word as a float: decimal or scientific notation (``inf`` and ``nan`` too,
    for the caller's range check to refuse); underscores (Python's ``1_0``) and non-ASCII digits
    raise `ValueError`."""
    if not isinstance(text, str) or "_" in text or not text.isascii():
        raise ValueError(f"expected a number, got {text!r}")
    return float(text)


def parse_integer(text: str) -> int:
    """A command-line word as an int: an optional sign and ASCII digits only (no underscores, no
    ``1e3``); else `ValueError`."""
    word = text.strip() if isinstance(text, str) else ""
    digits = word[1:] if word[:1] in "+-" else word
    if not (digits.isascii() and digits.isdigit()):
        raise ValueError(f"expected an integer, got {text!r}")
    return int(word)


def check_bool(name: str, value) -> bool:
    """Return ``value`` if it is a bool (numpy's too), else raise `ValueError` ("no" is not a bool).

    Parameters
    ----------
    name, value : str, object
        As in `check_finite_number`, with ``value`` a Python or numpy bool.
    """
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def check_choice(name: str, value, choices):
    """Return ``value`` if it is one of ``choices`` (same type too), else raise `ValueError`.

    Parameters
    ----------
    name, value : str, object
        The name for the error message, and the value to check.
    choices : iterable
        The allowed values; ``value`` must equal one of them and have the same type.
    """
    # True is not the choice 1, and 1.0 is not "1".
    if not any(type(value) is type(c) and value == c for c in choices):
        raise ValueError(f"{name} must be one of {tuple(choices)}, got {value!r}")
    return value


def check_instance(name: str, value, types, allowed: str):
    """Return ``value`` if it is an instance of ``types``, else raise `ValueError` saying that
    ``name`` must be ``allowed`` (e.g. "a RigConfig").

    Parameters
    ----------
    name, value : str, object
        As in `check_choice`: the name for the message and the value to check.
    types : type or tuple of type
        The allowed types, as for `isinstance`.
    allowed : str
        What ``name`` must be, in words, for the error message (e.g. ``"a RigConfig"``).
    """
    if not isinstance(value, types):
        raise ValueError(f"{name} must be {allowed}, got {value!r}")
    return value


def check_instance_or_default(name: str, value, cls):
    """Return ``cls()`` if ``value`` is None, ``value`` if it is a ``cls``, else raise `ValueError`
    (a string or a look-alike object is not a parameter set).

    Parameters
    ----------
    name, value : str, object or None
        As in `check_instance`; a None ``value`` stands for the default ``cls()``.
    cls : type
        The required class; it must be constructible without arguments.
    """
    return cls() if value is None else check_instance(name, value, cls, f"a {cls.__name__}")


def check_sign(name: str, value) -> int:
    """Return ``value`` as an int if it is the integer +1 or -1, else raise `ValueError`.

    Parameters
    ----------
    name, value : str, int
        As in `check_finite_number`, with ``value`` a direction: +1 or -1 (not a bool, not
        ``1.0``).
    """
    if (isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer))
            or value not in (1, -1)):
        raise ValueError(f"{name} must be +1 or -1, got {value!r} (an integer)")
    return int(value)


def coerce_float_fields(params, optional: tuple = ()) -> None:
    """Make every field of a frozen parameter dataclass a finite float, or raise `ValueError`.

    The message names the class, the field and the value, e.g. ``HoopParams.Ro must be a finite
    number``. Fields named in ``optional`` may also be None. Range rules (positivity and the like)
    stay with each class.

    Parameters
    ----------
    params : dataclass instance
        The frozen parameter dataclass whose fields are checked and replaced in place (with
        `object.__setattr__`) by floats.
    optional : tuple of str, optional
        Names of fields that may also be None; empty by default.
    """
    owner = type(params).__name__
    for f in dataclasses.fields(params):
        value = getattr(params, f.name)
        if value is None and f.name in optional:
            continue
        object.__setattr__(params, f.name, check_finite_number(f"{owner}.{f.name}", value))
