"""Meshcat views of the double hoop and the juggler, live in the browser and as standalone replays.

Both scenes are drawn in Meshcat's 2-D mode (an orthographic camera looking at the world x-z
plane): world x is to the right and world z is up. For the hoop the paper's x axis points down, so
a ball at polar angle psi and radius r is drawn at (r sin psi, -r cos psi); positive angles turn
counter-clockwise on the screen.

Pieces
------
`HoopScene` and `JugglerScene` create the Meshcat objects and draw one instant (``draw``).
`HoopVisualizer` and `JugglerVisualizer` are Drake systems that call ``draw`` from a periodic
publish event, so a simulation animates the scene; `replay_hoop` and `replay_juggler` draw a stored
record instead. Every ``draw`` passes ``time_in_recording``, so that a Meshcat which is recording
(`start_recording`) keeps the frames, and `write_replay` turns them into a standalone HTML page
that plays offline.

Meshcat records only transforms and properties (``SetObject`` is never recorded, and a recorded
``color`` property does not play back), so everything that changes is a transform or a
``visible`` flag: the mode colour is one ball per mode of which only the current one is visible,
and the trace is a pool of dots per mode that are moved into place and switched on.

`attach_meshcat` adds the right visualizer to a closed-loop builder (the ``builder_hook`` of the
task diagrams); `get_meshcat` starts Drake's Meshcat server on localhost once per process.
"""

from __future__ import annotations

import atexit
import logging
import math
import os
import pathlib
import sys
import time
import zipfile

import numpy as np
from pydrake.geometry import Box, Meshcat, MeshcatAnimation, MeshcatParams, Rgba, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import LeafSystem

from .checks import check_finite_vector
from .replay_page import HOOP_KEY, JUGGLER_KEY, annotate_page, inline_replay

__all__ = [
    "HoopScene",
    "JugglerScene",
    "HoopVisualizer",
    "JugglerVisualizer",
    "get_meshcat",
    "replay_meshcat",
    "write_replays",
    "start_recording",
    "write_replay",
    "replay_hoop",
    "replay_juggler",
    "attach_meshcat",
    "start_live",
    "finish_live",
    "inline_replay",
    "FRAMES_PER_SECOND",
]

#: Frame rate of recordings and of the visualizers' publish events.
FRAMES_PER_SECOND = 64.0

#: Meshcat paths the scenes draw under. A scene deletes all of them first: one Meshcat serves the
#: whole process, and a replay page must show only its own scene.
SCENE_PREFIXES = {"/hoop", "/juggler"}

_SERVERS: dict[str, Meshcat] = {}


def _server(role: str) -> Meshcat:
    if role not in _SERVERS:
        params = MeshcatParams()
        params.host = "localhost"  # never listen beyond this machine
        drake_log, level = logging.getLogger("drake"), logging.getLogger("drake").level
        if role == "replay":
            # Nobody connects to the replay server: an ephemeral port keeps 7000 for a live
            # one, and Drake's "listening at" line would read like an invitation.
            params.port = 0
            drake_log.setLevel(max(level, logging.WARNING))
        try:
            _SERVERS[role] = Meshcat(params)
        finally:
            drake_log.setLevel(level)
    return _SERVERS[role]


def get_meshcat() -> Meshcat:
    """The process's live Meshcat server on localhost, started on first use (port 7000 or the next).

    Returns
    -------
    Meshcat
        One shared instance; scenes clear what they draw before they draw it.
    """
    return _server("live")


def replay_meshcat() -> Meshcat:
    """A second Meshcat of the process, used to make replay pages from records.

    Kept apart from `get_meshcat` so that writing replays after a live run does not replace the
    scene and the recording that the browser is showing.
    """
    return _server("replay")


def _rgba(color, alpha: float = 1.0) -> Rgba:
    """An `Rgba` from a Matplotlib colour name or an RGB(A) tuple."""
    from matplotlib.colors import to_rgba

    r, g, b, a = to_rgba(color)
    return Rgba(r, g, b, a * alpha)


def _planar(angle: float, x: float = 0.0, z: float = 0.0, depth: float = 0.0) -> RigidTransform:
    """A pose in the drawing plane: turned counter-clockwise by ``angle``, at (x, z).

    ``depth`` moves along world y; the camera looks along +y, so a negative depth is in front.
    """
    return RigidTransform(RotationMatrix.MakeYRotation(-angle), [x, depth, z])


