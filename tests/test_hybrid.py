"""The shared hybrid record and simulation helper, on a toy bouncing ball with known answers."""

import math

import numpy as np
import pytest

from drake_hoop.app.io import save_npz
from pydrake.systems.framework import (BasicVector, DiagramBuilder, EventStatus, LeafSystem,
                                       UnrestrictedUpdateEvent, WitnessFunctionDirection)
from pydrake.systems.primitives import ZeroOrderHold

from drake_hoop.checks import check_finite_vector, check_positive
from drake_hoop.hybrid import HybridLeafSystem, HybridTrajectory, simulate_hybrid
from drake_hoop.interpolation import hermite

G, E = 9.81, 0.5


class ToyBall(HybridLeafSystem):
    """A ball [height, velocity] bouncing on the floor with restitution E; mode counts bounces % 2.

    It reports termination at bounce number ``stop_after``.
    """

    def __init__(self, stop_after=None):
        super().__init__(initial_mode=0, state_names=("h", "v"))
        self.stop_after = stop_after
        self.DeclareContinuousState(1, 1, 0)
        self.DeclareVectorOutputPort("state", BasicVector(2), self._out,
                                     prerequisites_of_calc={self.all_state_ticket()})
        # Height is positive in flight; the floor is reached when -h becomes non-negative.
        self._touchdown = self.MakeWitnessFunction(
            "touchdown", WitnessFunctionDirection.kPositiveThenNonPositive,
            lambda ctx: ctx.get_continuous_state_vector()[0], UnrestrictedUpdateEvent(self._bounce))

    def _out(self, context, output):
        output.SetFromVector(context.get_continuous_state_vector().CopyToVector())

    def recorded_vector(self, context):
        return context.get_continuous_state_vector().CopyToVector()

    def DoCalcTimeDerivatives(self, context, derivatives):
        h, v = context.get_continuous_state_vector().CopyToVector()
        derivatives.get_mutable_vector().SetFromVector([v, -G])

    def DoGetWitnessFunctions(self, context):
        return [self._touchdown]

    def _bounce(self, context, event, state):
        h, v = context.get_continuous_state_vector().CopyToVector()
        state.get_mutable_continuous_state().SetFromVector([0.0, -E * v])
        mode, jumps = self.mode_of(context), self.jumps_of(context) + 1
        self.write_mode(state, 1 - mode, jumps)
        self.record_jump(context.get_time(), mode, 1 - mode, [h, v], [0.0, -E * v], state)
        if self.stop_after is not None and jumps >= self.stop_after:
            return EventStatus.ReachedTermination(self, f"bounce {jumps}")
        return EventStatus.Succeeded()


def bounce_times(h0, n):
    """Closed-form times of the first n bounces from rest at height h0."""
    v = math.sqrt(2 * G * h0)
    t, times = v / G, []
    for _ in range(n):
        times.append(t)
        v *= E
        t += 2 * v / G
    return np.array(times)


def run(ball, h0=1.0, t_final=1.2, **kwargs):
    context = ball.CreateDefaultContext()
    context.SetContinuousState([h0, 0.0])
    return simulate_hybrid(ball, ball, t_final, context=context, **kwargs)


def test_jump_times_and_counter_follow_the_closed_form():
    record = run(ToyBall())
    expected = bounce_times(1.0, len(record.events))
    assert len(record.events) == 3
    np.testing.assert_allclose([t for t, _, _ in record.events], expected, atol=1e-7)
    assert record.j[-1] == 3 and record.termination is None
    for k, (t, a, b) in enumerate(record.events):
        pre = np.nonzero((record.t == t) & (record.j == k))[0]
        post = np.nonzero((record.t == t) & (record.j == k + 1))[0]
        assert pre.size == post.size == 1
        assert record.mode[pre[0]] == a and record.mode[post[0]] == b
        assert record.state[post[0], 1] == pytest.approx(-E * record.state[pre[0], 1])


