"""The Meshcat scenes of the double hoop and the juggler, drawn in Meshcat's 2-D mode, and the
process's Meshcat servers.

`HoopScene` and `JugglerScene` create the Meshcat objects and draw one instant (``draw``). Every
``draw`` passes ``time_in_recording``, so that a Meshcat which is recording keeps the frames.

Meshcat records only transforms and properties (``SetObject`` is never recorded, and a recorded
``color`` property does not play back), so everything that changes is a transform or a
``visible`` flag: the mode colour is one ball per mode of which only the current one is visible,
and the trace is a pool of dots per mode that are moved into place and switched on.
"""

from __future__ import annotations

import logging
import math

import numpy as np
from pydrake.geometry import Box, Meshcat, MeshcatParams, Rgba, Sphere
from pydrake.math import RigidTransform, RotationMatrix

from ..checks import check_finite_vector

__all__ = ["HoopScene", "JugglerScene", "get_meshcat", "replay_meshcat", "FRAMES_PER_SECOND",
           "SCENE_PREFIXES"]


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
    """A second Meshcat of the process, for making replay pages from records.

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
        from ..hoop.analysis.figures import MODE_COLORS
        from ..hoop.model.params import HoopParams
        from ..hoop.model.plant import Mode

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
        from ..hoop.model.plant import Mode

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
