"""The equations of the double hoop: rolling flow, free fall, guards and reset maps.

The hoop paper, sec. 2.

Every function here is written once for both hoops (see `drake_hoop.hoop.params`) and, where it is
used by the planner, the TVLQR or the EKF, works on floats, AutoDiffXd and symbolic Expressions
alike. `RollingBall_` is the AutoDiff-ready system of one rolling mode, (23)-(24) for the outer hoop;
the hybrid `HoopPlant` uses the same `rolling_derivatives`, so planner and plant cannot disagree.

Conventions (docs/modelling.md, "Conventions"): psi is the ball's angle about the hoop centre, 0 at the bottom; theta the
hoop's angle; u = theta_ddot; free fall in Cartesian coordinates, x pointing down = r cos psi,
y = r sin psi.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.math import cos, sin
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from ...checks import check_instance_or_default
from .params import Hoop, HoopParams, RollingCoefficients, rolling_coefficients

__all__ = [
    "rolling_derivatives",
    "leave_guard",
    "takeoff",
    "touchdown_psi_dot",
    "touchdown_psi_dot_no_slip",
    "touchdown_rate",
    "touchdown_speed_gain",
    "TOUCHDOWN_MODELS",
    "spin_angle",
    "spin_rate",
    "ballistic",
    "wrap_angle",
    "RollingBall_",
    "RollingBall",
]


def rolling_derivatives(x, u, coeffs: RollingCoefficients):
    """Time derivative of x = [theta, theta_dot, psi, psi_dot] while rolling, (24) and its twin.

    ``psi_ddot = (-b psi_dot - c sin psi - d theta_dot + e u) / a`` (row 4 of (24) as corrected in docs/modelling.md, "Rolling dynamics").

    Parameters
    ----------
    x : sequence of 4 scalars (float, AutoDiffXd or Expression)
    u : scalar
        Hoop angular acceleration theta_ddot, rad/s^2.
    coeffs : RollingCoefficients

    Returns
    -------
    ndarray of 4 scalars
    """
    c = coeffs
    psi_ddot = (-c.b * x[3] - c.c * sin(x[2]) - c.d * x[1] + c.e * u) / c.a
    return np.array([x[1], u, x[3], psi_ddot])


def ballistic(x, y, vx, vy, g: float, t):
    """The free fall (9) in closed form: position and velocity ``t`` seconds on.

    Gravity ``g`` points along +x (down, see docs/modelling.md, "Conventions").

    Parameters
    ----------
    x, y, vx, vy : float
        Ball centre (m) and its velocity (m/s) now.
    g : float
        Gravitational acceleration, m/s^2.
    t : float or ndarray
        Time ahead, s.

    Returns
    -------
    (x, y, vx, vy) : floats or ndarrays
    """
    return x + vx * t + g * t * t / 2, y + vy * t, vx + g * t, vy


def wrap_angle(angle):
    """``angle`` wrapped to [-pi, pi) (floats or arrays)."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


def leave_guard(psi, psi_dot, coeffs: RollingCoefficients):
    """The take-off guard of a rolling mode: the ball leaves the hoop when this becomes positive.

    Outer hoop, gamma_1 of (14): ``-g cos psi - (Ro - Rb) psi_dot^2``; inner hoop, gamma_4:
    ``g cos psi + (Ri + Rb) psi_dot^2``. It is the (negated, per unit mass) normal contact force,
    so it is negative while the hoop holds the ball.

    Parameters
    ----------
    psi, psi_dot : scalar (float, AutoDiffXd or Expression)
        The ball's polar angle psi, rad, and its rate, rad/s.
    coeffs : RollingCoefficients
        The rolling mode's coefficients (`rolling_coefficients`); ``side`` picks gamma_1 or gamma_4.
    """
    return -coeffs.side * (coeffs.g * cos(psi) + coeffs.rho * psi_dot**2)


