"""Task 2's landing on the rig: the hoop's speed matched to the estimated flight
(docs/modelling.md, "Task 2" and "Resets").

The throw plan sets the hoop speed at release so that, with the hoop coasting through the flight,
the ball lands on the inner hoop at rest (theta_dot_des). On the rig the true plant differs from
the plan's model and the throw is tracked from late, noisy frames, so the ball leaves with an
error; the flight then carries it to a landing with a psi_dot the balancing LQR, at 50 Hz
behind the camera's latency, cannot catch.

The flight itself cannot be steered, but the touchdown reset ((20): ``psi_dot+ = psi_dot- +
theta_dot - s phi_dot / k``) is one-to-one in the hoop's speed at touchdown. `LandingSpeedMatcher`
uses that: when the EKF first says the ball flies, it predicts the touchdown on the inner hoop
from the EKF's flight estimate (exact free fall), and until then drives the hoop so that its speed at
touchdown gives the ball the landing rate ``-capture_gain * (psi_land - pi)``: zero on the top,
and back towards the top when the ball lands beside it. Before the flight and after the first
landing it passes the task's command through.
"""

from __future__ import annotations

import math

import numpy as np

from ...checks import check_bool, check_positive
from ..model.dynamics import ballistic, touchdown_rate, touchdown_speed_gain, wrap_angle
from ..model.params import Hoop, HoopParams, rolling_coefficients
from ..model.plant import Mode
from .override import HeldCommandOverride

__all__ = ["LandingSpeedMatcher", "predict_touchdown", "capture_rate"]

#: Longest flight looked ahead, s, and the step of the search for the touchdown.
_HORIZON, _SEARCH_STEP = 1.0, 2e-3


def predict_touchdown(flight, params: HoopParams):
    """The first touchdown on the inner hoop of the free fall from ``flight``.

    Parameters
    ----------
    flight : array_like (5)
        [px, py, vx, vy, phi_dot] now (x down, m and m/s).
    params : HoopParams

    Returns
    -------
    (float, float, float) or None
        Time to touchdown (s), psi and the flight's polar rate psi_dot- there; None if the flight
        does not reach the inner hoop within the horizon.
    """
    px, py, vx, vy = (float(v) for v in flight[:4])
    rho = params.Ri + params.Rb
    s = np.arange(0.0, _HORIZON, _SEARCH_STEP)
    x, y, _, _ = ballistic(px, py, vx, vy, params.g, s)
    inside = np.hypot(x, y) <= rho
    if not inside.any() or inside[0]:
        return None
    j = int(np.argmax(inside))
    lo, hi = s[j - 1], s[j]
    for _ in range(30):  # bisection on the radius
        mid = 0.5 * (lo + hi)
        xm, ym, _, _ = ballistic(px, py, vx, vy, params.g, mid)
        lo, hi = (mid, hi) if math.hypot(xm, ym) > rho else (lo, mid)
    xt, yt, vxt, vyt = ballistic(px, py, vx, vy, params.g, hi)
    return hi, math.atan2(yt, xt), (xt * vyt - yt * vxt) / (xt**2 + yt**2)


def capture_rate(params: HoopParams) -> float:
    """The rate of the top of the inner hoop as an unstable equilibrium of the ball alone,
    ``sqrt(c / a)`` of the inner rolling coefficients, 1/s: the ball landing ``e`` beside the
    top with psi_dot = -rate * e rolls up towards it (on the stable manifold of the ball)."""
    c = rolling_coefficients(params, Hoop.INNER)
    return math.sqrt(abs(c.c / c.a))


