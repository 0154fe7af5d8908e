"""Task 2's target: the release state, theta_dot_des and the predicted landing (paper sec. 3, Task 2).

The free flight S2 is uncontrolled, so landing on top of the inner hoop is a condition on the state
at release (paper, Task 2): the ball leaves the outer hoop on its release boundary

    g cos psi + (Ro - Rb) psi_dot^2 = 0      (gamma_1 = 0, (14))

and flies a parabola (9) (Cartesian, x down: x_ddot = g, y_ddot = 0) that must reach the top of the
inner hoop, psi = pi, r = Ri + Rb, without touching either hoop before. On the boundary psi_dot is
fixed by psi (its sign is the direction of travel), and the flight reaches y = 0 at
t* = -y0 / y_dot0, so the condition is one equation in one unknown, x(t*) = -(Ri + Rb), solved with
Brent's method on (pi/2, pi) (or its mirror (-pi, -pi/2) for the other direction).

theta_dot_des (32a, corrected): the hoop **coasts** during the flight (u = 0, the choice of this
package; the `ModeSupervisor` applies it), so the hoop speed at landing equals that at release and
psi_dot just after landing, by (15d) and (20), is affine in theta_dot_des; it is set to make that
psi_dot zero.

The throw itself is planned by `drake_hoop.hoop.planning.plan_throw` (the OCP (25) with final
conditions (32)) and stabilised by the controllers of `drake_hoop.hoop.control`, both shared with
Task 1.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ...checks import check_instance_or_default, check_sign
from ..model.dynamics import ballistic, spin_angle, spin_rate, touchdown_rate
from ..model.params import Hoop, HoopParams, rolling_coefficients

__all__ = [
    "ReleaseState",
    "PredictedLanding",
    "release_state",
    "free_flight",
    "landing_psi_dot",
    "theta_dot_des",
    "predict_landing",
    "free_flight_state",
]


@dataclasses.dataclass(frozen=True)
class ReleaseState:
    """The state on the release boundary of S1 whose flight lands on top of the inner hoop.

    Parameters
    ----------
    psi : float
        psi_des of (32b), rad (in (pi/2, pi) for direction +1, (-pi, -pi/2) for -1).
    psi_dot : float
        psi_dot_des of (32c, corrected), rad/s; ``g cos psi + (Ro - Rb) psi_dot^2 = 0``.
    direction : int
        +1: the ball travels towards increasing psi; -1: decreasing.
    flight_time : float
        Duration t* of the flight from release to touchdown, s.
    landing_psi : float
        psi at touchdown (pi for direction +1, -pi for -1: the top of the inner hoop).
    landing_polar_rate : float
        The polar rate of the flight at touchdown (psi_dot- of (17)), rad/s.
    """

    psi: float
    psi_dot: float
    direction: int
    flight_time: float
    landing_psi: float
    landing_polar_rate: float


@dataclasses.dataclass(frozen=True)
class PredictedLanding:
    """Where and how the ball lands on the inner hoop.

    Parameters
    ----------
    time : float
        Touchdown time, s (absolute when from `predict_landing` with a release time).
    psi : float
        psi at touchdown, rad.
    psi_dot : float
        psi_dot just after the reset (20), rad/s.
    theta_dot : float
        Hoop speed at touchdown (the coasting speed), rad/s.
    """

    time: float
    psi: float
    psi_dot: float
    theta_dot: float

    def as_dict(self) -> dict:
        """``{"time", "psi", "psi_dot", "theta_dot"}``."""
        return dataclasses.asdict(self)


def _boundary_rate(psi, params, direction):
    """psi_dot on the release boundary at ``psi`` (gamma_1 = 0)."""
    rho = params.Ro - params.Rb
    return direction * math.sqrt(max(-params.g * math.cos(psi), 0.0) / rho)


def free_flight(psi, psi_dot, params: HoopParams, t):
    """The flight (9) from the outer hoop at (psi, psi_dot): ball centre x, y (x down) at ``t``.

    Parameters
    ----------
    psi, psi_dot : float
        Ball angle and rate at release (rolling on the outer hoop, r = Ro - Rb).
    params : HoopParams
    t : float or ndarray
        Time since release, s.

    Returns
    -------
    (x, y) : floats or ndarrays, m
    """
    rho = params.Ro - params.Rb
    x0, y0 = rho * math.cos(psi), rho * math.sin(psi)
    vx, vy = -rho * math.sin(psi) * psi_dot, rho * math.cos(psi) * psi_dot
    x, y, _, _ = ballistic(x0, y0, vx, vy, params.g, t)
    return x, y


def _miss(psi, params, direction):
    """x at the crossing of y = 0 plus (Ri + Rb): zero when the flight meets the inner hoop's top."""
    psi_dot = _boundary_rate(psi, params, direction)
    t_cross = -math.tan(psi) / psi_dot
    x, _ = free_flight(psi, psi_dot, params, t_cross)
    return x + (params.Ri + params.Rb)


