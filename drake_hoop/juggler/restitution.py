"""The juggler's online restitution estimate: least squares of the impact law (6)-(8) over the
observed impacts (Tian, Koessler & Sanfelice), its state a numpy vector for a Drake system's
discrete state.
"""

from __future__ import annotations

import math

import numpy as np

from .ballistics import descending_speed_at, launch_speed_for_flight_time
from .params import JugglerParams

__all__ = ["RestitutionEstimator"]


class RestitutionEstimator:
    """Online least-squares estimate of the restitution e from the observed impacts.

    Impact law (6)-(8) rearranged: ``w - lambda v - (1 - lambda) p = e (1 - lambda)(p - v)`` with v, p the
    pre-impact ball and piston speeds and w the ball's post-impact speed. ``w`` is not measured: it is
    recovered from the time to the next impact and the two impact heights (the flight of (1) is known),
    and, when v is not measured either, v of the next impact follows from the same flight. The estimate
    is ``sum(y phi) / sum(phi^2)``.

    The state lives in a numpy vector (`size` entries) so that it can be discrete state of a Drake
    system: ``[n, t_prev, h_prev, p_prev, v_prev, sum_y_phi, sum_phi2]``.

    Parameters
    ----------
    params : JugglerParams
        The model (g_u, g_d of the flight, lambda of the impact law).
    min_flight : float
        Shortest time between two impacts that yields an observation, s (0.02).
    """

    size = 7

    def __init__(self, params: JugglerParams, min_flight: float = 0.02):
        self.params = params
        self.min_flight = min_flight

    @staticmethod
    def initial() -> np.ndarray:
        """The empty estimator state."""
        return np.array([0.0, 0.0, 0.0, 0.0, np.nan, 0.0, 0.0])

    def update(self, memo, t: float, h: float, p: float, v: float = float("nan")) -> np.ndarray:
        """Add the impact at time ``t``, height ``h``, piston speed ``p`` (and ball speed ``v`` if known).

        Returns the new estimator state.
        """
        n, t_prev, h_prev, p_prev, v_prev, s_yphi, s_phi2 = memo
        g_u, g_d, lam = self.params.g_u, self.params.g_d, self.params.lam
        if n >= 1 and t - t_prev > self.min_flight:
            try:
                w_prev = launch_speed_for_flight_time(t - t_prev, h_prev, h, g_u, g_d)
            except ValueError:
                w_prev = float("nan")
            if math.isfinite(w_prev):
                if math.isfinite(v_prev):
                    phi = (1 - lam) * (p_prev - v_prev)
                    y = w_prev - lam * v_prev - (1 - lam) * p_prev
                    s_yphi += y * phi
                    s_phi2 += phi * phi
                if not math.isfinite(v):
                    v = descending_speed_at(h_prev, w_prev, h, g_u, g_d)
        return np.array([n + 1, t, h, p, v, s_yphi, s_phi2])

    def estimate(self, memo, prior: float) -> float:
        """The current estimate of e (``prior`` before the first observation), clipped to (0.05, 1]."""
        s_yphi, s_phi2 = memo[5], memo[6]
        if s_phi2 <= 0:
            return prior
        return min(max(s_yphi / s_phi2, 0.05), 1.0)
