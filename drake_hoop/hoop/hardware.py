"""The hardware loop in simulation (paper 000, sec. 4): camera, EKF, sampled controller, speed-mode motor.

One `DiagramBuilder` diagram holds the chain of the real rig,

    HoopPlant -> Camera -> DelayCompensatedEKF -> controller (sampled, T = 20 ms)
              -> SpeedCommandIntegrator -> Motor -> HoopPlant,

each block a Drake system of its own (`drake_hoop.hoop.camera`, `drake_hoop.hoop.estimation`,
`drake_hoop.hoop.motor`). The controllers are those of Tasks 1 and 2 (`drake_hoop.hoop.control`,
`drake_hoop.hoop.throw`), evaluated every T on the EKF's estimate instead of the true state; the
Task-2 supervisor switches on the EKF's estimated mode.

- `HardwareConfig`: every setting of the loop (defaults documented there).
- `build_hardware_diagram` / `run_hardware`: one closed-loop run and its summary (success, the
  EKF's error statistics against the camera noise, frames dropped, latency, motor constants).
- `latency_sweep`: the latency at which the loop first fails, with and without compensation.
- `robustness`: seeded Monte Carlo over noise, dropped frames and model mismatch, trials in
  parallel processes (Drake's Python `MonteCarloSimulation` is serial under the GIL).
- `run_task_hardware`: the ``--loop hardware`` option of ``drake-hoop task1|task2``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import multiprocessing
import os
import pathlib
import sys
import time
from typing import Callable

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.trajectories import PiecewisePolynomial

from ..hybrid import HybridTrajectory, simulate_hybrid
from ..checks import check_finite_vector, check_integer, check_positive, check_probability
from .camera import DEFAULT_PIXEL_NOISE, DEFAULT_PIXEL_SIZE, Camera, psi_noise_std, tick_index
from .estimation import FLIGHT_MODELS, DelayCompensatedEKF
from .motor import (DEFAULT_MOTOR_MAX_ACCELERATION, DEFAULT_MOTOR_TIME_CONSTANT, Motor,
                    SpeedCommandIntegrator)
from .params import HoopParams
from .plant import HoopPlant, Mode

__all__ = [
    "TASKS",
    "HardwareConfig",
    "build_hardware_diagram",
    "run_hardware",
    "hardware_summary",
    "latency_sweep",
    "robustness",
    "draw_perturbation",
    "run_task_hardware",
    "plot_hardware",
    "register_robustness",
    "default_plan",
    "estimation_errors",
    "tracking_error",
    "balance_outcome",
]

#: Tasks the hardware loop runs.
TASKS = ("task1", "task2")

#: The EKF's psi error is judged after this start-up time, s (the issue's 0.2 s).
SETTLE_TIME = 0.2


def _check_task(task_name) -> str:
    if task_name not in TASKS:
        raise ValueError(f"task must be one of {TASKS}, got {task_name!r}")
    return task_name


@dataclasses.dataclass(frozen=True)
class HardwareConfig:
    """Settings of the simulated rig; the defaults are the paper's rig as far as it is described.

    Parameters
    ----------
    period : float
        Control, camera and EKF period T, s (0.02, 50 Hz: sec. 4.2).
    latency_periods : int
        Camera latency in periods (2: the measured 40 ms).
    compensate_delay : bool
        The EKF's two-step prediction (33)-(34) on (True) or off.
    estimator_latency_periods : int, optional
        The latency the EKF compensates; the camera's by default (a mismatch is for experiments).
    pixel_size : float
        Hoop-plane size of a pixel, m (0.4 mm: 640 px across 240 mm).
    pixel_noise : float
        Ball centroid noise, pixels per axis (1.0): psi std 4.5e-3 rad on the outer hoop.
    dropout_probability : float
        Probability of a lost frame (0; 0.05 in the robustness sweep).
    outlier_probability : float
        Probability of a wrong detection (0).
    seed : int
        Seed of the camera's noise, dropouts and outliers.
    motor_time_constant : float
        Speed-loop time constant of the motor, s (0.01).
    motor_max_acceleration : float
        The motor's acceleration limit, rad/s^2 (300).
    estimator_motor_model : bool
        The EKF predicts the hoop's speed from the commands it sent through the motor's
        first-order lag with ``motor_time_constant`` (True, the default), or takes it as the
        plain integral of u (False: the paper's "given by integration of the input u"). Either
        way theta and theta_dot come from the inputs, not from a measurement (the ESC's speed is
        not read). See `DelayCompensatedEKF`'s ``motor_time_constant``. Measured at 40 ms
        (seed 0): Task 2 lands 0.011 rad off the top instead of 0.066; robustness (seed 0,
        100 trials) Task 2 81/100 instead of 74/100; Task 1 20/20 either way (20 trials),
        tracking psi rms 0.047 rad instead of 0.063.
    process_noise : float
        The EKF's psi_ddot process noise, rad/s^2 (5).
    gate : float
        The EKF's innovation gate, standard deviations (4).
    flight_model : {"ballistic", "hold"}
        The EKF in flight.
    compensation_substeps : int
        Euler substeps of each compensation step (1: (33)-(34) exactly).
    plant_params : HoopParams, optional
        The true plant; the plan's parameters (no mismatch) by default. The EKF and the
        controllers always use the plan's.
    initial_estimate_error : (float, float)
        Error of the EKF's initial psi, psi_dot estimate (0, 0).
    controller_u_max : float, optional
        Saturation of the task's controllers. By default the plan's u_max (100 rad/s^2) for
        Task 2: at 40 ms latency the sampled throw still lands the ball about 0.01 rad and
        1.5 rad/s off the top of the inner hoop (estimation errors and the motor lag; the
        ideal 20 ms loop lands within 1e-3; 0.07 rad and 1.6 rad/s without the EKF's motor
        model), and the balancing LQR saturated at 100 rad/s^2 loses it from 80 ms latency
        (without the motor model at 0 ms too); at 300 it holds it up to 60 ms latency and again
        at 100 and 120 ms (seed 0; without the motor model up to 100 ms).
    """

    period: float = 0.02
    latency_periods: int = 2
    compensate_delay: bool = True
    estimator_latency_periods: int | None = None
    pixel_size: float = DEFAULT_PIXEL_SIZE
    pixel_noise: float = DEFAULT_PIXEL_NOISE
    dropout_probability: float = 0.0
    outlier_probability: float = 0.0
    seed: int = 0
    motor_time_constant: float = DEFAULT_MOTOR_TIME_CONSTANT
    motor_max_acceleration: float = DEFAULT_MOTOR_MAX_ACCELERATION
    estimator_motor_model: bool = True
    process_noise: float = 5.0
    gate: float = 4.0
    flight_model: str = "ballistic"
    compensation_substeps: int = 1
    plant_params: HoopParams | None = None
    initial_estimate_error: tuple = (0.0, 0.0)
    controller_u_max: float | None = None

    def __post_init__(self):
        # Checked here, once, so that a bad setting fails before any planning or simulation (and
        # is not reported as every robustness trial failing); the rules are the blocks' own.
        for name in ("period", "pixel_size", "motor_time_constant", "motor_max_acceleration",
                     "gate"):
            object.__setattr__(self, name, check_positive(name, getattr(self, name)))
        for name in ("pixel_noise", "process_noise"):
            object.__setattr__(self, name, check_positive(name, getattr(self, name), allow_zero=True))
        for name in ("dropout_probability", "outlier_probability"):
            object.__setattr__(self, name, check_probability(name, getattr(self, name)))
        for name in ("latency_periods", "seed"):
            object.__setattr__(self, name, check_integer(name, getattr(self, name)))
        if self.estimator_latency_periods is not None:
            check_integer("estimator_latency_periods", self.estimator_latency_periods)
        check_integer("compensation_substeps", self.compensation_substeps, minimum=1)
        if self.flight_model not in FLIGHT_MODELS:
            raise ValueError(f"flight_model must be one of {FLIGHT_MODELS}, got "
                             f"{self.flight_model!r}")
        if self.plant_params is not None and not isinstance(self.plant_params, HoopParams):
            raise ValueError(f"plant_params must be a HoopParams or None, got "
                             f"{self.plant_params!r}")
        object.__setattr__(self, "initial_estimate_error", tuple(float(v) for v in (
            check_finite_vector("initial_estimate_error", self.initial_estimate_error, 2))))
        if self.controller_u_max is not None:
            check_positive("controller_u_max", self.controller_u_max)

    def replace(self, **changes) -> "HardwareConfig":
        """A copy with some settings changed."""
        return dataclasses.replace(self, **changes)

    @property
    def latency_s(self) -> float:
        """The camera latency, s."""
        return self.latency_periods * self.period

    def describe(self) -> dict:
        """The settings as JSON-ready values (plant parameters as a dict)."""
        out = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, HoopParams):
                value = dataclasses.asdict(value)
            elif isinstance(value, tuple):
                value = list(value)
            out[f.name] = value
        return out


# -- controllers of the two tasks -------------------------------------------------------------------
def _add_controllers(builder, task_name, plan, period, u_max=None):
    """Add the task's sampled controller(s); return the parts, the command port, the inputs
    that want the estimated state and those that want the estimated mode."""
    if task_name == "task1":
        from .control import make_loop_controller

        controller = builder.AddNamedSystem("controller", make_loop_controller(
            plan, period=period, u_max=u_max))
        return ({"controller": controller}, controller.GetOutputPort("hoop_acceleration"),
                [controller.GetInputPort("state")], [])
    from .control import add_throw_controllers

    parts = add_throw_controllers(builder, plan, period=period, u_max=u_max)
    return parts, parts["command"], parts["state_inputs"], parts["mode_inputs"]


def balance_outcome(trajectory, settle_psi: float = 0.3):
    """Task 2 judged on a run: (balanced, reason).

    Balanced: the ball landed on the inner hoop, never left it afterwards, and ends within
    ``settle_psi`` rad of the top (psi = pi modulo 2 pi).
    """
    landings = [t for t, a, b in trajectory.events if a == Mode.FREE and b == Mode.INNER]
    if trajectory.mode[0] == Mode.INNER:
        landings.insert(0, float(trajectory.t[0]))  # started there (a balancing probe)
    if not landings:
        return False, f"never landed on the inner hoop (modes seen: " \
                      f"{sorted(Mode(m).name for m in set(trajectory.mode))})"
    falls = [t for t, a, b in trajectory.events if a == Mode.INNER and b == Mode.FREE]
    if falls and falls[-1] >= landings[-1] or trajectory.mode[-1] != Mode.INNER:
        t_fall = falls[-1] if falls else trajectory.t[-1]
        return False, f"landed on the inner hoop at t = {landings[0]:.3f} s, fell off at " \
                      f"t = {t_fall:.3f} s"
    error = (trajectory.column("psi")[-1] - math.pi + math.pi) % (2 * math.pi) - math.pi
    if abs(error) > settle_psi:
        return False, f"on the inner hoop but {error:+.2f} rad from the top at the end"
    return True, ""


def build_hardware_diagram(task_name: str, plan, config: HardwareConfig | None = None, *,
                           controller=None, builder_hook: Callable | None = None):
    """The closed loop of the rig for ``task_name`` around ``plan`` in one diagram.

    Parameters
    ----------
    task_name : {"task1", "task2"}
        Which controllers to use: the Task-1 TVLQR then hold LQR, or the Task-2 throw TVLQR,
        coasting and balancing LQR under the mode supervisor.
    plan : PlannedTrajectory or the Task-2 plan
        The nominal trajectory (its ``params`` are the model of the EKF and the controllers).
    config : HardwareConfig, optional
    controller : LeafSystem, optional
        Use this sampled controller (input ``state`` (4), output ``hoop_acceleration``, output
        depending on its state only) instead of the task's.
    builder_hook : callable, optional
        ``builder_hook(builder, parts)`` is called before ``Build`` (Graphviz, Meshcat, loggers);
        it may add entries to ``parts``.

    Returns
    -------
    (Diagram, dict)
        The diagram and its parts: ``plant``, ``camera``, ``ekf``, ``speed_command``, ``motor``,
        ``controller`` (and for Task 2 the throw/balance controllers and ``supervisor``),
        ``command`` (the output port of the controller's u) and ``config``.
    """
    _check_task(task_name)
    config = config if config is not None else HardwareConfig()
    model = plan.params
    truth = config.plant_params if config.plant_params is not None else model
    T = config.period
    ekf_latency = (config.latency_periods if config.estimator_latency_periods is None
                   else config.estimator_latency_periods)
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("hoop", HoopPlant(truth))
    camera = builder.AddNamedSystem("camera", Camera(
        period=T, latency_periods=config.latency_periods, pixel_size=config.pixel_size,
        pixel_noise=config.pixel_noise, dropout_probability=config.dropout_probability,
        outlier_probability=config.outlier_probability, seed=config.seed))
    ekf = builder.AddNamedSystem("ekf", DelayCompensatedEKF(
        model, period=T, latency_periods=ekf_latency, compensate_delay=config.compensate_delay,
        position_noise=max(config.pixel_size * config.pixel_noise, 1e-6),
        process_noise=config.process_noise, gate=config.gate, flight_model=config.flight_model,
        compensation_substeps=config.compensation_substeps,
        motor_time_constant=config.motor_time_constant if config.estimator_motor_model else None))
    if controller is not None:
        controller = builder.AddNamedSystem("controller", controller)
        parts = {"controller": controller}
        command = controller.GetOutputPort("hoop_acceleration")
        state_inputs, mode_inputs = [controller.GetInputPort("state")], []
    else:
        u_max = config.controller_u_max
        if u_max is None and task_name == "task2":
            u_max = config.motor_max_acceleration
        parts, command, state_inputs, mode_inputs = _add_controllers(builder, task_name, plan, T,
                                                                     u_max)
    integrator = builder.AddNamedSystem("speed_command", SpeedCommandIntegrator())
    motor = builder.AddNamedSystem("motor", Motor(config.motor_time_constant,
                                                  config.motor_max_acceleration))

    builder.Connect(plant.GetOutputPort("state"), camera.GetInputPort("state"))
    for name in ("psi_measured", "r_measured", "frame_valid"):
        builder.Connect(camera.GetOutputPort(name), ekf.GetInputPort(name))
    for port in state_inputs:
        builder.Connect(ekf.GetOutputPort("state_estimate"), port)
    for port in mode_inputs:
        builder.Connect(ekf.GetOutputPort("mode_estimate"), port)
    builder.Connect(command, integrator.GetInputPort("hoop_acceleration"))
    builder.Connect(command, ekf.GetInputPort("hoop_acceleration"))
    builder.Connect(integrator.GetOutputPort("speed_command"), motor.GetInputPort("speed_command"))
    builder.Connect(motor.GetOutputPort("hoop_acceleration"), plant.GetInputPort("hoop_acceleration"))
    parts.update(plant=plant, camera=camera, ekf=ekf, speed_command=integrator, motor=motor,
                 command=command, config=config)
    if builder_hook is not None:
        builder_hook(builder, parts)
    diagram = builder.Build()
    diagram.set_name(f"{task_name}_hardware")
    return diagram, parts


def _initial_context(diagram, parts, x0, config, mode=Mode.OUTER):
    context = diagram.CreateDefaultContext()
    plant, ekf = parts["plant"], parts["ekf"]
    plant.set_initial_state(plant.GetMyMutableContextFromRoot(context), x0, mode)
    estimate = np.array(x0, dtype=float)
    estimate[2:] += np.asarray(config.initial_estimate_error, dtype=float)
    ekf.set_initial_estimate(ekf.GetMyMutableContextFromRoot(context), estimate, mode)
    for name in ("speed_command", "motor"):
        system = parts[name]
        system.set_speed(system.GetMyMutableContextFromRoot(context), x0[1])
    return context


def run_hardware(task_name: str, plan, config: HardwareConfig | None = None, *, x0=None,
                 t_final: float | None = None, controller=None, builder_hook=None,
                 success: Callable | None = None, accuracy: float = 1e-6,
                 initial_mode: Mode = Mode.OUTER):
    """Simulate the hardware loop once and summarise it.

    Parameters
    ----------
    task_name : {"task1", "task2"}
    plan : the task's plan
    config : HardwareConfig, optional
    x0 : array_like (4), optional
        The plant's initial rolling state; the plan's x*(0) (rest at the bottom) by default.
    t_final : float, optional
        End time, s; Tf + 2 s by default.
    controller, builder_hook
        As in `build_hardware_diagram`.
    success : callable, optional
        ``success(trajectory) -> (bool, str)`` to judge a run with a custom controller; the
        task's criterion by default (see `hardware_summary`).
    accuracy : float
        Integrator and witness accuracy (1e-6: the loop's commands are piecewise constant and
        the motor lags, and at 1e-8 the step count quadruples with no visible change; in a
        Task-1 run the final psi agreed to 1e-9 rad).
    initial_mode : Mode
        The plant's (and the EKF's) initial rolling mode (OUTER; INNER to probe the balancing
        controller alone).

    Returns
    -------
    (HybridTrajectory, dict)
        The run, with signals ``x_hat`` (state_estimate), ``x_delayed``, ``mode_hat``,
        ``frame_counts``, ``u_command``, ``u_motor``, ``speed_command``, ``psi_measured``,
        ``frame_valid``, and its `hardware_summary`.
    """
    _check_task(task_name)
    config = config if config is not None else HardwareConfig()
    x0 = plan.x_traj.value(0.0).ravel() if x0 is None else check_finite_vector("x0", x0, 4)
    t_final = plan.Tf + 2.0 if t_final is None else float(t_final)
    diagram, parts = build_hardware_diagram(task_name, plan, config, controller=controller,
                                            builder_hook=builder_hook)
    initial_mode = Mode(initial_mode)
    if initial_mode is Mode.FREE:
        raise ValueError("initial_mode must be OUTER or INNER, got FREE")
    context = _initial_context(diagram, parts, x0, config, initial_mode)
    ekf, camera = parts["ekf"], parts["camera"]
    signals = {"x_hat": ekf.GetOutputPort("state_estimate"),
               "x_delayed": ekf.GetOutputPort("delayed_estimate"),
               "mode_hat": ekf.GetOutputPort("mode_estimate"),
               "frame_counts": ekf.GetOutputPort("frame_counts"),
               "u_command": parts["command"],
               "u_motor": parts["motor"].GetOutputPort("hoop_acceleration"),
               "speed_command": parts["speed_command"].GetOutputPort("speed_command"),
               "psi_measured": camera.GetOutputPort("psi_measured"),
               "frame_valid": camera.GetOutputPort("frame_valid")}
    error = None
    try:
        trajectory = simulate_hybrid(diagram, parts["plant"], t_final, context=context,
                                     signals=signals, accuracy=accuracy)
        if trajectory.termination:
            error = f"simulation terminated: {trajectory.termination}"
    except (RuntimeError, FloatingPointError) as err:  # a failed run is a failed trial, said so
        error = f"simulation stopped: {err}"
        trajectory = None
    summary = hardware_summary(task_name, plan, trajectory, parts, success=success, error=error)
    return trajectory, summary


# -- judging a run ------------------------------------------------------------------------------------
def _task_outcome(task_name, plan, trajectory):
    """(success, failure reason, the task's own summary)."""
    if task_name == "task1":
        from .control import loop_summary

        summary = loop_summary(trajectory, plan.x_final[2])
        if summary["completed_loop"]:
            return True, "", summary
        if summary["left_hoop"]:
            return False, f"left the outer hoop at t = {summary['left_hoop_time']:.3f} s", summary
        return False, (f"did not complete the loop: final psi error "
                       f"{summary['final_error']['psi']:+.3f} rad"), summary
    from .control import throw_summary

    ok, reason = balance_outcome(trajectory)
    summary = throw_summary(trajectory, plan)
    summary.update(balanced=ok, final_psi=float(trajectory.column("psi")[-1]),
                   final_mode=Mode(int(trajectory.mode[-1])).name)
    return ok, reason, summary


def _per_tick(trajectory, name, period):
    """The signal's value at each tick k (its output is piecewise constant from tick to tick)."""
    ticks = np.array([tick_index(t, period) for t in trajectory.t])
    keep = np.flatnonzero(np.diff(np.append(-1, ticks)) > 0)
    return ticks[keep], trajectory.signals[name][keep]


def estimation_errors(trajectory: HybridTrajectory, parts) -> dict:
    """The EKF's psi errors at the control ticks, in rad and in camera noise standard deviations.

    ``delayed``: the filtered x[k-L] against the true psi at the frame's time (k - L) T, the error
    the issue bounds by 3 sigma after 0.2 s; ``compensated``: x[k] (after (33)-(34)) against the
    true psi at k T, what the controller gets. Only ticks where the ball rolls on the outer hoop
    at both times count towards sigma (the psi noise depends on the radius).
    """
    ekf, camera = parts["ekf"], parts["camera"]
    T, lag = ekf.period, ekf.lag
    ticks, x_hat = _per_tick(trajectory, "x_hat", T)
    _, x_delayed = _per_tick(trajectory, "x_delayed", T)
    t_now, t_frame = ticks * T, (ticks - lag) * T
    psi = trajectory.column("psi")
    # psi is continuous and piecewise smooth; interpolate (samples are <= 1 ms apart).
    true_now = np.interp(t_now, trajectory.t, psi)
    true_frame = np.interp(t_frame, trajectory.t, psi)
    mode_now = np.interp(t_now, trajectory.t, trajectory.mode)
    mode_frame = np.interp(np.maximum(t_frame, 0.0), trajectory.t, trajectory.mode)
    rolling = (mode_now == Mode.OUTER) & (mode_frame == Mode.OUTER)
    sigma = camera.psi_std(plan_rho := ekf.coeffs[Mode.OUTER].rho)
    out = {"sigma_psi": sigma, "radius": plan_rho, "settle_time": SETTLE_TIME}
    for name, est, truth, t in (("delayed", x_delayed[:, 2], true_frame, t_frame),
                                ("compensated", x_hat[:, 2], true_now, t_now)):
        use = rolling & (t >= SETTLE_TIME)
        err = (est - truth)[use]
        if err.size == 0:
            out[name] = None
            continue
        out[name] = {"rms": float(np.sqrt(np.mean(err**2))), "max_abs": float(np.max(np.abs(err))),
                     "rms_sigma": float(np.sqrt(np.mean(err**2)) / sigma),
                     "max_sigma": float(np.max(np.abs(err)) / sigma),
                     "fraction_over_3_sigma": float(np.mean(np.abs(err) > 3 * sigma)),
                     "samples": int(err.size)}
    return out


def tracking_error(trajectory: HybridTrajectory, plan) -> dict:
    """RMS and maximum of psi - psi*(t) over the plan's [0, Tf], rad."""
    t = trajectory.t[trajectory.t <= plan.Tf]
    psi = trajectory.column("psi")[trajectory.t <= plan.Tf]
    nominal = np.array([plan.x_traj.value(ti)[2, 0] for ti in t])
    err = psi - nominal
    return {"psi_rms": float(np.sqrt(np.mean(err**2))), "psi_max_abs": float(np.max(np.abs(err)))}


def hardware_summary(task_name, plan, trajectory, parts, *, success=None, error=None) -> dict:
    """The ``hardware`` block of the task JSON: outcome, EKF statistics, frames, latency, motor.

    Success is the task's criterion, through the full loop: Task 1 `control.loop_summary`'s
    ``completed_loop`` (never left the outer hoop, passed the top, ended within 0.1 rad of
    -2 pi); Task 2 `balance_outcome` (landed on the inner hoop, stayed on it to the end, within
    0.3 rad of the top).
    """
    config = parts["config"]
    ekf, motor = parts["ekf"], parts["motor"]
    block = {"task": task_name, "latency_s": config.latency_s,
             "latency_periods": config.latency_periods, "period_s": config.period,
             "compensate_delay": config.compensate_delay,
             "camera": {"pixel_size_m": config.pixel_size, "pixel_noise_px": config.pixel_noise,
                        "psi_std_outer_rad": psi_noise_std(ekf.coeffs[Mode.OUTER].rho,
                                                           config.pixel_size, config.pixel_noise),
                        "dropout_probability": config.dropout_probability,
                        "outlier_probability": config.outlier_probability, "seed": config.seed},
             "motor": {"time_constant_s": motor.time_constant,
                       "max_acceleration": motor.max_acceleration},
             "ekf": {"process_noise": ekf.process_noise, "gate_sigma": ekf.gate,
                     "flight_model": ekf.flight_model, "filter_substeps": ekf.filter_substeps,
                     "compensation_substeps": ekf.compensation_substeps,
                     "motor_time_constant_s": ekf.motor_time_constant}}
    if trajectory is None or error:
        block.update(success=False, failure_reason=error or "no trajectory")
        return block
    if success is not None:
        ok, reason = success(trajectory)
        task = {}
    else:
        ok, reason, task = _task_outcome(task_name, plan, trajectory)
    counts = trajectory.signals["frame_counts"][-1]
    block.update(success=bool(ok), failure_reason=reason, task_summary=task,
                 frames={"used": int(counts[0]), "dropped": int(counts[1]),
                         "rejected": int(counts[2]), "used_in_flight": int(counts[3])},
                 estimation=estimation_errors(trajectory, parts),
                 tracking=tracking_error(trajectory, plan),
                 u_motor_max_abs=float(np.max(np.abs(trajectory.signals["u_motor"]))),
                 events=[(float(t), Mode(a).name, Mode(b).name) for t, a, b in trajectory.events])
    return block


# -- latency ------------------------------------------------------------------------------------------
def latency_sweep(task_name: str, plan, latencies=range(0, 7), config: HardwareConfig | None = None,
                  compensate=(True, False), **run_options) -> dict:
    """Run the loop at each latency with and without compensation; find where each first fails.

    Parameters
    ----------
    task_name : {"task1", "task2"}
    plan : the task's plan
    latencies : iterable of int
        Camera latencies in periods (the EKF compensates the same latency).
    config : HardwareConfig, optional
        The other settings.
    compensate : tuple of bool
        The variants to run.
    **run_options
        Passed to `run_hardware`.

    Returns
    -------
    dict
        ``runs``: list of {latency_periods, latency_s, compensate_delay, success, failure_reason,
        tracking_psi_rms}; ``first_failure_s``: {"compensated": s or None, "uncompensated": ...}.
    """
    config = config if config is not None else HardwareConfig()
    runs, first = [], {}
    for comp in compensate:
        key = "compensated" if comp else "uncompensated"
        first[key] = None
        for L in latencies:
            _, s = run_hardware(task_name, plan, config.replace(latency_periods=int(L),
                                                                compensate_delay=comp),
                                **run_options)
            runs.append({"latency_periods": int(L), "latency_s": int(L) * config.period,
                         "compensate_delay": comp, "success": s["success"],
                         "failure_reason": s["failure_reason"],
                         "tracking_psi_rms": s.get("tracking", {}).get("psi_rms")})
            if not s["success"] and first[key] is None:
                first[key] = int(L) * config.period
    return {"task": task_name, "runs": runs, "first_failure_s": first}


# -- robustness ----------------------------------------------------------------------------------------
def draw_perturbation(seed: int, trial: int, mismatch: float = 0.05,
                      dropout_probability: float = 0.05) -> dict:
    """The perturbation of one robustness trial, drawn from ``default_rng((seed, trial))``.

    I, b and Rb of the true plant are scaled by independent factors uniform in
    [1 - mismatch, 1 + mismatch]; the camera gets its own seed (noise, dropouts) and drops frames
    with ``dropout_probability``.
    """
    rng = np.random.default_rng((int(seed), int(trial)))
    factors = rng.uniform(1 - mismatch, 1 + mismatch, size=3)
    return {"trial": int(trial), "camera_seed": int(rng.integers(0, 2**31 - 1)),
            "I_factor": float(factors[0]), "b_factor": float(factors[1]),
            "Rb_factor": float(factors[2]), "dropout_probability": float(dropout_probability)}


def _perturbed_config(base: HardwareConfig, model: HoopParams, p: dict) -> HardwareConfig:
    truth = model.replace(I=model.I * p["I_factor"], b=model.b * p["b_factor"],
                          Rb=model.Rb * p["Rb_factor"])
    return base.replace(plant_params=truth, seed=p["camera_seed"],
                        dropout_probability=p["dropout_probability"])


# Plans hold Drake trajectories, which do not pickle; they travel to the workers as knot data.
def _portable(value):
    if isinstance(value, PiecewisePolynomial):
        breaks = np.array(value.get_segment_times())
        degree = max(value.getSegmentPolynomialDegree(i) for i in range(value.get_number_of_segments()))
        values = np.hstack([value.value(t) for t in breaks])
        if degree <= 1:
            return ("__pp_foh__", breaks, values)
        if degree == 3:
            slopes = np.hstack([value.derivative(1).value(t) for t in breaks])
            return ("__pp_hermite__", breaks, values, slopes)
        raise TypeError(f"cannot ship a PiecewisePolynomial of degree {degree}")
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        fields = {}
        for f in dataclasses.fields(value):
            v = getattr(value, f.name)
            fields[f.name] = None if f.name == "model" else _portable(v)
        return ("__dataclass__", type(value), fields)
    if isinstance(value, dict):
        return {k: _portable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)) and not isinstance(value, str):
        return type(value)(_portable(v) for v in value)
    return value


def _restore(value):
    if isinstance(value, tuple) and value and isinstance(value[0], str):
        tag = value[0]
        if tag == "__pp_foh__":
            return PiecewisePolynomial.FirstOrderHold(value[1], value[2])
        if tag == "__pp_hermite__":
            return PiecewisePolynomial.CubicHermite(value[1], value[2], value[3])
        if tag == "__dataclass__":
            cls, fields = value[1], value[2]
            return cls(**{k: _restore(v) for k, v in fields.items()})
    if isinstance(value, dict):
        return {k: _restore(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)) and not isinstance(value, str):
        return type(value)(_restore(v) for v in value)
    return value


_WORKER_PLAN = None


def _worker_init(portable_plan):
    global _WORKER_PLAN
    _WORKER_PLAN = _restore(portable_plan)


def _run_trial(job):
    task_name, base, perturbation = job
    plan = _WORKER_PLAN
    config = _perturbed_config(base, plan.params, perturbation)
    start = time.perf_counter()
    try:
        _, s = run_hardware(task_name, plan, config)
        outcome = {"success": s["success"], "failure_reason": s["failure_reason"],
                   "tracking_psi_rms": s.get("tracking", {}).get("psi_rms"),
                   "frames_dropped": s.get("frames", {}).get("dropped"),
                   "frames_rejected": s.get("frames", {}).get("rejected")}
    except Exception as err:  # noqa: BLE001 - a crashed trial is reported, not hidden
        outcome = {"success": False, "failure_reason": f"{type(err).__name__}: {err}"}
    outcome.update(perturbation=perturbation, seconds=time.perf_counter() - start)
    return outcome


class _Progress:
    """A one-line progress bar on stderr."""

    def __init__(self, total, label, stream=None, width=30):
        self.total, self.label, self.width = total, label, width
        self.stream = stream if stream is not None else sys.stderr
        self.start, self.done, self.ok = time.perf_counter(), 0, 0

    def update(self, success):
        self.done += 1
        self.ok += bool(success)
        elapsed = time.perf_counter() - self.start
        eta = elapsed / self.done * (self.total - self.done)
        filled = int(self.width * self.done / self.total)
        self.stream.write(f"\r{self.label} [{'#' * filled}{'.' * (self.width - filled)}] "
                          f"{self.done}/{self.total} ok {self.ok} "
                          f"elapsed {elapsed:5.0f} s eta {eta:5.0f} s")
        if self.done == self.total:
            self.stream.write("\n")
        self.stream.flush()


def robustness(task, trials: int = 100, seed: int = 0, processes: int | None = None, *,
               plan=None, config: HardwareConfig | None = None, mismatch: float = 0.05,
               dropout_probability: float = 0.05, progress: bool = True) -> dict:
    """Seeded Monte Carlo of the hardware loop: noise, dropped frames and model mismatch.

    Trial i draws `draw_perturbation` ``(seed, i)``: the camera's own noise seed, 5 % dropped
    frames, and the true plant's I, b and Rb scaled by up to +-5 %; the EKF and the controllers
    keep the nominal model. Trials run in ``processes`` worker processes (the GIL serialises
    threads); the result does not depend on the number of processes.

    Parameters
    ----------
    task : {"task1", "task2"}
    trials : int
        Number of trials (>= 1).
    seed : int
        Seed of the whole sweep (>= 0).
    processes : int, optional
        Worker processes (>= 1); ``os.cpu_count()`` by default, 1 runs in this process.
    plan : optional
        The task's plan; planned here with the task's defaults if omitted.
    config : HardwareConfig, optional
        The unperturbed settings (latency, noise, motor ...).
    mismatch : float
        Largest relative error of I, b and Rb (0.05).
    dropout_probability : float
        Probability of a dropped frame (0.05).
    progress : bool
        Draw a progress bar on stderr.

    Returns
    -------
    dict
        ``task``, ``trials``, ``seed``, ``success_rate``, ``successes``, ``config``, ``outcomes``
        (per trial: perturbation drawn, success, failure reason, tracking error, frames) and
        ``seconds``.
    """
    _check_task(task)
    if isinstance(trials, bool) or not isinstance(trials, (int, np.integer)) or trials < 1:
        raise ValueError(f"trials must be an integer >= 1, got {trials!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    if processes is None:
        processes = os.cpu_count() or 1
    processes = check_integer("processes", processes, minimum=1)
    mismatch = check_positive("mismatch", mismatch, allow_zero=True)
    if not mismatch < 1.0:
        raise ValueError(f"mismatch must be in [0, 1), got {mismatch!r}")
    dropout_probability = check_probability("dropout_probability", dropout_probability)
    config = config if config is not None else HardwareConfig()
    if not isinstance(config, HardwareConfig):
        raise ValueError(f"config must be a HardwareConfig, got {config!r}")
    plan = plan if plan is not None else default_plan(task)
    jobs = [(task, config, draw_perturbation(seed, i, mismatch, dropout_probability))
            for i in range(trials)]
    bar = _Progress(trials, f"robustness {task}") if progress else None
    start = time.perf_counter()
    portable = _portable(plan)
    outcomes = []
    if processes == 1:
        _worker_init(portable)
        for job in jobs:
            outcomes.append(_run_trial(job))
            if bar:
                bar.update(outcomes[-1]["success"])
    else:
        context = multiprocessing.get_context("spawn")
        with context.Pool(min(processes, trials), initializer=_worker_init,
                          initargs=(portable,)) as pool:
            for outcome in pool.imap(_run_trial, jobs):
                outcomes.append(outcome)
                if bar:
                    bar.update(outcome["success"])
    successes = sum(o["success"] for o in outcomes)
    return {"task": task, "trials": trials, "seed": seed, "success_rate": successes / trials,
            "successes": successes, "mismatch": mismatch,
            "dropout_probability": dropout_probability, "processes": processes,
            "config": config.describe(), "outcomes": outcomes,
            "seconds": time.perf_counter() - start}


def default_plan(task):
    """The task's plan with its defaults (Task 1 `plan_loop`, Task 2 `plan_throw`)."""
    _check_task(task)
    if task == "task1":
        from .planning import plan_loop

        return plan_loop()
    from .planning import plan_throw

    return plan_throw()


# -- command line and figure ----------------------------------------------------------------------------
def run_task_hardware(task_name: str, plan, args, out_dir) -> dict:
    """``drake-hoop task1|task2 --loop hardware``: run the loop, write the PNG, return the block.

    Reads optional ``args`` attributes: ``latency_periods`` (2), ``seed`` (0),
    ``no_compensation`` (False), ``dropout`` (0). Writes ``<task>_hardware.png`` (estimate against
    truth) and ``<task>_hardware.npz`` into ``out_dir``.

    Returns
    -------
    dict
        The `hardware_summary` block (for the task JSON's ``"hardware"``), with ``png`` and
        ``npz`` paths.
    """
    _check_task(task_name)
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    config = HardwareConfig(latency_periods=int(getattr(args, "latency_periods", 2) or 2),
                            seed=int(getattr(args, "seed", 0) or 0),
                            compensate_delay=not bool(getattr(args, "no_compensation", False)),
                            dropout_probability=float(getattr(args, "dropout", 0.0) or 0.0))
    trajectory, summary = run_hardware(task_name, plan, config)
    if trajectory is not None:
        png, npz = out / f"{task_name}_hardware.png", out / f"{task_name}_hardware.npz"
        plot_hardware(trajectory, summary, png, plan=plan)
        trajectory.save_npz(npz)
        summary.update(png=str(png), npz=str(npz))
    return summary


def plot_hardware(trajectory: HybridTrajectory, summary: dict, path=None, plan=None):
    """psi: truth, camera frames, the EKF's compensated estimate (and the plan); the estimate's
    error against the noise band; commanded and delivered u; true and estimated mode.

    Parameters
    ----------
    trajectory : HybridTrajectory
        A `run_hardware` run.
    summary : dict
        Its summary.
    path : str or Path, optional
        PNG to write; the figure is returned either way.
    plan : optional
        The nominal trajectory to draw.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = trajectory.t
    T = summary["period_s"]
    lag = summary["latency_periods"] if summary["compensate_delay"] else 0
    fig, axes = plt.subplots(4, 1, figsize=(9, 9), sharex=True, layout="constrained")
    ax = axes[0]
    ax.plot(t, trajectory.column("psi"), color="k", lw=1.2, label="true psi")
    valid = trajectory.signals["frame_valid"][:, 0] > 0.5
    ax.plot(t[valid], trajectory.signals["psi_measured"][valid, 0], ".", ms=2, color="tab:orange",
            label=f"camera frame ({summary['latency_s'] * 1e3:.0f} ms late)")
    ax.plot(t, trajectory.signals["x_hat"][:, 2], color="tab:blue", lw=1, label="EKF x[k]")
    if plan is not None:
        tp, xp, _ = plan.sample(0.01)
        ax.plot(tp, xp[:, 2], "--", color="0.5", lw=1, label="plan psi*")
    ax.set_ylabel("psi [rad]")
    ax.legend(fontsize=8, loc="best")
    ax.set_title(f"{summary['task']} through the hardware loop: "
                 f"{'success' if summary['success'] else 'FAILED: ' + summary['failure_reason']}",
                 fontsize=10)
    ax = axes[1]
    est = summary.get("estimation", {})
    sigma = est.get("sigma_psi", float("nan"))
    ticks = np.array([tick_index(ti, T) for ti in t])
    psi_frame_time = np.interp((ticks - lag) * T, t, trajectory.column("psi"))
    ax.plot(t, (trajectory.signals["x_delayed"][:, 2] - psi_frame_time) / sigma, color="tab:blue",
            lw=0.8, label="filtered x[k-L] - truth")
    psi_tick_time = np.interp(ticks * T, t, trajectory.column("psi"))
    ax.plot(t, (trajectory.signals["x_hat"][:, 2] - psi_tick_time) / sigma,
            color="tab:purple", lw=0.8, alpha=0.7, label="compensated x[k] - truth")
    ax.axhline(3, color="r", lw=0.8, ls=":")
    ax.axhline(-3, color="r", lw=0.8, ls=":", label="3 sigma")
    ax.set_ylim(-10, 10)
    ax.set_ylabel("psi error [sigma]")
    ax.legend(fontsize=8, loc="upper right")
    ax = axes[2]
    ax.plot(t, trajectory.signals["u_command"][:, 0], color="tab:green", lw=1, label="u commanded")
    ax.plot(t, trajectory.signals["u_motor"][:, 0], color="k", lw=0.8, label="motor theta_ddot")
    ax.set_ylabel("u [rad/s^2]")
    ax.legend(fontsize=8)
    ax = axes[3]
    ax.step(t, trajectory.mode, where="post", color="k", label="true mode")
    ax.step(t, trajectory.signals["mode_hat"][:, 0] + 0.05, where="post", color="tab:blue",
            label="estimated mode")
    ax.set_yticks([m.value for m in Mode], [m.name for m in Mode])
    ax.set_xlabel("t [s]")
    ax.legend(fontsize=8)
    if path is not None:
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return fig


def _count(minimum):
    import argparse

    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, got {text!r}") \
                from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, got {text!r}")
        return value

    return parse


def run_robustness_command(args) -> int:
    """``drake-hoop robustness task1|task2``: the sweep, written to ``DIR/robustness.json``."""
    out = pathlib.Path(args.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {str(out)!r} exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    config = HardwareConfig(latency_periods=args.latency_periods,
                            compensate_delay=not args.no_compensation)
    result = robustness(args.task, trials=args.trials, seed=args.seed, processes=args.processes,
                        config=config)
    write_json(out / "robustness.json", result)
    failures = [o for o in result["outcomes"] if not o["success"]]
    print(f"  {args.task}: success rate {result['success_rate']:.2f} "
          f"({result['successes']}/{result['trials']}, seed {args.seed}) "
          f"in {result['seconds']:.0f} s")
    for o in failures[:5]:
        print(f"  trial {o['perturbation']['trial']}: {o['failure_reason']}")
    print(f"wrote {out / 'robustness.json'}")
    return 0


def register_robustness(subparsers) -> None:
    """Add ``robustness`` to the ``drake-hoop`` subcommands."""
    p = subparsers.add_parser(
        "robustness", help="Monte Carlo of the hardware loop: noise, 5 %% dropped frames, "
                           "I, b, Rb off by up to 5 %%")
    p.add_argument("task", choices=TASKS, help="which task to run through the hardware loop")
    p.add_argument("--trials", type=_count(1), default=100, help="number of trials (100)")
    p.add_argument("--seed", type=_count(0), default=0, help="seed of the sweep (0)")
    p.add_argument("--processes", type=_count(1), default=None,
                   help="worker processes (all cores by default)")
    p.add_argument("--latency-periods", type=_count(0), default=2,
                   help="camera latency in 20 ms periods (2)")
    p.add_argument("--no-compensation", action="store_true",
                   help="turn the EKF's delay compensation (33)-(34) off")
    p.add_argument("--out", default="out", help="output directory")
    p.set_defaults(func=run_robustness_command)


def write_json(path, data) -> None:
    """Write ``data`` as indented JSON (numpy scalars converted)."""
    def default(o):
        if isinstance(o, (np.integer,)):
            return int(o)
        if isinstance(o, (np.floating,)):
            return float(o)
        if isinstance(o, np.ndarray):
            return o.tolist()
        if isinstance(o, HoopParams):
            return dataclasses.asdict(o)
        raise TypeError(f"not JSON-serialisable: {type(o).__name__}")

    pathlib.Path(path).write_text(json.dumps(data, indent=2, default=default))
