"""The EKF's discrete state: `EstimatorMemory`, the filter's estimate, covariances, frame counts
and pending inputs, and its flat packing into the discrete state of the Drake system.
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np

__all__ = ["EstimatorMemory"]


@dataclasses.dataclass
class EstimatorMemory:
    """The EKF's discrete state, unpacked.

    Parameters
    ----------
    tick : int
        The last control step k processed (-1 before the first).
    mode : int
        The filter's mode at its estimate's time (k - L).
    x : ndarray (4)
        The filtered estimate x[k-L] = [theta, theta_dot, psi, psi_dot] (in flight psi is the
        unwrapped polar angle and psi_dot the polar rate).
    P : ndarray (4, 4)
        Its covariance (rolling modes).
    flight : ndarray (5)
        [px, py, vx, vy, phi_dot] of the flight (x down), meaningful in FREE.
    Pf : ndarray (4, 4)
        Covariance of [px, py, vx, vy] in flight.
    flight_periods : int
        Periods spent in FREE since the last take-off.
    left_mode : int
        The rolling mode of the last take-off.
    u_history : ndarray (L)
        u[k-L], ..., u[k-1]: the inputs still to be applied to x[k-L] to reach x[k].
    speed_lag : float
        With the motor model, the motor's lag behind its speed command at the time k - L,
        theta_dot_des - theta_dot, rad/s (0 without it).
    used, missing, rejected, in_flight, consecutive : int
        Frames used, invalid (dropped) after the first valid one, rejected by the gate, used in
        flight (a subset of used), and the current run of rejections.
    seen_frame : bool
        Whether a valid frame has arrived.
    innovation, innovation_std : float
        The last rolling update's psi innovation and its predicted standard deviation (0 if none).
    x_hat : ndarray (4)
        The compensated estimate x[k] (output ``state_estimate``).
    mode_hat : int
        The mode predicted for step k (output ``mode_estimate``).
    flight_hat : ndarray (5)
        [px, py, vx, vy, phi_dot] predicted for step k, meaningful when ``mode_hat`` is FREE
        (output ``flight_estimate``).
    """

    tick: int
    mode: int
    x: np.ndarray
    P: np.ndarray
    flight: np.ndarray
    Pf: np.ndarray
    flight_periods: int
    left_mode: int
    u_history: np.ndarray
    used: int
    missing: int
    rejected: int
    in_flight: int
    consecutive: int
    seen_frame: bool
    innovation: float
    innovation_std: float
    x_hat: np.ndarray
    mode_hat: int
    speed_lag: float = 0.0
    flight_hat: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(5))

    _HEAD = 13
    _ARRAYS = ("x", "P", "flight", "Pf", "u_history", "x_hat", "flight_hat")
    #: Index of ``mode_hat`` in the packed vector.
    MODE_HAT_INDEX = 12
    #: Where the outputs' entries lie in the packed vector: x, x_hat, flight_hat, the frame
    #: counts (used, missing, rejected, in flight) and (innovation, innovation_std).
    X_SLICE, X_HAT_SLICE, FLIGHT_HAT_SLICE = slice(13, 17), slice(54, 58), slice(59, 64)
    COUNTS_SLICE, INNOVATION_SLICE = slice(4, 8), slice(10, 12)

    def pack(self) -> np.ndarray:
        """The flat vector stored in the context."""
        head = [self.tick, self.mode, self.flight_periods, self.left_mode, self.used, self.missing,
                self.rejected, self.in_flight, self.consecutive, float(self.seen_frame),
                self.innovation, self.innovation_std, self.mode_hat]
        return np.concatenate([np.array(head, dtype=float), self.x, self.P.reshape(-1),
                               self.flight, self.Pf.reshape(-1), self.x_hat,
                               [self.speed_lag], self.flight_hat, self.u_history]).astype(float)

    @classmethod
    def unpack(cls, v) -> "EstimatorMemory":
        """Inverse of `pack`."""
        v = np.array(v, dtype=float)  # one copy, of which the array fields are views
        head = [int(round(value)) for value in v[:cls._HEAD].tolist()]
        return cls(tick=head[0], mode=head[1], flight_periods=head[2], left_mode=head[3],
                   used=head[4], missing=head[5], rejected=head[6], in_flight=head[7],
                   consecutive=head[8], seen_frame=bool(v[9] > 0.5), innovation=float(v[10]),
                   innovation_std=float(v[11]), mode_hat=head[12], x=v[13:17],
                   P=v[17:33].reshape(4, 4), flight=v[33:38], Pf=v[38:54].reshape(4, 4),
                   x_hat=v[54:58], speed_lag=float(v[58]), flight_hat=v[59:64],
                   u_history=v[64:])

    def copy(self) -> "EstimatorMemory":
        """A deep copy."""
        new = copy.copy(self)
        for name in self._ARRAYS:
            setattr(new, name, getattr(self, name).copy())
        return new
