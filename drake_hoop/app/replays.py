"""Replay pages as files: the app layer's side of `drake_hoop.viz.replay`.

`write_replay` writes a recording's page, `replay_hoop` and `replay_juggler` a stored run's, and
`write_replays` a page ``<name>.html`` beside each hoop or juggler record ``<name>.npz``. Every
page is written atomically (`drake_hoop.app.io.write_text`).
"""

from __future__ import annotations

import os
import pathlib

from pydrake.geometry import Meshcat

from ..viz import hoop_replay_html, juggler_replay_html, record_replay_html, recording_html
from .io import write_text

__all__ = ["write_replay", "replay_hoop", "replay_juggler", "write_replays"]


def _replay_path(path) -> pathlib.Path:
    path = pathlib.Path(path)
    if path.suffix.lower() != ".html":
        raise ValueError(f"a replay is an .html file, got {str(path)!r}")
    if not path.parent.is_dir():
        raise ValueError(f"directory {str(path.parent)!r} does not exist")
    return path


def write_replay(path, meshcat: Meshcat | None = None, loop: bool = False) -> pathlib.Path:
    """Stop the recording and write its standalone page (`recording_html`) to ``path``.

    Parameters
    ----------
    path : str or Path
        The ``.html`` file to write (its directory must exist).
    meshcat : Meshcat, optional
        `drake_hoop.viz.get_meshcat` by default.
    loop : bool
        Repeat the animation forever.

    Returns
    -------
    Path
    """
    path = _replay_path(path)
    return write_text(path, recording_html(meshcat, loop=loop, title=path.stem))


def replay_hoop(trajectory, path, params=None, meshcat: Meshcat | None = None,
                **scene_options) -> pathlib.Path:
    """Write the standalone replay of a hoop run (`hoop_replay_html`) to ``path``.

    Parameters
    ----------
    trajectory : HybridTrajectory
        A hoop record.
    path : str or Path
        The ``.html`` file to write.
    params : HoopParams, optional
    meshcat : Meshcat, optional
    **scene_options
        Passed to `drake_hoop.viz.HoopScene`.

    Returns
    -------
    Path
    """
    path = _replay_path(path)
    scene_options.setdefault("title", f"{path.stem}: the double hoop")
    return write_text(path, hoop_replay_html(trajectory, params, meshcat, **scene_options))


def replay_juggler(t, state, reference, path, meshcat: Meshcat | None = None,
                   **scene_options) -> pathlib.Path:
    """Write the standalone replay of a juggler run (`juggler_replay_html`) to ``path``; returns
    the path.

    Parameters
    ----------
    t, state, reference, meshcat, **scene_options
        As in `drake_hoop.viz.juggler_replay_html` (the scene options go to `JugglerScene`).
    path : str or Path
        The ``.html`` file to write.
    """
    path = _replay_path(path)
    scene_options.setdefault("title", f"{path.stem}: the juggler")
    return write_text(path, juggler_replay_html(t, state, reference, meshcat, **scene_options))


def write_replays(records, recursive: bool = False, overwrite: bool = False,
                  stream=None) -> list[pathlib.Path]:
    """A replay ``<name>.html`` next to each hoop or juggler record ``<name>.npz``.

    Parameters
    ----------
    records : str, Path or sequence of them
        The ``.npz`` records to replay, or a directory: then every ``.npz`` in it. A file that is
        not a hoop or juggler record (see `record_kind`) is skipped, and its ``.html`` neighbour
        is left alone.
    recursive : bool
        With a directory, also look in subdirectories.
    overwrite : bool
        Rewrite replays that exist already (by default a replay newer than its record is kept).
    stream : file, optional
        If given, a line per replay written is printed there.

    Returns
    -------
    list of Path
        The replays next to records (written now or kept).
    """
    replays = []
    for record in _record_files(records, recursive):
        target = record.with_suffix(".html")
        if (target.exists() and not overwrite
                and target.stat().st_mtime >= record.stat().st_mtime):
            replays.append(target)
            continue
        page = record_replay_html(record)
        if page is not None:
            write_text(target, page)
            replays.append(target)
            if stream is not None:
                print(f"wrote {target} (Meshcat replay of {record.name})", file=stream, flush=True)
    return replays


def _record_files(records, recursive: bool) -> list[pathlib.Path]:
    """The ``.npz`` files ``records`` names (a directory: those in it)."""
    if isinstance(records, (str, os.PathLike)):
        if not pathlib.Path(records).is_dir():
            raise ValueError(f"{str(records)!r} is not a directory")
        return sorted(pathlib.Path(records).glob("**/*.npz" if recursive else "*.npz"))
    return [pathlib.Path(r) for r in records if pathlib.Path(r).suffix == ".npz"]