def release_state(params: HoopParams | None = None, direction: int = 1) -> ReleaseState:
    """Find the release state of Task 2 (the 1-D root-finding problem on the release boundary).

    Parameters
    ----------
    params : HoopParams, optional
        Table 1 by default.
    direction : {+1, -1}
        Direction of travel of the ball at release.

    Returns
    -------
    ReleaseState

    Raises
    ------
    ValueError
        If ``direction`` is not +1 or -1, or if the flight found touches a hoop before reaching
        the top of the inner hoop.
    """
    params = check_instance_or_default("params", params, HoopParams)
    direction = check_sign("direction", direction)
    eps = 1e-6
    # Solve on (pi/2, pi) for direction +1; the other direction is its mirror image psi -> -psi.
    from scipy.optimize import brentq  # scipy.optimize loads argparse; only when solving

    psi_pos = brentq(lambda s: _miss(s, params, 1), math.pi / 2 + eps, math.pi - eps, xtol=1e-15)
    psi = direction * psi_pos
    psi_dot = _boundary_rate(psi, params, direction)
    flight_time = -math.tan(psi) / psi_dot
    # Touchdown at (x, y) = (-(Ri + Rb), 0): the polar rate there is y_dot / x.
    rho = params.Ro - params.Rb
    vy = rho * math.cos(psi) * psi_dot
    release = ReleaseState(psi=psi, psi_dot=psi_dot, direction=direction,
                           flight_time=flight_time, landing_psi=direction * math.pi,
                           landing_polar_rate=vy / -(params.Ri + params.Rb))
    _check_clear_flight(release, params)
    return release


def _check_clear_flight(release, params, samples=4001):
    """The flight stays strictly between the hoops until its touchdown."""
    t = np.linspace(0.0, release.flight_time, samples)[1:-1]
    x, y = free_flight(release.psi, release.psi_dot, params, t)
    r = np.hypot(x, y)
    inner, outer = params.Ri + params.Rb, params.Ro - params.Rb
    if np.any(r <= inner) or np.any(r > outer):
        raise ValueError(f"the flight from psi = {release.psi:.4f} touches a hoop before the top "
                         f"of the inner hoop (r in [{r.min():.5f}, {r.max():.5f}] m)")


def landing_psi_dot(release: ReleaseState, theta_dot: float, params: HoopParams) -> float:
    """psi_dot just after touchdown on the inner hoop, with the hoop coasting at ``theta_dot``.

    The spin of the flight is phi_dot of (15d) at release; the touchdown reset is (20):
    ``psi_dot+ = psi_dot- + theta_dot + (Rb / Ri) phi_dot`` (with ``spin="physical"`` the no-slip
    spin and touchdown, `touchdown_rate`).

    Parameters
    ----------
    release : ReleaseState
        The release state on the outer hoop (its psi_dot and the flight's polar rate at touchdown).
    theta_dot : float
        The hoop speed, rad/s, at release and at touchdown alike (the hoop coasts).
    params : HoopParams
        The hoop and ball parameters.
    """
    outer = rolling_coefficients(params, Hoop.OUTER)
    inner = rolling_coefficients(params, Hoop.INNER)
    phi_dot = spin_rate(theta_dot, release.psi_dot, outer)
    return touchdown_rate(release.landing_polar_rate, theta_dot, phi_dot, inner)


def theta_dot_des(release: ReleaseState, params: HoopParams | None = None) -> float:
    """theta_dot_des of (32a, corrected): the coasting hoop speed that lands the ball at rest.

    `landing_psi_dot` is affine in theta_dot, so its zero is exact (it always exists with a
    coasting hoop; whether the planner can reach it within u_max is the OCP's business).

    Parameters
    ----------
    release : ReleaseState
        The release state (from `release_state`).
    params : HoopParams, optional
        Table 1 by default.
    """
    params = check_instance_or_default("params", params, HoopParams)
    at0 = landing_psi_dot(release, 0.0, params)
    slope = landing_psi_dot(release, 1.0, params) - at0
    return -at0 / slope


def predict_landing(release: ReleaseState, theta_dot: float, params: HoopParams | None = None,
                    release_time: float = 0.0) -> PredictedLanding:
    """The landing of the flight from ``release`` with the hoop coasting at ``theta_dot``.

    Parameters
    ----------
    release : ReleaseState
        The release state (from `release_state`).
    theta_dot : float
        The coasting hoop speed, rad/s.
    params : HoopParams, optional
        Table 1 by default.
    release_time : float, optional
        The time of release, s (0 by default); the landing time is this plus the flight time t*.

    Returns
    -------
    PredictedLanding
        ``time = release_time + t*``, psi = the top of the inner hoop, psi_dot after (20).
    """
    params = check_instance_or_default("params", params, HoopParams)
    return PredictedLanding(time=release_time + release.flight_time, psi=release.landing_psi,
                            psi_dot=landing_psi_dot(release, theta_dot, params),
                            theta_dot=theta_dot)


def free_flight_state(release: ReleaseState, theta: float, theta_dot: float,
                      params: HoopParams | None = None, nudge: float = 1e-9) -> np.ndarray:
    """The plant's 8-vector just after take-off from ``release`` (reset (15)), for a FREE start.

    [theta, theta_dot, psi, psi_dot, r, r_dot, phi, phi_dot] with r ``nudge`` metres inside the
    outer hoop (as the plant's own take-off does, so its landing witness starts negative).

    Parameters
    ----------
    release : ReleaseState
        The release state (its psi and psi_dot).
    theta, theta_dot : float
        The hoop angle, rad, and speed, rad/s, at release.
    params : HoopParams, optional
        Table 1 by default.
    nudge : float, optional
        How far inside the outer hoop's rolling radius ``Ro - Rb`` the ball starts, m (1e-9 by
        default).
    """
    params = check_instance_or_default("params", params, HoopParams)
    outer = rolling_coefficients(params, Hoop.OUTER)
    return np.array([theta, theta_dot, release.psi, release.psi_dot, outer.rho - nudge, 0.0,
                     spin_angle(theta, release.psi, outer),
                     spin_rate(theta_dot, release.psi_dot, outer)])
