"""Identification of the rig's drive: speed command to hoop speed, a first-order lag and a gain.

The drive (`drake_hoop.hoop.rig.Motor`) follows its speed command through
``omega_dot = (K theta_dot_des - omega) / tau``. `simulate_drive_experiment` runs a speed-command
chirp or PRBS, held for each control period, through that Drake system and records the hoop's
speed at the ticks with Gaussian noise (an encoder's rate); `identify_drive` fits ``tau`` and
``K`` by output-error least squares on the exact discretisation of the lag
(``omega[k+1] = alpha omega[k] + K (1 - alpha) c[k]``, ``alpha = exp(-T / tau)``) with standard
errors from the Jacobian at the optimum.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource, ZeroOrderHold
from pydrake.trajectories import PiecewisePolynomial
from scipy.optimize import least_squares

from ...checks import check_integer, check_positive
from ..rig.motor import Motor
from .sysid import excitation_signal

__all__ = ["DriveExperiment", "DriveIdentification", "simulate_drive_experiment",
           "identify_drive"]


@dataclasses.dataclass
class DriveExperiment:
    """The record of a drive identification run.

    Parameters
    ----------
    t : ndarray
        Tick times k T, s.
    period : float
        Control period T, s.
    speed_command : ndarray
        The speed command held over period k, rad/s.
    hoop_speed_measured : ndarray
        The hoop's speed measured at tick k, rad/s (noisy).
    speed_noise : float
        The measurement's standard deviation, rad/s.
    truth : dict
        ``time_constant`` and ``gain`` of the simulated drive.
    """

    t: np.ndarray
    period: float
    speed_command: np.ndarray
    hoop_speed_measured: np.ndarray
    speed_noise: float
    truth: dict


@dataclasses.dataclass
class DriveIdentification:
    """The result of `identify_drive`.

    Parameters
    ----------
    estimates : dict of str to dict
        ``time_constant`` (s) and ``gain``: each ``value`` and ``standard_error``.
    residual_rms : float
        RMS of the output error at the fit, rad/s.
    """

    estimates: dict
    residual_rms: float

    def summary(self) -> dict:
        """The result as JSON-ready values."""
        return {"estimates": self.estimates, "residual_rms": self.residual_rms}


def simulate_drive_experiment(time_constant: float = 0.01, gain: float = 1.0,
                              excitation: str = "prbs", duration: float = 10.0,
                              period: float = 0.02, amplitude: float = 2.0,
                              speed_noise: float = 0.05, seed: int = 0) -> DriveExperiment:
    """Simulate a speed-command experiment on the drive (`Motor`) and record the hoop's speed.

    Parameters
    ----------
    time_constant : float
        The drive's lag, s (the truth).
    gain : float
        The drive's static gain (the truth).
    excitation : {"chirp", "prbs"}
        The speed command's shape (`excitation_signal`), rad/s.
    duration : float
        Length, s.
    period : float
        Control period T, s.
    amplitude : float
        Speed command amplitude, rad/s.
    speed_noise : float
        Standard deviation of the measured speed, rad/s (>= 0).
    seed : int
        Seed of the PRBS and of the measurement noise.
    """
    tau, K = check_positive("time_constant", time_constant), check_positive("gain", gain)
    period = check_positive("period", period)
    duration = check_positive("duration", duration)
    speed_noise = check_positive("speed_noise", speed_noise, allow_zero=True)
    seed = check_integer("seed", seed)
    n = int(round(duration / period))
    command = excitation_signal(excitation, n, period, amplitude, seed)
    breaks = (np.arange(n + 1) - 0.5) * period
    builder = DiagramBuilder()
    source = builder.AddNamedSystem("speed_command", TrajectorySource(
        PiecewisePolynomial.ZeroOrderHold(breaks, np.append(command, command[-1]).reshape(1, -1))))
    hold = builder.AddNamedSystem("command_hold", ZeroOrderHold(period, 1))
    motor = builder.AddNamedSystem("motor", Motor(tau, gain=K))
    builder.Connect(source.get_output_port(0), hold.get_input_port(0))
    builder.Connect(hold.get_output_port(0), motor.GetInputPort("speed_command"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.get_mutable_integrator().set_target_accuracy(1e-6)
    context = simulator.get_mutable_context()
    speed_port = motor.GetOutputPort("speed")
    speeds = np.empty(n)
    for k in range(n):
        simulator.AdvanceTo(k * period)
        speeds[k] = speed_port.Eval(motor.GetMyContextFromRoot(context))[0]
    rng = np.random.default_rng((seed, 1))
    return DriveExperiment(t=np.arange(n) * period, period=period, speed_command=command,
                           hoop_speed_measured=speeds + speed_noise * rng.standard_normal(n),
                           speed_noise=speed_noise, truth={"time_constant": tau, "gain": K})


def _simulated_speeds(theta, command, period, start):
    tau, K = theta
    alpha = math.exp(-period / tau)
    out = np.empty(len(command))
    omega = start
    for k, c in enumerate(command):
        out[k] = omega
        omega = alpha * omega + K * (1.0 - alpha) * c
    return out


def identify_drive(record: DriveExperiment, time_constant_guess: float = 0.02) -> DriveIdentification:
    """Fit the drive's lag ``tau`` and gain ``K`` to a `DriveExperiment` record.

    Output-error least squares (scipy's ``least_squares``) of the measured speeds against the
    exact discretisation of the first-order lag under the held command, from the measured
    first speed; the standard errors are ``sqrt(diag(s^2 (J^T J)^-1))`` with the residual
    variance ``s^2``.

    Parameters
    ----------
    record : DriveExperiment
    time_constant_guess : float
        Start of the fit, s.
    """
    if not isinstance(record, DriveExperiment):
        raise ValueError(f"record must be a DriveExperiment, got {type(record).__name__}")
    guess = check_positive("time_constant_guess", time_constant_guess)
    measured = record.hoop_speed_measured
    start = 0.0  # the run starts at rest

    def residual(theta):
        return _simulated_speeds(theta, record.speed_command, record.period, start) - measured

    fit = least_squares(residual, x0=[guess, 1.0], bounds=([1e-4, 1e-3], [10.0, 100.0]),
                        x_scale=[0.01, 1.0])
    dof = max(len(measured) - 2, 1)
    variance = float(fit.fun @ fit.fun) / dof
    covariance = variance * np.linalg.inv(fit.jac.T @ fit.jac)
    errors = np.sqrt(np.diag(covariance))
    return DriveIdentification(
        estimates={"time_constant": {"value": float(fit.x[0]), "standard_error": float(errors[0]),
                                     "unit": "s"},
                   "gain": {"value": float(fit.x[1]), "standard_error": float(errors[1]),
                            "unit": "1"}},
        residual_rms=math.sqrt(float(fit.fun @ fit.fun) / len(measured)))
