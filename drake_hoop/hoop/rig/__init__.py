"""The rig of the double hoop in simulation: camera, delay-compensated EKF, speed-mode motor, the
closed rig loop and its Monte Carlo (docs/modelling.md, "The rig")."""

from .camera import Camera
from .estimation import DelayCompensatedEKF
from .loop import HardwareConfig, build_hardware_diagram, latency_sweep, run_hardware
from .montecarlo import draw_perturbation, robustness
from .motor import Motor, SpeedCommandIntegrator

__all__ = [
    "Camera",
    "DelayCompensatedEKF",
    "Motor",
    "SpeedCommandIntegrator",
    "HardwareConfig",
    "build_hardware_diagram",
    "run_hardware",
    "latency_sweep",
    "draw_perturbation",
    "robustness",
]
