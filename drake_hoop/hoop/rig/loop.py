"""The rig loop in simulation: camera, EKF, sampled controller, speed-mode motor
(docs/modelling.md, "The rig").

One `DiagramBuilder` diagram holds the chain of the real rig,

    HoopPlant -> Camera -> DelayCompensatedEKF -> controller (sampled, T = 20 ms)
              -> SpeedCommandIntegrator -> Motor -> HoopPlant,

each block a Drake system of its own (`camera`, `estimation`, `motor` of this package). Two
optional blocks: Task 2's `LandingSpeedMatcher` (`landing`) between the controller and the speed
command, and the `LostBallStop` (`safety`) between the speed command and the motor. The
controllers are the task's (`drake_hoop.hoop.tasks`), evaluated every T on the EKF's estimate
instead of the true state; the Task-2 supervisor switches on the EKF's estimated mode.

- `HardwareConfig`: every setting of the loop (defaults documented there).
- `build_hardware_diagram` / `run_hardware`: one closed-loop run and its summary (success, the
  EKF's error statistics against the camera noise, frames dropped, latency, motor constants).
- `latency_sweep`: the latency at which the loop first fails, with and without compensation.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Multiplexer

from ...checks import (check_bool, check_choice, check_finite_vector, check_instance,
                       check_integer, check_positive, check_probability)
from ...hybrid import HybridTrajectory, simulate_hybrid
from ...interpolation import VectorisedSignal
from ..params import HoopParams
from ..plant import HoopPlant, Mode
from ..lqr import design_drive_balance_lqr, lead_nominal_input
from ..tasks import LoopTask, ThrowTask
from .camera import (DEFAULT_PIXEL_NOISE, DEFAULT_PIXEL_SIZE, Camera, check_blackout,
                     psi_noise_std, tick_index)
from .estimation import FLIGHT_MODELS, DelayCompensatedEKF
from .motor import (DEFAULT_MOTOR_MAX_ACCELERATION, DEFAULT_MOTOR_TIME_CONSTANT, SPEED_COMMANDS,
                    Motor, SpeedCommandIntegrator, check_max_speed, make_speed_command)
from .landing import LandingSpeedMatcher
from .balance import DriveBalancer
from .safety import LostBallStop, check_lost_ball_frames

__all__ = [
    "HardwareConfig",
    "build_hardware_diagram",
    "run_hardware",
    "hardware_summary",
    "lost_ball_summary",
    "latency_sweep",
    "estimation_errors",
    "tracking_error",
    "check_task",
    "check_config",
    "BALANCE_DESIGNS",
]

#: Allowed values of `HardwareConfig.balance_design`.
BALANCE_DESIGNS = ("drive", "continuous")

#: The EKF's psi error is judged after this start-up time, s.
SETTLE_TIME = 0.2


def check_task(task):
    """Return ``task`` if it is a task object (`LOOP` or `THROW`), else raise `ValueError`."""
    return check_instance("task", task, (LoopTask, ThrowTask), "a task (LOOP or THROW)")


def check_config(config) -> "HardwareConfig":
    """``config`` if it is a `HardwareConfig`, the defaults for None; else `ValueError`."""
    if config is None:
        return HardwareConfig()
    return check_instance("config", config, HardwareConfig, "a HardwareConfig or None")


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
        not read). See `DelayCompensatedEKF`'s ``motor_time_constant``; the README carries the
        measured effect.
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
        Saturation of the task's controllers. By default the motor's limit for both tasks: the
        feedback that corrects a model error near the top of the loop, and the balancing of the
        ball that lands with the estimator's and the motor's errors, need more than the plan's
        bound (`controller_saturation`).
    speed_command : {"exact", "euler"}
        How u becomes the motor's speed command: the exact integral ("exact",
        `SpeedCommandIntegrator`) or the forward-Euler staircase updated every period
        ("euler", `EulerSpeedCommand`: about half a period more lag).
    max_hoop_speed : float, optional
        Clip of the speed command, rad/s (None: no limit).
    round_pixels : bool
        Round the measured centroid to whole pixels (False).
    lost_ball_frames : int, optional
        After this many consecutive frames without a valid measurement the speed command goes
        to zero for the rest of the run (`LostBallStop`); None: never.
    camera_blackout : (float, float), optional
        ``(t_start, t_end)``, s: the camera sees nothing in that window (None).
    landing_speed_match : bool
        Task 2: in the flight, drive the hoop to the speed that lands the ball at rest or
        rolling back to the top (`LandingSpeedMatcher`, True), or coast as planned (False).
    capture_gain : float
        `LandingSpeedMatcher`'s ``capture_gain`` (1.0).
    keep_takeoffs : bool, optional
        The EKF's ``keep_takeoffs``; None (the default): on for Task 2, whose ball leaves the
        outer hoop for good, off for Task 1.
    balance_design : {"drive", "continuous"}
        Task 2's balancing on the inner hoop: the discrete-time LQR of the sampled drive (held
        u, motor lag, the Euler staircase's step; `DriveBalancer`, "drive", the default) or the
        task's continuous balancing LQR sampled every period ("continuous").
    throw_feedforward_lead : float, optional
        Task 2: the throw TVLQR's nominal input u* is read this long ahead, s (>= 0;
        `lead_nominal_input`), to cancel the mean lag of the drive that its model does not
        hold. None (the default): for the Euler staircase half a period (the staircase's mean
        lag behind the exact integral) plus ``motor_time_constant``; 0 for the exact command.
        See `throw_lead`.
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
    speed_command: str = "exact"
    max_hoop_speed: float | None = None
    round_pixels: bool = False
    lost_ball_frames: int | None = None
    camera_blackout: tuple | None = None
    landing_speed_match: bool = True
    capture_gain: float = 1.0
    keep_takeoffs: bool | None = None
    balance_design: str = "drive"
    throw_feedforward_lead: float | None = None

    def __post_init__(self):
        # Checked here, once, so that a bad setting fails before any planning or simulation (and
        # is not reported as every robustness trial failing); the rules are the blocks' own.
        for name in ("period", "pixel_size", "motor_time_constant", "motor_max_acceleration",
                     "gate"):
            object.__setattr__(self, name, check_positive(name, getattr(self, name)))
        for name in ("pixel_noise", "process_noise", "capture_gain"):
            object.__setattr__(self, name, check_positive(name, getattr(self, name), allow_zero=True))
        for name in ("dropout_probability", "outlier_probability"):
            object.__setattr__(self, name, check_probability(name, getattr(self, name)))
        for name in ("latency_periods", "seed"):
            object.__setattr__(self, name, check_integer(name, getattr(self, name)))
        if self.estimator_latency_periods is not None:
            check_integer("estimator_latency_periods", self.estimator_latency_periods)
        check_integer("compensation_substeps", self.compensation_substeps, minimum=1)
        check_choice("flight_model", self.flight_model, FLIGHT_MODELS)
        for name in ("compensate_delay", "estimator_motor_model", "round_pixels",
                     "landing_speed_match"):
            object.__setattr__(self, name, check_bool(name, getattr(self, name)))
        check_choice("speed_command", self.speed_command, SPEED_COMMANDS)
        check_choice("balance_design", self.balance_design, BALANCE_DESIGNS)
        if self.keep_takeoffs is not None:
            check_bool("keep_takeoffs", self.keep_takeoffs)
        object.__setattr__(self, "max_hoop_speed",
                           check_max_speed("max_hoop_speed", self.max_hoop_speed))
        object.__setattr__(self, "lost_ball_frames",
                           check_lost_ball_frames("lost_ball_frames", self.lost_ball_frames))
        object.__setattr__(self, "camera_blackout",
                           check_blackout("camera_blackout", self.camera_blackout))
        if self.plant_params is not None:
            check_instance("plant_params", self.plant_params, HoopParams, "a HoopParams or None")
        object.__setattr__(self, "initial_estimate_error", tuple(float(v) for v in (
            check_finite_vector("initial_estimate_error", self.initial_estimate_error, 2))))
        if self.controller_u_max is not None:
            check_positive("controller_u_max", self.controller_u_max)
        if self.throw_feedforward_lead is not None:
            object.__setattr__(self, "throw_feedforward_lead", check_positive(
                "throw_feedforward_lead", self.throw_feedforward_lead, allow_zero=True))

    def replace(self, **changes) -> "HardwareConfig":
        """A copy with some settings changed."""
        return dataclasses.replace(self, **changes)

    @property
    def controller_saturation(self) -> float:
        """The task controllers' saturation on the rig, rad/s^2: ``controller_u_max``, else the
        motor's limit. The loop's plan uses nearly all of its own u_max near the top, where a
        model error needs feedback beyond it, and balancing a landed ball needs more than the
        throw plan's bound; the motor can give both."""
        if self.controller_u_max is not None:
            return self.controller_u_max
        return self.motor_max_acceleration

    @property
    def throw_lead(self) -> float:
        """The lead of the throw's nominal input, s: ``throw_feedforward_lead``, or its default
        (half a period plus the motor's time constant for the Euler staircase, else 0)."""
        if self.throw_feedforward_lead is not None:
            return self.throw_feedforward_lead
        if self.speed_command != "euler":
            return 0.0
        return 0.5 * self.period + self.motor_time_constant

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



