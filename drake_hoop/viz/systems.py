"""Drake systems that draw the scenes while a diagram simulates: `HoopVisualizer`,
`JugglerVisualizer`, and `attach_meshcat`, which adds the right one to a closed-loop builder.

Each visualiser takes its inputs from explicit ports, as Drake's own visualisers do, and
publishes at initialisation and at a fixed rate.
"""

from __future__ import annotations

import math
import time

from pydrake.geometry import Meshcat
from pydrake.systems.framework import LeafSystem

from .scenes import FRAMES_PER_SECOND, HoopScene, JugglerScene, get_meshcat

__all__ = ["HoopVisualizer", "JugglerVisualizer", "attach_meshcat", "RealtimePacer"]


class RealtimePacer:
    """Holds a run back to ``rate`` times the wall clock from the instant its clock starts.

    What ``Simulator.set_target_realtime_rate`` does, for loops whose simulators are made
    elsewhere (`drake_hoop.hybrid.simulate_hybrid`): a visualiser or a live run calls `wait`
    with the simulated time at each drawing or step.

    Parameters
    ----------
    rate : float
        Simulated seconds per wall-clock second (1.0: real time), finite and > 0.
    """

    def __init__(self, rate: float):
        if not (math.isfinite(rate) and rate > 0):
            raise ValueError(f"realtime_rate must be None or finite and > 0, got {rate!r}")
        self.rate = rate
        self.reset()

    def reset(self) -> None:
        """Forget the start: the next `start` or `wait` starts the clock again."""
        self._start = None

    @property
    def started(self) -> bool:
        """Whether the clock runs."""
        return self._start is not None

    def start(self, t: float) -> None:
        """Start the clock now, at simulated time ``t``."""
        self._start = time.perf_counter() - t / self.rate

    def wait(self, t: float) -> float:
        """Sleep until the wall clock reaches simulated time ``t`` (starting the clock at ``t`` if
        it does not run yet); return how far the run is behind the wall clock, s (negative: it
        was ahead and waited)."""
        if self._start is None:
            self.start(t)
        behind = time.perf_counter() - (self._start + t / self.rate)
        if behind < 0:
            time.sleep(-behind)
        return behind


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
        self.scene = scene
        self.realtime_rate = realtime_rate
        self._pacer = RealtimePacer(realtime_rate) if realtime_rate is not None else None
        self._ports = [self.DeclareVectorInputPort(name, size) for name, size in ports.items()]
        self.DeclareInitializationPublishEvent(self._initialize)
        self.DeclarePeriodicPublishEvent(publish_period, 0.0, self._publish)

    def _initialize(self, context):
        # A new simulation (the same diagram may be simulated again): fresh trail, fresh clock.
        self.scene.reset()
        if self._pacer is not None:
            self._pacer.reset()
        self._publish(context)

    def _publish(self, context):
        t = context.get_time()
        if self._pacer is not None:
            self._pacer.wait(t)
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
                   realtime_rate: float | None = None, **options):
    """Add a `HoopVisualizer` or `JugglerVisualizer` to a closed-loop ``builder`` before Build.

    Meant as the ``builder_hook`` of the task and juggler diagrams (``--meshcat`` adds it through
    `drake_hoop.app.live_view`, which also prints the URL and keeps the recording). The kind is
    chosen from the ports found among ``parts``: an 8-wide ``state`` with a ``mode`` output is the
    hoop; a 4-wide ``state`` with a 2-wide ``reference`` is the juggler; the visualiser's input
    ports are connected to exactly those ports.

    Parameters
    ----------
    builder : DiagramBuilder
    parts : dict
        Systems already in ``builder`` (the diagram builders' parts dict, e.g. ``plant``).
    meshcat : Meshcat, optional
        `get_meshcat` by default.
    params : HoopParams, optional
        Hoop geometry (default: the plant's ``params`` attribute, else Table 1).
    realtime_rate : float or None
        Pace of the run relative to the wall clock (1.0: real time); None: no pacing.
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
    options["realtime_rate"] = realtime_rate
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
