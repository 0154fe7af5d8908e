"""The hybrid tracking controller H_c (section III-A): virtual piston z, its reset kappa_c, and the
piston tracking law, plus the stroke-respecting piston reference and an online restitution estimate.

Piston reference (not in the paper; docs/modelling.md, "Juggler choices"). The paper's virtual piston is the ramp
``z1(t) = z1* + z2* (t - T0)`` of (11)-(13); it starts several centimetres below the impact height,
far outside the +-10 mm stroke. The controller keeps z (it is the paper's state and an output) but by
default the piston tracks a *planned* reference that meets the same impact condition
``(p, p_dot)(T_n) = (r1*, z2*) = (z1(T_n), z2(T_n))`` inside the stroke:

1. ``brake``: from the post-impact piston state, a constant deceleration to rest;
2. ``reposition``: a cubic with zero end speeds to a parking point behind the impact height;
3. ``strike``: a constant acceleration from rest that reaches r1* at speed z2* exactly at T_n;
4. ``follow_through``: a constant deceleration to rest inside the stroke (used if the ball is late);
5. ``hold``.

Every segment stays inside the stroke less a margin. Policies ``"ramp"`` (the paper literally) and
``"clipped_ramp"`` (the ramp clipped to the stroke) are kept for comparison.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import (BasicVector, EventStatus, LeafSystem,
                                       UnrestrictedUpdateEvent, WitnessFunctionDirection)

from ..checks import check_positive
from .ballistics import descending_speed_at, kappa_c, launch_speed_for_flight_time
from .params import JugglerParams, impact_coefficients
from .reference import BouncingReference

__all__ = [
    "POLICIES",
    "N_SEGMENTS",
    "plan_piston_reference",
    "ramp_plan",
    "hold_plan",
    "evaluate_plan",
    "RestitutionEstimator",
    "HybridTrackingController",
    "SampledTrackingController",
]

POLICIES = ("planned", "clipped_ramp", "ramp")
#: Segments of a piston plan; a plan is an array (N_SEGMENTS, 5) of rows [t_start, c0, c1, c2, c3]
#: holding ``p(t) = c0 + c1 s + c2 s^2 + c3 s^3`` with ``s = t - t_start`` until the next row's start.
N_SEGMENTS = 5
_UNUSED = 1e30


def _plan(rows) -> np.ndarray:
    out = np.zeros((N_SEGMENTS, 5))
    out[:, 0] = _UNUSED
    for i, row in enumerate(rows):
        out[i] = row
    return out


def hold_plan(position: float, t: float = -_UNUSED) -> np.ndarray:
    """A plan that holds the piston at ``position`` (m) from time ``t``."""
    return _plan([[t, position, 0.0, 0.0, 0.0]])


def ramp_plan(t0: float, z1: float, z2: float) -> np.ndarray:
    """The paper's virtual piston (11): ``z1 + z2 (t - t0)``."""
    return _plan([[t0, z1, z2, 0.0, 0.0]])


def _hermite(t0, p0, v0, p1, v1, duration):
    d = duration
    delta = p1 - p0
    return [t0, p0, v0, (3 * delta - (2 * v0 + v1) * d) / d**2, (-2 * delta + (v0 + v1) * d) / d**3]


