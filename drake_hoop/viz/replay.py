"""Replays: a run's Meshcat recording as a standalone HTML page that plays offline.

`start_recording` starts a recording; a visualiser's drawings (or `hoop_replay_html` and
`juggler_replay_html`, which draw a stored record frame by frame) fill it; `recording_html`
returns the page. `record_kind` and `record_replay_html` do the same for a record file of a hoop
or juggler run. Writing the pages to files is the app layer's (`drake_hoop.app.replays`).
"""

from __future__ import annotations

import pathlib
import zipfile

import numpy as np
from pydrake.geometry import Meshcat, MeshcatAnimation

from ..hybrid import HybridTrajectory
from .scenes import FRAMES_PER_SECOND, HoopScene, JugglerScene, get_meshcat, replay_meshcat

__all__ = ["start_recording", "recording_html", "hoop_replay_html", "juggler_replay_html",
           "record_kind", "record_replay_html", "inline_replay"]


def start_recording(meshcat: Meshcat | None = None, live: bool = False) -> Meshcat:
    """Clear any old recording and start a new one at `FRAMES_PER_SECOND`.

    Parameters
    ----------
    meshcat : Meshcat, optional
        `get_meshcat` by default.
    live : bool
        Also send every drawing to connected browsers while recording (for ``--meshcat``).

    Returns
    -------
    Meshcat
    """
    meshcat = meshcat if meshcat is not None else get_meshcat()
    meshcat.DeleteRecording()
    meshcat.StartRecording(FRAMES_PER_SECOND, live)
    return meshcat


def recording_html(meshcat: Meshcat | None = None, loop: bool = False) -> str:
    """Stop recording, publish the recording and return Meshcat's standalone HTML page.

    The page embeds the Meshcat viewer and the animation (no server, no network); it plays on
    opening and, unless ``loop``, stops on the last frame.

    Parameters
    ----------
    meshcat : Meshcat, optional
        `get_meshcat` by default.
    loop : bool
        Repeat the animation forever.

    Returns
    -------
    str
        The page.
    """
    meshcat = meshcat if meshcat is not None else get_meshcat()
    meshcat.StopRecording()
    animation = meshcat.get_mutable_recording()
    if loop:
        animation.set_loop_mode(MeshcatAnimation.LoopMode.kLoopRepeat)
        animation.set_repetitions(1_000_000)
    else:
        animation.set_loop_mode(MeshcatAnimation.LoopMode.kLoopOnce)
        animation.set_clamp_when_finished(True)
    meshcat.PublishRecording()
    return meshcat.StaticHtml()