def build_hardware_diagram(task, plan, config: HardwareConfig | None = None, *,
                           controller=None, builder_hook: Callable | None = None):
    """The closed loop of the rig for ``task`` around ``plan`` in one diagram.

    Parameters
    ----------
    task : LoopTask or ThrowTask
        Whose controllers to use (`LOOP`: TVLQR then hold LQR; `THROW`: throw TVLQR, coasting and
        balancing LQR under the mode supervisor), sampled every ``config.period``.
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
        ``controller`` (and for Task 2 the throw/balance controllers, ``supervisor`` and
        ``landing_matcher``; ``lost_ball_stop`` with ``config.lost_ball_frames``), ``command``
        (the output port of the u sent to the drive) and ``config``.
    """
    task = check_task(task)
    config = check_config(config)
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
        outlier_probability=config.outlier_probability, seed=config.seed,
        round_pixels=config.round_pixels, blackout=config.camera_blackout))
    ekf = builder.AddNamedSystem("ekf", DelayCompensatedEKF(
        model, period=T, latency_periods=ekf_latency, compensate_delay=config.compensate_delay,
        position_noise=max(config.pixel_size * config.pixel_noise, 1e-6),
        process_noise=config.process_noise, gate=config.gate, flight_model=config.flight_model,
        compensation_substeps=config.compensation_substeps,
        motor_time_constant=_estimator_motor_lag(config),
        keep_takeoffs=config.keep_takeoffs if config.keep_takeoffs is not None
        else isinstance(task, ThrowTask), command_changes=_command_changes(plan, controller)))
    if controller is not None:
        controller = builder.AddNamedSystem("controller", controller)
        parts = {"controller": controller}
        command = controller.GetOutputPort("hoop_acceleration")
        state_inputs, mode_inputs = [controller.GetInputPort("state")], []
    else:
        parts = task.add_controllers(builder, plan, period=T, u_max=config.controller_saturation,
                                     design=_throw_design(task, plan, config))
        command = parts.pop("command")
        state_inputs, mode_inputs = parts.pop("state_inputs"), parts.pop("mode_inputs")
    if controller is None and isinstance(task, ThrowTask) and config.landing_speed_match:
        command = _add_landing_matcher(builder, parts, command, ekf, model, config,
                                       config.controller_saturation)
    if controller is None and isinstance(task, ThrowTask) and config.balance_design == "drive":
        command = _add_drive_balancer(builder, parts, command, ekf, plan, config,
                                      config.controller_saturation)
    integrator = builder.AddNamedSystem("speed_command", make_speed_command(
        config.speed_command, period=T, max_speed=config.max_hoop_speed,
        command_changes=_command_changes(plan, controller)))
    motor = builder.AddNamedSystem("motor", Motor(config.motor_time_constant,
                                                  config.motor_max_acceleration))

    builder.Connect(plant.GetOutputPort("state"), camera.GetInputPort("state"))
    for name in ("psi_measured", "r_measured", "frame_valid"):
        builder.Connect(camera.GetOutputPort(name), ekf.GetInputPort(name))
    for port in state_inputs:
        builder.Connect(ekf.GetOutputPort("state_estimate"), port)
    for port in mode_inputs:  # the supervisor's command holds between ticks
        builder.Connect(ekf.GetOutputPort("held_mode_estimate"), port)
    builder.Connect(command, integrator.GetInputPort("hoop_acceleration"))
    builder.Connect(command, ekf.GetInputPort("hoop_acceleration"))
    builder.Connect(_add_lost_ball_stop(builder, parts, integrator, camera, config),
                    motor.GetInputPort("speed_command"))
    builder.Connect(motor.GetOutputPort("hoop_acceleration"), plant.GetInputPort("hoop_acceleration"))
    parts.update(plant=plant, camera=camera, ekf=ekf, speed_command=integrator, motor=motor,
                 command=command, config=config)
    if builder_hook is not None:
        builder_hook(builder, parts)
    diagram = builder.Build()
    diagram.set_name(f"{task.name}_hardware")
    return diagram, parts


