"""The ball in a double hoop (paper 000): hybrid plant, simulation, planning and control."""

from .control import (
    ModeSupervisor,
    StationaryLqr,
    TrajectoryStabilizer,
    build_loop_diagram,
    design_loop_tvlqr,
    design_tvlqr,
    loop_summary,
    make_balance_controller,
    make_loop_controller,
    run_loop,
    run_task1_outputs,
)
from .dynamics import RollingBall, RollingBall_
from .params import Hoop, HoopParams, rolling_coefficients
from .planning import PlannedTrajectory, PlanningError, plan_loop
from .plant import OUTPUT_NAMES, HoopPlant, Mode
from .simulate import simulate_hoop
from .camera import Camera
from .estimation import DelayCompensatedEKF
from .motor import Motor, SpeedCommandIntegrator
from .hardware import HardwareConfig, build_hardware_diagram, latency_sweep, robustness, run_hardware

__all__ = [
    "Hoop",
    "HoopParams",
    "HoopPlant",
    "Mode",
    "OUTPUT_NAMES",
    "RollingBall",
    "RollingBall_",
    "rolling_coefficients",
    "simulate_hoop",
    # the hardware loop (issue 5)
    "Camera",
    "DelayCompensatedEKF",
    "Motor",
    "SpeedCommandIntegrator",
    "HardwareConfig",
    "build_hardware_diagram",
    "run_hardware",
    "latency_sweep",
    "robustness",
]
