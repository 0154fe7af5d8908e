"""The hybrid ball-in-double-hoop plant: three modes, four witness-function transitions (the hoop paper, sec. 2.4).

Mode S1 (`Mode.OUTER`): the ball rolls inside the outer hoop, flow (7). Mode S2 (`Mode.FREE`): free
fall, integrated in Cartesian coordinates (9) (docs/modelling.md, "Free fall"). Mode S3
(`Mode.INNER`): the ball rolls on the inner hoop, flow (11). The mode is discrete state; each transition is a witness
function whose unrestricted-update reset applies the paper's map.
"""

from __future__ import annotations

import enum
import math

import numpy as np
from pydrake.common.containers import namedview
from pydrake.systems.framework import (
    BasicVector,
    EventStatus,
    UnrestrictedUpdateEvent,
    WitnessFunctionDirection,
)

from ...hybrid import HybridLeafSystem
from ...checks import check_finite_vector, check_instance_or_default
from .dynamics import TOUCHDOWN_MODELS, leave_guard, takeoff, touchdown_rate
from .params import Hoop, HoopParams, rolling_coefficients

__all__ = ["Mode", "HoopPlant", "HoopState", "OUTPUT_NAMES", "parse_mode"]


class Mode(enum.IntEnum):
    """The discrete modes of the hybrid model (paper Fig. 2)."""

    OUTER = 1  #: S1, rolling inside the outer hoop
    FREE = 2  #: S2, free fall
    INNER = 3  #: S3, rolling on the inner hoop

    @property
    def hoop(self) -> Hoop:
        """The hoop of a rolling mode."""
        if self is Mode.FREE:
            raise ValueError("Mode.FREE has no hoop")
        return Hoop.OUTER if self is Mode.OUTER else Hoop.INNER


#: Columns of the plant's ``state`` output and of `HybridTrajectory.state`.
OUTPUT_NAMES = ("theta", "theta_dot", "psi", "psi_dot", "r", "r_dot", "phi", "phi_dot")

#: The plant's continuous state. Rolling modes evolve theta..psi_dot; free fall evolves theta,
#: theta_dot, psi (the polar angle, integrated so that it stays unwrapped), px..vy and phi.
HoopState = namedview("HoopState", ["theta", "theta_dot", "psi", "psi_dot", "px", "py", "vx", "vy",
                                    "phi", "phi_dot"])

# Take-off puts the ball exactly on the landing guard of the hoop it leaves (r = rho); moving it
# this far off the hoop lets that witness start strictly negative, so it cannot re-trigger at once.
_TAKEOFF_NUDGE_M = 1e-9

# The modes as the floats stored in the discrete state (the hot path compares these).
_OUTER, _FREE, _INNER = float(1), float(2), float(3)


def _polynomial(coefficients, t):
    value = 0.0
    for c in coefficients:
        value = value * t + c
    return value


def _polynomial_slope(coefficients, t):
    n, value = len(coefficients) - 1, 0.0
    for k, c in enumerate(coefficients[:-1]):
        value = value * t + (n - k) * c
    return value


def _real_roots(coefficients):
    """The real roots of a polynomial (highest power first), polished by Newton's method to
    the last bits (a planned step ends within a fraction of the isolation window of them)."""
    roots = []
    for root in np.roots(coefficients):
        if abs(root.imag) > 1e-9 * max(1.0, abs(root.real)):
            continue
        t = float(root.real)
        for _ in range(2):
            slope = _polynomial_slope(coefficients, t)
            if slope == 0.0:
                break
            t -= _polynomial(coefficients, t) / slope
        roots.append(t)
    return roots


def parse_mode(mode) -> Mode:
    """``Mode(mode)``, accepting a Mode, its number or its name, with a clear error otherwise."""
    if isinstance(mode, str):
        try:
            return Mode[mode.upper()]
        except KeyError:
            pass
    elif not isinstance(mode, (bool, np.bool_)):  # True is not the mode 1
        try:
            return Mode(mode)
        except (ValueError, TypeError):
            pass
    allowed = ", ".join(f"{m.name} ({m.value})" for m in Mode)
    raise ValueError(f"unknown mode {mode!r}; allowed: {allowed}")


