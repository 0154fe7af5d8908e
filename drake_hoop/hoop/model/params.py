"""Physical parameters of the ball in a double hoop (the hoop paper, Table 1) and the rolling coefficients.

The same physics serves both hoops: a ball rolling without slip on a hoop of contact radius ``R_c``
whose centre follows a circle of rolling radius ``rho``. For the outer hoop the ball rolls inside
(``rho = Ro - Rb``, ``R_c = Ro``, side ``s = +1``); for the inner hoop it rolls on the outside
(``rho = Ri + Rb``, ``R_c = Ri``, ``s = -1``, the spin angle has the opposite orientation).
`rolling_coefficients` returns the coefficients of (7)/(8) or (11)/(12) for either; an identified
gravity coefficient (``HoopParams.c_o`` / ``c_i``) replaces ``m g rho`` of (8c) / (12c) there, so
the plant, the planners, the controllers and the EKF all see it.

Two spin models (``HoopParams.spin``): ``"paper"`` takes the ball's absolute spin as the paper's
kinetic energy does, ``phi_dot + theta_dot``; ``"physical"`` takes it from rolling without slip,
``phi_dot + psi_dot`` (docs/modelling.md, "Spin models"). Both write the spin rate as
``s (A theta_dot - B psi_dot)``; `RollingCoefficients.spin_theta` and ``spin_psi`` are A and B.
"""

from __future__ import annotations

import dataclasses
import enum

from ...checks import check_positive

__all__ = ["HoopParams", "Hoop", "RollingCoefficients", "rolling_coefficients", "SPIN_MODELS"]

#: The spin models: the paper's kinetic energy, and rolling without slip.
SPIN_MODELS = ("paper", "physical")


#: Fields that may be None (then the model's own formula is used).
_OPTIONAL_FIELDS = ("c_o", "c_i")

# The rig's measured geometry and friction and identified outer gravity coefficient (SI units).
_RIG_RB, _RIG_RO, _RIG_RI = 7.691e-3, 95.846e-3, 43.846e-3
_RIG_B = 1.3954e-6
_RIG_C_O = 0.0298


@dataclasses.dataclass(frozen=True)
class HoopParams:
    """Parameters of the demonstration model, Table 1 of the paper, in SI units.

    Parameters
    ----------
    Ro : float
        Radius of the outer hoop, m (95.8 mm).
    Ri : float
        Radius of the inner hoop, m (43.8 mm).
    Rb : float
        Radius of the ball, m (7.7 mm).
    I : float
        Moment of inertia of the ball, kg m^2 (1.28e-6).
    m : float
        Mass of the ball, kg (0.032).
    b : float
        Rolling friction of the ball, N m s (1.4e-6); may be 0.
    g : float
        Gravitational acceleration, m/s^2 (9.81).
    c_o : float, optional
        Gravity coefficient of the outer hoop, N m: overrides ``m g (Ro - Rb)`` of (8c) (an
        identified value absorbs what the model leaves out). None (the default) keeps (8c).
    c_i : float, optional
        Gravity coefficient of the inner hoop, N m: overrides ``m g (Ri + Rb)`` of (12c); None
        keeps (12c).
    spin : {"paper", "physical"}
        The ball's spin while rolling: the paper's ``phi_dot + theta_dot`` (default, what (8) and
        (12) are written with) or ``phi_dot + psi_dot`` from rolling without slip; it sets the
        inertia and coupling coefficients ``a``, ``e``, the flight's spin at take-off and the
        touchdown map (see `rolling_coefficients`).

    A copy made with `replace` keeps the overrides unless they are changed too.

    Raises
    ------
    ValueError
        If a value is not a number (strings and bools are not), not finite, or not positive
        (``b`` may be 0), if ``spin`` is not one of `SPIN_MODELS`, if the ball does not fit between the hoops (``Ri + 2 Rb < Ro``) or if
        ``Rb >= Ri``. The message names the field, its value and the rule.
    """

    Ro: float = 0.0958
    Ri: float = 0.0438
    Rb: float = 0.0077
    I: float = 1.28e-6
    m: float = 0.032
    b: float = 1.4e-6
    g: float = 9.81
    c_o: float | None = None
    c_i: float | None = None
    spin: str = "paper"

    def __post_init__(self):
        if not (isinstance(self.spin, str) and self.spin in SPIN_MODELS):
            raise ValueError(f"HoopParams.spin must be one of {', '.join(SPIN_MODELS)}, "
                             f"got {self.spin!r}")
        for f in dataclasses.fields(self):
            if f.name == "spin":
                continue
            v = getattr(self, f.name)
            if v is None and f.name in _OPTIONAL_FIELDS:
                continue
            object.__setattr__(self, f.name, check_positive(f"HoopParams.{f.name}", v,
                                                            allow_zero=f.name == "b"))
        if not self.Ri + 2 * self.Rb < self.Ro:
            raise ValueError(
                f"the ball must fit between the hoops: Ri + 2 Rb < Ro, got Ri={self.Ri}, "
                f"Rb={self.Rb}, Ro={self.Ro} (Ri + 2 Rb = {self.Ri + 2 * self.Rb})")
        if not self.Rb < self.Ri:
            raise ValueError(f"the ball must be smaller than the inner hoop: Rb < Ri, got "
                             f"Rb={self.Rb}, Ri={self.Ri}")

    def replace(self, **changes) -> "HoopParams":
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def with_spin(self, spin: str) -> "HoopParams":
        """The same ball and hoops under the spin model ``spin``: ``self`` if it has it already,
        else a copy without the gravity overrides ``c_o``, ``c_i`` (an identified coefficient
        belongs to the model it was fitted on; the other model's own ``m g rho`` replaces it)."""
        if spin == self.spin:
            return self
        return self.replace(spin=spin, c_o=None, c_i=None)

    @classmethod
    def identified(cls, spin: str = "paper") -> "HoopParams":
        """The authors' rig as identified: measured geometry and friction, identified ``c_o``.

        The ball radius, the hoop radii and the friction ``b`` are the rig's measured values and
        the outer hoop's gravity coefficient ``c_o`` its identified one (above ``m g (Ro - Rb)``);
        I, m, g are Table 1's and ``c_i`` keeps (12c) (docs/modelling.md, "The rig").

        Parameters
        ----------
        spin : {"paper", "physical"}
            ``"paper"`` (default): the identified model. ``"physical"``: the same geometry with
            the no-slip spin and the gravity coefficient of its own formula, ``m g (Ro - Rb)``
            (``c_o`` identified on the paper model absorbs the paper's larger inertia ``a``:
            ``c_o / a`` of the one matches ``m g (Ro - Rb) / a`` of the other to 0.3 %).
        """
        if spin == "physical":
            return cls(Ro=_RIG_RO, Ri=_RIG_RI, Rb=_RIG_RB, b=_RIG_B, spin=spin)
        return cls(Ro=_RIG_RO, Ri=_RIG_RI, Rb=_RIG_RB, b=_RIG_B, c_o=_RIG_C_O, spin=spin)


