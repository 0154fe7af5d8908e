"""The rig's state estimator (the hoop paper, sec. 4.2): a mode-aware EKF with two-step delay compensation.

`DelayCompensatedFilter` is the filter itself, in numpy: its memory (`ekf_memory`), the time
and measurement updates and the delay compensation, each step a pure function of the memory and
the step's inputs, so that it runs without a diagram. Drake has no EKF: `DelayCompensatedEKF`
(`estimation`) runs this filter as a discrete `LeafSystem` at the control period T. The paper's
scheme, for a camera whose frames arrive L = 2 periods late: at control step k the
filter updates the estimate x[k-2] from x[k-3], the frame psi_meas[k] (taken at (k-2) T) and
u[k-3]; then it compensates the delay by the two Euler predictions (33)-(34),

    x[k-1] = x[k-2] + T f_S1(x[k-2], u[k-2]),    x[k] = x[k-1] + T f_S1(x[k-1], u[k-1]),

and x[k] goes to the controller. For another latency L the same is done with L predictions.

Choices (the paper leaves them open):

- State x = [theta, theta_dot, psi, psi_dot]. theta and theta_dot are the integrated commanded
  input (the paper does not measure them): no process noise, never corrected.
- Motor model (``motor_time_constant``; None by default, the paper's "given by integration of
  the input u"): with a time constant tau the hoop's speed follows the integrated command
  through the motor's first-order speed lag, as the `motor.Motor` in speed mode does. The filter
  then also keeps the speed lag e = theta_dot_des - theta_dot (0 at the start, the motor at its
  command) and, over a period with u held, e(s) = u tau + (e(0) - u tau) exp(-s / tau); theta,
  theta_dot follow exactly, and the ball's model f_S1(x, a) (and the Euler steps (33)-(34))
  takes the hoop's *delivered* acceleration a, averaged over each (sub)step, instead of u. The
  motor's acceleration limit is not modelled: a(s) lies between a(0) and u, so it is never
  reached while the commands stay within it.
- The filter's own time update integrates the rolling model with ``filter_substeps`` Euler
  substeps (10 by default, so that its one-step error stays below the camera noise); the delay
  compensation uses ``compensation_substeps`` (1 by default: exactly (33)-(34)).
- Linearisation: the Jacobian of `rolling_derivatives` (the planner's model) in closed form,
  `rolling_jacobian` (`rolling_model`): the same floats as its AutoDiffXd evaluation, at a fraction of the cost.
- Modes: the outer-hoop model while the ball rolls there, the inner-hoop model on the inner hoop,
  each with its own guard: when the estimate's leave guard turns positive the filter applies the
  take-off map (15) / (21) and goes to flight.
- Flight (``flight_model="ballistic"``, the default): the ball centre falls freely (9); the filter
  keeps [px, py, vx, vy] with a linear Kalman filter (the free fall is linear) and updates it with
  the frame's position (psi and radius); the spin phi_dot comes from the take-off map (unobservable
  in flight). A predicted landing (radius reaching a hoop) applies the touchdown map (17)-(18) /
  (20). ``flight_model="hold"`` instead holds psi and psi_dot in flight and uses no flight frames,
  waiting for the camera to see the ball on a hoop.
- The camera's radius overrides the model's mode only when it disagrees with the predicted radius
  by more than ``contact_tolerance`` (a ball that has just taken off is still within millimetres
  of its hoop, where the camera cannot tell). A take-off that the camera contradicts within
  ``revert_periods`` periods is undone without a touchdown reset (that reset is not the identity
  for a zero-length flight; docs/modelling.md, "Resets").
- Gate: a frame whose innovation exceeds ``gate`` standard deviations (Mahalanobis distance with
  the predicted innovation covariance) is skipped and counted; after
  ``max_consecutive_rejections`` rejections in a row the filter takes the next frame as the truth
  (psi reset to it, psi_dot's variance inflated to ``reacquire_std``), so that a diverged
  estimate cannot lock itself out.
- ``compensate_delay=False`` treats every frame as current (L = 0): the filter updates x[k] from
  x[k-1], psi_meas[k] and u[k-1], and predicts nothing.
"""

from __future__ import annotations

import math

import numpy as np

from ...checks import (check_bool, check_choice, check_finite_vector, check_instance_or_default,
                       check_integer, check_positive)