def _command_changes(plan, controller):
    """When the command changes between ticks: at Tf, where the task's sampled controller takes
    one more sample to hand over (none for a custom ``controller``, sampled at the ticks)."""
    return (plan.Tf,) if controller is None else ()


def _throw_design(task, plan, config):
    """Task 2's sampled throw TVLQR with its nominal input led by ``config.throw_lead``
    (`lead_nominal_input`); None (the task's own design) for Task 1 or no lead."""
    if not isinstance(task, ThrowTask) or config.throw_lead == 0.0:
        return None
    return lead_nominal_input(task.design(plan, config.period), config.throw_lead)


def _estimator_motor_lag(config):
    """The EKF's motor time constant: the motor's, plus half a period for the Euler staircase
    (which holds each speed step for a period: about half a period more lag than the exact
    integral the EKF assumes); None without the motor model."""
    if not config.estimator_motor_model:
        return None
    extra = 0.5 * config.period if config.speed_command == "euler" else 0.0
    return config.motor_time_constant + extra


def _add_landing_matcher(builder, parts, command, ekf, model, config, u_max):
    """Put a `LandingSpeedMatcher` after the task's ``command``; returns the new command port."""
    matcher = builder.AddNamedSystem("landing_matcher", LandingSpeedMatcher(
        model, period=config.period, u_max=u_max, motor_time_constant=config.motor_time_constant,
        capture_gain=config.capture_gain))
    builder.Connect(command, matcher.GetInputPort("command"))
    for port, source in (("mode", "mode_estimate"), ("state", "state_estimate"),
                         ("flight", "flight_estimate"), ("frame_counts", "frame_counts")):
        builder.Connect(ekf.GetOutputPort(source), matcher.GetInputPort(port))
    parts["landing_matcher"] = matcher
    return matcher.GetOutputPort("hoop_acceleration")


