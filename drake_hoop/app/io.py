"""Output files of the app layer: one JSON writer, atomic writes, output folders, quick mode.

Every file a command writes goes through `atomic_write`: the content goes to a temporary file in
the same folder, which is renamed over the target only once it is complete. An interrupted run or a
full disk therefore leaves the previous file as it was, never a truncated one.
"""

from __future__ import annotations

import contextlib
import dataclasses
import enum
import json
import math
import os
import pathlib
import tempfile

import numpy as np

__all__ = [
    "QUICK_ENV",
    "atomic_write",
    "jsonable",
    "output_dir",
    "quick_mode",
    "save_figure",
    "save_npz",
    "write_json",
    "write_text",
]

#: The environment variable that asks for short settings (notebooks, tests, ``demo --quick``).
QUICK_ENV = "DRAKE_HOOP_QUICK"


def quick_mode(flag: bool = False) -> bool:
    """True when ``flag`` is set or ``DRAKE_HOOP_QUICK`` holds anything but ``""`` or ``"0"``."""
    return bool(flag) or os.environ.get(QUICK_ENV, "") not in ("", "0")


def output_dir(path) -> pathlib.Path:
    """Create (if needed) and return the output folder ``path``.

    Raises
    ------
    ValueError
        If ``path`` is empty, exists and is not a folder, or cannot be created (the message names
        the path and the reason).
    """
    if path is None or str(path) == "":
        raise ValueError("--out must name a folder, got an empty path")
    out = pathlib.Path(path)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {str(out)!r} exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ValueError(f"--out {str(out)!r} cannot be created: {err.strerror or err}") from None
    if not os.access(out, os.W_OK):
        raise ValueError(f"--out {str(out)!r} is not writable")
    return out


@contextlib.contextmanager
def atomic_write(path, mode: str = "wb"):
    """Open a temporary file beside ``path``; rename it to ``path`` when the block succeeds.

    Examples
    --------
    >>> with atomic_write("out/run.json", "w") as f:  # doctest: +SKIP
    ...     f.write("{}")
    """
    path = pathlib.Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, mode) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def jsonable(value):
    """``value`` with numpy types, dataclasses, enums and paths made JSON types.

    Non-finite floats become ``None`` (JSON ``null``), so the output is always valid JSON.
    """
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, enum.Enum):
        return value.name
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(float(value)) else None
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return jsonable(dataclasses.asdict(value))
    if isinstance(value, pathlib.PurePath):
        return str(value)
    if value is None or isinstance(value, str):
        return value
    raise TypeError(f"cannot write a {type(value).__name__} as JSON: {value!r}")


def write_json(path, data) -> pathlib.Path:
    """Write ``data`` (made `jsonable`) as indented JSON, atomically; return the path."""
    text = json.dumps(jsonable(data), indent=2, allow_nan=False) + "\n"
    return write_text(path, text)


def write_text(path, text: str) -> pathlib.Path:
    """Write ``text`` to ``path`` atomically; return the path."""
    with atomic_write(path, "w") as f:
        f.write(text)
    return pathlib.Path(path)


def save_npz(path, **arrays) -> pathlib.Path:
    """Write ``arrays`` to the ``.npz`` file ``path`` atomically; return the path."""
    with atomic_write(path, "wb") as f:
        np.savez(f, **arrays)
    return pathlib.Path(path)


def save_figure(fig, path, **savefig_options) -> pathlib.Path:
    """Save a matplotlib figure atomically (the format from the suffix), close it, return the path."""
    import matplotlib.pyplot as plt

    path = pathlib.Path(path)
    options = {"dpi": 120, **savefig_options}
    try:
        with atomic_write(path, "wb") as f:
            fig.savefig(f, format=path.suffix.lstrip(".") or "png", **options)
    finally:
        plt.close(fig)
    return path