@pytest.mark.parametrize("sample_period", [1e-3, 5e-3])
@pytest.mark.parametrize("max_step", [None, 2e-3])
def test_samples_lie_on_the_grid_apart_from_jumps_and_end(sample_period, max_step):
    record = run(ToyBall(), sample_period=sample_period, max_step=max_step)
    jump_times = {t for t, _, _ in record.events}
    on_grid = [t for t in record.t if t not in jump_times][:-1]
    k = np.round(np.array(on_grid) / sample_period)
    np.testing.assert_allclose(on_grid, k * sample_period, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(np.diff(k), 1)  # every grid time once, none skipped
    assert np.all(np.diff(record.t) >= 0) and record.t[-1] == pytest.approx(1.2)


@pytest.mark.parametrize("sample_period", [1e-3, 7e-3])
def test_fixed_period_record_has_pre_and_post_jump_samples(sample_period):
    ball = ToyBall()
    record = run(ball, sample_period=sample_period, signals={"out": ball.GetOutputPort("state")})
    assert len(record.events) == 3
    for k, (t, a, b) in enumerate(record.events):
        pre = np.nonzero((record.t == t) & (record.j == k))[0]
        post = np.nonzero((record.t == t) & (record.j == k + 1))[0]
        assert pre.size == post.size == 1 and post[0] == pre[0] + 1
        assert record.mode[pre[0]] == a and record.mode[post[0]] == b
        assert record.state[pre[0], 0] == pytest.approx(0.0, abs=1e-7)
        assert record.state[post[0], 1] == pytest.approx(-E * record.state[pre[0], 1])
    # The sampled output port agrees with the recorded state everywhere, jumps included.
    np.testing.assert_allclose(record.signals["out"], record.state, rtol=0, atol=1e-12)


def test_interpolated_samples_follow_the_closed_form_flight():
    """Between bounces the flight is the parabola h0 - g t^2 / 2 (first arc, from rest at 1 m)."""
    record = run(ToyBall(), sample_period=1e-3)
    first = record.j == 0
    t = record.t[first]
    np.testing.assert_allclose(record.state[first, 0], 1.0 - 0.5 * G * t**2, rtol=0, atol=1e-9)
    np.testing.assert_allclose(record.state[first, 1], -G * t, rtol=0, atol=1e-9)


@pytest.mark.parametrize("options", [dict(), dict(record="events"), dict(sample_period=0.05),
                                     dict(integrator="runge_kutta5", max_step=None),
                                     dict(max_step=None)])
def test_sampling_and_integrator_do_not_move_the_events(options):
    """Event times within 1e-6 s of a run at accuracy 1e-10 and of the closed form."""
    reference = run(ToyBall(), accuracy=1e-10)
    record = run(ToyBall(), **options)
    times = np.array([t for t, _, _ in record.events])
    assert len(times) == len(reference.events) == 3
    np.testing.assert_allclose(times, [t for t, _, _ in reference.events], rtol=0, atol=1e-6)
    np.testing.assert_allclose(times, bounce_times(1.0, 3), rtol=0, atol=1e-6)
    np.testing.assert_allclose(record.state[-1], reference.state[-1], rtol=0, atol=1e-5)


@pytest.mark.parametrize("t_final", [1.2, 1.6])
def test_events_record_keeps_only_ends_and_jumps(t_final):
    ball = ToyBall()
    record = run(ball, t_final=t_final, record="events", signals={"out": ball.GetOutputPort("state")})
    # start, a pre- and a post-jump sample per bounce, end: nothing that grows with the run.
    assert len(record) == 2 + 2 * len(record.events)
    assert record.t[0] == 0.0 and record.t[-1] == pytest.approx(t_final)
    np.testing.assert_allclose(record.signals["out"], record.state, rtol=0, atol=1e-12)
    full = run(ToyBall(), t_final=t_final)
    np.testing.assert_allclose(record.state[-1], full.state[-1], rtol=0, atol=1e-9)


@pytest.mark.parametrize("budget, message", [(dict(max_steps=5), "max_steps = 5"),
                                             (dict(max_wall_time=1e-9), "max_wall_time")])
def test_budget_ends_the_run_with_a_termination(budget, message):
    record = run(ToyBall(), t_final=100.0, **budget)
    assert record.termination is not None and message in record.termination
    assert record.t[-1] < 100.0 and len(record) >= 1


def test_hermite_interpolant_is_exact_for_polynomials_of_its_degree():
    nodes = np.array([0.0, 0.3, 1.0])
    coefficients = np.array([0.7, -1.2, 0.4, 2.0, -0.5, 0.3])  # degree 5 needs all three nodes

    def p(t, order=0):
        poly = np.polynomial.Polynomial(coefficients)
        return (poly.deriv(order) if order else poly)(t)

    times = np.linspace(0, 1, 11)
    values, slopes = p(nodes)[:, None], p(nodes, 1)[:, None]
    np.testing.assert_allclose(hermite(nodes, values, slopes, times)[:, 0], p(times), atol=1e-12)
    cubic = np.polynomial.Polynomial(coefficients[:4])
    two = np.array([0.0, 1.0])
    np.testing.assert_allclose(
        hermite(two, cubic(two)[:, None], cubic.deriv()(two)[:, None], times)[:, 0],
        cubic(times), atol=1e-12)


@pytest.mark.parametrize("derivative", [0, 1, 2])
def test_two_node_hermite_derivatives_are_the_cubics(derivative):
    """Closed form: the two-node interpolant of a cubic is the cubic, and so are its derivatives."""
    cubic = np.polynomial.Polynomial([0.3, -1.2, 0.7, 2.1])
    nodes, times = np.array([0.2, 0.9]), np.linspace(0.2, 0.9, 8)
    got = hermite(nodes, cubic(nodes)[:, None], cubic.deriv()(nodes)[:, None], times, derivative)
    np.testing.assert_allclose(got[:, 0], cubic.deriv(derivative)(times), rtol=0, atol=1e-12)


@pytest.mark.parametrize("nodes, derivative", [(2, 3), (2, -1), (3, 1)])
def test_hermite_rejects_a_derivative_it_does_not_give(nodes, derivative):
    times = np.linspace(0.0, 1.0, nodes)
    with pytest.raises(ValueError, match=f"derivative must be 0, 1 or 2.*{derivative}"):
        hermite(times, np.zeros((nodes, 1)), np.zeros((nodes, 1)), times, derivative)


def test_termination_is_reported_not_hidden():
    record = run(ToyBall(stop_after=2))
    assert record.termination is not None and "bounce 2" in record.termination
    assert record.t[-1] < 1.2 and len(record.events) == 2


def test_signals_are_sampled_with_the_state(tmp_path):
    ball = ToyBall()
    record = run(ball, signals={"out": ball.GetOutputPort("state")})
    assert record.signals["out"].shape == (len(record.t), 2)
    save_npz(tmp_path / "r.npz", **record.arrays())
    back = HybridTrajectory.load_npz(tmp_path / "r.npz")
    np.testing.assert_array_equal(back.signals["out"], record.signals["out"])
    assert back.events == record.events


def _ball_with_hold(period):
    """The toy ball and a `ZeroOrderHold` of its state every ``period`` in one diagram."""
    builder = DiagramBuilder()
    ball = builder.AddSystem(ToyBall())
    hold = builder.AddSystem(ZeroOrderHold(period, 2))
    builder.Connect(ball.GetOutputPort("state"), hold.get_input_port(0))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    ball.GetMyMutableContextFromRoot(context).SetContinuousState([1.0, 0.0])
    return diagram, ball, hold, context


@pytest.mark.parametrize("hold_period", [0.01, 0.0123])
@pytest.mark.parametrize("sample_period", [1e-3, 5e-3])
def test_held_signals_are_recorded_as_if_sampled_at_every_sample(hold_period, sample_period):
    # A held port (the hold's output changes only at its updates) recorded as held: once per
    # step at most, yet the same values as the same port evaluated at every sample.
    records = []
    for kind in ("signals", "held_signals"):
        diagram, ball, hold, context = _ball_with_hold(hold_period)
        ports = {"signals": {"out": ball.GetOutputPort("state")}}
        ports.setdefault(kind, {})["held"] = hold.get_output_port(0)
        records.append(simulate_hybrid(diagram, ball, 1.2, context=context,
                                       sample_period=sample_period, **ports))
    every, held = records
    np.testing.assert_array_equal(held.t, every.t)
    np.testing.assert_array_equal(held.signals["held"], every.signals["held"])
    np.testing.assert_array_equal(held.signals["out"], every.signals["out"])
    assert len(np.unique(held.signals["held"][:, 0])) > 50  # it did change, at the holds


class Oscillator(HybridLeafSystem):
    """x'' = -x, one mode, no jumps: a flow that a cubic between step ends does not follow."""

    def __init__(self):
        super().__init__(initial_mode=0, state_names=("x", "v"))
        self.DeclareContinuousState(1, 1, 0)

    def recorded_vector(self, context):
        return context.get_continuous_state_vector().CopyToVector()

    def DoCalcTimeDerivatives(self, context, derivatives):
        x, v = context.get_continuous_state_vector().CopyToVector()
        derivatives.get_mutable_vector().SetFromVector([v, -x])


class Ticks(LeafSystem):
    """Events every 10 ms that end the steps and change nothing of the flow: a publish, or a
    discrete update of a counter."""

    def __init__(self, update):
        super().__init__()
        if update:
            self.DeclareDiscreteState(1)
            self.DeclarePeriodicDiscreteUpdateEvent(0.01, 0.0, self._count)
        else:
            self.DeclarePeriodicPublishEvent(0.01, 0.0, lambda context: EventStatus.DidNothing())

    @staticmethod
    def _count(context, state):
        state.get_mutable_vector(0).SetAtIndex(0, context.get_discrete_state(0).GetAtIndex(0) + 1)


def test_an_update_that_leaves_the_flow_smooth_interpolates_as_a_publish_does():
    # Both end the steps at the same times; only the update is counted by the simulator. The
    # samples after it are still interpolated over two joined steps (the slope did not change).
    records = []
    for update in (False, True):
        builder = DiagramBuilder()
        plant = builder.AddSystem(Oscillator())
        builder.AddSystem(Ticks(update))
        diagram = builder.Build()
        context = diagram.CreateDefaultContext()
        plant.GetMyMutableContextFromRoot(context).SetContinuousState([1.0, 0.0])
        records.append(simulate_hybrid(diagram, plant, 0.5, context=context, accuracy=1e-6,
                                       integrator="runge_kutta5", max_step=None,
                                       sample_period=1e-3))
    published, updated = records
    np.testing.assert_array_equal(updated.t, published.t)
    np.testing.assert_array_equal(updated.state, published.state)
    np.testing.assert_allclose(updated.state[:, 0], np.cos(updated.t), rtol=0, atol=1e-6)


def test_a_name_in_signals_and_held_signals_is_rejected():
    diagram, ball, hold, context = _ball_with_hold(0.01)
    port = hold.get_output_port(0)
    with pytest.raises(ValueError, match=r"held_signals must not repeat a name of signals.*'x'"):
        simulate_hybrid(diagram, ball, 0.1, context=context, signals={"x": port},
                        held_signals={"x": port})


@pytest.mark.parametrize("kwargs, message", [(dict(t_final=-1.0), "t_final"),
                                             (dict(accuracy=0.0), "accuracy"),
                                             (dict(max_step=float("nan")), "max_step"),
                                             (dict(sample_period=0.0), "sample_period"),
                                             (dict(integrator="rk45"), "integrator must be one of"),
                                             (dict(record="all"), "record must be one of"),
                                             (dict(max_steps=0), "max_steps"),
                                             (dict(max_steps=2.5), "max_steps"),
                                             (dict(max_wall_time=-1.0), "max_wall_time"),
                                             (dict(event_tolerance=-1e-9), "event_tolerance")])
def test_bad_settings_are_rejected(kwargs, message):
    ball = ToyBall()
    with pytest.raises(ValueError, match=message):
        simulate_hybrid(ball, ball, **{"t_final": 1.0, **kwargs})


def test_validation_helpers_name_the_value():
    with pytest.raises(ValueError, match=r"x must have 3 entries, got 2"):
        check_finite_vector("x", [1, 2], 3)
    with pytest.raises(ValueError, match=r"x must be finite"):
        check_finite_vector("x", [1, float("inf")])
    with pytest.raises(ValueError, match=r"k must be finite and > 0, got -2"):
        check_positive("k", -2)
    assert check_positive("k", 0, allow_zero=True) == 0.0


class PredictingBall(ToyBall):
    """`ToyBall` that predicts its touchdown (closed form of the flight), scaled by ``bias``
    (1: exact) so that wrong predictions can be tried."""

    def __init__(self, bias=1.0, floor=0.0):
        super().__init__()
        self.bias, self.floor = bias, floor

    def time_to_event(self, context):
        h, v = context.get_continuous_state_vector().CopyToVector()
        if h <= 0.0:
            return math.inf
        return max(self.bias * (v + math.sqrt(v * v + 2 * G * h)) / G, self.floor)


def run_counted(ball, **kwargs):
    """`run` with a simulator kept: (record, derivative evaluations)."""
    from pydrake.systems.analysis import Simulator

    context = ball.CreateDefaultContext()
    context.SetContinuousState([1.0, 0.0])
    simulator = Simulator(ball, context)
    record = simulate_hybrid(ball, ball, 1.2, simulator=simulator, **kwargs)
    return record, simulator.get_integrator().get_num_derivative_evaluations()


@pytest.mark.parametrize("event_tolerance", [1e-9, 1e-12])
@pytest.mark.parametrize("options, cost_ratio", [
    (dict(), 0.8),  # 1 ms steps: 1200 steps of three evaluations whatever the isolation
    (dict(record="events"), 0.8),
    (dict(integrator="runge_kutta5", max_step=None), 0.1)])  # isolation is most of the cost
def test_predicted_jumps_keep_their_times_and_cost_fewer_evaluations(event_tolerance, options,
                                                                      cost_ratio):
    """Steps planned from `time_to_event`: the same jumps (closed form, within the isolation
    tolerance) for a fraction of the derivative evaluations of Drake's bisection alone."""
    options = dict(options, event_tolerance=event_tolerance)
    plain, plain_cost = run_counted(ToyBall(), **options)
    planned, planned_cost = run_counted(PredictingBall(), **options)
    times = [t for t, _, _ in planned.events]
    np.testing.assert_allclose(times, bounce_times(1.0, 3), rtol=0, atol=2 * event_tolerance + 1e-9)
    np.testing.assert_allclose(times, [t for t, _, _ in plain.events], rtol=0,
                               atol=2 * event_tolerance + 1e-9)
    np.testing.assert_allclose(planned.state[-1], plain.state[-1], rtol=0, atol=1e-6)
    assert planned_cost < cost_ratio * plain_cost


@pytest.mark.parametrize("bias, floor", [(0.5, 0.0), (0.9, 0.0), (1.1, 0.0), (2.0, 0.0),
                                         (1.0, 1e-3), (0.0, 1e-15)])
def test_wrong_predictions_cost_steps_not_events(bias, floor):
    """Early, late or useless predictions: the witness still finds every jump."""
    record, _ = run_counted(PredictingBall(bias, floor), event_tolerance=1e-10)
    np.testing.assert_allclose([t for t, _, _ in record.events], bounce_times(1.0, 3), rtol=0,
                               atol=1e-6)
    assert record.t[-1] == pytest.approx(1.2)


def test_accuracy_window_runs_at_its_accuracy():
    """A window over the whole run at 1e-10 gives the run at accuracy 1e-10; windows outside
    the run change nothing."""
    reference = run(ToyBall(), accuracy=1e-10, event_tolerance=1e-12)
    windowed = run(ToyBall(), accuracy=1e-5, event_tolerance=1e-12,
                   accuracy_windows=[(0.0, 1.2, 1e-10)])
    np.testing.assert_allclose(windowed.state, reference.state, rtol=0, atol=1e-12)
    loose = run(ToyBall(), accuracy=1e-5)
    outside = run(ToyBall(), accuracy=1e-5, accuracy_windows=[(5.0, 6.0, 1e-10)])
    np.testing.assert_array_equal(outside.state, loose.state)


@pytest.mark.parametrize("windows, message", [([(0.0, 1.0)], r"accuracy_windows\[0\] must be"),
                                              (["abc"], r"accuracy_windows\[0\] must be"),
                                              ([(0.5, 0.2, 1e-8)], "must end after it starts"),
                                              ([(0.0, 1.0, 0.0)], r"\[0\] accuracy"),
                                              ([(-1.0, 1.0, 1e-8)], r"\[0\] start"),
                                              ([(0.0, "1", 1e-8)], r"\[0\] end")])
def test_bad_accuracy_windows_are_rejected(windows, message):
    ball = ToyBall()
    with pytest.raises(ValueError, match=message):
        simulate_hybrid(ball, ball, 1.0, accuracy_windows=windows)