def spin_angle(theta, psi, coeffs: RollingCoefficients):
    """The ball's spin angle phi while rolling.

    Paper spin, (15c) / (21c): ``s k (theta - psi)``. No-slip spin: the ball's inertial angle
    ``s (k theta - (k - s) psi) = s k (theta - psi) + psi``, whose rate is `spin_rate`.

    Parameters
    ----------
    theta, psi : scalar (float, AutoDiffXd or Expression)
        The hoop angle theta and the ball's polar angle psi, rad.
    coeffs : RollingCoefficients
        The rolling mode's coefficients (its ``side``, spin ratio ``k`` and ``spin``).
    """
    phi = coeffs.side * coeffs.k * (theta - psi)
    return phi if coeffs.spin == "paper" else phi + psi


def spin_rate(theta_dot, psi_dot, coeffs: RollingCoefficients):
    """The ball's inertial spin rate phi_dot while rolling, ``s (A theta_dot - B psi_dot)``.

    Paper spin, (15d) / (21d): ``s ((k + s) theta_dot - k psi_dot)``; no-slip spin:
    ``s (k theta_dot - (k - s) psi_dot)``. It is the constant spin of the following free flight.

    Parameters
    ----------
    theta_dot, psi_dot : scalar (float, AutoDiffXd or Expression)
        The hoop's rate theta_dot and the ball's polar rate psi_dot, rad/s.
    coeffs : RollingCoefficients
        The rolling mode's coefficients (its ``side``, spin ratio ``k`` and ``spin``).
    """
    return coeffs.side * (coeffs.spin_theta * theta_dot - coeffs.spin_psi * psi_dot)


def takeoff(x, coeffs: RollingCoefficients) -> np.ndarray:
    """Reset map (15) / (21): rolling state [theta, theta_dot, psi, psi_dot] to the free-fall state.

    Parameters
    ----------
    x : array_like, shape (4,)
        The rolling state [theta, theta_dot, psi, psi_dot] at take-off, rad and rad/s.
    coeffs : RollingCoefficients
        The coefficients of the hoop the ball leaves (its rolling radius ``rho``, ``side``, ``k``).

    Returns
    -------
    ndarray, shape (6,)
        [px, py, vx, vy, phi, phi_dot]: the ball centre's Cartesian position and velocity (x down)
        at radius ``rho`` and the spin angle and rate of `spin_angle` and `spin_rate` (for the
        paper's spin (15c)-(15d) / (21c)-(21d)): the spin is continuous at take-off.
    """
    theta, theta_dot, psi, psi_dot = (float(v) for v in x)
    rho = coeffs.rho
    return np.array([
        rho * math.cos(psi), rho * math.sin(psi),
        -rho * math.sin(psi) * psi_dot, rho * math.cos(psi) * psi_dot,
        spin_angle(theta, psi, coeffs), spin_rate(theta_dot, psi_dot, coeffs),
    ])


def touchdown_psi_dot(psi_dot_flight, theta_dot, phi_dot, coeffs: RollingCoefficients):
    """Reset map (17)-(18) / (20): psi_dot just after the ball lands on a hoop.

    ``psi_dot+ = psi_dot- + theta_dot - s phi_dot / k``: the polar rate of the flight plus the
    rate implied by the ball's spin (the paper's bookkeeping; it is not the identity for a flight
    of zero length, docs/modelling.md, "Resets"). The formula is the same for either spin model.

    Parameters
    ----------
    psi_dot_flight : float
        The ball centre's polar rate psi_dot just before touchdown, rad/s.
    theta_dot : float
        The hoop's rate at touchdown, rad/s.
    phi_dot : float
        The ball's spin rate in flight, rad/s.
    coeffs : RollingCoefficients
        The coefficients of the hoop the ball lands on (its ``side`` and spin ratio ``k``).
    """
    return psi_dot_flight + theta_dot - coeffs.side * phi_dot / coeffs.k


