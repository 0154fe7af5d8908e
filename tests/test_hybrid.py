"""The shared hybrid record and simulation helper, on a toy bouncing ball with known answers."""

import math

import numpy as np
import pytest
from pydrake.systems.framework import (BasicVector, EventStatus, UnrestrictedUpdateEvent,
                                       WitnessFunctionDirection)

from drake_hoop.checks import check_finite_vector, check_positive
from drake_hoop.hybrid import HybridLeafSystem, HybridTrajectory, simulate_hybrid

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
        self.record_jump(context.get_time(), mode, 1 - mode, [h, v], [0.0, -E * v])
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


@pytest.mark.parametrize("max_step", [1e-3, 5e-3])
def test_samples_are_at_most_max_step_apart(max_step):
    record = run(ToyBall(), max_step=max_step)
    assert np.max(np.diff(record.t)) <= max_step * (1 + 1e-9)
    assert np.all(np.diff(record.t) >= 0)


def test_termination_is_reported_not_hidden():
    record = run(ToyBall(stop_after=2))
    assert record.termination is not None and "bounce 2" in record.termination
    assert record.t[-1] < 1.2 and len(record.events) == 2


def test_signals_are_sampled_with_the_state(tmp_path):
    ball = ToyBall()
    record = run(ball, signals={"out": ball.GetOutputPort("state")})
    assert record.signals["out"].shape == (len(record.t), 2)
    record.save_npz(tmp_path / "r.npz")
    back = HybridTrajectory.load_npz(tmp_path / "r.npz")
    np.testing.assert_array_equal(back.signals["out"], record.signals["out"])
    assert back.events == record.events


@pytest.mark.parametrize("kwargs, message", [(dict(t_final=-1.0), "t_final"),
                                             (dict(accuracy=0.0), "accuracy"),
                                             (dict(max_step=float("nan")), "max_step")])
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