def _annulus(meshcat: Meshcat, path: str, radius: float, width: float, rgba: Rgba,
             segments: int = 160) -> None:
    """A flat ring in the x-z plane (a line would be one pixel wide in WebGL)."""
    a = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    ring = lambda r: np.vstack([r * np.sin(a), np.zeros(segments), -r * np.cos(a)])  # noqa: E731
    vertices = np.hstack([ring(radius + width / 2), ring(radius - width / 2)])
    i = np.arange(segments)
    j = (i + 1) % segments
    faces = np.hstack([np.vstack([i, j, segments + i]), np.vstack([j, segments + j, segments + i])])
    meshcat.SetTriangleMesh(path, vertices, faces.astype(np.int32), rgba)


def _clear_scenes(meshcat: Meshcat, prefix: str) -> None:
    SCENE_PREFIXES.add(prefix)
    for path in sorted(SCENE_PREFIXES):
        meshcat.Delete(path)


class _TracePool:
    """A ring of dots, switched on one at a time where the ball was (recorded as transforms)."""

    def __init__(self, meshcat: Meshcat, path: str, count: int, radius: float, rgba: Rgba):
        self.meshcat, self.path, self.count = meshcat, path, count
        self.next = 0
        self.used = 0
        self.where = [RigidTransform()] * count
        for k in range(count):
            meshcat.SetObject(f"{path}/{k}", Sphere(radius), rgba)
            meshcat.SetProperty(f"{path}/{k}", "visible", False)

    def hide_all(self, time: float) -> None:
        for k in range(self.count):
            self.meshcat.SetProperty(f"{self.path}/{k}", "visible", False, time)

    def add(self, x: float, z: float, time: float, frame_step: float) -> None:
        dot = f"{self.path}/{self.next}"
        if self.used >= self.count:
            # Reusing the oldest dot: the replay interpolates transforms between keyframes, so pin
            # it where it was, hide it, and only then move it, to keep it from sliding visibly.
            hide, move = max(time - 2 * frame_step, 0.0), max(time - frame_step, 0.0)
            self.meshcat.SetTransform(dot, self.where[self.next], hide)
            self.meshcat.SetProperty(dot, "visible", False, hide)
            self.meshcat.SetTransform(dot, _planar(0.0, x, z, depth=0.01), move)
        self.meshcat.SetTransform(dot, _planar(0.0, x, z, depth=0.01), time)
        self.meshcat.SetProperty(dot, "visible", True, time)
        self.where[self.next] = _planar(0.0, x, z, depth=0.01)
        self.next = (self.next + 1) % self.count
        self.used += 1