def touchdown_psi_dot_no_slip(psi_dot_flight, theta_dot, phi_dot, coeffs: RollingCoefficients):
    """A physically consistent alternative to (17)-(18) / (20): psi_dot after a no-slip touchdown.

    A tangential impulse at the contact point restores rolling without slip, so the ball's angular
    momentum about the contact point is conserved: ``L = I Omega - s m Rb rho psi_dot`` with the
    inertial spin ``Omega`` (phi_dot in flight; `spin_rate` ``s (A theta_dot - B psi_dot)``
    while rolling). Solving for the rolling state gives ``psi_dot+ = (I A theta_dot - s I phi_dot
    + m Rb rho psi_dot-) / (I B + m Rb rho)``. Unlike the paper's map it is the identity for a
    flight of zero length.

    Parameters
    ----------
    psi_dot_flight, theta_dot : float
        As in `touchdown_psi_dot`: the polar rate just before touchdown and the hoop's rate, rad/s.
    phi_dot : float
        The ball's inertial spin rate in flight, rad/s.
    coeffs : RollingCoefficients
        The coefficients of the hoop the ball lands on (``side``, ``k``, ``rho``, the spin model's
        A and B and the ball's ``I``, ``m``, ``Rb``).
    """
    c = coeffs
    orbit = c.m * c.Rb * c.rho
    return ((c.I * c.spin_theta * theta_dot - c.side * c.I * phi_dot + orbit * psi_dot_flight)
            / (c.I * c.spin_psi + orbit))


def touchdown_rate(psi_dot_flight, theta_dot, phi_dot, coeffs: RollingCoefficients):
    """The spin model's own touchdown map: psi_dot just after the ball lands on a hoop.

    The paper's spin lands by the paper's map (17)-(18) / (20), `touchdown_psi_dot`; the no-slip
    spin by the no-slip impulse, `touchdown_psi_dot_no_slip` (with the no-slip spin rate).

    Parameters
    ----------
    psi_dot_flight : float
        The flight's polar rate at the touchdown, rad/s.
    theta_dot : float
        The hoop's speed, rad/s.
    phi_dot : float
        The flight's inertial spin, rad/s.
    coeffs : RollingCoefficients
        The hoop landed on.
    """
    if coeffs.spin == "paper":
        return touchdown_psi_dot(psi_dot_flight, theta_dot, phi_dot, coeffs)
    return touchdown_psi_dot_no_slip(psi_dot_flight, theta_dot, phi_dot, coeffs)


def touchdown_speed_gain(coeffs: RollingCoefficients) -> float:
    """d psi_dot+ / d theta_dot of `touchdown_rate` (the map is affine in the hoop's speed).

    1 for the paper's map; ``I A / (I B + m Rb rho)`` for the no-slip one.
    """
    if coeffs.spin == "paper":
        return 1.0
    c = coeffs
    return c.I * c.spin_theta / (c.I * c.spin_psi + c.m * c.Rb * c.rho)


#: Touchdown reset maps by name: the paper's and the no-slip alternative (a plant given none
#: lands by its spin model's own map, `touchdown_rate`).
TOUCHDOWN_MODELS = {"paper": touchdown_psi_dot, "no_slip": touchdown_psi_dot_no_slip}


@TemplateSystem.define("RollingBall_")
def RollingBall_(T):
    """The ball rolling on one hoop, x = [theta, theta_dot, psi, psi_dot], u = theta_ddot.

    The continuous model (23)-(24) of one rolling mode, convertible to AutoDiffXd and Expression
    for `DirectCollocation`, `FiniteHorizonLinearQuadraticRegulator` and the EKF's Jacobians.

    Ports
    -----
    input ``hoop_acceleration`` (1): u = theta_ddot, rad/s^2.
    output ``state`` (4): [theta, theta_dot, psi, psi_dot] (rad, rad/s).

    Parameters
    ----------
    params : HoopParams, optional
        Table 1 by default.
    hoop : Hoop
        Which hoop the ball rolls on (OUTER by default).
    """

    class Impl(LeafSystem_[T]):
        def _construct(self, params=None, hoop=Hoop.OUTER, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.params = check_instance_or_default("params", params, HoopParams)
            self.hoop = Hoop(hoop)
            self.coeffs = rolling_coefficients(self.params, self.hoop)
            self.DeclareVectorInputPort("hoop_acceleration", 1)
            state_index = self.DeclareContinuousState(2, 2, 0)
            self.DeclareStateOutputPort("state", state_index)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.params, other.hoop, converter=converter)

        def DoCalcTimeDerivatives(self, context, derivatives):
            x = context.get_continuous_state_vector().CopyToVector()
            u = self.get_input_port(0).Eval(context)[0]
            derivatives.get_mutable_vector().SetFromVector(rolling_derivatives(x, u, self.coeffs))

    return Impl


RollingBall = RollingBall_[None]