class LandingSpeedMatcher(HeldCommandOverride):
    """Between the task's command and the drive: in the first flight towards the inner hoop,
    u drives the hoop to the speed that lands the ball with the wanted psi_dot.

    The touchdown (time, psi, polar rate) is predicted once, at the first tick where the EKF's
    mode is FREE, and the hoop is driven until that time or until the EKF sees the landing.

    The wanted touchdown speed is ``theta_dot* = (psi_dot_wanted - touchdown_rate(psi_dot-, 0,
    phi_dot)) / touchdown_speed_gain`` (the gain is 1 for the paper's map) with ``psi_dot_wanted = -capture_gain * capture_rate * wrap(psi_land - pi)``; at
    every tick until the touchdown ``u = (theta_dot* - theta_dot_hat) / max(t_land - motor_time_constant,
    T)``, saturated at ``u_max`` and held for the period.

    Ports
    -----
    input ``command`` (1): the task's u (the supervisor's), rad/s^2.
    input ``mode`` (1): the EKF's ``mode_estimate``.
    input ``state`` (4): the EKF's ``state_estimate`` (theta_dot is used).
    input ``flight`` (5): the EKF's ``flight_estimate``.
    input ``frame_counts`` (4): the EKF's ``frame_counts`` (the fourth, frames used in flight,
    says when a flight frame was fused).
    output ``hoop_acceleration`` (1): u to the drive, rad/s^2 (held over each period).
    output ``matching`` (1): 1.0 while it overrides the command, else 0.0.

    Parameters
    ----------
    params : HoopParams
        The model (the plan's).
    period : float
        Control period T, s.
    u_max : float
        Saturation, rad/s^2.
    motor_time_constant : float
        The drive's lag, s (subtracted from the time left).
    capture_gain : float
        Scale of the landing rate towards the top (0: land at rest wherever it lands).
    refine : bool
        Predict again after each flight frame the EKF fuses (True), or only at the first flight
        tick (False).
    """

    def __init__(self, params: HoopParams, period: float = 0.02, u_max: float = 300.0,
                 motor_time_constant: float = 0.0, capture_gain: float = 1.0,
                 refine: bool = True):
        # [matching now, u held, landed once, touchdown speed theta_dot*, touchdown time (-1:
        # none predicted yet), frames the EKF has used in flight, the EKF's mode left FREE since]
        super().__init__("matching", [0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0])
        self.params = params
        self.period = check_positive("period", period)
        self.u_max = check_positive("u_max", u_max)
        self.motor_time_constant = check_positive("motor_time_constant", motor_time_constant,
                                                  allow_zero=True)
        self.capture_gain = check_positive("capture_gain", capture_gain, allow_zero=True)
        self.refine = check_bool("refine", refine)
        self._inner = rolling_coefficients(params, Hoop.INNER)
        self._rate = capture_rate(params)
        self._mode = self.DeclareVectorInputPort("mode", 1)
        self._state_in = self.DeclareVectorInputPort("state", 4)
        self._flight = self.DeclareVectorInputPort("flight", 5)
        self._counts = self.DeclareVectorInputPort("frame_counts", 4)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._tick)

    def touchdown_speed(self, flight):
        """(theta_dot*, time to touchdown) for the flight ``flight``, or None if it misses."""
        touchdown = predict_touchdown(flight, self.params)
        if touchdown is None:
            return None
        t_land, psi_land, rate = touchdown
        wanted = -self.capture_gain * self._rate * wrap_angle(psi_land - math.pi)
        landed_at_rest = touchdown_rate(rate, 0.0, float(flight[4]), self._inner)
        return (wanted - landed_at_rest) / touchdown_speed_gain(self._inner), t_land

    def _tick(self, context, discrete_state):
        (matching, u, landed, speed, t_land, frames_seen,
         flickered) = context.get_discrete_state(self._memory).CopyToVector()
        t = context.get_time()
        mode = Mode(int(round(self._mode.Eval(context)[0])))
        landed = 1.0 if landed or mode is Mode.INNER else 0.0
        if t_land >= 0 and mode is not Mode.FREE:
            flickered = 1.0  # the EKF doubted the take-off: its later flight is not trusted
        in_flight = self._counts.Eval(context)[3]
        fresh = in_flight > frames_seen
        frames_seen = in_flight
        if mode is Mode.FREE and not landed and (
                t_land < 0 or (fresh and self.refine and not flickered)):
            # Predicted at the first flight tick from the take-off estimate, then again after
            # each frame the EKF fuses in flight, unless its mode has flickered back meanwhile.
            target = self.touchdown_speed(self._flight.Eval(context))
            if target is not None:
                speed, t_land = target[0], t + target[1]
        matching, u = 0.0, 0.0
        if t_land >= 0 and not landed and t < t_land:
            time_left = max(t_land - t - self.motor_time_constant, self.period)
            u = (speed - self._state_in.Eval(context)[1]) / time_left
            matching, u = 1.0, min(max(u, -self.u_max), self.u_max)
        discrete_state.get_mutable_vector(self._memory).SetFromVector(
            [matching, u, landed, speed, t_land, frames_seen, flickered])
