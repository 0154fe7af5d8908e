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
    run_task2_outputs,
    run_throw,
    run_balance,
    throw_summary,
    add_throw_controllers,
    build_throw_diagram,
)
from .dynamics import RollingBall, RollingBall_
from .params import Hoop, HoopParams, rolling_coefficients
from .planning import PlannedThrow, PlannedTrajectory, PlanningError, plan_loop, plan_throw
from .throw import release_state, theta_dot_des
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
    # Tasks 1 and 2 (issues 3 and 4): planning and control
    "PlannedTrajectory",
    "PlannedThrow",
    "PlanningError",
    "plan_loop",
    "plan_throw",
    "release_state",
    "theta_dot_des",
    "design_tvlqr",
    "design_loop_tvlqr",
    "StationaryLqr",
    "TrajectoryStabilizer",
    "ModeSupervisor",
    "make_loop_controller",
    "make_balance_controller",
    "add_throw_controllers",
    "build_loop_diagram",
    "build_throw_diagram",
    "run_loop",
    "run_throw",
    "run_balance",
    "loop_summary",
    "throw_summary",
    "run_task1_outputs",
    "run_task2_outputs",
]