from .camera import DEFAULT_PIXEL_NOISE, DEFAULT_PIXEL_SIZE
from .ekf_memory import EstimatorMemory
from .rolling_model import rolling_step
from ..model.dynamics import ballistic, leave_guard, takeoff, touchdown_rate, wrap_angle
from ..model.params import Hoop, HoopParams, rolling_coefficients
from ..model.plant import Mode, parse_mode

__all__ = ["DelayCompensatedFilter", "FLIGHT_MODELS"]


#: Allowed values of ``flight_model``.
FLIGHT_MODELS = ("ballistic", "hold")


class DelayCompensatedFilter:
    """The mode-aware EKF of the ball and hoop with L-step delay compensation (33)-(34), in numpy.

    The filter's settings and its steps; the state it steps is an `EstimatorMemory`
    (`initial_memory`, then `step` once per control step). See the module docstring for the
    scheme and its choices.

    Parameters
    ----------
    params : HoopParams, optional
        The model the filter assumes (Table 1 by default); the plant may differ.
    period : float
        Control period T, s (0.02).
    latency_periods : int
        The latency L to compensate, in periods (2, the paper's 40 ms).
    compensate_delay : bool
        False: treat each frame as current (no prediction); see the module docstring.
    position_noise : float
        The camera's noise per image axis, m (pixel size x pixel noise, 0.4 mm); the psi noise is
        this over the rolling radius.
    process_noise : float
        Standard deviation of an unmodelled psi_ddot, held over each period, rad/s^2 (5.0).
    flight_process_noise : float
        Standard deviation of an unmodelled acceleration of the centre in flight, m/s^2 (0.5).
    initial_state : array_like (4)
        x at the start (the ball at rest at the bottom by default).
    initial_mode : Mode
        Mode at the start (OUTER).
    initial_std : (float, float)
        Standard deviations of psi and psi_dot at the start (0.05 rad, 0.5 rad/s).
    reacquire_std : float
        Standard deviation of psi_dot after a landing or a re-acquisition, rad/s (3.0).
    gate : float
        Innovation gate, standard deviations (4.0).
    max_consecutive_rejections : int
        Rejections in a row after which the next frame is taken as the truth (3).
    flight_model : {"ballistic", "hold"}
        What the filter does in flight ("ballistic").
    filter_substeps : int
        Euler substeps of the filter's own time update (10).
    compensation_substeps : int
        Euler substeps of each compensation step (1: the paper's (33)-(34)).
    contact_tolerance : float
        Radius disagreement between frame and prediction that makes the camera decide the mode, m;
        also the band around a hoop's rolling radius that counts as on it (2 mm, 5 noise std).
    revert_periods : int
        A take-off contradicted by the camera within this many periods is undone (3).
    keep_takeoffs : bool
        Instead, keep such a take-off from the outer hoop and take the frame as a flight frame
        (False). For a task whose ball leaves the outer hoop for good (Task 2's throw): there
        the frames just after the release are still within ``contact_tolerance`` of the outer
        hoop, and undoing the take-off would restart the flight later from a rolling estimate
        that has followed a flying ball (its spin, unobservable in flight, then wrong). With
        it, a landing whose touchdown psi_dot would throw the ball off at once starts from
        psi_dot = 0 instead (on the inner hoop when predicted, on either when seen).
    motor_time_constant : float, optional
        Time constant of the motor's speed loop, s: the filter predicts the hoop's speed from
        the commands through this first-order lag (see the module docstring). None (the
        default): theta_dot is the integral of u, as in the paper. The rig loop passes its
        motor's (`RigConfig.motor_time_constant`, `RigConfig.estimator_motor_model`).
    command_changes : sequence of float
    """

    def __init__(self, params: HoopParams | None = None, period: float = 0.02,
                 latency_periods: int = 2, compensate_delay: bool = True,
                 position_noise: float = DEFAULT_PIXEL_SIZE * DEFAULT_PIXEL_NOISE,
                 process_noise: float = 5.0, flight_process_noise: float = 0.5,
                 initial_state=(0.0, 0.0, 0.0, 0.0), initial_mode: Mode = Mode.OUTER,
                 initial_std=(0.05, 0.5), reacquire_std: float = 3.0, gate: float = 4.0,
                 max_consecutive_rejections: int = 3, flight_model: str = "ballistic",
                 filter_substeps: int = 10, compensation_substeps: int = 1,
                 contact_tolerance: float = 2e-3, revert_periods: int = 3,
                 motor_time_constant: float | None = None, keep_takeoffs: bool = False):
        self.params = check_instance_or_default("params", params, HoopParams)
        self.period = check_positive("period", period)
        self.latency_periods = check_integer("latency_periods", latency_periods)
        self.compensate_delay = bool(compensate_delay)
        #: The number of predictions from the filtered estimate to the output (L or 0).
        self.lag = self.latency_periods if self.compensate_delay else 0
        self.position_noise = check_positive("position_noise", position_noise)
        self.process_noise = check_positive("process_noise", process_noise, allow_zero=True)
        self.flight_process_noise = check_positive("flight_process_noise", flight_process_noise,
                                                   allow_zero=True)
        self.initial_state = check_finite_vector("initial_state", initial_state, 4)
        self.initial_mode = parse_mode(initial_mode)
        std = check_finite_vector("initial_std", initial_std, 2)
        if np.any(std < 0):
            raise ValueError(f"initial_std must be >= 0, got {std.tolist()}")
        self.initial_std = std
        self.reacquire_std = check_positive("reacquire_std", reacquire_std)
        self.gate = check_positive("gate", gate)
        for name, value in (("max_consecutive_rejections", max_consecutive_rejections),
                            ("filter_substeps", filter_substeps),
                            ("compensation_substeps", compensation_substeps),
                            ("revert_periods", revert_periods)):
            check_integer(name, value, minimum=1)
        self.max_consecutive_rejections = int(max_consecutive_rejections)
        self.filter_substeps = int(filter_substeps)
        self.compensation_substeps = int(compensation_substeps)
        self.revert_periods = int(revert_periods)
        self.keep_takeoffs = check_bool("keep_takeoffs", keep_takeoffs)
        self.flight_model = check_choice("flight_model", flight_model, FLIGHT_MODELS)
        self.contact_tolerance = check_positive("contact_tolerance", contact_tolerance)
        self.motor_time_constant = (None if motor_time_constant is None else
                                    check_positive("motor_time_constant", motor_time_constant))
        self.coeffs = {Mode.OUTER: rolling_coefficients(self.params, Hoop.OUTER),
                       Mode.INNER: rolling_coefficients(self.params, Hoop.INNER)}
        T = self.period
        G = np.array([0.0, 0.0, 0.5 * T**2, T])
        self.Q = self.process_noise**2 * np.outer(G, G)

    # -- memory ----------------------------------------------------------------------------------------
    def initial_memory(self, x0=None, mode=None) -> EstimatorMemory:
        """The memory before the first step: the initial estimate, no inputs applied yet (and
        the motor at its speed command)."""
        x0 = self.initial_state if x0 is None else check_finite_vector("x0", x0, 4)
        mode = self.initial_mode if mode is None else parse_mode(mode)
        if mode is Mode.FREE:
            raise ValueError("the EKF must start in a rolling mode (OUTER or INNER), got FREE")
        P = np.diag([0.0, 0.0, self.initial_std[0]**2, self.initial_std[1]**2])
        return EstimatorMemory(
            tick=-1, mode=int(mode), x=np.array(x0, float), P=P, flight=np.zeros(5),
            Pf=np.zeros((4, 4)), flight_periods=0, left_mode=int(mode),
            u_history=np.zeros(self.lag), used=0, missing=0, rejected=0, in_flight=0,
            consecutive=0, seen_frame=False, innovation=0.0, innovation_std=0.0,
            x_hat=np.array(x0, float), mode_hat=int(mode), speed_lag=0.0)

    def psi_std(self, mode) -> float:
        """The psi measurement standard deviation the filter assumes in a rolling ``mode``, rad."""
        return self.position_noise / self.coeffs[Mode(mode)].rho

    # -- the model ---------------------------------------------------------------------------------------
    def classify(self, radius: float) -> Mode:
        """The mode a frame's ball radius shows: on a hoop if within ``contact_tolerance`` of it."""
        for mode in (Mode.OUTER, Mode.INNER):
            if abs(radius - self.coeffs[mode].rho) < self.contact_tolerance:
                return mode
        return Mode.FREE

    def _free_fall(self, flight, s):
        return np.array([*ballistic(*flight[:4], self.params.g, s), flight[4]])

    def _flight_x(self, x, flight_before, flight, theta, theta_dot):
        """[theta, theta_dot, psi, psi_dot] of a flight state (psi kept unwrapped)."""
        px, py, vx, vy = flight[:4]
        psi = x[2] + wrap_angle(math.atan2(py, px) - math.atan2(flight_before[1], flight_before[0]))
        return np.array([theta, theta_dot, psi, (px * vy - py * vx) / (px**2 + py**2)])

    def _takeoff(self, mode, x, P):
        """Flight state and covariance leaving hoop ``mode`` from rolling estimate (x, P).

        The position and velocity variances are bounded isotropically by the tangential ones:
        sigma_p = rho sigma_psi, sigma_v = rho sigma_psi_dot + rho |psi_dot| sigma_psi.
        """
        c = self.coeffs[Mode(mode)]
        flight = takeoff(x, c)[[0, 1, 2, 3, 5]]
        s_psi, s_rate = math.sqrt(max(P[2, 2], 0.0)), math.sqrt(max(P[3, 3], 0.0))
        s_p = c.rho * s_psi + self.position_noise
        s_v = c.rho * (s_rate + abs(x[3]) * s_psi)
        return flight, np.diag([s_p**2, s_p**2, s_v**2, s_v**2])

    # -- the hoop's drive ---------------------------------------------------------------------------
    def speed_lag_after(self, speed_lag: float, u: float, s: float) -> float:
        """The motor's lag behind its command, theta_dot_des - theta_dot, after ``s`` under u.

        ``u tau + (e0 - u tau) exp(-s / tau)``; always 0 without the motor model.
        """
        if self.motor_time_constant is None:
            return 0.0
        tau = self.motor_time_constant
        return u * tau + (speed_lag - u * tau) * math.exp(-s / tau)

    def hoop_motion(self, theta: float, theta_dot: float, u: float, speed_lag: float,
                    s: float) -> tuple[float, float]:
        """theta and theta_dot after ``s`` under the held command u, from lag ``speed_lag``.

        Without the motor model theta_ddot = u; with it the exact solution of the first-order
        lag: ``theta_dot(s) = theta_dot + u s + (e0 - u tau)(1 - exp(-s / tau))``.
        """
        if self.motor_time_constant is None:
            return theta + s * theta_dot + 0.5 * s * s * u, theta_dot + s * u
        tau = self.motor_time_constant
        transient, rise = speed_lag - u * tau, -math.expm1(-s / tau)
        return (theta + s * theta_dot + 0.5 * s * s * u + transient * (s - tau * rise),
                theta_dot + s * u + transient * rise)

    def hoop_accelerations(self, u: float, speed_lag: float, dt: float, substeps: int):
        """The hoop's acceleration over ``dt`` for `rolling_step`: u itself without the motor
        model, else the mean delivered acceleration over each of the ``substeps`` substeps
        (so that the Euler steps advance theta_dot exactly)."""
        if self.motor_time_constant is None:
            return u
        tau = self.motor_time_constant
        h = dt / substeps
        decay = np.exp(-h * np.arange(substeps + 1) / tau)
        return u + (speed_lag - u * tau) * (decay[:-1] - decay[1:]) / h

    def propagate(self, mode, x, flight, u, substeps, P=None, Pf=None, duration=None,
                  speed_lag: float = 0.0, outer_landing: bool = True):
        """One period of the mode's model from (mode, x, flight) under the held input u.

        Rolling: Euler substeps (`rolling_step`), then the take-off map if the leave guard has
        become positive. Flight: exact free fall of the centre (x down) and of theta under u;
        a predicted landing (radius reaching a hoop) applies the touchdown map there and rolls for
        the rest of the period. ``flight_model="hold"`` keeps psi and psi_dot in flight.

        A landed ball whose leave guard is positive takes off again at once, as in the plant.

        With the motor model, ``speed_lag`` is the motor's lag at the start (`speed_lag_after`
        gives it at the end) and the hoop moves as `hoop_motion` / `hoop_accelerations` say.

        ``outer_landing=False`` predicts no landing on the outer hoop (a kept take-off's young
        flight, see `outer_landing_possible`).

        Returns
        -------
        (Mode, ndarray (4), ndarray (5), ndarray or None, ndarray or None)
            mode, x, flight, P, Pf after the period (or after ``duration``, s, if given).
        """
        T = self.period if duration is None else duration
        mode = Mode(mode)
        if mode is not Mode.FREE:
            c = self.coeffs[mode]
            x, P = rolling_step(x, self.hoop_accelerations(u, speed_lag, T, substeps), c, T,
                                substeps, P)
            if leave_guard(x[2], x[3], c) > 0:
                flight, Pf_new = self._takeoff(mode, x, P if P is not None else np.zeros((4, 4)))
                return Mode.FREE, x, flight, P, (Pf_new if Pf is not None else None)
            return mode, x, flight, P, Pf
        theta, theta_dot = x[0], x[1]
        if self.flight_model == "hold":
            return mode, np.array([*self.hoop_motion(theta, theta_dot, u, speed_lag, T),
                                   x[2], x[3]]), flight, P, Pf

        def radius(s):
            p = self._free_fall(flight, s)
            return math.hypot(p[0], p[1])

        landing, s_land = None, T
        r0, r_end = radius(0.0), radius(T)
        for hoop_mode, crossed in ((Mode.INNER, r_end <= self.coeffs[Mode.INNER].rho),
                                   (Mode.OUTER, outer_landing
                                    and r_end >= self.coeffs[Mode.OUTER].rho)):
            if crossed:
                rho = self.coeffs[hoop_mode].rho
                radial = flight[0] * flight[2] + flight[1] * flight[3]
                if (r0 <= rho and radial < 0) if hoop_mode is Mode.INNER else (
                        r0 >= rho and radial > 0):
                    # Already through the hoop and moving on (a flight frame put it there):
                    # it lands now.
                    landing, s_land = hoop_mode, 0.0
                    continue
                lo, hi = 0.0, T
                for _ in range(40):  # bisection for the first crossing of the hoop's radius
                    mid = 0.5 * (lo + hi)
                    if (radius(mid) - rho) * (r0 - rho) > 0:
                        lo = mid
                    else:
                        hi = mid
                landing, s_land = hoop_mode, hi
        s = s_land
        new = self._free_fall(flight, s)
        if Pf is not None:
            F = np.eye(4)
            F[0, 2] = F[1, 3] = s
            G = np.array([[0.5 * s * s, 0], [0, 0.5 * s * s], [s, 0], [0, s]])
            Pf = F @ Pf @ F.T + self.flight_process_noise**2 * G @ G.T
        xs = self._flight_x(x, flight, new, *self.hoop_motion(theta, theta_dot, u, speed_lag, s))
        if landing is None:
            return mode, xs, new, P, Pf
        c = self.coeffs[landing]
        xs[3] = touchdown_rate(xs[3], xs[1], new[4], c)
        if P is not None:
            P = self._landing_covariance(landing)
        if self.keep_takeoffs and landing is Mode.INNER:
            xs[3] = self._settled_rate(xs, c)
        if leave_guard(xs[2], xs[3], c) > 0:
            # Nothing holds the landed ball: it bounces off at once (and has the rest of the
            # period to fly).
            flight, Pf_new = self._takeoff(landing, xs, P if P is not None else np.zeros((4, 4)))
            Pf = Pf_new if Pf is not None else None
            if T - s <= 0:
                return Mode.FREE, xs, flight, P, Pf
            return self.propagate(Mode.FREE, xs, flight, u, substeps, P, Pf, duration=T - s,
                                  speed_lag=self.speed_lag_after(speed_lag, u, s))
        if T - s > 0:
            lag_s = self.speed_lag_after(speed_lag, u, s)
            xs, _ = rolling_step(xs, self.hoop_accelerations(u, lag_s, T - s, 1), c, T - s, 1)
        return landing, xs, new, P, Pf

    def outer_landing_possible(self, left_mode, flight_periods: int) -> bool:
        """Whether a flight may land on the outer hoop: not with ``keep_takeoffs`` within
        ``revert_periods`` of a take-off from it (a flight estimate started from noisy frames
        at the hoop may point outwards; the camera still ends a flight that does return)."""
        return not (self.keep_takeoffs and int(left_mode) == int(Mode.OUTER)
                    and flight_periods <= self.revert_periods)

    def _settled_rate(self, x, c) -> float:
        """psi_dot of a landing on hoop ``c`` with ``keep_takeoffs``: the touchdown map's, or 0
        if that would throw the ball off at once. The camera then sees the ball stay on the hoop:
        the spin estimate of the flight (unobservable in flight) was wrong, and starting from rest
        (with the landing's large psi_dot variance) beats bouncing the estimate off again."""
        return 0.0 if leave_guard(x[2], x[3], c) > 0 else float(x[3])

    def _landing_covariance(self, mode):
        return np.diag([0.0, 0.0, self.psi_std(mode)**2, self.reacquire_std**2])

    def _land(self, m: EstimatorMemory, mode: Mode, psi_frame: float) -> None:
        """Put the filter on hoop ``mode`` at the frame's psi (touchdown map for psi_dot)."""
        if not (m.left_mode == int(mode) and m.flight_periods <= self.revert_periods):
            # (A take-off that the camera contradicts at once is undone without the reset.)
            m.x[3] = touchdown_rate(m.x[3], m.x[1], m.flight[4], self.coeffs[mode])
        m.x[2] = psi_frame
        if self.keep_takeoffs:
            m.x[3] = self._settled_rate(m.x, self.coeffs[mode])
        m.mode = int(mode)
        m.P = self._landing_covariance(mode)
        m.flight_periods = 0

    def step(self, memory: EstimatorMemory, k: int, psi_frame: float, r_frame: float,
             frame_valid: bool, u_prev: float) -> EstimatorMemory:
        """The EKF's work at control step k (pure: returns a new memory).

        Time update of x[k-L-1] to x[k-L] with u[k-L-1]; mode check and gated measurement update
        with the frame; then the L compensating predictions with u[k-L], ..., u[k-1] ((33)-(34)
        for L = 2; with the motor model each from the motor's lag at its start). ``u_prev`` is
        u[k-1].

        Parameters
        ----------
        memory : EstimatorMemory
            The memory after step k-1.
        k : int
            The step.
        psi_frame, r_frame : float
            The frame delivered at step k (psi in rad, radius in m).
        frame_valid : bool
        u_prev : float
            u[k-1], rad/s^2.

        Returns
        -------
        EstimatorMemory
        """
        m = memory.copy()
        inputs = np.append(memory.u_history, u_prev)  # u[k-L-1] ... u[k-1]
        if k - self.lag <= 0:
            # The filtered estimate is still the initial one, at t = 0; only u[0] ... u[k-1]
            # have been applied since.
            to_predict = inputs[len(inputs) - k:] if k > 0 else inputs[:0]
        else:
            to_predict = inputs[1:]
            self._time_update(m, inputs[0])

        m.innovation, m.innovation_std = 0.0, 0.0
        if frame_valid:
            m.seen_frame = True
            self._frame_update(m, psi_frame, r_frame)
        elif m.seen_frame:
            m.missing += 1

        # Compensation: L predictions with u[k-L], ..., u[k-1]; (33)-(34) for L = 2.
        mode_hat, x_hat, flight_hat = Mode(m.mode), m.x.copy(), m.flight.copy()
        lag_hat, periods = m.speed_lag, m.flight_periods
        for u in to_predict:
            outer = self.outer_landing_possible(m.left_mode, periods)
            mode_hat, x_hat, flight_hat, _, _ = self.propagate(mode_hat, x_hat, flight_hat, u,
                                                               self.compensation_substeps,
                                                               speed_lag=lag_hat,
                                                               outer_landing=outer)
            periods += 1
            lag_hat = self.speed_lag_after(lag_hat, u, self.period)
        m.x_hat, m.mode_hat, m.flight_hat = x_hat, int(mode_hat), flight_hat
        m.u_history = inputs[1:].copy()
        m.tick = k
        return m

    def _time_update(self, m: EstimatorMemory, u: float) -> None:
        was = Mode(m.mode)
        mode, x, flight, P, Pf = self.propagate(
            was, m.x, m.flight, u, self.filter_substeps, m.P, m.Pf, speed_lag=m.speed_lag,
            outer_landing=self.outer_landing_possible(m.left_mode, m.flight_periods))
        m.x, m.flight, m.P, m.Pf, m.mode = x, flight, P, Pf, int(mode)
        m.speed_lag = self.speed_lag_after(m.speed_lag, u, self.period)
        if mode is Mode.FREE:
            if was is not Mode.FREE:
                m.left_mode, m.flight_periods = int(was), 0
            m.flight_periods += 1
        elif was is not Mode.FREE:
            m.P = m.P + self.Q
        else:
            m.flight_periods = 0

    def _frame_update(self, m: EstimatorMemory, psi_frame: float, r_frame: float) -> None:
        """Mode check against the frame's radius, then the measurement update of that mode."""
        mode = Mode(m.mode)
        r_predicted = self.coeffs[mode].rho if mode is not Mode.FREE else \
            math.hypot(m.flight[0], m.flight[1])
        if abs(r_frame - r_predicted) > self.contact_tolerance or self.flight_model == "hold":
            seen = self.classify(r_frame)
            if seen is Mode.FREE and mode is not Mode.FREE:
                # The camera shows the ball off the hoop: it has taken off (late).
                m.flight, m.Pf = self._takeoff(mode, m.x, m.P)
                m.left_mode, m.mode, m.flight_periods = int(mode), int(Mode.FREE), 0
            elif seen is not Mode.FREE and mode is Mode.FREE and not (
                    self.keep_takeoffs and m.left_mode == int(seen) == int(Mode.OUTER)
                    and m.flight_periods <= self.revert_periods):
                self._land(m, seen, psi_frame)
                m.used += 1
                return  # the frame was the landing point
            elif seen is not Mode.FREE and mode is not Mode.FREE and seen is not mode:
                # (A kept take-off stays in flight: its frames update the flight.)
                m.mode = int(seen)
        if Mode(m.mode) is Mode.FREE:
            if self.flight_model == "ballistic":
                self._flight_update(m, psi_frame, r_frame)
        else:
            self._rolling_update(m, psi_frame)

    def _reject(self, m: EstimatorMemory) -> bool:
        """Count a gate rejection; True if the filter should re-acquire on this frame."""
        m.rejected += 1
        m.consecutive += 1
        if m.consecutive <= self.max_consecutive_rejections:
            return False
        m.consecutive = 0
        return True

    def _rolling_update(self, m: EstimatorMemory, psi_frame: float) -> None:
        """Gated scalar Kalman update of psi (H = [0, 0, 1, 0])."""
        R = self.psi_std(m.mode)**2
        innovation = psi_frame - m.x[2]
        S = m.P[2, 2] + R
        m.innovation, m.innovation_std = innovation, math.sqrt(S)
        if innovation**2 > self.gate**2 * S:
            if self._reject(m):
                # Re-acquire: the estimate has lost the ball; take this frame as the truth.
                m.x[2] = psi_frame
                m.P[2, :] = m.P[:, 2] = 0.0
                m.P[2, 2] = R
                m.P[3, 3] = max(m.P[3, 3], self.reacquire_std**2)
            return
        m.consecutive = 0
        gain = m.P[:, 2] / S
        m.x = m.x + gain * innovation
        m.P = m.P - np.outer(gain, m.P[2, :])
        m.P = 0.5 * (m.P + m.P.T)
        m.used += 1

    def _flight_update(self, m: EstimatorMemory, psi_frame: float, r_frame: float) -> None:
        """Gated linear Kalman update of the flight position with the frame's ball centre."""
        z = r_frame * np.array([math.cos(psi_frame), math.sin(psi_frame)])
        H = np.hstack([np.eye(2), np.zeros((2, 2))])
        S = m.Pf[:2, :2] + self.position_noise**2 * np.eye(2)
        innovation = z - m.flight[:2]
        if innovation @ np.linalg.solve(S, innovation) > self.gate**2:
            if self._reject(m):
                m.flight[:2] = z
                m.Pf[:2, :] = m.Pf[:, :2] = 0.0
                m.Pf[:2, :2] = self.position_noise**2 * np.eye(2)
                m.Pf[2:, 2:] = np.maximum(m.Pf[2:, 2:], (0.1 * self.reacquire_std)**2 * np.eye(2))
                self._refresh_flight_x(m, z)
            return
        m.consecutive = 0
        gain = m.Pf @ H.T @ np.linalg.inv(S)
        before = m.flight.copy()
        m.flight[:4] = m.flight[:4] + gain @ innovation
        m.Pf = (np.eye(4) - gain @ H) @ m.Pf
        m.Pf = 0.5 * (m.Pf + m.Pf.T)
        m.x = self._flight_x(m.x, before, m.flight, m.x[0], m.x[1])
        m.used += 1
        m.in_flight += 1

    def _refresh_flight_x(self, m: EstimatorMemory, z) -> None:
        before = m.flight.copy()
        before[:2] = [math.cos(m.x[2]), math.sin(m.x[2])]
        m.x = self._flight_x(m.x, before, m.flight, m.x[0], m.x[1])
