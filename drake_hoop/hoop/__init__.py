"""The ball in a double hoop: hybrid plant, simulation, planning, control, the two tasks (and the
swing) and the rig loop."""

from .controllers import (ModeSupervisor, StationaryLqr, TrajectoryStabilizer,
                          make_balance_controller, make_loop_controller)
from .dynamics import RollingBall, RollingBall_
from .loops import (add_throw_controllers, build_loop_diagram, build_throw_diagram, loop_summary,
                    run_balance, run_loop, run_throw, throw_summary)
from .lqr import (StationaryDesign, TvlqrDesign, design_balance_lqr, design_hold_lqr,
                  design_loop_tvlqr, design_sampled_tvlqr, design_throw_tvlqr, design_tvlqr)
from .params import Hoop, HoopParams, rolling_coefficients
from .planning import PlannedThrow, PlannedTrajectory, PlanningError, plan_loop, plan_throw
from .plant import OUTPUT_NAMES, HoopPlant, Mode
from .rig import (Camera, DelayCompensatedEKF, HardwareConfig, Motor, SpeedCommandIntegrator,
                  build_hardware_diagram, latency_sweep, robustness, run_hardware)
from .simulate import simulate_hoop
from .tasks import LOOP, THROW, LoopTask, ThrowTask
from .planning import ViaPoint, plan_swing, solve_rolling_ocp
from .swing import judge_swing, swing_summary
from .tasks import SWING, SwingTask
from .throw import release_state, theta_dot_des

# The plot of a record over its hybrid time domain (shared with the juggler; loads pyplot only
# when called).
from ..figures_hybrid import plot_hybrid_time_domain

__all__ = [
    "plot_hybrid_time_domain",
    "Hoop",
    "HoopParams",
    "HoopPlant",
    "Mode",
    "OUTPUT_NAMES",
    "RollingBall",
    "RollingBall_",
    "rolling_coefficients",
    "simulate_hoop",
    # the two tasks
    "LOOP",
    "THROW",
    "LoopTask",
    "ThrowTask",
    "PlannedTrajectory",
    "PlannedThrow",
    "PlanningError",
    "plan_loop",
    "plan_throw",
    "release_state",
    "theta_dot_des",
    # controller designs and systems
    "TvlqrDesign",
    "StationaryDesign",
    "design_tvlqr",
    "design_loop_tvlqr",
    "design_sampled_tvlqr",
    "design_throw_tvlqr",
    "design_hold_lqr",
    "design_balance_lqr",
    "StationaryLqr",
    "TrajectoryStabilizer",
    "ModeSupervisor",
    "make_loop_controller",
    "make_balance_controller",
    # the ideal loops
    "add_throw_controllers",
    "build_loop_diagram",
    "build_throw_diagram",
    "run_loop",
    "run_throw",
    "run_balance",
    "loop_summary",
    "throw_summary",
    # the rig loop
    "HardwareConfig",
    "run_hardware",
    "robustness",
    "latency_sweep",
    "build_hardware_diagram",
    "Camera",
    "Motor",
    "SpeedCommandIntegrator",
    "DelayCompensatedEKF",
    # the swing and the rolling OCP underneath every task
    "SWING",
    "SwingTask",
    "plan_swing",
    "swing_summary",
    "judge_swing",
    "solve_rolling_ocp",
    "ViaPoint",
]
