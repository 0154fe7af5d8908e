"""System identification of the hoop: I, b and c_o of the outer-hoop rolling model (7) from a rig run.

A user with a rig fits the model to it before planning. The experiment (`simulate_hoop_experiment`)
is the rig's identification run: the hoop is driven in speed mode by a chirp or a pseudo-random
binary sequence (PRBS) of hoop accelerations, the ball rolls inside the outer hoop (S1), and the
camera films it at the control rate with pixel noise (docs/modelling.md, "The rig"). The record
holds what a real rig logs: the tick times, the commanded accelerations, the hoop speed and the
camera's psi, each frame stamped with the time it was captured (so the camera's latency does not
enter the fit).

`identify_hoop` fits (7),

    a_o psi_ddot + b_o (psi_dot - theta_dot) + c_o sin psi = e_o theta_ddot,

with ``a_o = m (Ro - Rb)^2 + I (Ro/Rb)^2``, ``b_o = b (Ro/Rb)^2`` and ``e_o = I (Ro/Rb)(Ro/Rb + 1)``
(docs/modelling.md, "Rolling dynamics"), for ``(I, b, c_o)`` with the geometry and the mass known:
an equation-error least-squares fit on Savitzky-Golay derivatives gives the start, then an
output-error fit (`scipy.optimize.least_squares`) simulates the model from the commanded
accelerations (through the speed-mode integrator and the motor's known first-order lag) and
matches the measured psi. Standard errors come from the Fisher information ``J^T J / s^2`` at the
optimum; where it is singular, or a standard error exceeds its estimate, the parameter is flagged
as not identifiable by the record and no value is given for it.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource, ZeroOrderHold
from pydrake.trajectories import PiecewisePolynomial
from scipy.optimize import least_squares
from scipy.signal import chirp, max_len_seq, savgol_filter

from ...checks import check_integer, check_positive
from ...hybrid import simulate_hybrid
from ..model.params import Hoop, HoopParams, rolling_coefficients
from ..model.plant import HoopPlant, Mode
from ..rig.camera import Camera
from ..rig.config import RigConfig
from ..rig.motor import Motor, SpeedCommandIntegrator

__all__ = [
    "EXCITATIONS",
    "IDENTIFIED_PARAMETERS",
    "MIN_DURATION",
    "MAX_DURATION",
    "DEFAULT_AMPLITUDE",
    "HoopExperiment",
    "HoopIdentification",
    "excitation_signal",
    "simulate_hoop_experiment",
    "identify_hoop",
    "table_rows",
    "format_table",
]

#: Excitations of the identification run.
EXCITATIONS = ("chirp", "prbs")
#: The parameters `identify_hoop` estimates, with their units.
IDENTIFIED_PARAMETERS = (("I", "kg m^2"), ("b", "N m s"), ("c_o", "N m"))
#: Shortest and longest identification run, s (the chirp sweeps its band over the whole run).
MIN_DURATION = 5.0
MAX_DURATION = 120.0
#: Default excitation amplitudes, rad/s^2: small enough that the ball stays well inside S1.
DEFAULT_AMPLITUDE = {"chirp": 4.0, "prbs": 3.0}

# The chirp's band, Hz: it brackets the ball's pendulum frequency sqrt(c_o / a_o) / (2 pi).
_CHIRP_BAND = (0.2, 3.0)
# PRBS bit length in control periods (a 0.1 s bit at 50 Hz: flat spectrum up to about 4 Hz).
_PRBS_BIT_TICKS = 5
# Integrator accuracy of the simulated run (also its witness isolation).
_SIMULATION_ACCURACY = 1e-8
# Fit-model integration: RK4 substeps per control period.
_SUBSTEPS = 4
# A parameter whose standard error exceeds this fraction of its estimate is not identified.
_MAX_RELATIVE_ERROR = 1.0
# Singular values of the scaled Jacobian below this fraction of the largest are null directions.
_SINGULAR_RTOL = 1e-8
# A null direction involves a parameter when its component along it exceeds this.
_NULL_COMPONENT = 1e-3


@dataclasses.dataclass
class HoopExperiment:
    """The record of an identification run, as a rig logs it (one row per control tick).

    Parameters
    ----------
    t : ndarray (n,)
        Tick times ``k T``, s.
    commanded_acceleration : ndarray (n,)
        u sent at each tick (held for one period, integrated into the speed command), rad/s^2.
    hoop_speed : ndarray (n,)
        The hoop's speed theta_dot at each tick, rad/s.
    psi_measured : ndarray (n,)
        The camera's psi of the frame captured at each tick, rad (NaN where the frame was lost).
    period : float
        Control and camera period T, s.
    psi_std : float
        The camera's psi noise on the outer hoop, rad (standard deviation).
    motor_time_constant, motor_max_acceleration : float
        The speed-mode drive (known to the fit).
    excitation : str
    amplitude : float
        Excitation amplitude, rad/s^2.
    seed : int
    truth : HoopParams or None, optional
        The parameters the run was simulated with (None, the default, for a real rig's record).
    """

    t: np.ndarray
    commanded_acceleration: np.ndarray
    hoop_speed: np.ndarray
    psi_measured: np.ndarray
    period: float
    psi_std: float
    motor_time_constant: float
    motor_max_acceleration: float
    excitation: str
    amplitude: float
    seed: int
    truth: HoopParams | None = None


def excitation_signal(excitation: str, n_ticks: int, period: float, amplitude: float,
                      seed: int = 0) -> np.ndarray:
    """The commanded hoop accelerations u_k of an identification run, rad/s^2.

    ``"chirp"``: ``amplitude`` times a logarithmic sine sweep across the band bracketing the
    ball's pendulum frequency, faded in and out over the first and last second. ``"prbs"``: a
    maximum-length binary sequence of +-``amplitude`` with 0.1 s bits (five periods at 50 Hz),
    starting from a register state drawn from ``seed``; its mean is near zero, so the hoop speed
    does not drift far.

    Parameters
    ----------
    excitation : {"chirp", "prbs"}
    n_ticks : int
        Number of control periods (>= 1).
    period : float
        Control period T, s.
    amplitude : float
        rad/s^2 (>= 0; 0 gives no excitation).
    seed : int
        >= 0; the PRBS's register state (the chirp does not depend on it).
    """
    if excitation not in EXCITATIONS:
        raise ValueError(f"excitation must be one of {EXCITATIONS}, got {excitation!r}")
    n_ticks = check_integer("n_ticks", n_ticks, minimum=1)
    period = check_positive("period", period)
    amplitude = check_positive("amplitude", amplitude, allow_zero=True)
    seed = check_integer("seed", seed)
    t = np.arange(n_ticks) * period
    if excitation == "chirp":
        duration = max(t[-1], period)
        sweep = chirp(t, _CHIRP_BAND[0], duration, _CHIRP_BAND[1], method="logarithmic", phi=-90)
        fade = np.clip(np.minimum(t, duration - t) / 1.0, 0.0, 1.0)
        return amplitude * fade * sweep
    bits = int(math.ceil(n_ticks / _PRBS_BIT_TICKS))
    nbits = max(6, int(math.ceil(math.log2(bits + 1))))
    state = np.random.default_rng(seed).integers(0, 2, nbits)
    state[0] = 1  # an all-zero register would give a constant sequence
    sequence = max_len_seq(nbits, state=state, length=bits)[0]
    u = amplitude * (2.0 * np.repeat(sequence, _PRBS_BIT_TICKS)[:n_ticks] - 1.0)
    return u


def _check_duration(duration) -> float:
    duration = check_positive("duration", duration)
    if not MIN_DURATION <= duration <= MAX_DURATION:
        raise ValueError(f"duration must be in [{MIN_DURATION:g}, {MAX_DURATION:g}] s, got "
                         f"{duration!r}")
    return duration


def _experiment_diagram(params, config, u, seed):
    """Excitation -> zero-order hold -> speed command -> motor -> HoopPlant -> camera."""
    T = config.period
    n = len(u)
    # Breaks half a period before each tick, so that the hold samples u_k unambiguously at k T.
    breaks = (np.arange(n + 1) - 0.5) * T
    values = np.append(u, u[-1]).reshape(1, -1)
    builder = DiagramBuilder()
    source = builder.AddNamedSystem("excitation", TrajectorySource(
        PiecewisePolynomial.ZeroOrderHold(breaks, values)))
    hold = builder.AddNamedSystem("command_hold", ZeroOrderHold(T, 1))
    integrator = builder.AddNamedSystem("speed_command", SpeedCommandIntegrator())
    motor = builder.AddNamedSystem("motor", Motor(config.motor_time_constant,
                                                  config.motor_max_acceleration))
    plant = builder.AddNamedSystem("hoop", HoopPlant(params))
    camera = builder.AddNamedSystem("camera", Camera(
        period=T, latency_periods=config.latency_periods, pixel_size=config.pixel_size,
        pixel_noise=config.pixel_noise, dropout_probability=config.dropout_probability,
        outlier_probability=config.outlier_probability, seed=seed))
    builder.Connect(source.get_output_port(0), hold.get_input_port(0))
    builder.Connect(hold.get_output_port(0), integrator.GetInputPort("hoop_acceleration"))
    builder.Connect(integrator.GetOutputPort("speed_command"), motor.GetInputPort("speed_command"))
    builder.Connect(motor.GetOutputPort("hoop_acceleration"),
                    plant.GetInputPort("hoop_acceleration"))
    builder.Connect(plant.GetOutputPort("state"), camera.GetInputPort("state"))
    diagram = builder.Build()
    diagram.set_name("hoop_identification")
    return diagram, plant, camera


def _frames_by_tick(trajectory, n_ticks, period):
    """The delivered frames' psi, indexed by the tick at which each was captured (NaN if lost)."""
    psi = np.full(n_ticks, np.nan)
    captured = trajectory.signals["frame_time"][:, 0]
    valid = trajectory.signals["frame_valid"][:, 0] > 0.5
    measured = trajectory.signals["psi_measured"][:, 0]
    for k, ok, value in zip(np.rint(captured / period).astype(int), valid, measured):
        if ok and 0 <= k < n_ticks:
            psi[k] = value
    return psi


def simulate_hoop_experiment(params: HoopParams | None = None, excitation: str = "chirp",
                             duration: float = 20.0, seed: int = 0,
                             config: RigConfig | None = None,
                             amplitude: float | None = None) -> HoopExperiment:
    """Simulate the rig's identification run and return its record.

    The diagram is the rig's drive and camera around the hybrid plant: the excitation's u_k, held
    for one period, goes through `SpeedCommandIntegrator` and `Motor` into `HoopPlant`, filmed by
    `Camera`. The ball starts at rest at the bottom of the outer hoop, the hoop at rest.

    Parameters
    ----------
    params : HoopParams, optional
        The true plant (Table 1 by default).
    excitation : {"chirp", "prbs"}
        See `excitation_signal`.
    duration : float
        Length of the run, s, in [`MIN_DURATION`, `MAX_DURATION`].
    seed : int
        Seed of the camera noise (and of the PRBS); replaces ``config.seed``.
    config : RigConfig, optional
        The rig: period, camera latency and noise, dropped frames, motor (defaults: the rig's).
    amplitude : float, optional
        Excitation amplitude, rad/s^2 (>= 0), `DEFAULT_AMPLITUDE` by default.

    Returns
    -------
    HoopExperiment

    Raises
    ------
    ValueError
        For a bad argument, or if the excitation threw the ball off the outer hoop (the message
        says when; use a smaller ``amplitude``).
    """
    params = params if params is not None else HoopParams()
    if not isinstance(params, HoopParams):
        raise ValueError(f"params must be a HoopParams, got {params!r}")
    config = config if config is not None else RigConfig()
    if not isinstance(config, RigConfig):
        raise ValueError(f"config must be a RigConfig or None, got {config!r}")
    duration = _check_duration(duration)
    seed = check_integer("seed", seed)
    if excitation not in EXCITATIONS:
        raise ValueError(f"excitation must be one of {EXCITATIONS}, got {excitation!r}")
    amplitude = DEFAULT_AMPLITUDE[excitation] if amplitude is None else amplitude
    T = config.period
    n_ticks = int(round(duration / T))
    u = excitation_signal(excitation, n_ticks, T, amplitude, seed)
    diagram, plant, camera = _experiment_diagram(params, config, u, seed)
    context = diagram.CreateDefaultContext()
    plant.set_initial_state(plant.GetMyMutableContextFromRoot(context), [0.0, 0.0, 0.0, 0.0])
    signals = {name: camera.GetOutputPort(name)
               for name in ("frame_time", "psi_measured", "frame_valid")}
    # Run on until the camera has delivered the frame of the last tick.
    t_end = (n_ticks - 1 + config.latency_periods) * T + 0.5 * T
    # RK5 takes about one step per camera period here at this accuracy (RK3 many more); four
    # samples a period see every delivered frame and give the hoop speed at the ticks.
    try:
        trajectory = simulate_hybrid(diagram, plant, t_end, context=context,
                                     accuracy=_SIMULATION_ACCURACY, integrator="runge_kutta5",
                                     max_step=T, sample_period=T / 4, signals=signals)
    except FloatingPointError as err:  # the input, not the simulation, is at fault
        raise ValueError(f"the excitation ({excitation}, amplitude {float(amplitude)!r} rad/s^2) "
                         f"drives the run out of range ({err}); use a smaller amplitude") from None
    if trajectory.events or np.any(trajectory.mode != Mode.OUTER):
        t_left = trajectory.events[0][0] if trajectory.events else float(trajectory.t[0])
        raise ValueError(f"the excitation ({excitation}, amplitude {float(amplitude)!r} rad/s^2) "
                         f"threw the ball off the outer hoop at t = {t_left:.3f} s; use a "
                         f"smaller amplitude")
    t = np.arange(n_ticks) * T
    speed = np.interp(t, trajectory.t, trajectory.column("theta_dot"))
    return HoopExperiment(
        t=t, commanded_acceleration=u, hoop_speed=speed,
        psi_measured=_frames_by_tick(trajectory, n_ticks, T), period=T,
        psi_std=camera.psi_std(rolling_coefficients(params, Hoop.OUTER).rho),
        motor_time_constant=config.motor_time_constant,
        motor_max_acceleration=config.motor_max_acceleration, excitation=excitation,
        amplitude=float(amplitude), seed=seed, truth=params)


# -- the fit ------------------------------------------------------------------------------------------
def _motor_stages(record: HoopExperiment, substeps: int):
    """Hoop speed and acceleration at every RK4 stage of the fit model's grid.

    The drive (speed-command integral and motor lag) does not depend on the ball, so it is
    integrated once; returns arrays of shape (n_ticks * substeps, 3): the stage values at the
    step's start, middle and end, for omega and for theta_ddot.
    """
    tau, limit = record.motor_time_constant, record.motor_max_acceleration
    h = record.period / substeps

    def accel(command, omega):
        return min(max((command - omega) / tau, -limit), limit)

    omegas, accels = [], []
    command, omega = 0.0, 0.0
    for u in record.commanded_acceleration:
        for _ in range(substeps):
            a1 = accel(command, omega)
            o2 = omega + 0.5 * h * a1
            a2 = accel(command + 0.5 * h * u, o2)
            o3 = omega + 0.5 * h * a2
            a3 = accel(command + 0.5 * h * u, o3)
            o4 = omega + h * a3
            a4 = accel(command + h * u, o4)
            omegas.append((omega, o2, o3, o4))
            accels.append((a1, a2, a3, a4))
            omega += h * (a1 + 2 * a2 + 2 * a3 + a4) / 6
            command += h * u
    return np.array(omegas), np.array(accels)


class _OutputErrorModel:
    """The rolling model (7) driven by the record's drive: psi at every tick for given (I, b, c_o)."""

    def __init__(self, record: HoopExperiment, known: HoopParams, substeps: int = _SUBSTEPS):
        self.record, self.known, self.substeps = record, known, substeps
        self.h = record.period / substeps
        omegas, accels = _motor_stages(record, substeps)
        self.stages = [tuple(map(tuple, pair)) for pair in zip(omegas.tolist(), accels.tolist())]

    def coefficients(self, theta):
        I, b, c_o = (float(v) for v in theta)
        return rolling_coefficients(self.known.replace(I=I, b=b, c_o=c_o), Hoop.OUTER)

    def psi(self, theta) -> np.ndarray:
        """Simulated psi at the record's ticks (RK4 on the record's drive)."""
        co = self.coefficients(theta)
        inv_a, fb, fc, fd, fe = 1.0 / co.a, co.b, co.c, co.d, co.e
        sin, h = math.sin, self.h
        psi, rate = 0.0, 0.0
        out = np.empty(len(self.record.t))
        for i, (om, ac) in enumerate(self.stages):
            if i % self.substeps == 0:
                out[i // self.substeps] = psi
            k1 = (-fb * rate - fc * sin(psi) - fd * om[0] + fe * ac[0]) * inv_a
            p2, r2 = psi + 0.5 * h * rate, rate + 0.5 * h * k1
            k2 = (-fb * r2 - fc * sin(p2) - fd * om[1] + fe * ac[1]) * inv_a
            p3, r3 = psi + 0.5 * h * r2, rate + 0.5 * h * k2
            k3 = (-fb * r3 - fc * sin(p3) - fd * om[2] + fe * ac[2]) * inv_a
            p4, r4 = psi + h * r3, rate + h * k3
            k4 = (-fb * r4 - fc * sin(p4) - fd * om[3] + fe * ac[3]) * inv_a
            psi += h * (rate + 2 * r2 + 2 * r3 + r4) / 6
            rate += h * (k1 + 2 * k2 + 2 * k3 + k4) / 6
        return out


def _equation_error_start(record: HoopExperiment, known: HoopParams):
    """(I, b, c_o) from linear least squares on (7) with Savitzky-Golay derivatives, or None.

    The same filter smooths psi and the hoop speed, so the linear terms of (7) stay consistent.
    """
    T = record.period
    psi = record.psi_measured.copy()
    ok = np.isfinite(psi)
    if ok.sum() < 30:
        return None
    psi = np.interp(record.t, record.t[ok], psi[ok])
    window = 2 * int(round(0.12 / T)) + 1  # about a quarter of the pendulum period
    smooth = {d: savgol_filter(psi, window, 3, deriv=d, delta=T) for d in (0, 1, 2)}
    omega = savgol_filter(record.hoop_speed, window, 3, deriv=0, delta=T)
    omega_dot = savgol_filter(record.hoop_speed, window, 3, deriv=1, delta=T)
    inner = slice(window, len(psi) - window)
    co = rolling_coefficients(known, Hoop.OUTER)
    k, rho = co.k, co.rho
    # a = m rho^2 + I B^2 and e = I A B (spin rate s (A theta_dot - B psi_dot)); B = k, A = k + 1
    # for the paper's spin
    spin_theta, spin_psi = co.spin_theta, co.spin_psi
    A = np.column_stack([spin_psi * spin_psi * smooth[2] - spin_psi * spin_theta * omega_dot,
                         k * k * (smooth[1] - omega), np.sin(smooth[0])])[inner]
    y = -(known.m * rho * rho * smooth[2])[inner]
    if not np.all(np.isfinite(A)) or np.linalg.matrix_rank(A) < 3:
        return None
    theta, *_ = np.linalg.lstsq(A, y, rcond=None)
    return theta if np.all(theta > 0) else None


@dataclasses.dataclass
class HoopIdentification:
    """The result of `identify_hoop`.

    Parameters
    ----------
    estimates : dict of str to dict
        Per parameter (``I``, ``b``, ``c_o``): ``value`` and ``standard_error`` (None when not
        identifiable), ``identifiable`` (bool), ``unit``, ``start`` (the equation-error value the
        fit started from) and ``truth`` (None for a real rig).
    params : HoopParams or None
        The known geometry and mass with the estimates; None if a parameter is not identifiable.
    message : str
        Empty when every parameter is identified; otherwise why not (which, and what to change).
    normalised_residual : float
        ``||psi_measured - psi_predicted|| / ||psi_measured - mean||`` over the valid frames.
    residual_std : float
        Standard deviation of the fit's residual, rad (compare ``record.psi_std``).
    predicted_psi : ndarray
        The fitted model's psi at the record's ticks.
    singular_values : ndarray
        Of the Jacobian in parameters relative to their estimates (the Fisher information's
        square roots, up to the noise).
    record : HoopExperiment
    """

    estimates: dict
    params: HoopParams | None
    message: str
    normalised_residual: float
    residual_std: float
    predicted_psi: np.ndarray
    singular_values: np.ndarray
    record: HoopExperiment

    @property
    def identified(self) -> bool:
        """Whether every parameter was identified."""
        return all(e["identifiable"] for e in self.estimates.values())

    def within(self, name: str, n_standard_errors: float = 2.0) -> bool:
        """Whether the estimate of ``name`` is within that many standard errors of the truth."""
        est = self.estimates[name]
        if not est["identifiable"] or est["truth"] is None:
            return False
        return abs(est["value"] - est["truth"]) <= n_standard_errors * est["standard_error"]


def _truth_values(record):
    if record.truth is None:
        return {name: None for name, _ in IDENTIFIED_PARAMETERS}
    return {"I": record.truth.I, "b": record.truth.b,
            "c_o": rolling_coefficients(record.truth, Hoop.OUTER).c}


def _identifiability(J_scaled, residual, n_params):
    """Standard errors (relative to the estimates) and the null-space flags of a scaled Jacobian."""
    dof = max(residual.size - n_params, 1)
    s2 = float(residual @ residual) / dof
    _, sv, Vt = np.linalg.svd(J_scaled, full_matrices=False)
    if sv.size == 0 or sv[0] <= 0.0:
        return np.full(n_params, np.inf), np.ones(n_params, bool), sv
    null = sv < _SINGULAR_RTOL * sv[0]
    in_null = np.any(np.abs(Vt[null]) > _NULL_COMPONENT, axis=0) if null.any() else \
        np.zeros(n_params, bool)
    keep = ~null
    cov = (Vt[keep].T / sv[keep] ** 2) @ Vt[keep] * s2
    relative = np.sqrt(np.maximum(np.diag(cov), 0.0))
    relative[in_null] = np.inf
    return relative, in_null, sv


def identify_hoop(record: HoopExperiment, params: HoopParams | None = None) -> HoopIdentification:
    """Fit I, b and c_o of (7) to an identification record (output error, least squares).

    Parameters
    ----------
    record : HoopExperiment
    params : HoopParams, optional
        The known geometry (Ro, Ri, Rb), mass and gravity, and the start of the search for I, b
        (and c_o, where set); Table 1 by default.

    Returns
    -------
    HoopIdentification
        With ``message`` saying which parameters the record cannot identify (a singular Fisher
        information, e.g. no excitation, or a standard error larger than the estimate); those
        have no value and ``params`` is None.

    Raises
    ------
    ValueError
        If ``record`` is not a `HoopExperiment`, or has fewer than 30 valid frames.
    """
    if not isinstance(record, HoopExperiment):
        raise ValueError(f"record must be a HoopExperiment (from simulate_hoop_experiment), got "
                         f"{type(record).__name__}")
    known = params if params is not None else HoopParams()
    if not isinstance(known, HoopParams):
        raise ValueError(f"params must be a HoopParams or None, got {params!r}")
    valid = np.isfinite(record.psi_measured)
    if valid.sum() < 30:
        raise ValueError(f"the record has {int(valid.sum())} valid frames; the fit needs at "
                         f"least 30")
    prior = np.array([known.I, known.b, rolling_coefficients(known, Hoop.OUTER).c])
    start = _equation_error_start(record, known)
    start = prior if start is None else start
    model = _OutputErrorModel(record, known)
    measured = record.psi_measured[valid]
    if np.ptp(measured) == 0.0:
        raise ValueError(f"the record's measured psi is constant ({float(measured[0])!r} rad in "
                         f"every frame): nothing to fit; excite the hoop (a nonzero amplitude)")

    def residual(scaled):
        return model.psi(scaled * start)[valid] - measured

    fit = least_squares(residual, np.ones(3), bounds=(1e-6, np.inf), x_scale=1.0,
                        diff_step=1e-6, xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=200)
    theta = fit.x * start
    r = fit.fun
    # Jacobian in parameters relative to the estimates: d psi / d ln(theta).
    relative_se, in_null, sv = _identifiability(fit.jac * fit.x, r, 3)
    return _result(record, known, theta, start, relative_se, in_null, sv, model, valid, measured)


def _result(record, known, theta, start, relative_se, in_null, sv, model, valid, measured):
    truths = _truth_values(record)
    estimates, problems = {}, []
    for i, (name, unit) in enumerate(IDENTIFIED_PARAMETERS):
        ok = bool(np.isfinite(relative_se[i]) and relative_se[i] <= _MAX_RELATIVE_ERROR)
        if in_null[i]:
            problems.append(f"{name} (the Fisher information is singular along it)")
        elif not ok:
            problems.append(f"{name} (standard error {relative_se[i]:.0%} of the estimate)")
        estimates[name] = dict(value=float(theta[i]) if ok else None,
                               standard_error=float(relative_se[i] * theta[i]) if ok else None,
                               identifiable=ok, unit=unit, start=float(start[i]),
                               truth=truths[name])
    predicted = model.psi(theta)
    res = predicted[valid] - measured
    spread = np.linalg.norm(measured - measured.mean())
    message = ""
    if problems:
        message = ("the record cannot identify " + ", ".join(problems) + "; excite the hoop "
                   "more (a larger amplitude or a longer run)")
    params = None if problems else known.replace(I=float(theta[0]), b=float(theta[1]),
                                                 c_o=float(theta[2]))
    return HoopIdentification(
        estimates=estimates, params=params, message=message,
        normalised_residual=float(np.linalg.norm(res) / spread) if spread > 0 else math.nan,
        residual_std=float(np.std(res)), predicted_psi=predicted, singular_values=sv,
        record=record)


def table_rows(result: HoopIdentification) -> list:
    """The identification table as a list of dicts (one per parameter) for JSON."""
    rows = []
    for name, est in result.estimates.items():
        rows.append(dict(parameter=name, **est, within_2_standard_errors=(
            result.within(name) if est["truth"] is not None else None)))
    return rows


def format_table(result: HoopIdentification) -> str:
    """The identification table as Markdown: estimate, standard error, truth, normalised residual."""
    names = [name for name, _ in IDENTIFIED_PARAMETERS]
    units = dict(IDENTIFIED_PARAMETERS)
    head = "| | " + " | ".join(f"{n} {units[n]}" for n in names) + " |\n"
    head += "|---" * (len(names) + 1) + "|\n"

    def cell(value, fmt="{:.4g}"):
        return "not identifiable" if value is None else fmt.format(value)

    def row(label, key):
        return f"| {label} | " + " | ".join(cell(result.estimates[n][key]) for n in names) + " |\n"

    out = head + row("Estimate", "value") + row("Std error", "standard_error")
    out += row("Start (equation error)", "start")
    if result.record.truth is not None:
        out += row("Truth", "truth")
        out += "| Within 2 std errors | " + " | ".join(
            str(result.within(n)) if result.estimates[n]["identifiable"] else "-"
            for n in names) + " |\n"
    out += (f"\nNorm. residual {result.normalised_residual:.4f}; residual std "
            f"{result.residual_std:.3g} rad (camera psi noise {result.record.psi_std:.3g} rad).\n")
    if result.message:
        out += f"\n{result.message}.\n"
    return out