class HoopScene:
    """The double hoop in Meshcat: both hoops turning with theta, the ball, its spin and its trace.

    The hoops (dark rings, a light-blue spoke and an orange marker on the outer rim so that the
    rotation shows) turn together with theta. The ball is coloured by mode with the colours of
    `drake_hoop.hoop.figures.MODE_COLORS`; a white stripe across it turns with its inertial spin
    angle; a trail of dots in the mode colours shows the recent path.

    Parameters
    ----------
    meshcat : Meshcat
    params : HoopParams, optional
        Table 1 by default.
    prefix : str
        Meshcat path under which everything is drawn (this and the other scenes' paths are
        deleted first).
    trace_points : int
        Dots in the trail per mode (>= 1).
    trace_period : float
        Seconds between two trail dots (> 0).
    """

    def __init__(self, meshcat: Meshcat, params=None, prefix: str = "/hoop",
                 trace_points: int = 200, trace_period: float = 1 / FRAMES_PER_SECOND):
        from .hoop.figures import MODE_COLORS
        from .hoop.params import HoopParams
        from .hoop.plant import Mode

        if int(trace_points) < 1:
            raise ValueError(f"trace_points must be >= 1, got {trace_points!r}")
        if not (math.isfinite(trace_period) and trace_period > 0):
            raise ValueError(f"trace_period must be finite and > 0, got {trace_period!r}")
        self.meshcat, self.prefix = meshcat, prefix.rstrip("/")
        self.params = params if params is not None else HoopParams()
        self.modes = list(Mode)
        self.trace_period = float(trace_period)
        p = self.params
        view = 1.2 * p.Ro
        _clear_scenes(meshcat, self.prefix)
        meshcat.Set2dRenderMode(xmin=-view, xmax=view, ymin=-view, ymax=view)
        hoops = f"{self.prefix}/hoops"
        width = 0.25 * p.Rb
        # The rings are drawn at the contact radii, so the ball touches their middle line.
        _annulus(meshcat, f"{hoops}/outer", p.Ro + width / 2, width, _rgba("0.2"))
        _annulus(meshcat, f"{hoops}/inner", p.Ri - width / 2, width, _rgba("0.2"))
        # Rotation markers: a spoke of the inner hoop and a block on the outer rim, at theta.
        meshcat.SetObject(f"{hoops}/spoke", Box(0.12 * p.Rb, 0.001, p.Ri - width), _rgba("lightsteelblue"))
        meshcat.SetTransform(f"{hoops}/spoke", _planar(0.0, 0.0, -(p.Ri - width) / 2, depth=0.005))
        meshcat.SetObject(f"{hoops}/marker", Box(0.9 * p.Rb, 0.001, 1.6 * p.Rb), _rgba("tab:orange"))
        meshcat.SetTransform(f"{hoops}/marker", _planar(0.0, 0.0, -(p.Ro + width), depth=-0.002))
        ball = f"{self.prefix}/ball"
        for mode in self.modes:
            meshcat.SetObject(f"{ball}/{mode.name.lower()}", Sphere(p.Rb), _rgba(MODE_COLORS[mode]))
        meshcat.SetObject(f"{ball}/spin/stripe", Box(1.7 * p.Rb, 0.001, 0.35 * p.Rb), _rgba("white"))
        meshcat.SetTransform(f"{ball}/spin/stripe", _planar(0.0, 0.0, 0.0, depth=-1.2 * p.Rb))
        self.trace = {mode: _TracePool(meshcat, f"{self.prefix}/trace/{mode.name.lower()}",
                                       int(trace_points), 0.18 * p.Rb, _rgba(MODE_COLORS[mode], 0.8))
                      for mode in self.modes}
        self._shown = None
        self._last_trace = -math.inf
        self._theta_at_takeoff = 0.0

    def reset(self) -> None:
        """Start a new run: the next `draw` hides the old trail and shows the ball afresh."""
        for pool in self.trace.values():
            pool.next = pool.used = 0
        self._shown = None
        self._last_trace = -math.inf

    def draw(self, time: float, state, mode) -> None:
        """Draw the instant ``time`` (also recorded at that time if Meshcat is recording).

        Parameters
        ----------
        time : float
            Simulation time, s.
        state : array_like, shape (8,)
            theta, theta_dot, psi, psi_dot, r, r_dot, phi, phi_dot (the plant's ``state`` port).
        mode : int
            1 OUTER, 2 FREE, 3 INNER.
        """
        from .hoop.plant import Mode

        theta, _, psi, _, r, _, phi, _ = check_finite_vector("state", state, 8)
        try:
            mode = Mode(int(round(float(np.asarray(mode).reshape(-1)[0]))))
        except ValueError:
            raise ValueError(f"mode must be 1, 2 or 3, got {mode!r}") from None
        m, t = self.meshcat, float(time)
        m.SetTransform(f"{self.prefix}/hoops", _planar(theta), t)
        x, z = r * math.sin(psi), -r * math.cos(psi)
        # While rolling phi is measured from the hoop, so the ball's inertial angle is phi + theta
        # (the kinetic energy (1) has phi_dot + theta_dot); in flight phi carries on from take-off
        # with the inertial rate, so the hoop angle of the take-off instant is kept.
        if mode is not Mode.FREE:
            self._theta_at_takeoff = theta
        m.SetTransform(f"{self.prefix}/ball", _planar(phi + self._theta_at_takeoff, x, z), t)
        if self._shown is None:
            # A dot's first recorded keyframe would hold from time 0: hide them all at the start.
            for pool in self.trace.values():
                pool.hide_all(t)
        if mode is not self._shown:
            for other in self.modes:
                m.SetProperty(f"{self.prefix}/ball/{other.name.lower()}", "visible",
                              other is mode, t)
            self._shown = mode
        if t - self._last_trace >= self.trace_period - 1e-9:
            self.trace[mode].add(x, z, t, 1.0 / FRAMES_PER_SECOND)
            self._last_trace = t