def _add_drive_balancer(builder, parts, command, ekf, plan, config, u_max):
    """Put a `DriveBalancer` after ``command``; returns the new command port."""
    design = design_drive_balance_lqr(plan.params, config.period, config.motor_time_constant,
                                      config.speed_command)
    balancer = builder.AddNamedSystem("drive_balancer", DriveBalancer(
        design, u_max, command_changes=_command_changes(plan, None)))
    builder.Connect(command, balancer.GetInputPort("command"))
    for port, source in (("mode", "mode_estimate"), ("state", "state_estimate")):
        builder.Connect(ekf.GetOutputPort(source), balancer.GetInputPort(port))
    parts["drive_balancer"] = balancer
    return balancer.GetOutputPort("hoop_acceleration")


def _add_lost_ball_stop(builder, parts, integrator, camera, config):
    """The speed command port for the motor: the integrator's, through a `LostBallStop` when
    ``config.lost_ball_frames`` is set."""
    speed = integrator.GetOutputPort("speed_command")
    if config.lost_ball_frames is None:
        return speed
    stop = builder.AddNamedSystem("lost_ball_stop", LostBallStop(config.lost_ball_frames,
                                                                 config.period))
    builder.Connect(speed, stop.GetInputPort("speed_command"))
    for name in ("frame_valid", "frame_time"):
        builder.Connect(camera.GetOutputPort(name), stop.GetInputPort(name))
    parts["lost_ball_stop"] = stop
    return stop.GetOutputPort("speed_command")


def _extra_signals(parts) -> dict:
    """Signals of the optional blocks: the landing matcher's and the lost-ball stop's."""
    out = {}
    if "landing_matcher" in parts:
        out["landing_matching"] = parts["landing_matcher"].GetOutputPort("matching")
    if "drive_balancer" in parts:
        out["drive_balancing"] = parts["drive_balancer"].GetOutputPort("balancing")
    if "lost_ball_stop" in parts:
        out["motor_stopped"] = parts["lost_ball_stop"].GetOutputPort("stopped")
        out["stop_time"] = parts["lost_ball_stop"].GetOutputPort("stop_time")
    return out


#: Signals packed in one vector port each (one evaluation per sample): the port's name in
#: `_recorded_ports` and the signals in its columns.
_PACKED_SIGNALS = {
    "estimates": (("x_hat", 0, 4), ("x_delayed", 4, 8), ("mode_hat", 8, 9),
                  ("frame_counts", 9, 13)),
    "frame": (("psi_measured", 1, 2), ("frame_valid", 3, 4)),
}


