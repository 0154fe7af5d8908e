"""Output files of the app layer: one JSON writer, atomic writes, output folders, quick mode.

Every file a command writes goes through `atomic_write`: the content goes to a temporary file in
the same folder, which is renamed over the target only once it is complete. An interrupted run or a
full disk therefore leaves the previous file as it was, never a truncated one. Each file written is
logged (`written_files`), so the command line writes replays for this run's records only.
"""

from __future__ import annotations

import contextlib
import dataclasses
import enum
import json
import math
import os
import pathlib
import shutil
import tempfile

import numpy as np

__all__ = [
    "QUICK_ENV",
    "atomic_write",
    "copy_file",
    "jsonable",
    "output_dir",
    "quick_mode",
    "save_figure",
    "save_npz",
    "write_json",
    "write_text",
    "written_files",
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
        If ``path`` is empty, exists and is not a folder, is a dangling symbolic link, or cannot
        be created (a parent is a file, a read-only place such as ``/proc``, a name too long):
        the message names the path and the reason.
    """
    if path is None or str(path) == "":
        raise ValueError("--out must name a folder, got an empty path")
    out = pathlib.Path(path)
    try:
        if out.is_symlink() and not out.exists():
            raise ValueError(f"--out {str(out)!r} is a dangling symbolic link (to "
                             f"{os.readlink(out)!r})")
        if out.exists() and not out.is_dir():
            raise ValueError(f"--out {str(out)!r} exists and is not a directory")
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ValueError(f"--out {str(out)!r} cannot be created: {err.strerror or err}") from None
    if not os.access(out, os.W_OK):
        raise ValueError(f"--out {str(out)!r} is not writable")
    return out


#: The files `atomic_write` completed in this process, in order (see `written_files`).
_WRITTEN: list[pathlib.Path] = []


def written_files(since: int = 0, suffix: str | None = None) -> list[pathlib.Path]:
    """The files written through `atomic_write` in this process, from the ``since``-th on.

    ``len(written_files())`` before a run and ``written_files(since=that)`` after it give the
    run's own files; ``suffix`` (e.g. ``".npz"``) keeps those with that suffix.

    Parameters
    ----------
    since : int, optional
        Index of the first file to list, in write order (0 by default: all of them).
    suffix : str, optional
        Keep only files with this suffix (e.g. ``".npz"``); None (the default) keeps all.
    """
    return [p for p in _WRITTEN[since:] if suffix is None or p.suffix == suffix]


@contextlib.contextmanager
def atomic_write(path, mode: str = "wb"):
    """Open a temporary file beside ``path``; rename it to ``path`` when the block succeeds.

    Parameters
    ----------
    path : str or Path
        The file to write; its folder must exist.
    mode : str, optional
        The open mode, ``"wb"`` (the default) or ``"w"`` (text, UTF-8).

    Examples
    --------
    >>> with atomic_write("out/run.json", "w") as f:  # doctest: +SKIP
    ...     f.write("{}")
    """
    path = pathlib.Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name[:200]}.", suffix=".tmp", dir=path.parent)
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual permissions
        with os.fdopen(fd, mode, **({} if "b" in mode else {"encoding": "utf-8"})) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        _WRITTEN.append(path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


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
    """Write ``data`` (made `jsonable`) as indented JSON, atomically; return the path.

    Parameters
    ----------
    path : str or Path
        The file to write.
    data : object
        Dicts, lists, numbers, strings, numpy values, dataclasses, enums and paths (made JSON
        types by `jsonable`; a non-finite number becomes ``null``).
    """
    text = json.dumps(jsonable(data), indent=2, allow_nan=False) + "\n"
    return write_text(path, text)


def write_text(path, text: str) -> pathlib.Path:
    """Write ``text`` to ``path`` atomically; return the path.

    Parameters
    ----------
    path : str or Path
        The file to write.
    text : str
        The text, written as UTF-8.
    """
    with atomic_write(path, "w") as f:
        f.write(text)
    return pathlib.Path(path)


def copy_file(source, path) -> pathlib.Path:
    """Copy the file ``source`` to ``path`` atomically; return the path.

    Parameters
    ----------
    source : str or Path
        The file to copy.
    path : str or Path
        The copy's path.
    """
    with open(source, "rb") as src, atomic_write(path, "wb") as f:
        shutil.copyfileobj(src, f)
    return pathlib.Path(path)


def save_npz(path, **arrays) -> pathlib.Path:
    """Write ``arrays`` to the ``.npz`` file ``path`` atomically; return the path.

    Parameters
    ----------
    path : str or Path
        The ``.npz`` file to write.
    **arrays
        The arrays by name, as for `numpy.savez`.
    """
    with atomic_write(path, "wb") as f:
        np.savez(f, **arrays)
    return pathlib.Path(path)


def save_figure(fig, path, **savefig_options) -> pathlib.Path:
    """Save a matplotlib figure atomically (the format from the suffix), close it, return the path.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure; it is closed afterwards, saved or not.
    path : str or Path
        The file to write; its suffix gives the format (``png`` without one).
    **savefig_options
        Further options of `Figure.savefig` (``dpi`` is 120 unless given).
    """
    import matplotlib.pyplot as plt

    path = pathlib.Path(path)
    options = {"dpi": 120, "format": path.suffix.lstrip(".") or "png", **savefig_options}
    try:
        with atomic_write(path, "wb") as f:
            fig.savefig(f, **options)
    finally:
        plt.close(fig)
    return path
