"""The hoop's drive in speed mode: u integrated into a speed command, a lagging motor.

The hoop paper, sec. 4.1.

The rig's BLDC motor runs under a PearControl ESC3 regulator in speed mode. The controllers of
Tasks 1 and 2 output u = theta_ddot, so the paper integrates u numerically into the speed command
theta_dot_des and lets the regulator's own loop follow it. Here `SpeedCommandIntegrator` is that
integration and `Motor` the regulated motor: a first-order speed lag with an acceleration
(torque) limit. The plant then receives the motor's actual theta_ddot, not the controller's u.

Two speed commands: `SpeedCommandIntegrator`, the exact integral of u (a continuous state), and
`EulerSpeedCommand`, the forward-Euler staircase a 50 Hz controller computes
(theta_dot_des[k+1] = theta_dot_des[k] + T u[k], held between ticks), which lags the exact
integral by about half a period. Either may clip the command to a largest hoop speed, in one of
two ways (`SPEED_CLIPS`): the integral's state stops at the limit ("state") or the integral runs
on and only the command it gives is clipped ("output": it winds up, and a command back from the
limit waits until the integral has come back); and either may limit u before it is integrated
(``u_limit``). `make_speed_command` picks one by name.

Defaults (choices; the paper gives no motor data): time constant 10 ms, a speed loop of about
16 Hz bandwidth, plausible for a hobby BLDC under an ESC driving a light 3D-printed hoop; and an
acceleration limit of 300 rad/s^2, three times the planner's u_max = 100 rad/s^2, so the limit is
reached only by feedback transients.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import (BasicVector, Diagram, DiagramBuilder, EventStatus,
                                       LeafSystem)
from pydrake.systems.primitives import Gain, Integrator, MatrixGain, Multiplexer, Saturation

from ...checks import check_choice, check_finite_number, check_positive
from .applied import AppliedCommand
from .camera import tick_index

__all__ = ["SpeedCommandIntegrator", "EulerSpeedCommand", "Motor", "make_speed_command",
           "check_max_speed", "SPEED_COMMANDS", "SPEED_CLIPS", "DEFAULT_MOTOR_TIME_CONSTANT",
           "DEFAULT_MOTOR_MAX_ACCELERATION"]

#: The speed commands `make_speed_command` builds.
SPEED_COMMANDS = ("exact", "euler")
#: Where the speed command's clip acts: on the integral's state, or on its output (windup).
SPEED_CLIPS = ("state", "output")


def check_max_speed(name: str, value):
    """Return ``value`` as a float > 0 (rad/s), or None (no limit); else raise `ValueError`.

    Parameters
    ----------
    name, value : str, float or None
        As in `drake_hoop.checks.check_positive`, with ``value`` the speed limit, rad/s (> 0), or
        None for no limit.
    """
    return None if value is None else check_positive(name, value)


def _clip(speed: float, max_speed) -> float:
    return speed if max_speed is None else min(max(speed, -max_speed), max_speed)


def _check_drive_law(speed_clip, u_limit):
    """(speed_clip, u_limit) checked: one of `SPEED_CLIPS`, and a float > 0 or None."""
    return (check_choice("speed_clip", speed_clip, SPEED_CLIPS),
            None if u_limit is None else check_positive("u_limit", u_limit))

#: Time constant of the motor's speed loop, s.
DEFAULT_MOTOR_TIME_CONSTANT = 0.01
#: Largest angular acceleration the motor delivers, rad/s^2.
DEFAULT_MOTOR_MAX_ACCELERATION = 300.0


class _SpeedState(Diagram):
    """A Diagram around one integrator (Drake's `Integrator`, or `_ClampedIntegrator`) whose
    state is a speed, rad/s (the integrator's output depends on its state only). With Drake's
    blocks a simulation evaluates them without calling Python."""

    def __init__(self, initial_speed: float):
        super().__init__()
        self.initial_speed = check_finite_number("initial_speed", initial_speed)

    def _build(self, builder, integrator) -> None:
        builder.BuildInto(self)
        self._integrator = integrator
        if isinstance(integrator, Integrator):  # (a `_ClampedIntegrator` is built at its start)
            integrator.set_default_integral_value([self.initial_speed])

    def set_speed(self, context, speed: float) -> None:
        """Set the speed in this system's ``context``."""
        self._integrator.set_integral_value(
            self.GetMutableSubsystemContext(self._integrator, context),
            [check_finite_number("speed", speed)])


class _ClampedIntegrator(LeafSystem):
    """A one-state integrator of its input whose integral stops at +-``limit`` instead of
    winding up (a law Drake's blocks do not have), starting at ``initial``; ``set_integral_value``
    as in Drake's `Integrator`, so `_SpeedState` holds either."""

    def __init__(self, limit: float, initial: float):
        super().__init__()
        self.limit = limit
        self.DeclareVectorInputPort("u", 1)
        self.DeclareContinuousState(BasicVector([initial]))
        # Clipped here too: the integration step that reaches the limit may pass it a little.
        self.DeclareVectorOutputPort(
            "y", BasicVector(1),
            lambda context, out: out.SetAtIndex(0, _clip(
                context.get_continuous_state_vector().GetAtIndex(0), self.limit)),
            prerequisites_of_calc={self.all_state_ticket()})

    def set_integral_value(self, context, value) -> None:
        """Set the integral in this system's ``context``."""
        context.SetContinuousState([float(value[0])])

    def DoCalcTimeDerivatives(self, context, derivatives):
        u = self.get_input_port(0).Eval(context)[0]
        speed = context.get_continuous_state_vector().GetAtIndex(0)
        if (speed >= self.limit and u > 0) or (speed <= -self.limit and u < 0):
            u = 0.0
        derivatives.get_mutable_vector().SetAtIndex(0, u)


class SpeedCommandIntegrator(_SpeedState):
    """theta_dot_des(t) = theta_dot_0 + integral of u: the paper's speed command (sec. 4.1).

    The integration is exact (continuous state), so a zero-order-held u becomes a piecewise-linear
    speed command. With ``max_speed`` the command stays in [-max_speed, max_speed] (the integral
    stops at the limit instead of winding up). A Diagram around Drake's `Integrator` (no Python
    in the simulation's derivative evaluations), or with ``max_speed`` around a Python
    integrator that stops at the limit.

    Ports
    -----
    input ``hoop_acceleration`` (1): the controller's u = theta_ddot, rad/s^2.
    output ``speed_command`` (1): theta_dot_des, rad/s (depends on the state only).

    Parameters
    ----------
    initial_speed : float
        theta_dot_des at the start, rad/s (0: the hoop at rest). Can also be set per context with
        `set_speed`.
    max_speed : float, optional
        Largest |theta_dot_des|, rad/s (None: no limit).
    speed_clip : {"state", "output"}
        The clip on the integral's state ("state", no windup) or on its output only ("output",
        the integral winds up; Drake's `Integrator` and a `Saturation`).
    u_limit : float, optional
        u is limited to +-``u_limit`` before it is integrated, rad/s^2 (None: not).
    """

    def __init__(self, initial_speed: float = 0.0, max_speed: float | None = None,
                 speed_clip: str = "state", u_limit: float | None = None):
        super().__init__(initial_speed)
        self.max_speed = check_max_speed("max_speed", max_speed)
        self.speed_clip, self.u_limit = _check_drive_law(speed_clip, u_limit)
        builder = DiagramBuilder()
        clamped = self.max_speed is not None and self.speed_clip == "state"
        law = (_ClampedIntegrator(self.max_speed, self.initial_speed) if clamped
               else Integrator(1))
        integral = builder.AddNamedSystem("speed_integral", law)
        if self.u_limit is None:
            builder.ExportInput(integral.get_input_port(0), "hoop_acceleration")
        else:
            limit = builder.AddNamedSystem("u_limit", Saturation([-self.u_limit], [self.u_limit]))
            builder.ExportInput(limit.get_input_port(0), "hoop_acceleration")
            builder.Connect(limit.get_output_port(0), integral.get_input_port(0))
        output = integral.get_output_port(0)
        if self.max_speed is not None and not clamped:
            clip = builder.AddNamedSystem("speed_clip", Saturation([-self.max_speed],
                                                                   [self.max_speed]))
            builder.Connect(output, clip.get_input_port(0))
            output = clip.get_output_port(0)
        builder.ExportOutput(output, "speed_command")
        self._build(builder, integral)

    def speed_commands(self, integrals) -> np.ndarray:
        """The ``speed_command`` output for the integral values ``integrals`` (its state), all at
        once: the same floats as the port's."""
        integrals = np.asarray(integrals, dtype=float)
        if self.max_speed is None:
            return integrals
        return np.minimum(np.maximum(integrals, -self.max_speed), self.max_speed)


class EulerSpeedCommand(LeafSystem):
    """theta_dot_des[k+1] = clip(theta_dot_des[k] + T u[k]): the speed command as a sampled
    controller computes it, a staircase held between ticks (sec. 4.1).

    At tick k the step uses the u held over the period that ends there (u[k-1] as it stood
    just after tick k-1, `AppliedCommand`), so the staircase lags the exact integral of a
    zero-order-held u by about half a period.

    Ports
    -----
    Those of `SpeedCommandIntegrator`: input ``hoop_acceleration`` (u, rad/s^2), output
    ``speed_command`` (theta_dot_des, rad/s, from the state only).

    Parameters
    ----------
    period : float
        Update period T, s (0.02).
    initial_speed, max_speed : float
        As in `SpeedCommandIntegrator` (``max_speed`` None: no limit).
    command_changes : sequence of float
        Times between the ticks at which the held u changes, s (`AppliedCommand`).
    speed_clip, u_limit
        As in `SpeedCommandIntegrator`: with ``"output"`` the state is the unclipped sum and the
        output its clip; ``u_limit`` limits u before the Euler step.
    """

    def __init__(self, period: float = 0.02, initial_speed: float = 0.0,
                 max_speed: float | None = None, command_changes=(), speed_clip: str = "state",
                 u_limit: float | None = None):
        super().__init__()
        self.period = check_positive("period", period)
        self.initial_speed = check_finite_number("initial_speed", initial_speed)
        self.max_speed = check_max_speed("max_speed", max_speed)
        self.speed_clip, self.u_limit = _check_drive_law(speed_clip, u_limit)
        output_clip = self.max_speed if self.speed_clip == "output" else None
        command = self.DeclareVectorInputPort("hoop_acceleration", 1)
        self._speed = self.DeclareDiscreteState(BasicVector([self.initial_speed]))
        self._applied = AppliedCommand(self, command, self.period, command_changes)
        # At the ticks k T themselves (the times of the other blocks' updates, which it must not
        # see), from the first: nothing was applied before tick 0.
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._step)
        if output_clip is None:
            self.DeclareVectorOutputPort(
                "speed_command", BasicVector(1),
                lambda context, out: out.SetFromVector(
                    context.get_discrete_state(self._speed).value()),
                prerequisites_of_calc={self.xd_ticket()})
        else:
            self.DeclareVectorOutputPort(
                "speed_command", BasicVector(1),
                lambda context, out: out.SetAtIndex(0, _clip(
                    context.get_discrete_state(self._speed).GetAtIndex(0), output_clip)),
                prerequisites_of_calc={self.xd_ticket()})

    def set_speed(self, context, speed: float) -> None:
        """Set theta_dot_des (the integral's state) in this system's ``context``."""
        context.SetDiscreteState(self._speed, [check_finite_number("speed", speed)])

    def _step(self, context, discrete_state):
        k = tick_index(context.get_time(), self.period)
        if k < 1:
            return EventStatus.DidNothing()
        speed = context.get_discrete_state(self._speed).GetAtIndex(0)
        u = _clip(self._applied.before_tick(context, k), self.u_limit)
        state_clip = self.max_speed if self.speed_clip == "state" else None
        discrete_state.get_mutable_vector(self._speed).SetAtIndex(
            0, _clip(speed + self.period * u, state_clip))
        return EventStatus.Succeeded()


def make_speed_command(kind: str = "exact", *, period: float = 0.02,
                       max_speed: float | None = None, command_changes=(),
                       speed_clip: str = "state", u_limit: float | None = None):
    """The speed command ``kind`` (`SPEED_COMMANDS`): ``"exact"``, `SpeedCommandIntegrator`;
    ``"euler"``, `EulerSpeedCommand` at ``period`` (with ``command_changes``); either clipped
    at ``max_speed`` (on its state or its output, ``speed_clip``), u limited to ``u_limit``
    first.

    Parameters
    ----------
    kind : {"exact", "euler"}, optional
        Which speed command; ``"exact"`` by default.
    period : float, optional
        Update period T of the Euler command, s (0.02 by default); unused for ``"exact"``.
    max_speed : float, optional
        Limit of the speed command, rad/s; None (the default) for no limit.
    command_changes : sequence of float, optional
        Times between the ticks at which the held u changes, s (Euler command only; none by
        default).
    speed_clip : {"state", "output"}, optional
        Where the clip acts (`SPEED_CLIPS`; ``"state"`` by default).
    u_limit : float, optional
        u limited to +-this before it is integrated, rad/s^2 (None: not).
    """
    kind = check_choice("speed_command", kind, SPEED_COMMANDS)
    if kind == "exact":
        return SpeedCommandIntegrator(max_speed=max_speed, speed_clip=speed_clip, u_limit=u_limit)
    return EulerSpeedCommand(period, max_speed=max_speed, command_changes=command_changes,
                             speed_clip=speed_clip, u_limit=u_limit)


class Motor(_SpeedState):
    """The hoop motor in speed mode: first-order speed lag with an acceleration limit.

    ``theta_ddot = clip((gain theta_dot_des - omega) / time_constant, -max_acceleration,
    max_acceleration)``, ``omega_dot = theta_ddot``, where omega is the motor's (= the hoop's)
    speed. The motor keeps omega as its own state; started at the plant's theta_dot it stays equal
    to it, because both integrate the same theta_ddot. A Diagram of Drake blocks: the speed error
    (`Multiplexer`, `MatrixGain`), the gain 1 / time_constant, a `Saturation` and the
    `Integrator` of omega.

    Ports
    -----
    input ``speed_command`` (1): theta_dot_des, rad/s.
    output ``hoop_acceleration`` (1): the delivered theta_ddot, rad/s^2 (to the plant).
    output ``speed`` (1): omega, rad/s (depends on the state only).

    Parameters
    ----------
    time_constant : float
        Time constant of the speed loop, s (> 0; 0.01).
    max_acceleration : float
        Acceleration limit, rad/s^2 (> 0; 300).
    initial_speed : float
        omega at the start, rad/s (0). Can also be set per context with `set_speed`.
    gain : float
        Static gain of the speed loop: omega settles at ``gain * theta_dot_des`` (> 0; 1).
    """

    def __init__(self, time_constant: float = DEFAULT_MOTOR_TIME_CONSTANT,
                 max_acceleration: float = DEFAULT_MOTOR_MAX_ACCELERATION,
                 initial_speed: float = 0.0, gain: float = 1.0):
        self.time_constant = check_positive("time_constant", time_constant)
        self.max_acceleration = check_positive("max_acceleration", max_acceleration)
        self.gain = check_positive("gain", gain)
        super().__init__(initial_speed)
        builder = DiagramBuilder()
        speeds = builder.AddNamedSystem("command_and_speed", Multiplexer([1, 1]))
        error = builder.AddNamedSystem("speed_error", MatrixGain(np.array([[self.gain, -1.0]])))
        demand = builder.AddNamedSystem("speed_loop_gain", Gain(1.0 / self.time_constant, 1))
        limit = builder.AddNamedSystem("acceleration_limit", Saturation(
            [-self.max_acceleration], [self.max_acceleration]))
        omega = builder.AddNamedSystem("speed", Integrator(1))
        builder.ExportInput(speeds.get_input_port(0), "speed_command")
        builder.Connect(omega.get_output_port(0), speeds.get_input_port(1))
        builder.Connect(speeds.get_output_port(0), error.get_input_port(0))
        builder.Connect(error.get_output_port(0), demand.get_input_port(0))
        builder.Connect(demand.get_output_port(0), limit.get_input_port(0))
        builder.Connect(limit.get_output_port(0), omega.get_input_port(0))
        builder.ExportOutput(limit.get_output_port(0), "hoop_acceleration")
        builder.ExportOutput(omega.get_output_port(0), "speed")
        self._acceleration = limit
        self._build(builder, omega)
        self.set_name("motor")

    def accelerations(self, speed_commands, speeds) -> np.ndarray:
        """The ``hoop_acceleration`` output for many (theta_dot_des, omega) at once, rad/s^2: the
        same floats as the Drake blocks' (difference, gain 1 / time_constant, saturation)."""
        commands = np.asarray(speed_commands, dtype=float)
        if self.gain != 1.0:
            commands = self.gain * commands
        demand = (1.0 / self.time_constant) * (commands - np.asarray(speeds, dtype=float))
        return np.minimum(np.maximum(demand, -self.max_acceleration), self.max_acceleration)

    def acceleration(self, context) -> float:
        """The delivered theta_ddot for this system's ``context``, rad/s^2."""
        return float(self.GetOutputPort("hoop_acceleration").Eval(context)[0])