class JugglerScene:
    """The 1-DOF juggler in Meshcat: the rod, the piston, the ball and the reference ball as a ghost.

    Heights are drawn to scale along the vertical rod (the juggler paper, Fig. 1: the ball on
    [-0.01, 0.60] m, the piston on [-0.01, 0.01] m). The ball rests on the piston's top face when
    their heights are equal; the ghost is a translucent red ball at the reference height r1, drawn
    just right of the rod.

    Parameters
    ----------
    meshcat : Meshcat
    prefix : str
        Meshcat path under which everything is drawn (this and the other scenes' paths are
        deleted first).
    ball_radius : float
        Drawn radius of the balls, m (> 0).
    rod_top : float
        Height of the top of the rod, m.
    """

    def __init__(self, meshcat: Meshcat, prefix: str = "/juggler", ball_radius: float = 0.02,
                 rod_top: float = 0.62):
        if not (math.isfinite(ball_radius) and ball_radius > 0):
            raise ValueError(f"ball_radius must be finite and > 0, got {ball_radius!r}")
        self.meshcat, self.prefix, self.ball_radius = meshcat, prefix.rstrip("/"), float(ball_radius)
        bottom = -0.08
        _clear_scenes(meshcat, self.prefix)
        half_height = (rod_top - bottom) / 2 * 1.08
        centre = (rod_top + bottom) / 2
        meshcat.Set2dRenderMode(xmin=-half_height, xmax=half_height, ymin=centre - half_height,
                                ymax=centre + half_height)
        p = self.prefix
        meshcat.SetObject(f"{p}/rod", Box(0.004, 0.004, rod_top - bottom), _rgba("0.45"))
        meshcat.SetTransform(f"{p}/rod", _planar(0.0, 0.0, (rod_top + bottom) / 2, depth=0.02))
        meshcat.SetObject(f"{p}/base", Box(0.16, 0.004, 0.01), _rgba("0.3"))
        meshcat.SetTransform(f"{p}/base", _planar(0.0, 0.0, bottom - 0.005, depth=0.02))
        # The piston's frame is at its top face.
        meshcat.SetObject(f"{p}/piston/body", Box(0.09, 0.004, 0.04), _rgba("tab:green"))
        meshcat.SetTransform(f"{p}/piston/body", _planar(0.0, 0.0, -0.02))
        meshcat.SetObject(f"{p}/ghost", Sphere(self.ball_radius), _rgba("tab:red", 0.35))
        meshcat.SetObject(f"{p}/ball", Sphere(self.ball_radius), _rgba("tab:blue"))

    def reset(self) -> None:
        """Nothing to forget between runs (kept for symmetry with `HoopScene`)."""

    def draw(self, time: float, state, reference) -> None:
        """Draw the instant ``time``, s, as `HoopScene.draw` does (recorded when Meshcat records).

        Parameters
        ----------
        state : array_like, shape (4,)
            x11 ball height, x12 ball velocity, x21 piston height, x22 piston velocity (m, m/s).
        reference : array_like, shape (2,)
            r1 reference ball height, r2 its velocity.
        """
        x11, _, x21, _ = check_finite_vector("state", state, 4)
        r1, _ = check_finite_vector("reference", reference, 2)
        m, t, R = self.meshcat, float(time), self.ball_radius
        m.SetTransform(f"{self.prefix}/piston", _planar(0.0, 0.0, x21), t)
        m.SetTransform(f"{self.prefix}/ball", _planar(0.0, 0.0, x11 + R, depth=-0.01), t)
        # The ghost runs in its own lane beside the rod, so that it stays visible when the ball
        # tracks it closely.
        m.SetTransform(f"{self.prefix}/ghost", _planar(0.0, 3 * R, r1 + R, depth=0.01), t)


