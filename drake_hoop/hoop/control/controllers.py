"""Controller systems of the double hoop: Drake diagrams of C++ primitives that apply the designs
of `drake_hoop.hoop.lqr`.

- `TrajectoryStabilizer`: u = sat(u*(t) - K(t)(x - x*(t)) - k0(t)) along a plan, then after Tf
  either the design's stationary hold (Task 1) or coasting, u = 0 (Task 2: the hoop keeps its
  speed while the ball flies, as the throw was planned).
- `StationaryLqr`: u = sat(u_eq - K (x - x_eq)) at an equilibrium of (24) or (11), the psi
  error wrapped.
- `ModeSupervisor`: reads the plant's ``mode`` and passes on the throw command (OUTER), u = 0
  (FREE) or the balancing command (INNER).

The laws are Drake's own systems (`TrajectorySource`, `TrajectoryAffineSystem`, `MatrixGain`,
`SymbolicVectorSystem`, `PortSwitch`, `Saturation`), so the simulator evaluates them without
calling Python. The hand-over at Tf is a discrete selector updated at Tf (a `ZeroOrderHold` of the
switch's port index), so t <= Tf runs the TVLQR and the integrator steps to Tf. Each controller is
continuous, or sampled every ``period`` seconds with a zero-order hold (`SampleAndHold`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.symbolic import Expression, MakeVectorVariable, floor
from pydrake.symbolic import max as symbolic_max
from pydrake.symbolic import min as symbolic_min
from pydrake.systems.framework import (Diagram, DiagramBuilder, EventStatus,
                                       InputPortIndex, LeafSystem)
from pydrake.systems.primitives import (ConstantValueSource, ConstantVectorSource, MatrixGain,
                                        Multiplexer, PassThrough, PortSwitch, Saturation,
                                        SymbolicVectorSystem, TrajectoryAffineSystem,
                                        TrajectorySource, ZeroOrderHold)
from pydrake.trajectories import PiecewisePolynomial

from ...checks import check_positive
from .lqr import (StationaryDesign, TvlqrDesign, design_balance_lqr, design_hold_lqr,
                  design_loop_tvlqr)
from .sampled_lqr import TICK_TOLERANCE
from ..model.params import HoopParams

__all__ = [
    "StationaryLqr",
    "TrajectoryStabilizer",
    "ModeSupervisor",
    "SampleAndHold",
    "StepStops",
    "make_loop_controller",
    "make_balance_controller",
]

#: Period of the one-shot events at Tf (longer than any run), s.
_ONE_SHOT_PERIOD = 1e6
#: The `PortSwitch` inputs of the TVLQR (t <= Tf) and of the law after Tf (input 0 of a
#: `PortSwitch` is its selector).
_DURING, _AFTER = 1, 2


class SampleAndHold(LeafSystem):
    """Zero-order hold of a command: samples ``command`` every ``period`` from t = 0 (and at
    initialisation, and once at ``extra_time`` if given) and holds it.

    The output is the discrete state (computed without Python); the sampling runs in Python only
    at the samples.

    Ports
    -----
    input ``command`` (1): the law to sample.
    output ``hoop_acceleration`` (1): the held sample (depends on the state only).

    Parameters
    ----------
    period : float
        Sampling period, s (> 0); samples at 0, ``period``, 2 ``period``, ...
    extra_time : float, optional
        One more sample at this time, s (e.g. the end of a plan, between two periodic samples);
        None (the default) for none.
    """

    def __init__(self, period: float, extra_time: float | None = None):
        super().__init__()
        self.period = check_positive("period", period)
        self._input = self.DeclareVectorInputPort("command", 1)
        held = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._sample)
        self.DeclareInitializationDiscreteUpdateEvent(self._sample)
        if extra_time is not None:
            self.DeclarePeriodicDiscreteUpdateEvent(_ONE_SHOT_PERIOD, extra_time, self._sample)
        self.DeclareStateOutputPort("hoop_acceleration", held)

    def _sample(self, context, discrete_state):
        discrete_state.get_mutable_vector(0).SetAtIndex(0, self._input.Eval(context)[0])


class StepStops(LeafSystem):
    """No ports: makes the integrator end a step at each of ``times`` (a no-op publish event).

    The plan's input u*(t) is first-order hold, so the TVLQR's command has a kink at every knot;
    a step that ends there keeps the kink out of the error estimate (fewer rejected steps).
    """

    def __init__(self, times):
        super().__init__()
        self.times = tuple(float(t) for t in times)
        for t in self.times:
            self.DeclarePeriodicPublishEvent(_ONE_SHOT_PERIOD, t, self._stop)

    @staticmethod
    def _stop(context):
        return EventStatus.DidNothing()


class _Controller(Diagram):
    """Common ports of the controllers: ``state`` (4) in, ``hoop_acceleration`` (1) out.

    ``_finish(builder, law, state_inputs, extra_time)`` saturates ``law`` (an output port of a
    system in ``builder``), samples it when ``period`` is set, exports the ports and builds.
    """

    def __init__(self, u_max: float, period: float | None):
        super().__init__()
        self.u_max = check_positive("u_max", u_max)
        self.period = None if period is None else check_positive("period", period)

    def _finish(self, builder, law, state_inputs, extra_time=None, name="controller"):
        saturation = builder.AddNamedSystem("saturation", Saturation([-self.u_max], [self.u_max]))
        builder.Connect(law, saturation.get_input_port(0))
        output = saturation.get_output_port(0)
        if self.period is not None:
            hold = builder.AddNamedSystem("sample_and_hold", SampleAndHold(self.period, extra_time))
            builder.Connect(output, hold.get_input_port(0))
            output = hold.get_output_port(0)
        builder.ExportInput(state_inputs[0], "state")
        for port in state_inputs[1:]:
            builder.ConnectInput("state", port)
        builder.ExportOutput(output, "hoop_acceleration")
        builder.BuildInto(self)
        self.set_name(name)
        self._law_system = saturation

    def _law_context(self, t: float, x):
        context = self.CreateDefaultContext()
        context.SetTime(float(t))
        self.get_input_port(0).FixValue(context, np.asarray(x, dtype=float))
        return context

    def command(self, t: float, x) -> float:
        """The saturated command at time ``t`` for state ``x`` (the law before any sampling)."""
        context = self._law_context(t, x)
        sub = self.GetSubsystemContext(self._law_system, context)
        return float(self._law_system.get_output_port(0).Eval(sub)[0])


def _stationary_law(design: StationaryDesign, u_max: float | None = None):
    """u_eq - K (x - x_eq) with the psi error wrapped to [-pi, pi) (psi and psi + 2 pi alike),
    saturated at ``u_max`` if given, as a `SymbolicVectorSystem` (input: the 4 states)."""
    x = MakeVectorVariable(4, "x")
    error = [x[i] - design.x_eq[i] for i in range(4)]
    shifted = error[2] + math.pi
    error[2] = shifted - 2 * math.pi * floor(shifted / (2 * math.pi)) - math.pi
    u = Expression(float(design.u_eq))
    for i in range(4):
        if design.K[0, i]:  # theta's gain is zero
            u = u - float(design.K[0, i]) * error[i]
    if u_max is not None:
        u = symbolic_max(-u_max, symbolic_min(u_max, u))
    # Drake evaluates the time derivatives of every subsystem, and a stateless
    # SymbolicVectorSystem refuses that: one constant state (zero derivative) keeps it continuous.
    constant = MakeVectorVariable(1, "unused")
    return SymbolicVectorSystem(state=constant, dynamics=[Expression(0.0)], input=x, output=[u],
                                time_period=0.0)


class StationaryLqr(_Controller):
    """Stationary LQR at an equilibrium of a rolling mode: u = sat(u_eq - K (x - x_eq), u_max).

    Applies a `StationaryDesign` (`drake_hoop.hoop.control.lqr.design_stationary_lqr`). The psi error is
    wrapped to [-pi, pi), so the controller treats psi and psi + 2 pi alike. A Diagram of a
    `SymbolicVectorSystem` law and a `Saturation` (and a `SampleAndHold` when sampled).

    Ports
    -----
    input ``state`` (4): [theta, theta_dot, psi, psi_dot].
    output ``hoop_acceleration`` (1): u = theta_ddot, rad/s^2, saturated at u_max.

    Parameters
    ----------
    design : StationaryDesign
    u_max : float
    period : float, optional
        None for a continuous controller, else the sampling period (zero-order hold).
    """

    def __init__(self, design: StationaryDesign, u_max: float = 100.0,
                 period: float | None = None):
        super().__init__(u_max, period)
        self.design = design
        self.hoop, self.x_eq, self.u_eq = design.hoop, design.x_eq, design.u_eq
        self.K, self.S, self.A, self.B = design.K, design.S, design.A, design.B
        builder = DiagramBuilder()
        law = builder.AddNamedSystem("lqr_law", _stationary_law(design))
        self._finish(builder, law.get_output_port(0), [law.get_input_port(0)],
                     name="stationary_lqr")


def _zoh(breaks, values):
    """A zero-order-hold trajectory: ``values[i]`` (a matrix) on [breaks[i], breaks[i + 1])."""
    values = [np.atleast_2d(np.asarray(v, dtype=float)) for v in values]
    return PiecewisePolynomial.ZeroOrderHold(list(breaks), [*values, values[-1]])


def _tick_trajectories(design: TvlqrDesign):
    """x*, u^ff, K, k0 of a sampled design as trajectories constant around each tick.

    Tick k's values hold on [(k - 1/2) T, (k + 1/2) T), so a sample at k T (whatever its
    rounding) reads tick k; from Tf - `TICK_TOLERANCE` on they are the law after Tf (the hold's
    affine law, or zero), which the sample at Tf reads.
    """
    T, Tf, count = design.period, design.plan.Tf, len(design.u_samples)
    breaks = [(k - 0.5) * T for k in range(count)] + [Tf - TICK_TOLERANCE, Tf + 1.0]
    x_ticks = [design.plan.x_traj.value(k * T).ravel() for k in range(count)]
    hold = design.hold
    x_after = hold.x_eq if hold is not None else np.zeros(4)
    K_after = hold.K if hold is not None else np.zeros((1, 4))
    u_after = hold.u_eq if hold is not None else 0.0
    column = lambda v: np.reshape(v, (-1, 1))  # noqa: E731
    return (_zoh(breaks, [column(x) for x in [*x_ticks, x_after]]),
            _zoh(breaks, [[[u]] for u in [*design.u_samples, u_after]]),
            _zoh(breaks, [np.reshape(k, (1, 4)) for k in [*design.K_samples, K_after]]),
            _zoh(breaks, [[[k]] for k in [*design.k0_samples, 0.0]]))


def _empty(rows, cols):
    return PiecewisePolynomial(np.zeros((rows, cols)))


def _add_tvlqr_law(builder, design: TvlqrDesign, feedback: bool, state_inputs: list):
    """u*(t) - K(t)(x - x*(t)) - k0(t) (or u*(t) alone) in ``builder``; returns its output port.

    ``state_inputs`` gets the input ports that take the state."""
    if design.period is None:
        x_ref, u_ref, K, k0 = design.plan.x_traj, design.plan.u_traj, design.K, design.k0
    else:
        x_ref, u_ref, K, k0 = _tick_trajectories(design)
    nominal = builder.AddNamedSystem("nominal_input", TrajectorySource(u_ref))
    if not feedback:
        return nominal.get_output_port(0)
    reference = builder.AddNamedSystem("nominal_state", TrajectorySource(x_ref))
    stack = builder.AddNamedSystem("state_and_nominal", Multiplexer([4, 4]))
    error = builder.AddNamedSystem("state_error", MatrixGain(np.hstack([np.eye(4), -np.eye(4)])))
    # y = K(t) e + k0(t), an output-only (stateless) time-varying affine system.
    gain = builder.AddNamedSystem("tvlqr_gain", TrajectoryAffineSystem(
        _empty(0, 0), _empty(0, 4), _empty(0, 1), _empty(1, 0), K, k0))
    total = builder.AddNamedSystem("nominal_and_feedback", Multiplexer([1, 1]))
    combine = builder.AddNamedSystem("tvlqr_command", MatrixGain(np.array([[1.0, -1.0]])))
    state_inputs.append(stack.get_input_port(0))
    builder.Connect(reference.get_output_port(0), stack.get_input_port(1))
    builder.Connect(stack.get_output_port(0), error.get_input_port(0))
    builder.Connect(error.get_output_port(0), gain.get_input_port(0))
    builder.Connect(nominal.get_output_port(0), total.get_input_port(0))
    builder.Connect(gain.get_output_port(0), total.get_input_port(1))
    builder.Connect(total.get_output_port(0), combine.get_input_port(0))
    return combine.get_output_port(0)


class TrajectoryStabilizer(_Controller):
    """Stabilise a plan with TVLQR, then hand over to a final controller (or coast) after Tf.

    For t <= Tf: u = sat(u*(t) - K(t)(x - x*(t)) - k0(t)) (29), (31); with ``feedback=False`` the
    nominal u*(t) alone (the hoop paper's FF run). For t > Tf: the design's ``hold`` (Task 1:
    the stationary LQR at the end state), or u = 0 if it has none or feedback is off.

    A Diagram: the TVLQR as `TrajectorySource` (x*, u*), `TrajectoryAffineSystem` (K(t), k0(t))
    and `MatrixGain` blocks, the law after Tf, a `PortSwitch` between them whose selector (a
    `ZeroOrderHold` of the port index) switches at Tf, a `Saturation`, and when sampled a
    `SampleAndHold`; a continuous controller of a continuous design also holds `StepStops` at
    the knots of u*. A sampled design (`design_sampled_tvlqr`) uses its held gains and nominal
    inputs at the ticks, and one more sample at Tf hands over.

    Ports
    -----
    input ``state`` (4): [theta, theta_dot, psi, psi_dot] (the first 4 entries of the plant's
    ``state`` output).
    output ``hoop_acceleration`` (1): u = theta_ddot, rad/s^2, saturated at u_max.

    Parameters
    ----------
    design : TvlqrDesign
        Its ``hold`` (a `StationaryDesign` or None) is the law after Tf.
    feedback : bool
    u_max : float, optional
        The plan's u_max by default.
    period : float, optional
        None (continuous) or the sampling period, s (zero-order hold).
    """

    def __init__(self, design: TvlqrDesign, feedback: bool = True, u_max: float | None = None,
                 period: float | None = None):
        plan = design.plan
        super().__init__(plan.u_max if u_max is None else u_max, period)
        if design.period is not None and (period is None or
                                          not math.isclose(period, design.period, rel_tol=1e-9)):
            raise ValueError(f"a sampled TVLQR designed for period {design.period} s needs a "
                             f"controller with that period, got period={period!r}")
        self.design, self.feedback = design, bool(feedback)
        self.Tf = plan.Tf
        if not self.feedback:
            design = dataclasses.replace(design, hold=None)
        builder = DiagramBuilder()
        state_inputs = []
        during = _add_tvlqr_law(builder, design, self.feedback, state_inputs)
        if design.hold is not None:
            after_law = builder.AddNamedSystem("hold_law", _stationary_law(design.hold))
            state_inputs.append(after_law.get_input_port(0))
        else:
            after_law = builder.AddNamedSystem("coast", ConstantVectorSource([0.0]))
        switch = builder.AddNamedSystem("hand_over", PortSwitch(1))
        for index, (name, port) in enumerate((("tvlqr", during),
                                              ("after_tf", after_law.get_output_port(0))), 1):
            switch_input = switch.DeclareInputPort(name)
            assert switch_input.get_index() == index
            builder.Connect(port, switch_input)
        # The selector holds the TVLQR's port index until its one update at Tf.
        selector = builder.AddNamedSystem("after_tf_index", ConstantValueSource(
            AbstractValue.Make(InputPortIndex(_AFTER))))
        self._selector = builder.AddNamedSystem("hand_over_at_tf", ZeroOrderHold(
            _ONE_SHOT_PERIOD, AbstractValue.Make(InputPortIndex(_DURING)), self.Tf))
        builder.Connect(selector.get_output_port(0), self._selector.get_input_port())
        builder.Connect(self._selector.get_output_port(), switch.get_port_selector_input_port())
        if design.period is None and self.period is None:
            knots = np.asarray(plan.u_traj.get_segment_times())
            builder.AddNamedSystem("plan_knots", StepStops(knots[(knots > 0) & (knots < self.Tf)]))
        if not state_inputs:  # the feedforward law reads no state
            state_inputs.append(builder.AddNamedSystem("unused_state",
                                                       PassThrough(4)).get_input_port(0))
        # The sampled design's last hold ends at Tf, not at the next tick: one more sample at Tf
        # hands over (coasting for Task 2); held to the next tick, u_N would keep accelerating
        # the hoop after the release.
        self._finish(builder, switch.get_output_port(), state_inputs,
                     extra_time=self.Tf if design.period is not None else None,
                     name="trajectory_stabilizer")

    def _law_context(self, t, x):
        context = super()._law_context(t, x)
        if t > self.Tf:
            self.GetMutableSubsystemContext(self._selector, context).get_mutable_abstract_state(
                0).set_value(InputPortIndex(_AFTER))
        return context


class ModeSupervisor(LeafSystem):
    """Task 2's switch: which command reaches the hoop, chosen from the plant's mode.

    OUTER (1) -> ``throw`` (the trajectory stabiliser); FREE (2) -> 0 (the ball cannot be steered
    in flight, and the throw was planned with the hoop coasting at its release speed);
    INNER (3) -> ``balance`` (the stationary LQR on top of the inner hoop). Once the ball has been
    on the inner hoop, a later flight (a fall from it) also coasts: the throw plan is over.

    Its outputs depend on its inputs alone, so where the commands are sampled (the rig) the
    selection is computed once per sample, not at every derivative evaluation.

    Ports
    -----
    input ``mode`` (1): the plant's mode output.
    input ``throw`` (1): command of the throw controller, rad/s^2.
    input ``balance`` (1): command of the balancing controller, rad/s^2.
    output ``hoop_acceleration`` (1): the selected command.
    output ``active`` (1): 1 throw, 2 coast, 3 balance (for plots; depends on ``mode`` only).
    """

    def __init__(self):
        super().__init__()
        mode = self.DeclareVectorInputPort("mode", 1)
        throw = self.DeclareVectorInputPort("throw", 1)
        balance = self.DeclareVectorInputPort("balance", 1)
        commands = (throw, None, balance)

        def select(context, output):
            port = commands[min(max(int(round(mode.Eval(context)[0])), 1), 3) - 1]
            output.SetAtIndex(0, 0.0 if port is None else port.Eval(context)[0])

        self.DeclareVectorOutputPort(
            "hoop_acceleration", 1, select,
            prerequisites_of_calc={mode.ticket(), throw.ticket(), balance.ticket()})
        self.DeclareVectorOutputPort(
            "active", 1, lambda context, output: output.SetAtIndex(0, mode.Eval(context)[0]),
            prerequisites_of_calc={mode.ticket()})


def make_loop_controller(plan, feedback: bool = True, *, design: TvlqrDesign | None = None,
                         period: float | None = None,
                         u_max: float | None = None) -> TrajectoryStabilizer:
    """The Task-1 controller: TVLQR along ``plan``, then the stationary hold at its end state.

    Parameters
    ----------
    plan : PlannedTrajectory
        A loop plan (ends at rest at psi = -2 pi).
    feedback : bool
        False: nominal input u*(t) only (FF), zero after Tf.
    design : TvlqrDesign, optional
        `drake_hoop.hoop.control.lqr.design_loop_tvlqr` of ``plan`` by default. A design without a
        ``hold`` gets the default hold.
    period : float, optional
        None (continuous) or the sampling period, s.
    u_max : float, optional
        Saturation, the plan's u_max by default.

    Returns
    -------
    TrajectoryStabilizer
    """
    design = design if design is not None else design_loop_tvlqr(plan)
    if design.hold is None:
        design = dataclasses.replace(design, hold=design_hold_lqr(plan))
    return TrajectoryStabilizer(design, feedback=feedback,
                                u_max=plan.u_max if u_max is None else u_max, period=period)


def make_balance_controller(params: HoopParams | None = None, Q=None, R=None,
                            u_max: float = 100.0, period: float | None = None) -> StationaryLqr:
    """The stationary LQR balancing the ball on top of the inner hoop ((11) linearised at psi = pi).

    Parameters
    ----------
    params : HoopParams, optional
    Q : array (3, 3), optional
        Weights on [theta_dot, psi, psi_dot], `DEFAULT_BALANCE_Q` by default.
    R : array (1, 1), optional
    u_max : float
    period : float, optional

    Returns
    -------
    StationaryLqr
    """
    return StationaryLqr(design_balance_lqr(params, Q, R), u_max=u_max, period=period)
