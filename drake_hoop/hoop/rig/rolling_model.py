"""The EKF's rolling model: Euler steps of the rolling dynamics that carry the covariance, with
the closed-form Jacobian of `rolling_derivatives` (the planner's model) that linearises them.

The Jacobian is the same floats as the AutoDiffXd evaluation of `rolling_derivatives`, at a
fraction of the cost; `rolling_step` is the form of the delay compensation's Euler predictions
(33)-(34) of Gurtner & Zemanek.
"""

from __future__ import annotations

import math

import numpy as np

from ..model.dynamics import rolling_derivatives

__all__ = ["rolling_jacobian", "rolling_step"]


def rolling_jacobian(x, coeffs) -> np.ndarray:
    """df/dx of `rolling_derivatives` at ``x`` (it does not depend on u), in closed form.

    ``f = [theta_dot, u, psi_dot, (-b psi_dot - c sin psi - d theta_dot + e u) / a]`` ((24)
    and its twin, docs/modelling.md, "Rolling dynamics"): the rows of the kinematic states are
    constant, the last is ``[0, -d / a, -c cos psi / a, -b / a]``.

    Parameters
    ----------
    x : array_like (4)
        [theta, theta_dot, psi, psi_dot].
    coeffs : RollingCoefficients

    Returns
    -------
    ndarray (4, 4)
    """
    c = coeffs
    inverse_a = 1.0 / c.a  # times 1 / a, as AutoDiff divides: the same floats
    return np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0],
                     [0.0, -c.d * inverse_a, -(c.c * math.cos(x[2])) * inverse_a,
                      -c.b * inverse_a]])


def rolling_step(x, u, coeffs, dt, substeps=1, covariance=None):
    """Euler-integrate the rolling model over ``dt`` in ``substeps`` steps; optionally carry P.

    Each substep is ``x <- x + h f(x, u)`` with ``h = dt / substeps`` (the form of (33)-(34)) and,
    when ``covariance`` is given, ``P <- F P F'`` with ``F = I + h df/dx`` (`rolling_jacobian`,
    the closed form of the AutoDiff linearisation of `rolling_derivatives`).

    Parameters
    ----------
    x : array_like (4)
        [theta, theta_dot, psi, psi_dot].
    u : float or array_like (substeps)
        Held hoop acceleration, rad/s^2; or one per substep (the motor model's mean delivered
        acceleration over each).
    coeffs : RollingCoefficients
    dt : float
        Duration, s.
    substeps : int
    covariance : array_like (4, 4), optional

    Returns
    -------
    (ndarray, ndarray or None)
        The new state and the new covariance (None if none was given).
    """
    x = np.array(x, dtype=float)
    h = dt / substeps
    P = None if covariance is None else np.array(covariance, dtype=float)
    inputs = np.asarray(u, dtype=float)
    if inputs.ndim == 0:
        inputs = np.full(substeps, inputs)
    elif inputs.shape != (substeps,):
        raise ValueError(f"u must be a number or {substeps} values (one per substep), got shape "
                         f"{inputs.shape}")
    for u in inputs.tolist():  # (Python floats: the same arithmetic, less overhead)
        if P is not None:  # F at the substep's start, as x is advanced from there
            F = _IDENTITY + h * rolling_jacobian(x, coeffs)
            P = F @ P @ F.T
        x = x + h * rolling_derivatives(x, u, coeffs)
    return x, P


_IDENTITY = np.eye(4)