class _SceneVisualizer(LeafSystem):
    """A system that draws a scene from its input ports at a fixed rate and at initialisation.

    With a ``realtime_rate`` it also holds each drawing back until the wall clock has caught up
    with ``time / realtime_rate`` since the first one, which is what
    ``Simulator.set_target_realtime_rate`` does; the task commands' simulators are created inside
    `drake_hoop.hybrid.simulate_hybrid`, so the pacing lives here.
    """

    def __init__(self, scene, ports: dict, publish_period: float, realtime_rate=None):
        super().__init__()
        if not (math.isfinite(publish_period) and publish_period > 0):
            raise ValueError(f"publish_period must be finite and > 0, got {publish_period!r}")
        if realtime_rate is not None and not (math.isfinite(realtime_rate) and realtime_rate > 0):
            raise ValueError(f"realtime_rate must be None or finite and > 0, got {realtime_rate!r}")
        self.scene = scene
        self.realtime_rate = realtime_rate
        self._wall_start = None
        self._ports = [self.DeclareVectorInputPort(name, size) for name, size in ports.items()]
        self.DeclareInitializationPublishEvent(self._initialize)
        self.DeclarePeriodicPublishEvent(publish_period, 0.0, self._publish)

    def _initialize(self, context):
        # A new simulation (the same diagram may be simulated again): fresh trail, fresh clock.
        self.scene.reset()
        self._wall_start = None
        self._publish(context)

    def _publish(self, context):
        t = context.get_time()
        if self.realtime_rate is not None:
            now = time.perf_counter()
            if self._wall_start is None:
                self._wall_start = now - t / self.realtime_rate
            ahead = self._wall_start + t / self.realtime_rate - now
            if ahead > 0:
                time.sleep(ahead)
        values = [port.Eval(context) for port in self._ports]
        self.scene.draw(t, *values)


class HoopVisualizer(_SceneVisualizer):
    """Draws the double hoop in Meshcat (`HoopScene`) while a diagram simulates.

    Ports
    -----
    input ``state`` (8): theta, theta_dot, psi, psi_dot, r, r_dot, phi, phi_dot (the plant's
    ``state`` output).
    input ``mode`` (1): 1 OUTER, 2 FREE, 3 INNER (the plant's ``mode`` output).

    No outputs. Publishes at initialisation and every ``publish_period`` seconds.

    Parameters
    ----------
    meshcat : Meshcat, optional
        `get_meshcat` by default.
    params : HoopParams, optional
    publish_period : float
        Seconds between two drawings (> 0), one recording frame by default.
    realtime_rate : float, optional
        Pace the drawings to this multiple of the wall clock (1.0: real time); None: no pacing.
    **scene_options
        Passed to `HoopScene` (``trace_points``, ``trace_period``, ``prefix``).
    """

    def __init__(self, meshcat: Meshcat | None = None, params=None,
                 publish_period: float = 1 / FRAMES_PER_SECOND, realtime_rate=None,
                 **scene_options):
        scene = HoopScene(meshcat if meshcat is not None else get_meshcat(), params, **scene_options)
        super().__init__(scene, {"state": 8, "mode": 1}, publish_period, realtime_rate)


class JugglerVisualizer(_SceneVisualizer):
    """Draws the juggler in Meshcat (`JugglerScene`) while a diagram simulates.

    Ports
    -----
    input ``state`` (4): x11 ball height, x12, x21 piston height, x22 (the plant's ``state``).
    input ``reference`` (2): r1 reference height, r2 (the reference generator's output).

    No outputs. Publishes at initialisation and every ``publish_period`` seconds.

    Parameters
    ----------
    meshcat : Meshcat, optional
        `get_meshcat` by default.
    publish_period : float
        Seconds between two drawings (> 0), one recording frame by default.
    realtime_rate : float, optional
        Pace the drawings to this multiple of the wall clock (1.0: real time); None: no pacing.
    **scene_options
        Passed to `JugglerScene`.
    """

    def __init__(self, meshcat: Meshcat | None = None,
                 publish_period: float = 1 / FRAMES_PER_SECOND, realtime_rate=None,
                 **scene_options):
        scene = JugglerScene(meshcat if meshcat is not None else get_meshcat(), **scene_options)
        super().__init__(scene, {"state": 4, "reference": 2}, publish_period, realtime_rate)


# -- recordings --------------------------------------------------------------------------------------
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