def plan_piston_reference(t0: float, p0: float, v0: float, t_hit: float, p_hit: float, v_hit: float,
                          lower: float, upper: float) -> np.ndarray:
    """Plan a piston reference inside ``[lower, upper]`` that is at ``(p_hit, v_hit)`` at ``t_hit``.

    Segments brake / reposition / strike / follow-through / hold (module docstring). The strike uses
    at most the room behind the impact point and at most 40 % of the time available, the brake at most
    30 %; when the time is too short for that a single cubic joins the two states directly.

    Parameters
    ----------
    t0 : float
        Planning time (the impact), s.
    p0, v0 : float
        Piston reference state at ``t0`` (m, m/s).
    t_hit : float
        Planned impact time T_n, s (> t0).
    p_hit, v_hit : float
        Required piston state at T_n: (z1(T_n), z2(T_n)) = (r1*, z2*) of (13)-(14).
    lower, upper : float
        Allowed range (the stroke less a margin), m; ``lower < p_hit < upper``.

    Returns
    -------
    ndarray, shape (N_SEGMENTS, 5)
    """
    vals = dict(t0=t0, p0=p0, v0=v0, t_hit=t_hit, p_hit=p_hit, v_hit=v_hit)
    for k, v in vals.items():
        if not math.isfinite(v):
            raise ValueError(f"plan_piston_reference: {k} must be finite, got {v!r}")
    if not lower < p_hit < upper:
        raise ValueError(f"plan_piston_reference: p_hit = {p_hit!r} must be inside ({lower}, {upper})")
    if not t_hit > t0:
        raise ValueError(f"plan_piston_reference: t_hit = {t_hit!r} must be after t0 = {t0!r}")
    p0 = min(max(p0, lower), upper)
    span = t_hit - t0
    side = 1.0 if v_hit >= 0 else -1.0
    speed = abs(v_hit)
    # Strike: from rest at p_hit - side d3 with constant acceleration side A3.
    room_behind = (p_hit - lower) if side > 0 else (upper - p_hit)
    d3 = min(room_behind, 0.5 * speed * 0.4 * span)
    tau3 = 2.0 * d3 / speed if speed > 0 else 0.0
    park = p_hit - side * d3
    # Brake: constant deceleration to rest within the room ahead and 30 % of the time.
    if abs(v0) > 0:
        room_ahead = max((upper - p0) if v0 > 0 else (p0 - lower), 1e-6)
        dec = max(v0 * v0 / (2.0 * room_ahead), abs(v0) / (0.3 * span))
        tau1 = abs(v0) / dec
    else:
        dec, tau1 = 0.0, 0.0
    p1 = p0 + 0.5 * v0 * tau1
    tau2 = span - tau1 - tau3
    rows = []
    if tau2 >= 0.1 * span:
        if tau1 > 0:
            rows.append([t0, p0, v0, -0.5 * math.copysign(dec, v0), 0.0])
        rows.append(_hermite(t0 + tau1, p1, 0.0, park, 0.0, tau2))
        if tau3 > 0:
            rows.append([t_hit - tau3, park, 0.0, 0.5 * side * speed / tau3, 0.0])
    else:
        rows.append(_hermite(t0, p0, v0, p_hit, v_hit, span))
    # Follow-through: decelerate to rest within the room ahead of the impact point.
    room_after = max((upper - p_hit) if side > 0 else (p_hit - lower), 1e-6)
    if speed > 0:
        dec4 = speed * speed / (2.0 * room_after)
        tau4 = speed / dec4
        rows.append([t_hit, p_hit, v_hit, -0.5 * side * dec4, 0.0])
        rows.append([t_hit + tau4, p_hit + side * room_after, 0.0, 0.0, 0.0])
    else:
        rows.append([t_hit, p_hit, 0.0, 0.0, 0.0])
    return _plan(rows)


def evaluate_plan(plan: np.ndarray, t: float, lower: float | None = None,
                  upper: float | None = None) -> np.ndarray:
    """Position, velocity and acceleration ``[p, p_dot, p_ddot]`` of a plan at time ``t``.

    With ``lower``/``upper`` the position is clipped to that range (velocity and acceleration are then
    zero): the ``clipped_ramp`` policy, and a last safety net for the planned one.
    """
    plan = np.asarray(plan).reshape(N_SEGMENTS, 5)
    i = 0
    for k in range(1, N_SEGMENTS):
        if plan[k, 0] <= t:
            i = k
    t_start, c0, c1, c2, c3 = plan[i]
    s = t - t_start if t_start > -_UNUSED else 0.0
    p = c0 + s * (c1 + s * (c2 + s * c3))
    v = c1 + s * (2 * c2 + 3 * c3 * s)
    a = 2 * c2 + 6 * c3 * s
    if lower is not None and p < lower:
        return np.array([lower, 0.0, 0.0])
    if upper is not None and p > upper:
        return np.array([upper, 0.0, 0.0])
    return np.array([p, v, a])