class HoopPlant(HybridLeafSystem):
    """The ball in a double hoop as a hybrid Drake system.

    Ports
    -----
    input ``hoop_acceleration`` (1): u = theta_ddot, rad/s^2.
    output ``state`` (8): theta, theta_dot, psi, psi_dot, r, r_dot, phi, phi_dot (rad, rad/s, m,
    m/s) in every mode; in rolling modes r, r_dot, phi, phi_dot follow from the rolling constraint
    (phi and phi_dot by `spin_angle` and `spin_rate` of the spin model, (15c)-(15d)/(21c)-(21d)
    for the paper's, so phi_dot is continuous at take-off).
    output ``mode`` (1): 1 = OUTER (S1), 2 = FREE (S2), 3 = INNER (S3).
    output ``continuous_state`` (10): the continuous state, `HoopState` (a copy, cheaper than
    ``state``): [theta, theta_dot, psi, psi_dot] first while rolling; in free fall psi is the
    integrated polar angle, psi_dot its value at take-off and the polar rate follows from px,
    py, vx, vy.

    The outputs depend on the state (and ``state`` and ``continuous_state`` on time, for the
    integrator's retried steps; see the constructor), not on the input.

    Witness functions (only the current mode's are active)
    -------------------------------------------------------
    ``outer_hoop_release`` (S1 -> S2), guard gamma_1 (14); ``outer_hoop_touchdown`` (S2 -> S1),
    gamma_2 (16); ``inner_hoop_touchdown`` (S2 -> S3), gamma_3 (19); ``inner_hoop_release``
    (S3 -> S2), gamma_4. Each guard is negative while its mode is valid, hence the direction
    negative-then-non-negative. A rolling state whose release guard is already positive (at the
    start, or right after a touchdown) has no contact force holding it: it takes off at once.

    Parameters
    ----------
    params : HoopParams, optional
        Table 1 by default.
    touchdown : {None, "paper", "no_slip"}
        The touchdown reset: None (default) the spin model's own, `touchdown_rate` (the paper's
        (17)-(18)/(20) for ``spin="paper"``, what the tasks are planned with; the no-slip impulse
        for ``spin="physical"``); ``"paper"`` the paper's map whatever the spin; ``"no_slip"``
        `touchdown_psi_dot_no_slip`, which conserves angular momentum about the contact point
        and is the identity for a flight of zero length.
    """

    def __init__(self, params: HoopParams | None = None, touchdown: str | None = None):
        super().__init__(initial_mode=Mode.OUTER, state_names=OUTPUT_NAMES)
        if touchdown is not None and touchdown not in TOUCHDOWN_MODELS:
            raise ValueError(f"touchdown must be one of {sorted(TOUCHDOWN_MODELS)} or None, "
                             f"got {touchdown!r}")
        self.touchdown = touchdown
        self._touchdown_psi_dot = (touchdown_rate if touchdown is None
                                   else TOUCHDOWN_MODELS[touchdown])
        self.params = check_instance_or_default("params", params, HoopParams)
        self.coeffs = {Mode.OUTER: rolling_coefficients(self.params, Hoop.OUTER),
                       Mode.INNER: rolling_coefficients(self.params, Hoop.INNER)}
        self.DeclareVectorInputPort("hoop_acceleration", 1)
        self.DeclareContinuousState(len(HoopState._fields))
        # The outputs read by the controllers depend on time as well as on the state: when
        # error control rejects a step, Drake's integrator writes the step's initial state back
        # without telling the cache, and only the time change invalidates entries. An output
        # that depended on the state alone would feed the retried step's first stage the input
        # computed from the rejected step's last stage (a wrong slope, which error control then
        # rejects again and again, down to a hundredth of the step).
        state_and_time = {self.all_state_ticket(), self.time_ticket()}
        self.DeclareVectorOutputPort("state", BasicVector(8), self._calc_state,
                                     prerequisites_of_calc=state_and_time)
        self.DeclareStateOutputPort("mode", self._mode_index)  # evaluated without Python
        self.DeclareVectorOutputPort("continuous_state", BasicVector(len(HoopState._fields)),
                                     self._calc_continuous_state,
                                     prerequisites_of_calc={self.xc_ticket(), self.time_ticket()})
        self.DeclareInitializationUnrestrictedUpdateEvent(self._release_if_unsupported)

        def witness(name, guard, reset):
            return self.MakeWitnessFunction(
                name, WitnessFunctionDirection.kNegativeThenNonNegative, guard,
                UnrestrictedUpdateEvent(reset))

        self._witnesses = {
            Mode.OUTER: [witness("outer_hoop_release", self._outer_release_guard, self._release)],
            Mode.FREE: [
                witness("outer_hoop_touchdown", self._outer_touchdown_guard, self._outer_touchdown),
                witness("inner_hoop_touchdown", self._inner_touchdown_guard, self._inner_touchdown),
            ],
            Mode.INNER: [witness("inner_hoop_release", self._inner_release_guard, self._release)],
        }
        self._cache_coefficients()

    # -- state set-up ------------------------------------------------------------------------------
    def set_params(self, params: HoopParams) -> None:
        """Simulate ``params`` from now on (the diagram stays as built: a Gymnasium environment
        draws a perturbed plant per episode); set before a run, not during one."""
        self.params = check_instance_or_default("params", params, HoopParams)
        self.coeffs = {Mode.OUTER: rolling_coefficients(self.params, Hoop.OUTER),
                       Mode.INNER: rolling_coefficients(self.params, Hoop.INNER)}
        self._cache_coefficients()

    def set_initial_state(self, context, x0, mode: Mode = Mode.OUTER) -> None:
        """Write an initial condition into the plant's ``context``.

        Parameters
        ----------
        context : Context
            The plant's context.
        x0 : array_like
            [theta, theta_dot, psi, psi_dot] for a rolling mode; for FREE the 8-vector of the
            ``state`` output [theta, theta_dot, psi, psi_dot, r, r_dot, phi, phi_dot].
        mode : Mode

        Raises
        ------
        ValueError
            If ``x0`` has the wrong size or is not finite, or (FREE) if r is not between the hoops.
        """
        mode = Mode(mode)
        s = HoopState(np.zeros(len(HoopState._fields)))
        x0 = check_finite_vector("x0", x0, 8 if mode is Mode.FREE else 4)
        s.theta, s.theta_dot, s.psi, s.psi_dot = x0[:4]
        if mode is Mode.FREE:
            r, r_dot, phi, phi_dot = x0[4:8]
            inner, outer = self.coeffs[Mode.INNER].rho, self.coeffs[Mode.OUTER].rho
            if not inner <= r <= outer:
                raise ValueError(f"x0[4] (r) must be between the hoops in free fall, "
                                 f"[Ri + Rb, Ro - Rb] = [{inner:.6g}, {outer:.6g}] m, got {float(r)!r}")
            c, sn = math.cos(s.psi), math.sin(s.psi)
            s.px, s.py = r * c, r * sn
            s.vx = r_dot * c - r * sn * s.psi_dot
            s.vy = r_dot * sn + r * c * s.psi_dot
            s.phi, s.phi_dot = phi, phi_dot
        context.SetContinuousState(s[:])
        self.set_mode(context, mode, 0)

    # -- flow ----------------------------------------------------------------------------------------
    # The hot path (derivatives, guards, outputs) reads the mode as a float and uses the per-mode
    # float tuples of `_cache_coefficients`: no enum, view or coefficient object per call.
    def _cache_coefficients(self):
        self._input = self.get_input_port(0)
        self._g = float(self.params.g)
        flows = {}
        for mode, c in self.coeffs.items():
            # psi_ddot = (-b psi_dot - c sin psi - d theta_dot + e u) / a, as `rolling_derivatives`.
            # then the spin rate's A, B and the spin angle's psi term (docs/modelling.md)
            flows[float(mode)] = (c.a, c.b, c.c, c.d, c.e, c.side, c.g, c.rho, c.k,
                                  c.spin_theta, c.spin_psi, 0.0 if c.spin == "paper" else 1.0)
        self._flows = flows
        self._witnesses_by_value = {float(m): w for m, w in self._witnesses.items()}
        self._touchdown_cache = None

    def _mode_value(self, context) -> float:
        return context.get_discrete_state(self._mode_group)[0]

    def DoCalcTimeDerivatives(self, context, derivatives):
        # The integrator's hot path: one read of the state as floats, one of the input and the
        # mode, a tuple written back (no array or view built per call).
        x = context.get_continuous_state_vector().CopyToVector().tolist()
        u = self._input.Eval(context)[0]
        mode = context.get_discrete_state(self._mode_group)[0]
        if mode == _FREE:
            # (9): x_ddot = g, y_ddot = 0; the hoop is still driven; psi integrates the polar rate.
            px, py, vx, vy = x[4], x[5], x[6], x[7]
            derivatives.SetFromVector((x[1], u, (px * vy - py * vx) / (px * px + py * py), 0.0,
                                       vx, vy, self._g, 0.0, x[9], 0.0))
        else:
            a, b, c, d, e = self._flows[mode][:5]
            psi_dot = x[3]
            derivatives.SetFromVector((x[1], u, psi_dot,
                                       (-b * psi_dot - c * math.sin(x[2]) - d * x[1] + e * u) / a,
                                       0.0, 0.0, 0.0, 0.0, 0.0, 0.0))

    @staticmethod
    def _polar_rate(s) -> float:
        return (s.px * s.vy - s.py * s.vx) / (s.px**2 + s.py**2)

    # -- outputs ---------------------------------------------------------------------------------------
    def _output_from(self, x, mode: float) -> list:
        """The ``state`` output (a list of 8 floats) of continuous state ``x`` in ``mode``."""
        if mode == _FREE:
            px, py, vx, vy = x[4], x[5], x[6], x[7]
            r2 = px * px + py * py
            r = math.sqrt(r2)
            return [x[0], x[1], x[2], (px * vy - py * vx) / r2, r, (px * vx + py * vy) / r,
                    x[8], x[9]]
        side, _, rho, k, spin_theta, spin_psi, extra = self._flows[mode][5:]
        # phi and phi_dot as `spin_angle` and `spin_rate` ((15c)-(15d) / (21c)-(21d), paper).
        phi = side * k * (x[0] - x[2])
        return [x[0], x[1], x[2], x[3], rho, 0.0, phi + extra * x[2] if extra else phi,
                side * (spin_theta * x[1] - spin_psi * x[3])]

    def output_vector(self, context) -> np.ndarray:
        """The 8-vector of the ``state`` output for ``context``."""
        return np.array(self._output_from(context.get_continuous_state_vector().CopyToVector(),
                                          self._mode_value(context)))

    recorded_vector = output_vector
    mode_only_record = True  # the output depends on the continuous state and the mode only

    def recorded_vectors(self, context, times, states) -> np.ndarray:
        """`recorded_vector` of many continuous states (rows of ``states``) in the mode of
        ``context``, vectorised (the output depends on the state only)."""
        x = np.asarray(states, dtype=float).reshape(-1, len(HoopState._fields))
        out = np.empty((x.shape[0], 8))
        out[:, :4] = x[:, :4]
        mode = self._mode_value(context)
        if mode == _FREE:
            px, py, vx, vy = x[:, 4], x[:, 5], x[:, 6], x[:, 7]
            r2 = px * px + py * py
            r = np.sqrt(r2)
            out[:, 3] = (px * vy - py * vx) / r2
            out[:, 4], out[:, 5] = r, (px * vx + py * vy) / r
            out[:, 6:] = x[:, 8:10]
        else:
            side, _, rho, k, spin_theta, spin_psi, extra = self._flows[mode][5:]
            out[:, 4], out[:, 5] = rho, 0.0
            out[:, 6] = side * k * (x[:, 0] - x[:, 2])
            if extra:
                out[:, 6] += x[:, 2]
            out[:, 7] = side * (spin_theta * x[:, 1] - spin_psi * x[:, 3])
        return out

    @staticmethod
    def _calc_continuous_state(context, output):
        output.SetFrom(context.get_continuous_state_vector())

    def _calc_state(self, context, output):
        output.SetFromVector(self._output_from(context.get_continuous_state_vector().CopyToVector(),
                                               self._mode_value(context)))

    # -- guards ------------------------------------------------------------------------------------------
    def DoGetWitnessFunctions(self, context):
        return self._witnesses_by_value[self._mode_value(context)]

    def _rolling_guard(self, context, mode):
        # gamma_1 (14) / gamma_4, as `leave_guard`: -s (g cos psi + rho psi_dot^2).
        x = context.get_continuous_state_vector()
        flow = self._flows[mode]
        psi_dot = x[3]
        return -flow[5] * (flow[6] * math.cos(x[2]) + flow[7] * psi_dot * psi_dot)

    def _outer_release_guard(self, context):
        return self._rolling_guard(context, _OUTER)

    def _inner_release_guard(self, context):
        return self._rolling_guard(context, _INNER)

    def _radius(self, context):
        x = context.get_continuous_state_vector()
        return math.hypot(x[4], x[5])

    def _outer_touchdown_guard(self, context):
        # gamma_2 (16): r - (Ro - Rb), negative in flight.
        return self._radius(context) - self._flows[_OUTER][7]

    def _inner_touchdown_guard(self, context):
        # gamma_3 (19): (Ri + Rb) - r, negative in flight.
        return self._flows[_INNER][7] - self._radius(context)

    # -- predicted crossings (step planning, `HybridLeafSystem.time_to_event`) ---------------
    def time_to_event(self, context) -> float:
        """The predicted time to the next crossing of the current mode's guards, s.

        Rolling: one Newton step on the release guard, ``-gamma / gamma_dot`` with
        ``gamma_dot`` from the flow and the present input (inf unless gamma < 0 < gamma_dot).
        Free fall: the first touchdown of the ballistic flight (9) on either hoop, exact (the
        roots of ``|p(t)|^2 = rho^2``, a quartic in t).
        """
        x = context.get_continuous_state_vector().CopyToVector()
        mode = self._mode_value(context)
        if mode == _FREE:
            return self._time_to_touchdown(x, context.get_time())
        a, b, c, d, e, side, g, rho = self._flows[mode][:8]
        psi, psi_dot = x[2], x[3]
        guard = -side * (g * math.cos(psi) + rho * psi_dot * psi_dot)
        if guard >= 0.0:
            return math.inf
        u = self._input.Eval(context)[0]
        psi_ddot = (-b * psi_dot - c * math.sin(psi) - d * x[1] + e * u) / a
        rate = -side * psi_dot * (2.0 * rho * psi_ddot - g * math.sin(psi))
        return -guard / rate if rate > 0.0 else math.inf

    def _time_to_touchdown(self, x, t_now) -> float:
        px, py, vx, vy = x[4], x[5], x[6], x[7]
        half_g = 0.5 * self._g
        # |p(t)|^2 for p(t) = (px + vx t + g t^2 / 2, py + vy t), highest power first.
        square = (half_g * half_g, 2.0 * half_g * vx, vx * vx + vy * vy + 2.0 * half_g * px,
                  2.0 * (px * vx + py * vy), px * px + py * py)
        # (vy, hoop radius, touchdown time, time of the prediction) of the last flight
        cached = self._touchdown_cache
        # vy is constant in flight: the same one, unless the prediction lies ahead of now (a
        # later run of the same plant: without the check its result would depend on the last)
        if cached is not None and cached[0] == vy and cached[3] <= t_now:
            poly = square[:4] + (square[4] - cached[1] * cached[1],)
            tau = cached[2] - t_now
            slope = _polynomial_slope(poly, tau)
            if tau > 0.0 and slope != 0.0:
                tau -= _polynomial(poly, tau) / slope
                if abs(tau - (cached[2] - t_now)) < 1e-9:
                    return tau
        best, radius = math.inf, None
        # Outer hoop: |p| grows through rho_o; inner hoop: it shrinks through rho_i.
        for rho, outward in ((self._flows[_OUTER][7], True), (self._flows[_INNER][7], False)):
            poly = square[:4] + (square[4] - rho * rho,)
            for t in _real_roots(poly):
                if 0.0 < t < best and (_polynomial_slope(poly, t) > 0.0) == outward:
                    best, radius = t, rho
        self._touchdown_cache = None if radius is None else (vy, radius, t_now + best, t_now)
        return best

    # -- resets --------------------------------------------------------------------------------------------
    def _write(self, context, state, s, from_mode, to_mode, before):
        """Store the new continuous state and mode, bump j, and log the jump."""
        state.get_mutable_continuous_state().SetFromVector(s[:])
        jumps = self.jumps_of(context) + 1
        self.write_mode(state, to_mode, jumps)
        self.record_jump(context.get_time(), from_mode, to_mode, before,
                         self._output_of(s, to_mode), state)
        return jumps

    def _output_of(self, s, mode):
        """The ``state`` output of continuous state ``s`` in ``mode`` (for the jump log)."""
        return np.array(self._output_from(s[:], float(mode)))

    def _takeoff_state(self, s, mode):
        """Reset (15) / (21) applied to continuous state ``s`` rolling in ``mode``."""
        c = self.coeffs[mode]
        new = HoopState(np.array(s[:], dtype=float))
        new.px, new.py, new.vx, new.vy, new.phi, new.phi_dot = takeoff(s[:4], c)
        # Nudge off the hoop just left (inward from the outer, outward from the inner hoop).
        scale = (c.rho - c.side * _TAKEOFF_NUDGE_M) / c.rho
        new.px, new.py = new.px * scale, new.py * scale
        return new

    def _release(self, context, event, state):
        mode = Mode(self.mode_of(context))
        s = HoopState(context.get_continuous_state_vector().CopyToVector())
        self._write(context, state, self._takeoff_state(s, mode), mode, Mode.FREE,
                    self.output_vector(context))
        return EventStatus.Succeeded()

    def _release_if_unsupported(self, context, state):
        mode = Mode(self.mode_of(context))
        if mode is Mode.FREE:
            return EventStatus.DidNothing()
        s = HoopState(context.get_continuous_state_vector().CopyToVector())
        if leave_guard(s.psi, s.psi_dot, self.coeffs[mode]) <= 0:
            return EventStatus.DidNothing()
        return self._release(context, None, state)

    def _touchdown(self, context, state, mode):
        c = self.coeffs[mode]
        s = HoopState(context.get_continuous_state_vector().CopyToVector())
        before = self.output_vector(context)
        new = HoopState(np.array(s[:], dtype=float))
        # The integrated polar angle drifts a little from atan2; snap it to the contact point.
        angle = math.atan2(s.py, s.px)
        new.psi = angle + 2 * math.pi * round((s.psi - angle) / (2 * math.pi))
        new.psi_dot = self._touchdown_psi_dot(self._polar_rate(s), s.theta_dot, s.phi_dot, c)
        jumps = self._write(context, state, new, Mode.FREE, mode, before)
        if leave_guard(new.psi, new.psi_dot, c) > 0:
            # No contact force can hold the landed ball: it takes off again at the same instant.
            again = self._takeoff_state(new, mode)
            state.get_mutable_continuous_state().SetFromVector(again[:])
            self.write_mode(state, Mode.FREE, jumps + 1)
            self.record_jump(context.get_time(), mode, Mode.FREE, self._output_of(new, mode),
                             self._output_of(again, Mode.FREE), state)
        return EventStatus.Succeeded()

    def _outer_touchdown(self, context, event, state):
        return self._touchdown(context, state, Mode.OUTER)

    def _inner_touchdown(self, context, event, state):
        return self._touchdown(context, state, Mode.INNER)