def write_replay(path, meshcat: Meshcat | None = None, loop: bool = False, *,
                 title: str | None = None, key=(), start_time: float = 0.0) -> pathlib.Path:
    """Stop recording, publish the recording and write Meshcat's standalone HTML page to ``path``.

    The page embeds the Meshcat viewer and the animation (no server, no network); it plays on
    opening and, unless ``loop``, stops on the last frame. Over the scene it shows ``title``
    (the file's name by default), the ``key`` and the simulated time, the animation's time plus
    ``start_time`` (`drake_hoop.replay_page.annotate_page`).

    Parameters
    ----------
    path : str or Path
        The ``.html`` file to write (its directory must exist).
    meshcat : Meshcat, optional
        `get_meshcat` by default.
    loop : bool
        Repeat the animation forever.
    title, key, start_time
        As in `drake_hoop.replay_page.annotate_page`.

    Returns
    -------
    Path
    """
    path = pathlib.Path(path)
    if path.suffix.lower() != ".html":
        raise ValueError(f"a replay is an .html file, got {str(path)!r}")
    if not path.parent.is_dir():
        raise ValueError(f"directory {str(path.parent)!r} does not exist")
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
    _replace_text(path, annotate_page(meshcat.StaticHtml(), title or path.stem, key, start_time))
    return path


def _replace_text(path: pathlib.Path, text: str) -> None:
    """Write ``text`` beside ``path`` and rename it over: never a truncated page."""
    tmp = path.with_name(f".{path.name[:200]}.{os.getpid()}.tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _frame_indices(t: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Frame times over [t[0], t[-1]] and, for each, the last sample at or before it."""
    if t.ndim != 1 or t.size == 0 or not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0):
        raise ValueError("t must be a non-empty, finite, non-decreasing 1-D array")
    times = np.arange(t[0], t[-1] + 0.5 / fps, 1.0 / fps)
    times[-1] = min(times[-1], t[-1])
    return times, np.searchsorted(t, times, side="right") - 1


def replay_hoop(trajectory, path, params=None, meshcat: Meshcat | None = None,
                title: str | None = None, **scene_options) -> pathlib.Path:
    """Write the standalone HTML replay of a hoop run from its record.

    Parameters
    ----------
    trajectory : HybridTrajectory
        A hoop record (``state`` with the 8 columns of the plant's ``state`` port).
    path : str or Path
        The ``.html`` file to write.
    params : HoopParams, optional
    meshcat : Meshcat, optional
        `replay_meshcat` by default.
    title : str, optional
        Names the run on the page (``"<file name>: the double hoop"`` by default).
    **scene_options
        Passed to `HoopScene`.

    Returns
    -------
    Path
    """
    state = np.asarray(trajectory.state, dtype=float)
    if state.ndim != 2 or state.shape[1] != 8:
        raise ValueError(f"trajectory.state must have 8 columns, got shape {state.shape}")
    meshcat = start_recording(meshcat if meshcat is not None else replay_meshcat())
    scene = HoopScene(meshcat, params, **scene_options)
    times, rows = _frame_indices(np.asarray(trajectory.t, dtype=float), FRAMES_PER_SECOND)
    for t, i in zip(times, rows):
        scene.draw(t - times[0], state[i], trajectory.mode[i])
    return write_replay(path, meshcat, title=title or f"{pathlib.Path(path).stem}: the double hoop",
                        key=HOOP_KEY, start_time=float(times[0]))