def _recorded_ports(parts) -> tuple[dict, dict]:
    """The ports `run_hardware` records, the EKF's and the camera's as their packed vectors:
    those held between the ticks (the sampled systems' outputs; the controller's command is
    held by the contract of `build_hardware_diagram`) and those of the drive, which change
    with the continuous state."""
    held = {"estimates": parts["ekf"].GetOutputPort("estimates"), "u_command": parts["command"],
            "frame": parts["camera"].GetOutputPort("frame")}
    held.update(_extra_signals(parts))
    drive = {"u_motor": parts["motor"].GetOutputPort("hoop_acceleration"),
             "speed_command": parts["speed_command"].GetOutputPort("speed_command")}
    return held, drive


def _add_recorded_vectors(builder, parts) -> dict:
    """One `Multiplexer` each of the held and of the drive's recorded ports (the recorder then
    reads one port per kind); their outputs are ``parts["recorded_held"]`` and
    ``parts["recorded_drive"]``. Returns the columns of each: kind to (signal, first, end),
    the packed ports split."""
    columns = {}
    for kind, ports in zip(("held", "drive"), _recorded_ports(parts)):
        sizes = [port.size() for port in ports.values()]
        mux = builder.AddNamedSystem(f"recorded_{kind}_signals", Multiplexer(sizes))
        columns[kind], start = [], 0
        for index, (name, port) in enumerate(ports.items()):
            builder.Connect(port, mux.get_input_port(index))
            parts_of = _PACKED_SIGNALS.get(name, ((name, 0, port.size()),))
            columns[kind] += [(signal, start + lo, start + hi) for signal, lo, hi in parts_of]
            start += port.size()
        parts[f"recorded_{kind}"] = mux.get_output_port(0)
    return columns


def _recorded_drive(diagram, parts):
    """The recorded drive vector [u_motor, speed_command]: a `VectorisedSignal` formed from the
    interpolated states of the speed command's integral and the motor (no port evaluation per
    sample) when the motor follows the speed command directly; else the port itself."""
    port, motor, command = parts["recorded_drive"], parts["motor"], parts["speed_command"]
    if "lost_ball_stop" in parts:
        return port
    probe = diagram.CreateDefaultContext()  # each state's index in the root state vector
    probe.SetContinuousState(np.arange(probe.num_continuous_states(), dtype=float))

    def index(system):
        return int(system.GetMyContextFromRoot(probe).get_continuous_state_vector().GetAtIndex(0))

    omega = index(motor)
    if isinstance(command, SpeedCommandIntegrator):
        integral = index(command)

        def speeds(context, states):
            return command.speed_commands(states[:, integral])
    else:  # a discrete speed command: held between the updates
        def speeds(context, states):
            held = command.GetOutputPort("speed_command").Eval(
                command.GetMyContextFromRoot(context))
            return np.full(len(states), held[0])

    def rows(context, states):
        commanded = speeds(context, states)
        return np.column_stack([motor.accelerations(commanded, states[:, omega]), commanded])

    return VectorisedSignal(port, rows,
                            reads_context=not isinstance(command, SpeedCommandIntegrator))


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


