"""The implementation layer of section IV-B, simulated: what stands between H_c and the apparatus.

* `BounceSensor`: the apparatus' bounce signal, ringing spikes with noise after each impact (IV-B.2).
* `BounceDetector`: two thresholds and the 0.1 s peak-length rule (IV-B.2).
* `PistonEncoder`: the sampled, noisy piston position.
* `SavitzkyGolayVelocityEstimator`: a causal Savitzky-Golay fit giving piston position and velocity
  (IV-B.3). The coefficients come from `scipy.signal.savgol_coeffs`: a well-kept library computes them
  better than code of our own would.
* `PistonActuator`: the apparatus' internal high-bandwidth PD, position command in, force out
  (IV-B.4); alone it lags a ramp (figure 5).
* `PistonPID`: the external position PID and velocity PID that drive the internal PD's command
  (IV-B.4), here with feedforward of the reference through the internal PD's known gains.

All sampled blocks run at 1 kHz; each output is the block's state, so a signal crossing k blocks is
k samples late, as in a sampled implementation.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector, Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LinearSystem, MatrixGain, Multiplexer

from ..checks import check_finite_number, check_instance_or_default, check_positive
from .params import JugglerParams

__all__ = [
    "BounceSensor",
    "BounceDetector",
    "PistonEncoder",
    "SavitzkyGolayVelocityEstimator",
    "PistonActuator",
    "PistonPID",
    "PIDGains",
    "add_piston_servo",
    "add_implementation_layer",
    "SAMPLE_PERIOD",
]

SAMPLE_PERIOD = 1e-3
_NOISE_TABLE_SIZE = 1 << 16


def _noise_table(seed: int) -> np.ndarray:
    return np.random.default_rng(int(seed)).standard_normal(_NOISE_TABLE_SIZE)


def _sample_index(t: float, period: float) -> int:
    return int(round(t / period)) % _NOISE_TABLE_SIZE


class BounceSensor(LeafSystem):
    """Sampled bounce signal: after an impact, ``gain |v_rel| exp(-s/decay) cos(2 pi f s)`` plus noise.

    ``s`` is the time since the plant's last impact and ``v_rel`` its pre-impact relative speed; the
    noise is white Gaussian, reproducible from ``seed``.

    Ports
    -----
    input ``impacts`` (3): the plant's ``impacts`` output (count, last impact time s, relative speed m/s).
    output ``bounce_signal`` (1): V. State only (the latest sample).

    Parameters
    ----------
    gain : float
        V per m/s of impact speed.
    ring_frequency : float
        Hz.
    decay : float
        Ringing time constant, s.
    noise : float
        Noise standard deviation, V.
    period : float
        Sample period, s.
    seed : int
    """

    def __init__(self, *, gain: float = 2.0, ring_frequency: float = 150.0, decay: float = 0.008,
                 noise: float = 0.05, period: float = SAMPLE_PERIOD, seed: int = 0):
        super().__init__()
        self.period = check_positive("period", period)
        self.gain = check_positive("gain", gain)
        self.ring_frequency = check_positive("ring_frequency", ring_frequency)
        self.decay = check_positive("decay", decay)
        self.noise = check_positive("noise", noise, allow_zero=True)
        self._table = _noise_table(seed)
        self._impacts_port = self.DeclareVectorInputPort("impacts", 3)
        self._index = self.DeclareDiscreteState(1)
        self.DeclareStateOutputPort("bounce_signal", self._index)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._sample)

    def signal(self, t: float, t_impact: float, speed: float) -> float:
        """The noise-free signal at ``t`` after an impact at ``t_impact`` with relative speed ``speed``."""
        s = t - t_impact
        if t_impact < 0 or s < 0:
            return 0.0
        return self.gain * abs(speed) * math.exp(-s / self.decay) * math.cos(
            2 * math.pi * self.ring_frequency * s)

    def _sample(self, context, discrete_state):
        t = context.get_time()
        _, t_impact, speed = self._impacts_port.Eval(context).tolist()
        value = self.signal(t, t_impact, speed) + self.noise * self._table.item(_sample_index(t, self.period))
        discrete_state.get_mutable_vector(0).SetAtIndex(0, value)


class BounceDetector(LeafSystem):
    """Two-threshold bounce detector with the peak-length rule of section IV-B.2.

    The thresholded signal is 1 while the bounce signal is outside ``[lower, upper]``, 0 inside. A bounce
    is counted at the first sample outside; samples outside within ``peak_length`` of it belong to
    the same bounce's spike pattern and are ignored (the paper's 0.1 s).

    Ports
    -----
    input ``bounce_signal`` (1): V.
    output ``outside`` (1): the thresholded signal, 0 or 1. State only.
    output ``bounce_count`` (1): bounces counted. State only.

    Parameters
    ----------
    upper, lower : float, optional
        The thresholds, V (finite, ``lower < upper``; 0.3 and -0.3 by default).
    peak_length : float, optional
        The time after a bounce within which samples outside belong to it, s (0.1 by default).
    period : float, optional
        Sample period, s (`SAMPLE_PERIOD`, 1 ms, by default).
    """

    def __init__(self, *, upper: float = 0.3, lower: float = -0.3, peak_length: float = 0.1,
                 period: float = SAMPLE_PERIOD):
        super().__init__()
        if not (math.isfinite(upper) and math.isfinite(lower) and lower < upper):
            raise ValueError(f"thresholds must be finite with lower < upper, got lower={lower!r}, "
                             f"upper={upper!r}")
        self.upper, self.lower = float(upper), float(lower)
        self.peak_length = check_positive("peak_length", peak_length)
        self.period = check_positive("period", period)
        self._signal_port = self.DeclareVectorInputPort("bounce_signal", 1)
        self._outside = self.DeclareDiscreteState(1)
        self._count = self.DeclareDiscreteState(1)
        self._last_bounce = self.DeclareDiscreteState(BasicVector([-1e9]))  # time, s
        self.DeclareStateOutputPort("outside", self._outside)
        self.DeclareStateOutputPort("bounce_count", self._count)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._sample)
        # Plain ints from here on: pybind converts them far faster than a DiscreteStateIndex.
        self._outside, self._count, self._last_bounce = (int(self._outside), int(self._count),
                                                         int(self._last_bounce))

    def _sample(self, context, discrete_state):
        t = context.get_time()
        s = self._signal_port.Eval(context)[0]
        outside = 1.0 if (s > self.upper or s < self.lower) else 0.0
        discrete_state.get_mutable_vector(self._outside).SetAtIndex(0, outside)
        if outside:  # discrete_state starts as a copy: the count changes only here
            last = discrete_state.get_mutable_vector(self._last_bounce)
            if t - last.GetAtIndex(0) > self.peak_length:
                counter = discrete_state.get_mutable_vector(self._count)
                counter.SetAtIndex(0, counter.GetAtIndex(0) + 1.0)
                last.SetAtIndex(0, t)


class PistonEncoder(LeafSystem):
    """Sampled piston position with Gaussian noise and quantisation.

    Ports
    -----
    input ``plant_state`` (4): x11, x12, x21, x22.
    output ``position`` (1): measured x21, m. State only.

    Parameters
    ----------
    noise : float, optional
        Standard deviation of the position noise, m (>= 0; 1e-5 by default).
    resolution : float, optional
        Quantisation step of the measured position, m (> 0; 1e-6 by default).
    period : float, optional
        Sample period, s (`SAMPLE_PERIOD`, 1 ms, by default).
    seed : int, optional
        Seed of the noise (1 by default).
    initial_position : float, optional
        The measured position before the first sample, m (0 by default).
    """

    def __init__(self, *, noise: float = 1e-5, resolution: float = 1e-6,
                 period: float = SAMPLE_PERIOD, seed: int = 1, initial_position: float = 0.0):
        super().__init__()
        self.noise = check_positive("noise", noise, allow_zero=True)
        self.resolution = check_positive("resolution", resolution)
        self.period = check_positive("period", period)
        self._table = _noise_table(seed)
        self._state_port = self.DeclareVectorInputPort("plant_state", 4)
        self._index = self.DeclareDiscreteState(BasicVector([float(initial_position)]))
        self.DeclareStateOutputPort("position", self._index)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._sample)

    def _sample(self, context, discrete_state):
        t = context.get_time()
        x21 = self._state_port.Eval(context)[2]
        value = x21 + self.noise * self._table.item(_sample_index(t, self.period))
        discrete_state.get_mutable_vector(0).SetAtIndex(
            0, self.resolution * round(value / self.resolution))


def _linear_map(update, n_state: int, n_input: int):
    """(A, B) of a linear sample update ``x+ = update(x, u)``, read off its action on unit vectors."""
    eye_x, eye_u = np.eye(n_state), np.eye(n_input)
    zero_x, zero_u = np.zeros(n_state), np.zeros(n_input)
    A = np.column_stack([update(eye_x[i], zero_u) for i in range(n_state)]) if n_state else \
        np.zeros((0, 0))
    B = np.column_stack([update(zero_x, eye_u[j]) for j in range(n_input)])
    return A, B


def _sampled_linear_system(update, x0, n_input: int, output_rows, period: float):
    """Drake's discrete `LinearSystem` for a linear sample update whose output is part of its state.

    ``output_rows`` (indices into the state) are the output ``y = C x``; ``x0`` is the default state.
    The update runs in Drake's own code at every sample, with no Python callback.
    """
    x0 = np.asarray(x0, dtype=float)
    A, B = _linear_map(update, x0.size, n_input)
    C = np.eye(x0.size)[list(output_rows)]
    system = LinearSystem(A, B, C, np.zeros((C.shape[0], n_input)), period)
    system.configure_default_state(x0)
    return system


class SavitzkyGolayVelocityEstimator(Diagram):
    """Causal Savitzky-Golay estimate of piston position and velocity (section IV-B.3).

    Fits a polynomial of ``polyorder`` to the last ``window`` samples and evaluates it and its derivative
    at the newest one (``scipy.signal.savgol_coeffs`` with ``pos = window - 1``): exact for polynomial
    motion up to that order, with no lag; the noise it passes grows as the window shrinks.

    The filter is linear: it is Drake's discrete `LinearSystem` (state: the window of samples and
    the estimate; each sample shifts the window and applies the two coefficient rows).

    Ports
    -----
    input ``position`` (1): sampled position, m.
    output ``piston_estimate`` (2): position (m), velocity (m/s). State only.

    Parameters
    ----------
    window : int, optional
        Number of samples fitted (15 by default).
    polyorder : int, optional
        Order of the fitted polynomial, ``0 < polyorder < window`` (2 by default).
    period : float, optional
        Sample period, s (`SAMPLE_PERIOD`, 1 ms, by default).
    initial_position : float, optional
        The position that fills the window before the first sample, m (0 by default; velocity 0).
    """

    def __init__(self, *, window: int = 15, polyorder: int = 2, period: float = SAMPLE_PERIOD,
                 initial_position: float = 0.0):
        super().__init__()
        if not (isinstance(window, (int, np.integer)) and isinstance(polyorder, (int, np.integer))):
            raise ValueError(f"window and polyorder must be integers, got {window!r}, {polyorder!r}")
        if not 0 < polyorder < window:
            raise ValueError(f"need 0 < polyorder < window, got polyorder={polyorder}, window={window}")
        self.window, self.polyorder = int(window), int(polyorder)
        self.period = check_positive("period", period)
        # scipy.signal pulls in numpy.f2py (and argparse): load it only when a filter is built.
        from scipy.signal import savgol_coeffs

        self.position_coeffs = savgol_coeffs(self.window, self.polyorder, deriv=0,
                                             pos=self.window - 1, use="dot")
        self.velocity_coeffs = savgol_coeffs(self.window, self.polyorder, deriv=1, delta=self.period,
                                             pos=self.window - 1, use="dot")
        estimate_matrix = np.vstack([self.position_coeffs, self.velocity_coeffs])
        n = self.window

        def update(x, u):
            # State [window of samples, oldest first; estimate (position, velocity)].
            samples = np.append(x[1:n], u[0])
            return np.concatenate([samples, estimate_matrix @ samples])

        x0 = np.concatenate([np.full(n, float(initial_position)), [float(initial_position), 0.0]])
        builder = DiagramBuilder()
        fir = builder.AddNamedSystem("fir", _sampled_linear_system(update, x0, 1, (n, n + 1),
                                                                   self.period))
        builder.ExportInput(fir.get_input_port(), "position")
        builder.ExportOutput(fir.get_output_port(), "piston_estimate")
        builder.BuildInto(self)


class PistonActuator(Diagram):
    """The apparatus' internal PD: ``u = k (command - x21) - d x22`` (section IV-B.4, figure 5).

    ``k = m_p omega^2``, ``d = 2 zeta m_p omega``: a high-bandwidth loop (the paper's words) whose
    damping acts on the velocity alone, so a ramp of speed v lags by ``2 zeta v / omega`` (figure 5).
    Drake's `Multiplexer` and `MatrixGain`: evaluated at every substep without a Python call.

    Ports
    -----
    input ``command`` (1): position command, m.
    input ``plant_state`` (4): x11, x12, x21, x22.
    output ``force`` (1): u, N.

    Parameters
    ----------
    params : JugglerParams
        The piston's mass ``m_p``, kg, sets the gains.
    omega : float, optional
        Natural frequency of the loop, rad/s (100 by default).
    zeta : float, optional
        Damping ratio (0.6 by default).
    """

    def __init__(self, params: JugglerParams, *, omega: float = 100.0, zeta: float = 0.6):
        super().__init__()
        self.omega = check_positive("omega", omega)
        self.zeta = check_positive("zeta", zeta)
        self.k = params.m_p * self.omega**2
        self.d = 2 * self.zeta * params.m_p * self.omega
        builder = DiagramBuilder()
        inputs = builder.AddNamedSystem("inputs", Multiplexer([1, 4]))
        pd = builder.AddNamedSystem("pd", MatrixGain(np.array([[self.k, 0.0, 0.0, -self.k,
                                                                 -self.d]])))
        builder.Connect(inputs.get_output_port(0), pd.get_input_port())
        builder.ExportInput(inputs.get_input_port(0), "command")
        builder.ExportInput(inputs.get_input_port(1), "plant_state")
        builder.ExportOutput(pd.get_output_port(), "force")
        builder.BuildInto(self)


class PIDGains:
    """Gains of `PistonPID`: one PID on the position error, one on the velocity error (IV-B.4).

    Parameters
    ----------
    kp, ki, kd : float
        Position loop: proportional (1), integral (1/s), derivative (s).
    kv, kvi, kvd : float
        Velocity loop: proportional (s), integral (1), derivative (s^2).
    """

    def __init__(self, kp: float = 0.1, ki: float = 5.0, kd: float = 0.0, kv: float = 0.0,
                 kvi: float = 0.0, kvd: float = 0.0):
        values = dict(kp=kp, ki=ki, kd=kd, kv=kv, kvi=kvi, kvd=kvd)
        for name, v in values.items():
            setattr(self, name, check_positive(name, v, allow_zero=True))


class PistonPID(Diagram):
    """The external controller of section IV-B.4: a position PID and a velocity PID, sampled.

    ``command = p + PID_p(e_p) + PID_v(e_v) + (d p_dot + m_p p_ddot) / k`` with ``e_p = p - x21_est``,
    ``e_v = p_dot - x22_est``; each PID is ``k_P e + k_I int e + k_D de/dt`` (backward differences).
    The last term feeds the reference through the internal drive's gains k, d. The command is held
    for one sample, so the reference is taken half a sample ahead (the plan's own Taylor step), which
    removes the hold's lag. The estimate arrives ``estimate_delay`` late (encoder, then filter): the
    errors compare it with the reference of that long ago (kept in a short buffer). With
    ``enabled=False`` the command is the reference position alone: the internal drive by itself
    (figure 5). All of it is linear: Drake's discrete `LinearSystem` runs it (`sample_update` is
    its update, state ``[int e_p, int e_v, previous e_p, previous e_v, past (p, p_dot) pairs oldest
    first, command]``).

    Ports
    -----
    input ``piston_reference`` (3): p, p_dot, p_ddot (m, m/s, m/s^2).
    input ``piston_estimate`` (2): position (m), velocity (m/s).
    output ``command`` (1): position command to the internal drive, m. State only.

    Parameters
    ----------
    params : JugglerParams
        The piston's mass ``m_p`` (for the feedforward).
    actuator : PistonActuator
        The internal drive the command goes to (its gains k, d).
    gains : PIDGains, optional
        The PID gains; ``PIDGains()`` by default.
    enabled : bool, optional
        False: the command is the reference position alone (the internal drive by itself); True by
        default.
    feedforward : bool, optional
        Add the feedforward ``(d p_dot + m_p p_ddot) / k`` (True by default).
    period : float, optional
        Sample period, s (`SAMPLE_PERIOD`, 1 ms, by default).
    initial_command : float, optional
        The command before the first sample, m (0 by default).
    estimate_delay : float, optional
        How late the estimate arrives, s (>= 0; two samples, 2 ms, by default), rounded to whole
        samples.
    """

    def __init__(self, params: JugglerParams, actuator: PistonActuator, gains: PIDGains | None = None,
                 *, enabled: bool = True, feedforward: bool = True, period: float = SAMPLE_PERIOD,
                 initial_command: float = 0.0, estimate_delay: float = 2 * SAMPLE_PERIOD):
        super().__init__()
        self.estimate_delay = check_positive("estimate_delay", estimate_delay, allow_zero=True)
        self.gains = gains if gains is not None else PIDGains()
        self.enabled, self.feedforward = bool(enabled), bool(feedforward)
        self.k, self.d, self.m_p = actuator.k, actuator.d, params.m_p
        self.period = check_positive("period", period)
        # The reference's (p, p_dot) of the last samples, newest last: the estimate describes the
        # piston estimate_delay ago and is compared with the reference of that time.
        self._lag = max(int(round(self.estimate_delay / self.period)), 0)
        x0 = np.concatenate([np.zeros(4), np.tile([float(initial_command), 0.0], self._lag + 1),
                             [float(initial_command)]])
        builder = DiagramBuilder()
        inputs = builder.AddNamedSystem("inputs", Multiplexer([3, 2]))
        law = builder.AddNamedSystem("pid", _sampled_linear_system(
            self.sample_update, x0, 5, (x0.size - 1,), self.period))
        builder.Connect(inputs.get_output_port(0), law.get_input_port())
        builder.ExportInput(inputs.get_input_port(0), "piston_reference")
        builder.ExportInput(inputs.get_input_port(1), "piston_estimate")
        builder.ExportOutput(law.get_output_port(), "command")
        builder.BuildInto(self)

    def sample_update(self, x, u) -> np.ndarray:
        """The state after one sample from state ``x`` and input ``u = [p, p_dot, p_ddot, x21_est,
        x22_est]`` (linear in both)."""
        p, v, a, pos, vel = u
        out = np.array(x, dtype=float)
        if not self.enabled:
            out[-1] = p
            return out
        half = 0.5 * self.period
        p_ahead, v_ahead = p + half * (v + 0.5 * half * a), v + half * a
        past = out[4:-1]
        past[:-2] = past[2:]
        past[-2], past[-1] = p, v
        # Compare like with like: the estimate with the reference of estimate_delay ago.
        ep, ev = past[0] - pos, past[1] - vel
        ip, iv, ep_prev, ev_prev = x[:4]
        ip += ep * self.period
        iv += ev * self.period
        g = self.gains
        cmd = (p_ahead + g.kp * ep + g.ki * ip + g.kd * (ep - ep_prev) / self.period
               + g.kv * ev + g.kvi * iv + g.kvd * (ev - ev_prev) / self.period)
        if self.feedforward:
            cmd += (self.d * v_ahead + self.m_p * a) / self.k
        out[:4] = ip, iv, ep, ev
        out[-1] = cmd
        return out


def add_piston_servo(builder, plant, params: JugglerParams, piston_reference, *, seed: int = 0,
                     pid_enabled: bool = True, gains: PIDGains | None = None,
                     initial_position: float = 0.0) -> dict:
    """Add the piston's servo chain of section IV-B and close it around the plant.

    Encoder (noisy sampled position) -> causal Savitzky-Golay estimate -> external PID (or the
    internal PD alone) -> actuator -> the plant's ``force``, tracking ``piston_reference`` (an
    output port of 3: position, velocity, acceleration). Returns the added systems by name.

    Parameters
    ----------
    builder : DiagramBuilder
        The builder to add the servo chain to.
    plant : JugglerPlant
        The plant in ``builder`` (its ``state`` output and ``force`` input are connected).
    params : JugglerParams
        The parameters the actuator and the PID are built on.
    piston_reference : OutputPort
        The reference the servo tracks (3: position m, velocity m/s, acceleration m/s^2).
    seed : int, optional
        Noise seed (0 by default); the encoder uses ``seed + 1``.
    pid_enabled : bool, optional
        False: the internal PD alone (`PistonPID` with ``enabled=False``); True by default.
    gains : PIDGains, optional
        The PID gains; ``PIDGains()`` by default.
    initial_position : float, optional
        The piston's initial position, m, for the encoder, filter and command (0 by default).
    """
    encoder = builder.AddNamedSystem("piston_encoder", PistonEncoder(
        seed=seed + 1, initial_position=initial_position))
    sg = builder.AddNamedSystem("savitzky_golay", SavitzkyGolayVelocityEstimator(
        initial_position=initial_position))
    actuator = builder.AddNamedSystem("actuator", PistonActuator(params))
    pid = builder.AddNamedSystem("pid", PistonPID(params, actuator, gains, enabled=pid_enabled,
                                                  initial_command=initial_position))
    builder.Connect(plant.GetOutputPort("state"), encoder.GetInputPort("plant_state"))
    builder.Connect(encoder.GetOutputPort("position"), sg.GetInputPort("position"))
    builder.Connect(sg.GetOutputPort("piston_estimate"), pid.GetInputPort("piston_estimate"))
    builder.Connect(piston_reference, pid.GetInputPort("piston_reference"))
    builder.Connect(pid.GetOutputPort("command"), actuator.GetInputPort("command"))
    builder.Connect(plant.GetOutputPort("state"), actuator.GetInputPort("plant_state"))
    builder.Connect(actuator.GetOutputPort("force"), plant.GetInputPort("force"))
    return dict(piston_encoder=encoder, savitzky_golay=sg, pid=pid, actuator=actuator)


def add_implementation_layer(builder, plant, controller, params: JugglerParams, *, seed: int = 0,
                             pid_enabled: bool = True, initial_position: float = 0.0,
                             peak_length: float = 0.1) -> dict:
    """Add sensor, detector, encoder, Savitzky-Golay filter, PID and actuator between plant and controller.

    Connects everything but the controller's ``reference`` input; ``peak_length`` is the detector's
    (s). Returns the added systems by name.

    Parameters
    ----------
    builder : DiagramBuilder
        The builder to add the layer to.
    plant : JugglerPlant
        The plant in ``builder``.
    controller : SampledTrackingController
        The controller in ``builder`` (its ``bounce_count`` and ``piston_position`` inputs and
        ``piston_reference`` output are connected).
    params : JugglerParams
        The parameters the actuator and the PID are built on.
    seed : int, optional
        Noise seed of the bounce sensor (0 by default); the encoder uses ``seed + 1``.
    pid_enabled : bool, optional
        False: the internal PD alone; True by default.
    initial_position : float, optional
        The piston's initial position, m (0 by default).
    peak_length : float, optional
        The bounce detector's peak length, s (0.1 by default).
    """
    sensor = builder.AddNamedSystem("bounce_sensor", BounceSensor(seed=seed))
    detector = builder.AddNamedSystem("bounce_detector", BounceDetector(peak_length=peak_length))
    builder.Connect(plant.GetOutputPort("impacts"), sensor.GetInputPort("impacts"))
    builder.Connect(sensor.GetOutputPort("bounce_signal"), detector.GetInputPort("bounce_signal"))
    builder.Connect(detector.GetOutputPort("bounce_count"), controller.GetInputPort("bounce_count"))
    servo = add_piston_servo(builder, plant, params, controller.GetOutputPort("piston_reference"),
                             seed=seed, pid_enabled=pid_enabled, initial_position=initial_position)
    builder.Connect(servo["piston_encoder"].GetOutputPort("position"),
                    controller.GetInputPort("piston_position"))
    return dict(bounce_sensor=sensor, bounce_detector=detector, **servo)


class RampReference(LeafSystem):
    """A piston reference ramp: rest at ``start`` until ``t0``, then speed ``speed`` until ``stop``.

    Ports
    -----
    output ``piston_reference`` (3): p, p_dot, p_ddot (m, m/s, m/s^2). Time only.
    """

    def __init__(self, *, start: float = -0.008, stop: float = 0.008, speed: float = 0.1,
                 t0: float = 0.05):
        super().__init__()
        self.start = check_finite_number("start", start)
        self.stop = check_finite_number("stop", stop)
        self.speed = check_positive("speed", speed)
        self.t0 = check_finite_number("t0", t0)
        self.t1 = self.t0 + abs(self.stop - self.start) / self.speed
        self.DeclareVectorOutputPort("piston_reference", 3, self._calc,
                                     prerequisites_of_calc={self.time_ticket()})

    def at(self, t: float) -> np.ndarray:
        """[p, p_dot, p_ddot] at time ``t``."""
        direction = 1.0 if self.stop >= self.start else -1.0
        if t <= self.t0:
            return np.array([self.start, 0.0, 0.0])
        if t >= self.t1:
            return np.array([self.stop, 0.0, 0.0])
        return np.array([self.start + direction * self.speed * (t - self.t0), direction * self.speed, 0.0])

    def _calc(self, context, output):
        output.SetFromVector(self.at(context.get_time()))


def ramp_response(pid: bool, *, params: JugglerParams | None = None, speed: float = 0.1,
                  start: float = -0.008, stop: float = 0.008, t_final: float = 0.35,
                  gains: PIDGains | None = None, seed: int = 0) -> dict:
    """Piston response to a ramp, internal PD alone (``pid=False``, figure 5) or with the PID (figure 6).

    The ball is held out of the way (`JugglerPlant` with ``hold_ball=True``).

    Returns
    -------
    dict
        ``t``, ``reference`` (n, 3), ``x21``, ``x22``, ``estimate`` (n, 2) arrays and the maximum
        position and velocity errors during the ramp, ``max_position_error``, ``max_velocity_error``.
    """
    from pydrake.systems.framework import DiagramBuilder

    from ..hybrid import simulate_hybrid
    from .plant import JugglerPlant

    params = check_instance_or_default("params", params, JugglerParams)
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", JugglerPlant(params, hold_ball=True))
    ramp = builder.AddNamedSystem("ramp", RampReference(start=start, stop=stop, speed=speed))
    servo = add_piston_servo(builder, plant, params, ramp.GetOutputPort("piston_reference"),
                             seed=seed, pid_enabled=pid, gains=gains, initial_position=start)
    sg = servo["savitzky_golay"]
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant.set_initial_state(plant.GetMyMutableContextFromRoot(context), [0.5, 0.0, start, 0.0])
    traj = simulate_hybrid(diagram, plant, t_final, context=context, accuracy=1e-6,
                           signals=dict(reference=ramp.GetOutputPort("piston_reference"),
                                        estimate=sg.GetOutputPort("piston_estimate")))
    ref = traj.signals["reference"]
    x21, x22 = traj.column("x21"), traj.column("x22")
    during = (traj.t > ramp.t0 + 0.02) & (traj.t < ramp.t1)
    return dict(t=traj.t, reference=ref, x21=x21, x22=x22, estimate=traj.signals["estimate"],
                max_position_error=float(np.max(np.abs(ref[during, 0] - x21[during]))),
                max_velocity_error=float(np.max(np.abs(ref[during, 1] - x22[during]))),
                ramp_start=ramp.t0, ramp_end=ramp.t1)
