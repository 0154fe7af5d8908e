"""The guard gamma_1 (14) of a rolling plan between its knots (docs/modelling.md, "Guards").

A constraint at the knots alone lets
the cubic interpolant leave the hoop between two of them, so gamma_1 is imposed at the knots and
at `GUARD_POINTS` of the cubic Hermite interpolant of every interval (the trajectory that
``ReconstructStateTrajectory`` returns). `GuardBlock` evaluates all of them for a block of
intervals at once in numpy, with a hand-written Jacobian and a declared sparsity pattern, so the
solver calls Python a few times per iteration instead of evaluating hundreds of symbolic
expressions. The plan `solve_rolling_ocp` returns is re-checked on a dense grid (`PlannedTrajectory.guard_max`) and
carries a proven bound of gamma_1 between the grid points (`guard_upper_bound`,
`PlannedTrajectory.guard_bound`): a plan is returned only if that bound is <= 0.

`hermite_state` is that interpolant; `dense_guard` and `guard_upper_bound` check a solved plan.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff

from ..model.dynamics import leave_guard, rolling_derivatives
from ..model.params import Hoop, rolling_coefficients

__all__ = [
    "GUARD_POINTS",
    "hermite_state",
    "GuardBlock",
    "dense_guard",
    "guard_upper_bound",
]

#: Fractions of each knot interval where gamma_1 is enforced besides the knots (sixths).
GUARD_POINTS = (1 / 6, 1 / 3, 1 / 2, 2 / 3, 5 / 6)


def dense_guard(x_traj, params, per_interval):
    """gamma_1 on ``per_interval`` points of every segment of ``x_traj``: ``t``, ``gamma``.

    Parameters
    ----------
    x_traj : PiecewisePolynomial
        The plan's state [theta, theta_dot, psi, psi_dot].
    params : HoopParams
    per_interval : int
        Equally spaced points per segment (from its start; the last break is added).
    """
    coeffs = rolling_coefficients(params, Hoop.OUTER)
    breaks = np.array(x_traj.get_segment_times())
    s = np.linspace(0.0, 1.0, per_interval, endpoint=False)
    t = np.append((breaks[:-1, None] + np.diff(breaks)[:, None] * s).ravel(), breaks[-1])
    x = x_traj.vector_values(t)
    return t, np.array([leave_guard(psi, psi_dot, coeffs) for psi, psi_dot in x[2:].T])


def _bernstein_max_abs(coefficients):
    """max |Bernstein coefficient| of polynomials in s on [0, 1] (rows: monomial coefficients,
    lowest degree first): an upper bound of |p(s)| there."""
    degree = coefficients.shape[1] - 1
    bern = np.stack([sum(math.comb(k, j) / math.comb(degree, j) * coefficients[:, j]
                         for j in range(k + 1)) for k in range(degree + 1)], axis=1)
    return np.max(np.abs(bern), axis=1)


def guard_upper_bound(x_traj, params, per_interval: int = 40) -> np.ndarray:
    """A proven upper bound of gamma_1 (14) over each segment of a cubic trajectory.

    On a segment, with s in [0, 1], psi(s) and psi_dot(s) are cubics. Between two of the
    ``per_interval + 1`` equally spaced points (spacing d), gamma lies below the chord plus the
    interpolation error: ``gamma(s) <= max(gamma(a), gamma(b)) + d^2 / 8 max |gamma''|``, and
    ``|gamma''| <= g (max psi'^2 + max |psi''|) + 2 rho (max psi_dot'^2 + max |psi_dot|
    max |psi_dot''|)`` (derivatives in s), each maximum bounded by the largest Bernstein
    coefficient of the polynomial. So gamma never exceeds the bound anywhere on the segment.

    Parameters
    ----------
    x_traj : PiecewisePolynomial
        The plan's state [theta, theta_dot, psi, psi_dot], cubic on each segment.
    params : HoopParams
    per_interval : int
        Grid intervals per segment the bound is taken over (40).

    Returns
    -------
    ndarray (segments,)
    """
    c = rolling_coefficients(params, Hoop.OUTER)
    breaks = np.array(x_traj.get_segment_times())
    h = np.diff(breaks)
    # the cubic of every segment from four samples (the trajectory is continuous at the breaks)
    s4 = np.array([0.0, 1 / 3, 2 / 3, 1.0])
    samples = x_traj.vector_values((breaks[:-1, None] + h[:, None] * s4).ravel())
    to_monomial = np.linalg.inv(np.vander(s4, 4, increasing=True))
    psi = samples[2].reshape(-1, 4) @ to_monomial.T
    rate = samples[3].reshape(-1, 4) @ to_monomial.T

    def derivative(p):
        return p[:, 1:] * np.arange(1, p.shape[1])

    d_psi, d_rate = derivative(psi), derivative(rate)
    curvature = (c.g * (_bernstein_max_abs(d_psi) ** 2 + _bernstein_max_abs(derivative(d_psi)))
                 + 2 * c.rho * (_bernstein_max_abs(d_rate) ** 2 + _bernstein_max_abs(rate)
                                * _bernstein_max_abs(derivative(d_rate))))
    grid = np.linspace(0.0, 1.0, per_interval + 1)
    powers = np.vander(grid, 4, increasing=True).T
    gamma = -c.side * (c.g * np.cos(psi @ powers) + c.rho * (rate @ powers) ** 2)
    return gamma.max(axis=1) + curvature / (8.0 * per_interval**2)


def hermite_state(s, h, x0, u0, x1, u1, coeffs):
    """The cubic Hermite interpolant between two knots at fraction ``s`` of the interval.

    The interpolant of the Hermite-Simpson transcription (what ``ReconstructStateTrajectory``
    returns); at ``s = 1/2`` it is the collocation point ``x_c = (x0 + x1)/2 + h (f0 - f1)/8``.
    Works on floats, AutoDiff and symbolic Expressions.

    Parameters
    ----------
    s : float
        Fraction of the interval, in [0, 1].
    h : float
        The interval's length, s.
    x0, u0 : array_like (4), float
        State and input at the interval's first knot.
    x1, u1 : array_like (4), float
        State and input at its second knot.
    coeffs : RollingCoefficients
        The outer hoop's rolling model.
    """
    f0 = rolling_derivatives(x0, u0, coeffs)
    f1 = rolling_derivatives(x1, u1, coeffs)
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    # numpy raises spurious floating-point flags on object (symbolic) arrays
    with np.errstate(invalid="ignore"):
        return np.array([h00 * x0[i] + h10 * h * f0[i] + h01 * x1[i] + h11 * h * f1[i]
                         for i in range(4)])


class GuardBlock:
    """gamma_1 (14) on a block of n consecutive knot intervals: a constraint function of
    ``z = [h_0 .. h_{n-1}, (theta_dot, psi, psi_dot, u) of knots 0 .. n]``.

    Rows: gamma_1 at the fractions ``points`` of the cubic Hermite interpolant of every interval
    (interval-major), then, if ``with_knots``, gamma_1 at the right knot of every interval. The
    interpolant of psi has the knot slopes psi_dot; that of psi_dot has the slopes psi_ddot of
    `rolling_derivatives` (the same numbers as `hermite_state`). Values and the Jacobian are
    written out in numpy (no AutoDiff arithmetic in Python); `pattern` is the Jacobian's sparsity
    for ``SetGradientSparsityPattern``.

    Parameters
    ----------
    coeffs : RollingCoefficients
    intervals : int
        Number of intervals n in the block.
    points : sequence of float
        Fractions s in (0, 1) of every interval.
    with_knots : bool
        Also constrain gamma_1 at the right knot of every interval.
    """

    def __init__(self, coeffs, intervals: int, points, with_knots: bool = True):
        self.coeffs = coeffs
        self.intervals = n = int(intervals)
        s = np.asarray(points, dtype=float)
        self.weights = np.stack([2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s,
                                 -2 * s**3 + 3 * s**2, s**3 - s**2])[:, None, :]
        self.points = s.size
        self.with_knots = bool(with_knots)
        self.size = n * s.size + (n if self.with_knots else 0)
        self.num_vars = n + 4 * (n + 1)
        rows, cols = [], []
        for k in range(n):
            columns = [k, *range(n + 4 * k, n + 4 * k + 8)]
            for p in range(s.size):
                rows += [k * s.size + p] * 9
                cols += columns
        if self.with_knots:
            for k in range(n):
                rows += [n * s.size + k] * 2
                cols += [n + 4 * (k + 1) + 1, n + 4 * (k + 1) + 2]
        self.rows, self.cols = np.array(rows), np.array(cols)
        self.pattern = list(zip(rows, cols))

    def values_and_jacobian(self, z):
        """gamma_1 at the rows and the nonzeros of its Jacobian, in the order of `pattern`."""
        c, n = self.coeffs, self.intervals
        z = np.asarray(z, dtype=float)
        h = z[:n, None]
        theta_dot, psi, psi_dot, u = z[n:].reshape(n + 1, 4).T
        psi_ddot = (-c.b * psi_dot - c.c * np.sin(psi) - c.d * theta_dot + c.e * u) / c.a
        w00, w10, w01, w11 = self.weights
        wh0, wh1 = w10 * h, w11 * h
        v0, v1, a0, a1 = psi_dot[:-1, None], psi_dot[1:, None], psi_ddot[:-1, None], psi_ddot[1:, None]
        psi_s = w00 * psi[:-1, None] + wh0 * v0 + w01 * psi[1:, None] + wh1 * v1
        psi_dot_s = w00 * v0 + wh0 * a0 + w01 * v1 + wh1 * a1
        gamma = -c.side * (c.g * np.cos(psi_s) + c.rho * psi_dot_s**2)
        d_psi = c.side * c.g * np.sin(psi_s)
        d_psi_dot = -2.0 * c.side * c.rho * psi_dot_s
        d_acc_d_psi = -c.c * np.cos(psi) / c.a
        jac = np.empty((n, self.points, 9))
        jac[:, :, 0] = d_psi * (w10 * v0 + w11 * v1) + d_psi_dot * (w10 * a0 + w11 * a1)
        for offset, w, wh, knot in ((1, w00, wh0, slice(0, -1)), (5, w01, wh1, slice(1, None))):
            chain = d_psi_dot * wh  # d gamma / d psi_ddot at this knot
            jac[:, :, offset] = chain * (-c.d / c.a)
            jac[:, :, offset + 1] = d_psi * w + chain * d_acc_d_psi[knot, None]
            jac[:, :, offset + 2] = d_psi * wh + d_psi_dot * w + chain * (-c.b / c.a)
            jac[:, :, offset + 3] = chain * (c.e / c.a)
        values, entries = gamma.ravel(), jac.ravel()
        if self.with_knots:
            knot_gamma = -c.side * (c.g * np.cos(psi[1:]) + c.rho * psi_dot[1:] ** 2)
            knot_jac = np.stack([c.side * c.g * np.sin(psi[1:]),
                                 -2.0 * c.side * c.rho * psi_dot[1:]], axis=1)
            values = np.concatenate([values, knot_gamma])
            entries = np.concatenate([entries, knot_jac.ravel()])
        return values, entries

    def jacobian(self, z) -> np.ndarray:
        """The dense Jacobian (size x num_vars)."""
        dense = np.zeros((self.size, self.num_vars))
        dense[self.rows, self.cols] = self.values_and_jacobian(z)[1]
        return dense

    def __call__(self, z):
        if z.dtype != object:
            return self.values_and_jacobian(z)[0]
        values, entries = self.values_and_jacobian(ExtractValue(z).ravel())
        dense = np.zeros((self.size, self.num_vars))
        dense[self.rows, self.cols] = entries
        return InitializeAutoDiff(values, dense @ ExtractGradient(z))
