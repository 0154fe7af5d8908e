"""The rig of the double hoop in simulation: camera, delay-compensated EKF, speed-mode motor, the
closed rig loop with its lost-ball stop, Task 2's landing speed matcher and sampled-drive balancer, and its Monte Carlo (docs/modelling.md, "The rig")."""

from .camera import Camera
from .estimation import DelayCompensatedEKF
from .loop import HardwareConfig, build_hardware_diagram, latency_sweep, run_hardware
from .landing import LandingSpeedMatcher
from .balance import DriveBalancer
from .montecarlo import draw_perturbation, perturbed_config, robustness
from .motor import EulerSpeedCommand, Motor, SpeedCommandIntegrator
from .safety import LostBallStop

__all__ = [
    "Camera",
    "DelayCompensatedEKF",
    "Motor",
    "SpeedCommandIntegrator",
    "EulerSpeedCommand",
    "LostBallStop",
    "LandingSpeedMatcher",
    "DriveBalancer",
    "HardwareConfig",
    "build_hardware_diagram",
    "run_hardware",
    "latency_sweep",
    "draw_perturbation",
    "perturbed_config",
    "robustness",
]