def run_hardware(task, plan, config: HardwareConfig | None = None, *, x0=None,
                 t_final: float | None = None, controller=None, builder_hook=None,
                 success: Callable | None = None, accuracy: float = 2e-5,
                 initial_mode: Mode = Mode.OUTER):
    """Simulate the hardware loop once and summarise it.

    Parameters
    ----------
    task : LoopTask or ThrowTask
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
        task's judge by default (see `hardware_summary`).
    accuracy : float
        Integrator and witness accuracy (the loop's commands are piecewise constant and the
        motor lags, so a tighter accuracy costs steps without a visible change; the default's
        final rates stay within 1e-5 of a run at 1e-10, `benchmarks/bench_sim.py`).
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
    task = check_task(task)
    config = check_config(config)
    x0 = plan.x_traj.value(0.0).ravel() if x0 is None else check_finite_vector("x0", x0, 4)
    t_final = plan.Tf + 2.0 if t_final is None else check_positive("t_final", t_final)
    columns = {}

    def hook(builder, parts):
        columns.update(_add_recorded_vectors(builder, parts))
        if builder_hook is not None:
            builder_hook(builder, parts)

    diagram, parts = build_hardware_diagram(task, plan, config, controller=controller,
                                            builder_hook=hook)
    initial_mode = Mode(initial_mode)
    if initial_mode is Mode.FREE:
        raise ValueError("initial_mode must be OUTER or INNER, got FREE")
    context = _initial_context(diagram, parts, x0, config, initial_mode)
    error = None
    try:
        # The camera, EKF and controller are discrete (their events end the steps), the plant
        # and the motor smooth in between: the fifth-order step, free; samples every 2 ms, of
        # the two recorded vectors (the held one evaluated once per step at most).
        trajectory = simulate_hybrid(diagram, parts["plant"], t_final, context=context,
                                     signals={"drive": _recorded_drive(diagram, parts)},
                                     held_signals={"held": parts["recorded_held"]},
                                     accuracy=accuracy, integrator="runge_kutta5",
                                     max_step=None, sample_period=2e-3)
        for kind, kind_columns in columns.items():
            recorded = trajectory.signals.pop(kind)
            trajectory.signals.update({name: recorded[:, lo:hi].copy()
                                       for name, lo, hi in kind_columns})
        if trajectory.termination:
            error = f"simulation terminated: {trajectory.termination}"
    except (RuntimeError, FloatingPointError) as err:  # a failed run is a failed trial, said so
        error = f"simulation stopped: {err}"
        trajectory = None
    summary = hardware_summary(task, plan, trajectory, parts, success=success, error=error)
    return trajectory, summary


def _per_tick(trajectory, name, period):
    """The signal's value at each tick k (its output is piecewise constant from tick to tick)."""
    ticks = np.array([tick_index(t, period) for t in trajectory.t])
    keep = np.flatnonzero(np.diff(np.append(-1, ticks)) > 0)
    return ticks[keep], trajectory.signals[name][keep]


def estimation_errors(trajectory: HybridTrajectory, parts) -> dict:
    """The EKF's psi errors at the control ticks, in rad and in camera noise standard deviations.

    ``delayed``: the filtered x[k-L] against the true psi at the frame's time (k - L) T, the error
    bounded by 3 sigma after `SETTLE_TIME`; ``compensated``: x[k] (after (33)-(34)) against the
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
    # With a noiseless camera (sigma 0) errors in sigmas are undefined: None, not Infinity.
    in_sigmas = (lambda v: float(v / sigma)) if sigma > 0 else (lambda v: None)
    for name, est, truth, t in (("delayed", x_delayed[:, 2], true_frame, t_frame),
                                ("compensated", x_hat[:, 2], true_now, t_now)):
        use = rolling & (t >= SETTLE_TIME)
        err = (est - truth)[use]
        if err.size == 0:
            out[name] = None
            continue
        out[name] = {"rms": float(np.sqrt(np.mean(err**2))), "max_abs": float(np.max(np.abs(err))),
                     "rms_sigma": in_sigmas(np.sqrt(np.mean(err**2))),
                     "max_sigma": in_sigmas(np.max(np.abs(err))),
                     "fraction_over_3_sigma": (float(np.mean(np.abs(err) > 3 * sigma))
                                               if sigma > 0 else None),
                     "samples": int(err.size)}
    return out


def tracking_error(trajectory: HybridTrajectory, plan) -> dict:
    """RMS and maximum of psi - psi*(t) over the plan's [0, Tf], rad."""
    t = trajectory.t[trajectory.t <= plan.Tf]
    psi = trajectory.column("psi")[trajectory.t <= plan.Tf]
    nominal = np.array([plan.x_traj.value(ti)[2, 0] for ti in t])
    err = psi - nominal
    return {"psi_rms": float(np.sqrt(np.mean(err**2))), "psi_max_abs": float(np.max(np.abs(err)))}


def lost_ball_summary(trajectory: HybridTrajectory, config: HardwareConfig) -> dict:
    """The lost-ball stop's record: ``lost_ball_frames`` (the setting), ``motor_stopped`` and
    ``stop_time`` (s, None if it never stopped)."""
    out = {"lost_ball_frames": config.lost_ball_frames, "motor_stopped": False,
           "stop_time": None}
    if "motor_stopped" in trajectory.signals and trajectory.signals["motor_stopped"][-1, 0] > 0.5:
        out.update(motor_stopped=True, stop_time=float(trajectory.signals["stop_time"][-1, 0]))
    return out