def _frame_indices(t: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Frame times over [t[0], t[-1]] and, for each, the last sample at or before it."""
    if t.ndim != 1 or t.size == 0 or not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0):
        raise ValueError("t must be a non-empty, finite, non-decreasing 1-D array")
    times = np.arange(t[0], t[-1] + 0.5 / fps, 1.0 / fps)
    times[-1] = min(times[-1], t[-1])
    return times, np.searchsorted(t, times, side="right") - 1


def hoop_replay_html(trajectory, params=None, meshcat: Meshcat | None = None,
                     **scene_options) -> str:
    """The standalone HTML replay of a hoop run, from its record.

    Parameters
    ----------
    trajectory : HybridTrajectory
        A hoop record (``state`` with the 8 columns of the plant's ``state`` port).
    params : HoopParams, optional
    meshcat : Meshcat, optional
        `replay_meshcat` by default.
    **scene_options
        Passed to `HoopScene`.

    Returns
    -------
    str
        The standalone page (`recording_html`).
    """
    state = np.asarray(trajectory.state, dtype=float)
    if state.ndim != 2 or state.shape[1] != 8:
        raise ValueError(f"trajectory.state must have 8 columns, got shape {state.shape}")
    meshcat = start_recording(meshcat if meshcat is not None else replay_meshcat())
    scene = HoopScene(meshcat, params, **scene_options)
    times, rows = _frame_indices(np.asarray(trajectory.t, dtype=float), FRAMES_PER_SECOND)
    for t, i in zip(times, rows):
        scene.draw(t - times[0], state[i], trajectory.mode[i])
    return recording_html(meshcat)


def juggler_replay_html(t, state, reference, meshcat: Meshcat | None = None,
                        **scene_options) -> str:
    """The standalone HTML replay of a juggler run, from sampled signals.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times, non-decreasing.
    state : array_like, shape (n, 4)
        x11, x12, x21, x22 at each sample.
    reference : array_like, shape (n, 2)
        r1, r2 at each sample.
    meshcat : Meshcat, optional
        `replay_meshcat` by default.
    **scene_options
        Passed to `JugglerScene`.

    Returns
    -------
    str
        The standalone page (`recording_html`).
    """
    t = np.asarray(t, dtype=float)
    state, reference = np.asarray(state, dtype=float), np.asarray(reference, dtype=float)
    if state.shape != (t.size, 4) or reference.shape != (t.size, 2):
        raise ValueError(f"state must be ({t.size}, 4) and reference ({t.size}, 2), got "
                         f"{state.shape} and {reference.shape}")
    meshcat = start_recording(meshcat if meshcat is not None else replay_meshcat())
    scene = JugglerScene(meshcat, **scene_options)
    times, rows = _frame_indices(t, FRAMES_PER_SECOND)
    for frame_time, i in zip(times, rows):
        scene.draw(frame_time - times[0], state[i], reference[i])
    return recording_html(meshcat)


def _juggler_columns(data):
    """The (state, reference) keys of a juggler record in an open ``.npz``, or None.

    A record of `HybridTrajectory.arrays` holds ``state`` and ``signal_reference``; ``drake-hoop juggle``
    also writes ``x`` and ``r``.
    """
    for state, reference in (("state", "signal_reference"), ("x", "r")):
        if ("t" in data.files and state in data.files and reference in data.files
                and data[state].ndim == 2 and data[state].shape[1] == 4
                and data[reference].ndim == 2 and data[reference].shape[1] == 2):
            return state, reference
    return None


def record_kind(path) -> str | None:
    """``"hoop"``, ``"juggler"`` or None for the ``.npz`` file ``path``.

    A hoop record has ``t``, ``state`` (n, 8) and ``mode`` (`HybridTrajectory.arrays` of a hoop
    run); a juggler record has ``t``, a state (n, 4) and a reference (n, 2). Anything else, also a
    file that is not a readable ``.npz`` (truncated, foreign, pickled objects), is None.
    """
    try:
        with np.load(path, allow_pickle=False) as data:
            if ("t" in data.files and "mode" in data.files and "state" in data.files
                    and data["state"].ndim == 2 and data["state"].shape[1] == 8):
                return "hoop"
            return "juggler" if _juggler_columns(data) is not None else None
    except (OSError, ValueError, EOFError, AttributeError, zipfile.BadZipFile):
        return None


def record_replay_html(record) -> str | None:
    """The replay page of the ``.npz`` record ``record``; None if it is not a hoop or juggler
    record (`record_kind`).

    Parameters
    ----------
    record : str or Path
        A record written by a hoop or juggler run.

    Returns
    -------
    str or None
    """
    kind = record_kind(record)
    if kind == "hoop":
        return hoop_replay_html(HybridTrajectory.load_npz(record))
    if kind == "juggler":
        with np.load(record, allow_pickle=False) as data:
            return juggler_replay_html(data["t"], *(data[key] for key in _juggler_columns(data)))
    return None


def inline_replay(page, width: int = 520, height: int = 520):
    """A replay page shown inside a notebook cell (an iframe holding the page, works offline).

    Parameters
    ----------
    page : str or Path
        A replay page (`hoop_replay_html`, `juggler_replay_html`, `recording_html`), or the path
        of a replay file.
    width, height : int
        Size of the frame in pixels.

    Returns
    -------
    IPython.display.HTML
    """
    import html as html_module

    from IPython.display import HTML

    if isinstance(page, pathlib.Path) or (isinstance(page, str) and "<" not in page):
        path = pathlib.Path(page)
        if not path.is_file():
            raise ValueError(f"no replay at {str(path)!r}")
        page = path.read_text(encoding="utf-8")
    page = html_module.escape(page, quote=True)
    return HTML(f'<div><iframe srcdoc="{page}" width="{int(width)}" height="{int(height)}" '
                f'style="border: 1px solid #ccc"></iframe></div>')