def replay_juggler(t, state, reference, path, meshcat: Meshcat | None = None,
                   title: str | None = None, **scene_options) -> pathlib.Path:
    """Write the standalone HTML replay of a juggler run from sampled signals.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times, non-decreasing.
    state : array_like, shape (n, 4)
        x11, x12, x21, x22 at each sample.
    reference : array_like, shape (n, 2)
        r1, r2 at each sample.
    path : str or Path
        The ``.html`` file to write.
    meshcat : Meshcat, optional
        `replay_meshcat` by default.
    title : str, optional
        Names the run on the page (``"<file name>: the juggler"`` by default).
    **scene_options
        Passed to `JugglerScene`.

    Returns
    -------
    Path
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
    return write_replay(path, meshcat, title=title or f"{pathlib.Path(path).stem}: the juggler",
                        key=JUGGLER_KEY, start_time=float(times[0]))


def _juggler_columns(data):
    """The (state, reference) keys of a juggler record in an open ``.npz``, or None.

    `HybridTrajectory.save_npz` writes ``state`` and ``signal_reference``; ``drake-hoop juggle``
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

    A hoop record has ``t``, ``state`` (n, 8) and ``mode`` (`HybridTrajectory.save_npz` of a hoop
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
        if _write_record_replay(record, target):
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


def _write_record_replay(record: pathlib.Path, target: pathlib.Path) -> bool:
    """Write the replay of ``record`` to ``target``; False if it is not a hoop or juggler record."""
    from .hybrid import HybridTrajectory

    kind = record_kind(record)
    if kind == "hoop":
        replay_hoop(HybridTrajectory.load_npz(record), target)
    elif kind == "juggler":
        with np.load(record, allow_pickle=False) as data:
            replay_juggler(data["t"], *(data[key] for key in _juggler_columns(data)), target)
    return kind is not None


# -- closed loops ------------------------------------------------------------------------------------
def _find_port(parts: dict, name: str, size: int):
    """The output port ``name`` of size ``size`` of a system in ``parts`` (plants first)."""
    systems = [parts[k] for k in ("plant", "hoop", "juggler", "reference") if k in parts]
    systems += [v for v in parts.values() if v not in systems]
    for system in systems:
        if hasattr(system, "HasOutputPort") and system.HasOutputPort(name):
            port = system.GetOutputPort(name)
            if port.size() == size:
                return port
    return None


def attach_meshcat(builder, parts: dict, meshcat: Meshcat | None = None, params=None,
                   live: bool = True, realtime_rate: float | None = 1.0, **options):
    """Add a `HoopVisualizer` or `JugglerVisualizer` to a closed-loop ``builder`` before Build.

    Meant as the ``builder_hook`` of the task and juggler diagrams, which call it as
    ``attach_meshcat(builder, parts)`` for ``--meshcat``: by default the run is shown live, i.e.
    `start_live` prints the server's URL and records, the drawings are paced to real time, and at
    the end of the program the recording is loaded into the browser (`finish_live`). The kind is
    chosen from the ports found among ``parts``: an 8-wide ``state`` with a ``mode`` output is the
    hoop; a 4-wide ``state`` with a 2-wide ``reference`` is the juggler.

    Parameters
    ----------
    builder : DiagramBuilder
    parts : dict
        Systems already in ``builder`` (the diagram builders' parts dict, e.g. ``plant``).
    meshcat : Meshcat, optional
        `get_meshcat` by default.
    params : HoopParams, optional
        Hoop geometry (default: the plant's ``params`` attribute, else Table 1).
    live : bool
        Print the URL, record, and load the recording at exit (False: just draw; record with
        `start_recording` / `write_replay` yourself).
    realtime_rate : float or None
        Pace of a live run relative to the wall clock (ignored unless ``live``); None: no pacing.
    **options
        Passed to the visualizer (``publish_period``, scene options).

    Returns
    -------
    HoopVisualizer or JugglerVisualizer
        Added to ``builder`` under the name ``meshcat_visualizer``.
    """
    meshcat = meshcat if meshcat is not None else get_meshcat()
    hoop_state, mode = _find_port(parts, "state", 8), _find_port(parts, "mode", 1)
    juggler_state, reference = _find_port(parts, "state", 4), _find_port(parts, "reference", 2)
    if (hoop_state is None or mode is None) and (juggler_state is None or reference is None):
        raise ValueError(f"attach_meshcat: parts {sorted(parts)} hold neither a hoop plant "
                         f"(outputs state (8) and mode (1)) nor a juggler (state (4) and "
                         f"reference (2))")
    if live:
        start_live(meshcat)
    options["realtime_rate"] = realtime_rate if live else None
    if hoop_state is not None and mode is not None:
        if params is None:
            params = getattr(hoop_state.get_system(), "params", None)
        viz = builder.AddNamedSystem("meshcat_visualizer",
                                     HoopVisualizer(meshcat, params, **options))
        builder.Connect(hoop_state, viz.GetInputPort("state"))
        builder.Connect(mode, viz.GetInputPort("mode"))
        return viz
    viz = builder.AddNamedSystem("meshcat_visualizer", JugglerVisualizer(meshcat, **options))
    builder.Connect(juggler_state, viz.GetInputPort("state"))
    builder.Connect(reference, viz.GetInputPort("reference"))
    return viz


# -- live viewing (--meshcat) ------------------------------------------------------------------------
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