def hardware_summary(task, plan, trajectory, parts, *, success=None, error=None) -> dict:
    """The ``hardware`` block of the task JSON: outcome, EKF statistics, frames, latency, motor.

    Parameters
    ----------
    task : LoopTask or ThrowTask
        Its ``judge`` decides success (through the full loop), unless ``success`` is given.
    plan : the task's plan
    trajectory : HybridTrajectory or None
    parts : dict
        The parts of `build_hardware_diagram`.
    success : callable, optional
        ``success(trajectory) -> (bool, str)``.
    error : str, optional
        Why the run stopped early (a failed run).

    Returns
    -------
    dict
    """
    config = parts["config"]
    ekf, motor = parts["ekf"], parts["motor"]
    block = {"task": task.name, "latency_s": config.latency_s,
             "latency_periods": config.latency_periods, "period_s": config.period,
             "compensate_delay": config.compensate_delay,
             "camera": {"pixel_size_m": config.pixel_size, "pixel_noise_px": config.pixel_noise,
                        "psi_std_outer_rad": psi_noise_std(ekf.coeffs[Mode.OUTER].rho,
                                                           config.pixel_size, config.pixel_noise),
                        "dropout_probability": config.dropout_probability,
                        "outlier_probability": config.outlier_probability, "seed": config.seed,
                        "round_pixels": config.round_pixels,
                        "blackout_s": (list(config.camera_blackout)
                                       if config.camera_blackout is not None else None)},
             "motor": {"time_constant_s": motor.time_constant,
                       "max_acceleration": motor.max_acceleration},
             "drive": {"speed_command": config.speed_command,
                       "max_hoop_speed": config.max_hoop_speed,
                       "landing_speed_match": "landing_matcher" in parts,
                       "balance_design": ("drive" if "drive_balancer" in parts
                                          else "continuous"),
                       "throw_feedforward_lead_s": (config.throw_lead
                                                    if isinstance(task, ThrowTask) else None)},
             "ekf": {"process_noise": ekf.process_noise, "gate_sigma": ekf.gate,
                     "flight_model": ekf.flight_model, "filter_substeps": ekf.filter_substeps,
                     "compensation_substeps": ekf.compensation_substeps,
                     "motor_time_constant_s": ekf.motor_time_constant}}
    if trajectory is None or error:
        block.update(success=False, failure_reason=error or "no trajectory")
        return block
    if success is not None:
        ok, reason = success(trajectory)
        task_summary = {}
    else:
        ok, reason, task_summary = task.judge(trajectory, plan)
    counts = trajectory.signals["frame_counts"][-1]
    lost = lost_ball_summary(trajectory, config)
    if lost["motor_stopped"]:
        reason = (f"motor stopped at t = {lost['stop_time']:.2f} s after "
                  f"{config.lost_ball_frames} frames without the ball" + (
                      f"; {reason}" if reason else ""))
    block.update(success=bool(ok), failure_reason=reason, task_summary=task_summary,
                 frames={"used": int(counts[0]), "dropped": int(counts[1]),
                         "rejected": int(counts[2]), "used_in_flight": int(counts[3])},
                 estimation=estimation_errors(trajectory, parts),
                 tracking=tracking_error(trajectory, plan),
                 u_motor_max_abs=float(np.max(np.abs(trajectory.signals["u_motor"]))),
                 hoop_speed_max_abs=float(np.max(np.abs(trajectory.column("theta_dot")))),
                 lost_ball=lost,
                 events=[(float(t), Mode(a).name, Mode(b).name) for t, a, b in trajectory.events])
    return block



def latency_sweep(task, plan, latencies=range(0, 7), config: HardwareConfig | None = None,
                  compensate=(True, False), **run_options) -> dict:
    """Run the loop at each latency with and without compensation; find where each first fails.

    Parameters
    ----------
    task : LoopTask or ThrowTask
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
            _, s = run_hardware(task, plan, config.replace(latency_periods=int(L),
                                                                compensate_delay=comp),
                                **run_options)
            runs.append({"latency_periods": int(L), "latency_s": int(L) * config.period,
                         "compensate_delay": comp, "success": s["success"],
                         "failure_reason": s["failure_reason"],
                         "tracking_psi_rms": s.get("tracking", {}).get("psi_rms")})
            if not s["success"] and first[key] is None:
                first[key] = int(L) * config.period
    return {"task": task.name, "runs": runs, "first_failure_s": first}