class Hoop(enum.Enum):
    """Which hoop the ball rolls on: the outer one (inside it) or the inner one (outside it)."""

    OUTER = "outer"
    INNER = "inner"


@dataclasses.dataclass(frozen=True)
class RollingCoefficients:
    """Coefficients of ``a psi_ddot + b psi_dot + c sin psi + d theta_dot = e theta_ddot``.

    Parameters
    ----------
    a, b, c, d, e : float
        The barred coefficients of (8a)-(8e) (outer hoop) or (12a)-(12e) (inner hoop), with the
        corrections of docs/modelling.md, "Rolling dynamics".
    rho : float
        Rolling radius: distance of the ball's centre from the hoop centre (Ro - Rb or Ri + Rb), m.
    k : float
        Spin ratio ``R_c / Rb`` (Ro/Rb or Ri/Rb).
    side : int
        +1 for the outer hoop (ball inside), -1 for the inner hoop (ball outside).
    g : float
        Gravitational acceleration, m/s^2.
    I, m, Rb : float
        The ball's inertia, mass and radius (for the no-slip touchdown).
    spin : {"paper", "physical"}
        The spin model (`HoopParams.spin`).
    """

    a: float
    b: float
    c: float
    d: float
    e: float
    rho: float
    k: float
    side: int
    g: float
    I: float
    m: float
    Rb: float
    spin: str = "paper"

    @property
    def spin_theta(self) -> float:
        """A of the spin rate ``s (A theta_dot - B psi_dot)``: ``k + s`` (paper) or ``k``."""
        return self.k + self.side if self.spin == "paper" else self.k

    @property
    def spin_psi(self) -> float:
        """B of the spin rate ``s (A theta_dot - B psi_dot)``: ``k`` (paper) or ``k - s``."""
        return self.k if self.spin == "paper" else self.k - self.side


def rolling_coefficients(params: HoopParams, hoop: Hoop) -> RollingCoefficients:
    """The coefficients of the rolling model (7)/(8) or (11)/(12), one formula for both hoops.

    With rolling radius ``rho``, spin ratio ``k = R_c / Rb`` and side ``s`` (+1 outer, -1 inner),
    the ball's spin rate is ``s (A theta_dot - B psi_dot)`` and the Lagrangian gives
    ``a = m rho^2 + I B^2``, ``b = b k^2``, ``c = m g rho``, ``d = -b``, ``e = I A B``. The
    paper's spin has ``A = k + s``, ``B = k``: ``a = m rho^2 + I k^2``, ``e = I k (k + s)``
    ((8a), (8e), (12a), (12e)); rolling without slip has ``A = k``, ``B = k - s``:
    ``a = m rho^2 + I (k - s)^2``, ``e = I k (k - s)`` (docs/modelling.md, "Spin models").
    The friction acts on the rolled angle's rate ``s k (theta_dot - psi_dot)`` in both.
    ``c`` is ``params.c_o`` (outer) or ``params.c_i`` (inner) instead when that is set.

    Parameters
    ----------
    params : HoopParams
    hoop : Hoop

    Returns
    -------
    RollingCoefficients
    """
    hoop = Hoop(hoop)
    p = params
    if hoop is Hoop.OUTER:
        rho, k, side, gravity = p.Ro - p.Rb, p.Ro / p.Rb, +1, p.c_o
    else:
        rho, k, side, gravity = p.Ri + p.Rb, p.Ri / p.Rb, -1, p.c_i
    friction = p.b * k**2
    paper = p.spin == "paper"
    spin_psi = k if paper else k - side
    return RollingCoefficients(
        a=p.m * rho**2 + p.I * spin_psi**2,
        b=friction,
        c=p.m * p.g * rho if gravity is None else gravity,
        d=-friction,
        e=p.I * k * (k + side if paper else k - side),
        rho=rho,
        k=k,
        side=side,
        g=p.g,
        I=p.I,
        m=p.m,
        Rb=p.Rb,
        spin=p.spin,
    )
