"""``--meshcat``: the live view of a run in the browser.

`live_meshcat_hook` is the ``builder_hook`` that ``--meshcat`` gives the closed loops: it starts
the live view (`start_live` prints the server's URL once and starts a live recording) and adds
the visualiser (`drake_hoop.viz.attach_meshcat`), paced to real time. `finish_live` loads the
recording into the browser afterwards; it also runs at the end of the program if nobody called it.
"""

from __future__ import annotations

import atexit
import sys

from pydrake.geometry import Meshcat

from ..viz import attach_meshcat, get_meshcat, start_recording
from .replays import write_replay

__all__ = ["live_meshcat_hook", "start_live", "finish_live"]


def live_meshcat_hook(builder, parts: dict, meshcat: Meshcat | None = None, **options):
    """Start the live view and add a visualiser paced to real time to ``builder``.

    Parameters
    ----------
    builder : DiagramBuilder
    parts : dict
        The closed loop's parts (see `drake_hoop.viz.attach_meshcat`).
    meshcat : Meshcat, optional
        `drake_hoop.viz.get_meshcat` by default.
    **options
        Passed to `drake_hoop.viz.attach_meshcat`.

    Returns
    -------
    HoopVisualizer or JugglerVisualizer
    """
    meshcat = start_live(meshcat)
    options.setdefault("realtime_rate", 1.0)
    return attach_meshcat(builder, parts, meshcat, **options)


_LIVE = {"url_printed": False, "open": False, "atexit": False}


def start_live(meshcat: Meshcat | None = None, stream=None) -> Meshcat:
    """Start (or reuse) the Meshcat server, print its URL once, and (re)start a live recording.

    The recording is what the browser replays afterwards: `finish_live` loads it, and is also
    called at the end of the program if nobody did.

    Parameters
    ----------
    meshcat : Meshcat, optional
        `get_meshcat` by default.
    stream : file, optional
        Where the URL is printed (stdout).

    Returns
    -------
    Meshcat
    """
    meshcat = meshcat if meshcat is not None else get_meshcat()
    if not _LIVE["url_printed"]:
        print(f"Meshcat: open {meshcat.web_url()} in a browser to watch", file=stream or sys.stdout,
              flush=True)
        _LIVE["url_printed"] = True
    if not _LIVE["atexit"]:
        atexit.register(_finish_at_exit, meshcat)
        _LIVE["atexit"] = True
    _LIVE["open"] = True
    return start_recording(meshcat, live=True)


def finish_live(path=None, meshcat: Meshcat | None = None, stream=None, wait: bool | None = None):
    """After a live run: load the recording into the browser (it replays) and optionally save it.

    Parameters
    ----------
    path : str or Path, optional
        Also write the standalone replay there.
    meshcat : Meshcat, optional
        `get_meshcat` by default.
    stream : file, optional
        Where the notes are printed (stdout).
    wait : bool, optional
        Keep the server up until Enter is pressed (default: when stdin and stdout are terminals),
        since the browser loses the scene when the program ends.

    Returns
    -------
    Path or None
        The replay written, if any.
    """
    meshcat = meshcat if meshcat is not None else get_meshcat()
    stream = stream or sys.stdout
    _LIVE["open"] = False
    if path is not None:
        written = write_replay(path, meshcat)
    else:
        meshcat.StopRecording()
        meshcat.PublishRecording()
        written = None
    note = f"; replay saved to {written}" if written is not None else ""
    print(f"Meshcat: the recording is loaded at {meshcat.web_url()} (use its animation controls)"
          f"{note}", file=stream, flush=True)
    if wait is None:
        wait = sys.stdin is not None and sys.stdin.isatty() and stream.isatty()
    if wait:
        try:
            input("Press Enter to stop the Meshcat server. ")
        except EOFError:
            pass
    return written


def _finish_at_exit(meshcat):
    if _LIVE["open"]:
        finish_live(meshcat=meshcat)
