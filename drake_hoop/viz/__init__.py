"""Meshcat views of the double hoop and the juggler, live in the browser and as standalone replays.

Both scenes are drawn in Meshcat's 2-D mode (an orthographic camera looking at the world x-z
plane): world x is to the right and world z is up. For the hoop the paper's x axis points down, so
a ball at polar angle psi and radius r is drawn at (r sin psi, -r cos psi); positive angles turn
counter-clockwise on the screen.

Modules
-------
scenes
    `HoopScene`, `JugglerScene` (draw one instant) and the process's Meshcat servers
    (`get_meshcat` for live viewing, `replay_meshcat` for making replay pages).
systems
    `HoopVisualizer`, `JugglerVisualizer` (Drake systems with input ports, drawing from a
    periodic publish event), `attach_meshcat` (adds one to a closed-loop builder) and
    `RealtimePacer` (holds a run back to the wall clock).
replay
    Recordings as standalone pages: `start_recording`, `recording_html`, `hoop_replay_html`,
    `juggler_replay_html`, `record_kind`, `record_replay_html`, `inline_replay` for notebooks.

The visualisers never print or write files: the app layer prints the live URL and writes the
pages (`drake_hoop.app.live_view`, `drake_hoop.app.replays`).

May import: ``drake_hoop.hoop``, ``drake_hoop.juggler`` and the shared bottom layers; the hoop and
the juggler never import it.
"""

from .replay import (hoop_replay_html, inline_replay, juggler_replay_html, record_kind,
                     record_replay_html, recording_html, start_recording)
from .scenes import FRAMES_PER_SECOND, HoopScene, JugglerScene, get_meshcat, replay_meshcat
from .systems import HoopVisualizer, JugglerVisualizer, RealtimePacer, attach_meshcat

__all__ = [
    "HoopScene", "JugglerScene", "HoopVisualizer", "JugglerVisualizer", "attach_meshcat",
    "RealtimePacer",
    "get_meshcat", "replay_meshcat", "start_recording", "recording_html", "hoop_replay_html",
    "juggler_replay_html", "record_kind", "record_replay_html", "inline_replay",
    "FRAMES_PER_SECOND",
]
