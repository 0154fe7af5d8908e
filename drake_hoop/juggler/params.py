"""Parameters of the bouncing-ball apparatus (section II and Table I of the juggler paper).

Conventions (docs/modelling.md, "Juggler conventions"): heights up, gravity ``gamma``; ``g_u = gamma - a_fu`` is the deceleration of a
rising ball and ``g_d = gamma - a_fd`` the acceleration of a falling one (both > 0). The piston mass
``m_p`` is not in the paper: 0.3 kg is an assumption (docs/modelling.md, "Juggler choices"), and only the impact coefficient ``a``
of the ball depends on it.
"""

from __future__ import annotations

import dataclasses
import math

from ..checks import coerce_float_fields

__all__ = ["JugglerParams", "impact_coefficients", "consistent_post_impact_speed"]


@dataclasses.dataclass(frozen=True)
class JugglerParams:
    """Physical parameters of the juggler, SI units.

    Parameters
    ----------
    m_b : float
        Ball mass, kg (0.0233, section II).
    m_p : float
        Piston mass, kg. **Assumed** 0.3 kg: the paper does not give it (docs/modelling.md, "Juggler choices").
    a_fu : float
        Friction acceleration ``f_r / m_b`` while the ball rises, m/s^2 (-0.712, Table I); must be < 0.
    a_fd : float
        Friction acceleration while the ball falls, m/s^2 (0.270, Table I); must be > 0.
    e : float
        Restitution coefficient of ball-piston impacts (0.742, Table I); in (0, 1].
    gamma : float
        Gravitational acceleration, m/s^2 (9.81).
    x21_min, x21_max : float
        Piston stroke, m ([-0.01, 0.01], section II); hard stops of the plant.
    x11_min, x11_max : float
        Length of the rod available to the ball, m ([-0.01, 0.60]); the set X of (3). A ball that
        reaches ``x11_max`` ends the run (the plant reports termination).
    u_max : float
        Force limit of the actuator, N (> 0): the plant saturates its force input to
        ``[-u_max, u_max]``. Not in the paper (docs/modelling.md, "Juggler choices").

    Raises
    ------
    ValueError
        If a field is not a finite number or breaks its rule (masses > 0, ``a_fu < 0 < a_fd``,
        ``g_u, g_d > 0``, ``0 < e <= 1``, ordered ranges, stroke inside the rod). The message names the
        field, its value and the rule.
    """

    m_b: float = 0.0233
    m_p: float = 0.3
    a_fu: float = -0.712
    a_fd: float = 0.270
    e: float = 0.742
    gamma: float = 9.81
    x21_min: float = -0.01
    x21_max: float = 0.01
    x11_min: float = -0.01
    x11_max: float = 0.60
    u_max: float = 100.0

    def __post_init__(self):
        coerce_float_fields(self)
        rules = [
            ("m_b", self.m_b > 0, "> 0 (a mass)"),
            ("m_p", self.m_p > 0, "> 0 (a mass)"),
            ("u_max", self.u_max > 0, "> 0 (a force limit, N)"),
            ("gamma", self.gamma > 0, "> 0 (gravity points down)"),
            ("a_fu", self.a_fu < 0, "< 0 (friction opposes a rising ball)"),
            ("a_fd", self.a_fd > 0, "> 0 (friction opposes a falling ball)"),
            ("a_fd", self.a_fd < self.gamma, "< gamma (a falling ball must accelerate downwards)"),
            ("e", 0 < self.e <= 1, "in (0, 1] (a restitution coefficient)"),
            ("x21_max", self.x21_max > self.x21_min, f"> x21_min = {self.x21_min}"),
            ("x11_max", self.x11_max > self.x11_min, f"> x11_min = {self.x11_min}"),
            ("x21_min", self.x21_min >= self.x11_min, f">= x11_min = {self.x11_min} (stroke on the rod)"),
            ("x21_max", self.x21_max < self.x11_max, f"< x11_max = {self.x11_max} (stroke on the rod)"),
        ]
        for name, ok, rule in rules:
            if not ok:
                raise ValueError(f"JugglerParams.{name} must be {rule}, got {getattr(self, name)!r}")

    def replace(self, **changes) -> "JugglerParams":
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    # -- derived quantities (docs/modelling.md, "Juggler conventions") --------------------------------------------------------------
    @property
    def g_u(self) -> float:
        """Deceleration of a rising ball, ``gamma - a_fu`` (m/s^2)."""
        return self.gamma - self.a_fu

    @property
    def g_d(self) -> float:
        """Acceleration of a falling ball, ``gamma - a_fd`` (m/s^2)."""
        return self.gamma - self.a_fd

    @property
    def K(self) -> float:
        """``1/g_u + 1/sqrt(g_u g_d)``: a ball launched up at speed v returns to its height after v K (s^2/m)."""
        return 1.0 / self.g_u + 1.0 / math.sqrt(self.g_u * self.g_d)

    @property
    def lam(self) -> float:
        """Mass ratio ``lambda = m_b / (m_b + m_p)`` of (8)."""
        return self.m_b / (self.m_b + self.m_p)

    @property
    def a(self) -> float:
        """``a = [1 0] R [1 0]^T = lambda - (1 - lambda) e``: weight of the ball's speed in x12+."""
        return impact_coefficients(self.lam, self.e)[0]

    @property
    def b(self) -> float:
        """``b = [1 0] R [0 1]^T = (1 - lambda)(1 + e)``: weight of the piston's speed in x12+."""
        return impact_coefficients(self.lam, self.e)[1]

    def impact_matrix(self, e: float | None = None):
        """The matrix R of (8) (with restitution ``e``, default the parameter's)."""
        lam = self.lam
        e = self.e if e is None else e
        return [[lam - (1 - lam) * e, (1 - lam) * (1 + e)],
                [lam * (1 + e), 1 - lam - lam * e]]


def impact_coefficients(lam: float, e: float) -> tuple[float, float]:
    """``(a, b)`` of section III-A for mass ratio ``lam`` and restitution ``e``; ``a + b = 1``.

    Parameters
    ----------
    lam : float
        ``m_b / (m_b + m_p)``.
    e : float
        Restitution coefficient.
    """
    return lam - (1 - lam) * e, (1 - lam) * (1 + e)


def consistent_post_impact_speed(params: JugglerParams, period: float) -> float:
    """``r2* = T_r / K``: the reference's post-impact speed whose flight lasts exactly ``T_r`` (docs/modelling.md, "Juggler reference").

    Parameters
    ----------
    params : JugglerParams
    period : float
        The reference period ``T_r``, s (> 0).

    Returns
    -------
    float
        r2*, m/s .
    """
    if not (isinstance(period, (int, float)) and math.isfinite(period) and period > 0):
        raise ValueError(f"period T_r must be a finite number > 0 s, got {period!r}")
    return period / params.K