class RestitutionEstimator:
    """Online least-squares estimate of the restitution e from the observed impacts.

    Impact law (6)-(8) rearranged: ``w - lambda v - (1 - lambda) p = e (1 - lambda)(p - v)`` with v, p the
    pre-impact ball and piston speeds and w the ball's post-impact speed. ``w`` is not measured: it is
    recovered from the time to the next impact and the two impact heights (the flight of (1) is known),
    and, when v is not measured either, v of the next impact follows from the same flight. The estimate
    is ``sum(y phi) / sum(phi^2)``.

    The state lives in a numpy vector (`size` entries) so that it can be discrete state of a Drake
    system: ``[n, t_prev, h_prev, p_prev, v_prev, sum_y_phi, sum_phi2]``.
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


class _TrackingLogic:
    """What both controllers share: kappa_c, the piston plan, the estimator."""

    def _setup(self, params, reference, delta, omega, zeta, policy, margin, estimate_restitution,
               feedforward):
        if not isinstance(params, JugglerParams):
            raise ValueError(f"params must be a JugglerParams, got {type(params).__name__}")
        if not isinstance(reference, BouncingReference):
            raise ValueError(f"reference must be a BouncingReference, got {type(reference).__name__}")
        if policy not in POLICIES:
            raise ValueError(f"policy must be one of {POLICIES}, got {policy!r}")
        self.params = params
        self.r1_star, self.r2_star, self.period = reference.r1_star, reference.r2_star, reference.period
        self.delta = check_positive("delta", delta)
        if self.delta >= self.period:
            raise ValueError(f"delta = {delta!r} s must be shorter than the period T_r = {self.period} s")
        self.omega = check_positive("omega", omega)
        self.zeta = check_positive("zeta", zeta)
        self.policy = policy
        self.margin = check_positive("margin", margin, allow_zero=True)
        self.lower = params.x21_min + self.margin
        self.upper = params.x21_max - self.margin
        if not self.lower < self.r1_star < self.upper:
            raise ValueError(f"margin = {margin!r} m leaves no room around r1* = {self.r1_star} m "
                             f"in the stroke [{params.x21_min}, {params.x21_max}]")
        self.estimate_restitution = bool(estimate_restitution)
        self.feedforward = bool(feedforward)
        self.estimator = RestitutionEstimator(params)
        #: Impacts at which kappa_c had no solution (counted, not hidden; see `plan_at_impact`).
        self.plan_failures = 0

    def restitution(self, memo) -> float:
        """The e the controller plans with: the estimate if enabled, else ``params.e``."""
        if self.estimate_restitution:
            return self.estimator.estimate(memo, self.params.e)
        return self.params.e

    def plan_at_impact(self, t, x11, x12, piston_speed, r2, e):
        """kappa_c at an impact and the new piston plan; returns (KappaC or None, plan, v0).

        v0 is the ball's predicted post-impact speed. When kappa_c has no solution (the predicted flight
        never returns to r1*) the result is ``(None, hold at r1*, v0)`` and `plan_failures` counts it.
        """
        p = self.params
        a, b = impact_coefficients(p.lam, e)
        try:
            kc = kappa_c(x11, x12, piston_speed, r2, r1_star=self.r1_star, r2_star=self.r2_star,
                         period=self.period, delta=self.delta, a=a, b=b, g_u=p.g_u, g_d=p.g_d)
        except ValueError:
            # The predicted flight never comes back to r1* (only with bad estimates): no impact
            # can be planned, so the piston waits at r1* for the ball and the next impact re-plans.
            self.plan_failures += 1
            v0 = a * x12 + b * piston_speed
            return None, hold_plan(self.r1_star, t), v0
        t_hit = t + kc.t1
        if self.policy == "planned":
            # The piston right after this impact, by (8) with the planned e.
            piston_after = p.lam * (1 + e) * x12 + (1 - p.lam - p.lam * e) * piston_speed
            plan = plan_piston_reference(t, x11, piston_after, t_hit, self.r1_star, kc.z2_star,
                                         self.lower, self.upper)
        else:
            plan = ramp_plan(t, kc.z1_star, kc.z2_star)
        return kc, plan, kc.v0

    def reference_at(self, plan, t):
        """[p, p_dot, p_ddot] the piston tracks at time ``t`` under the policy."""
        if self.policy == "ramp":
            return evaluate_plan(plan, t)
        return evaluate_plan(plan, t, self.lower, self.upper)


class HybridTrackingController(LeafSystem, _TrackingLogic):
    """H_c for the ideal loop: resets at the plant's impacts, reads the plant's state, outputs force.

    Flow (11): ``z1' = z2, z2' = 0``. Jump (12) at each impact: ``z+ = kappa_c(x1, z, r)`` of (13)-(16)
    (`drake_hoop.juggler.ballistics.kappa_c`), evaluated from the pre-impact x11, x12 and the
    pre-impact piston speed x22 (the ideal loop knows it; the virtual piston's z2 is its plan). The
    piston follows the reference of the chosen policy with
    ``u = m_p p_ddot + k1 (p - x21) + k2 (p_dot - x22)``, kappa of section III-A with
    ``k1 = m_p omega^2``, ``k2 = 2 zeta m_p omega`` (the acceleration feedforward vanishes on the paper's
    ramp).

    Ports
    -----
    input ``plant_state`` (4): x11, x12, x21, x22 (m, m/s).
    input ``impact_guard`` (1): the plant's ``impact_guard`` output (m); its zero crossing is this
    system's ``impact`` witness, direction negative-then-non-negative like the plant's own.
    input ``reference`` (2): r1 (m), r2 (m/s) from `BouncingReference`.
    output ``force`` (1): u, N.
    output ``z`` (2): virtual piston z1 (m), z2 (m/s). State only.
    output ``piston_reference`` (3): p, p_dot, p_ddot the piston tracks (m, m/s, m/s^2). State and time.
    output ``restitution`` (1): the e the controller plans with. State only.

    Parameters
    ----------
    params : JugglerParams
        What the controller believes (its ``e`` may differ from the plant's).
    reference : BouncingReference
        Gives r1*, r2*, T_r.
    delta : float
        Minimum time between the planned next impact and the one after (16), s.
    omega, zeta : float
        Natural frequency (rad/s) and damping ratio of the piston tracking law.
    policy : {"planned", "clipped_ramp", "ramp"}
        The piston reference (module docstring).
    margin : float
        Distance kept from the stroke ends, m.
    estimate_restitution : bool
        Estimate e online from the impact times (`RestitutionEstimator`).
    feedforward : bool
        Add m_p p_ddot to the force.
    hold_position : float
        Where the piston waits for the first impact, m (default r1*).
    """

    def __init__(self, params: JugglerParams, reference: BouncingReference, *, delta: float = 0.1,
                 omega: float = 200.0, zeta: float = 1.0, policy: str = "planned",
                 margin: float = 1e-3, estimate_restitution: bool = False,
                 feedforward: bool = True, hold_position: float | None = None):
        LeafSystem.__init__(self)
        self._setup(params, reference, delta, omega, zeta, policy, margin, estimate_restitution,
                    feedforward)
        hold = self.r1_star if hold_position is None else float(hold_position)
        self.k1 = params.m_p * omega**2
        self.k2 = 2 * zeta * params.m_p * omega
        self.DeclareContinuousState(BasicVector([hold, 0.0]), 0, 0, 2)
        self._plan_index = self.DeclareDiscreteState(hold_plan(hold).reshape(-1))
        self._memo_index = self.DeclareDiscreteState(RestitutionEstimator.initial())
        self.DeclareVectorInputPort("plant_state", 4)
        self.DeclareVectorInputPort("impact_guard", 1)
        self.DeclareVectorInputPort("reference", 2)
        state_only = {self.all_state_ticket()}
        self.DeclareVectorOutputPort("force", 1, self._calc_force)
        self.DeclareVectorOutputPort("z", 2, self._calc_z, prerequisites_of_calc=state_only)
        self.DeclareVectorOutputPort("piston_reference", 3, self._calc_piston_reference,
                                     prerequisites_of_calc={self.all_state_ticket(),
                                                            self.time_ticket()})
        self.DeclareVectorOutputPort("restitution", 1, self._calc_restitution,
                                     prerequisites_of_calc=state_only)
        self._w_impact = self.MakeWitnessFunction(
            "impact", WitnessFunctionDirection.kNegativeThenNonNegative, self._guard,
            UnrestrictedUpdateEvent(self._on_impact))

    def DoCalcTimeDerivatives(self, context, derivatives):
        z2 = context.get_continuous_state_vector().GetAtIndex(1)
        derivatives.get_mutable_vector().SetFromVector([z2, 0.0])  # (11)

    def DoGetWitnessFunctions(self, context):
        return [self._w_impact]

    def _guard(self, context) -> float:
        # The plant's jump set D (5), seen through its impact_guard output.
        return float(self.get_input_port(1).Eval(context)[0])

    def _plan(self, context):
        return context.get_discrete_state(self._plan_index).CopyToVector()

    def _reference_now(self, context):
        return self.reference_at(self._plan(context), context.get_time())

    def _calc_force(self, context, output):
        x = self.get_input_port(0).Eval(context)
        p, v, a = self._reference_now(context)
        ff = self.params.m_p * a if self.feedforward else 0.0
        output.SetAtIndex(0, ff + self.k1 * (p - x[2]) + self.k2 * (v - x[3]))

    def _calc_z(self, context, output):
        output.SetFromVector(context.get_continuous_state_vector().CopyToVector())

    def _calc_piston_reference(self, context, output):
        output.SetFromVector(self._reference_now(context))

    def _calc_restitution(self, context, output):
        output.SetAtIndex(0, self.restitution(context.get_discrete_state(self._memo_index).CopyToVector()))

    def _on_impact(self, context, event, state):
        t = context.get_time()
        x = self.get_input_port(0).Eval(context)
        r = self.get_input_port(2).Eval(context)
        memo = context.get_discrete_state(self._memo_index).CopyToVector()
        memo = self.estimator.update(memo, t, x[2], x[3], x[1])
        e = self.restitution(memo)
        kc, plan, _ = self.plan_at_impact(t, x[0], x[1], x[3], r[1], e)
        z = [kc.z1_star, kc.z2_star] if kc is not None else [self.r1_star, 0.0]
        state.get_mutable_continuous_state().SetFromVector(z)  # (12)
        state.get_mutable_discrete_state(self._plan_index).SetFromVector(plan.reshape(-1))
        state.get_mutable_discrete_state(self._memo_index).SetFromVector(memo)
        return EventStatus.Succeeded()


class SampledTrackingController(LeafSystem, _TrackingLogic):
    """H_c as run on the hardware: sampled (1 kHz), triggered by the bounce detector (section IV-B).

    It never sees the ball. At a detected bounce it takes the impact time as the detection time less
    the known pipeline latency, the impact height and the pre-impact piston speed from the piston
    estimate a few samples back (before the impact disturbed it) carried forward along the piston plan
    to the impact, and the ball's pre-impact speed from
    the flight since the last impact (flow (1) from the launch speed that the measured flight time
    implies, or the drop it was told about for the first impact). Then kappa_c and the piston plan as
    in `HybridTrackingController`; z is discrete here (the sampled (11) is exact for a ramp).

    Ports
    -----
    input ``bounce_count`` (1): number of bounces the detector has seen.
    input ``piston_estimate`` (2): piston position (m) and velocity (m/s) from the Savitzky-Golay filter.
    input ``reference`` (2): r1 (m), r2 (m/s).
    output ``piston_reference`` (3): p, p_dot, p_ddot (m, m/s, m/s^2). State and time.
    output ``z`` (2): virtual piston (m, m/s). State only.
    output ``restitution`` (1): the e planned with. State only.

    Parameters
    ----------
    params, reference, delta, policy, margin, estimate_restitution
        As `HybridTrackingController`.
    drop_height : float
        Height the ball is released from at rest (m): the model of the ball before the first impact.
    period : float
        Sample period, s (1 ms).
    latency : float
        Mean delay from an impact to its detection reaching this controller, s.
    lookback : int
        Samples back to take the pre-impact piston state from.
    estimate_delay : float
        Age of the piston estimate when it arrives (encoder and filter samples), s.
    hold_position : float, optional
        Where the piston waits for the first impact, m (default r1*).
    """

    def __init__(self, params: JugglerParams, reference: BouncingReference, *, drop_height: float,
                 delta: float = 0.1, policy: str = "planned", margin: float = 1e-3,
                 estimate_restitution: bool = False, period: float = 1e-3,
                 latency: float = 2.5e-3, lookback: int = 2, estimate_delay: float = 2e-3,
                 hold_position: float | None = None):
        LeafSystem.__init__(self)
        self._setup(params, reference, delta, 1.0, 1.0, policy, margin, estimate_restitution, True)
        self.sample_period = check_positive("period", period)
        self.latency = check_positive("latency", latency, allow_zero=True)
        self.lookback = int(lookback)
        self.estimate_delay = check_positive("estimate_delay", estimate_delay, allow_zero=True)
        if not 1 <= self.lookback <= 20:
            raise ValueError(f"lookback must be an integer in [1, 20] samples, got {lookback!r}")
        self.drop_height = float(drop_height)
        if not params.x21_max < self.drop_height <= params.x11_max:
            raise ValueError(f"drop_height = {drop_height!r} m must be above the stroke and on the rod "
                             f"({params.x21_max}, {params.x11_max}]")
        hold = self.r1_star if hold_position is None else float(hold_position)
        self._z_index = self.DeclareDiscreteState(BasicVector([hold, 0.0]))
        self._plan_index = self.DeclareDiscreteState(hold_plan(hold).reshape(-1))
        self._memo_index = self.DeclareDiscreteState(RestitutionEstimator.initial())
        # Ball model [t_launch, h_launch, w_launch] and bounces seen.
        self._ball_index = self.DeclareDiscreteState(BasicVector([0.0, self.drop_height, 0.0, 0.0]))
        self._history_index = self.DeclareDiscreteState(np.zeros(2 * (self.lookback + 1)))
        self.DeclareVectorInputPort("bounce_count", 1)
        self.DeclareVectorInputPort("piston_estimate", 2)
        self.DeclareVectorInputPort("reference", 2)
        state_only = {self.all_state_ticket()}
        self.DeclareVectorOutputPort("piston_reference", 3, self._calc_piston_reference,
                                     prerequisites_of_calc={self.all_state_ticket(),
                                                            self.time_ticket()})
        self.DeclareVectorOutputPort("z", 2, self._calc_z, prerequisites_of_calc=state_only)
        self.DeclareVectorOutputPort("restitution", 1, self._calc_restitution,
                                     prerequisites_of_calc=state_only)
        self.DeclarePeriodicUnrestrictedUpdateEvent(self.sample_period, 0.0, self._tick)

    def _calc_piston_reference(self, context, output):
        plan = context.get_discrete_state(self._plan_index).CopyToVector()
        output.SetFromVector(self.reference_at(plan, context.get_time()))

    def _calc_z(self, context, output):
        output.SetFromVector(context.get_discrete_state(self._z_index).CopyToVector())

    def _calc_restitution(self, context, output):
        output.SetAtIndex(0, self.restitution(context.get_discrete_state(self._memo_index).CopyToVector()))

    def _tick(self, context, state):
        t = context.get_time()
        dt = self.sample_period
        p = self.params
        z = context.get_discrete_state(self._z_index).CopyToVector()
        z[0] += z[1] * dt
        history = context.get_discrete_state(self._history_index).CopyToVector().reshape(-1, 2)
        history = np.vstack([history[1:], self.get_input_port(1).Eval(context)])
        ball = context.get_discrete_state(self._ball_index).CopyToVector()
        count = float(self.get_input_port(0).Eval(context)[0])
        if count > ball[3]:
            t_imp = t - self.latency
            # The estimate lookback samples back describes the piston estimate_delay earlier still,
            # before the impact. Carry its deviation from the plan forward to the impact along the plan.
            pos_back, vel_back = history[0]
            t_back = t - self.lookback * dt - self.estimate_delay
            old_plan = context.get_discrete_state(self._plan_index).CopyToVector()
            ref_back = self.reference_at(old_plan, t_back)
            ref_imp = self.reference_at(old_plan, t_imp)
            vel_back = ref_imp[1] + (vel_back - ref_back[1])
            h = ref_imp[0] + (pos_back - ref_back[0]) + (vel_back - ref_imp[1]) * (t_imp - t_back)
            t_launch, h_launch, w_launch = ball[:3]
            first = ball[3] == 0
            if not first:
                # The flight just ended tells the speed it started with better than the plan did.
                try:
                    w_launch = launch_speed_for_flight_time(t_imp - t_launch, h_launch, h,
                                                            p.g_u, p.g_d)
                except ValueError:
                    pass
            try:
                v_pre = descending_speed_at(h_launch, w_launch, h, p.g_u, p.g_d)
            except ValueError:
                v_pre = -0.1  # the model says the ball cannot be here; assume a slow touch
            memo = context.get_discrete_state(self._memo_index).CopyToVector()
            memo = self.estimator.update(memo, t_imp, h, vel_back, v_pre if first else float("nan"))
            e = self.restitution(memo)
            r = self.get_input_port(2).Eval(context)
            kc, plan, w = self.plan_at_impact(t_imp, h, v_pre, vel_back, r[1], e)
            if kc is not None:
                z = np.array([kc.z1_star + kc.z2_star * (t - t_imp), kc.z2_star])
            else:
                z = np.array([self.r1_star, 0.0])
            ball = np.array([t_imp, h, w, count])
            state.get_mutable_discrete_state(self._plan_index).SetFromVector(plan.reshape(-1))
            state.get_mutable_discrete_state(self._memo_index).SetFromVector(memo)
        state.get_mutable_discrete_state(self._z_index).SetFromVector(z)
        state.get_mutable_discrete_state(self._ball_index).SetFromVector(ball)
        state.get_mutable_discrete_state(self._history_index).SetFromVector(history.reshape(-1))
        return EventStatus.Succeeded()
