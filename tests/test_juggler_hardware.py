"""Implementation layer: bounce detection, Savitzky-Golay estimate, PD against PID; system ID."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from drake_hoop.juggler import JugglerParams, identify, ramp_response, simulate_mocap
from drake_hoop.juggler.hardware import (BounceDetector, BounceSensor, PIDGains, PistonActuator,
                                         PistonPID, SavitzkyGolayVelocityEstimator)
from drake_hoop.juggler.sysid import format_table


class _ImpactSchedule(LeafSystem):
    """Test source of a plant-like ``impacts`` output: impacts at given times and speeds."""

    def __init__(self, times, speeds):
        super().__init__()
        self.times, self.speeds = np.asarray(times), np.asarray(speeds)
        self.DeclareVectorOutputPort("impacts", 3, self._calc)

    def _calc(self, context, output):
        t = context.get_time()
        past = np.flatnonzero(self.times <= t)
        if past.size == 0:
            output.SetFromVector([0, -1, 0])
        else:
            k = past[-1]
            output.SetFromVector([k + 1, self.times[k], self.speeds[k]])


@pytest.mark.parametrize("times, speeds, noise", [
    ([0.05, 0.25, 0.45, 0.65], [1.9, 1.2, 2.0, 1.0], 0.05),
    ([0.1, 0.21, 0.33], [0.5, 0.8, 3.0], 0.08),
    ([], [], 0.06),
])
def test_detector_counts_each_ringing_pattern_once_and_ignores_noise(times, speeds, noise):
    builder = DiagramBuilder()
    src = builder.AddSystem(_ImpactSchedule(times, speeds))
    sensor = builder.AddSystem(BounceSensor(noise=noise, seed=3))
    detector = builder.AddSystem(BounceDetector())
    builder.Connect(src.get_output_port(), sensor.get_input_port())
    builder.Connect(sensor.get_output_port(), detector.get_input_port())
    diagram = builder.Build()
    sim = Simulator(diagram)
    sim.AdvanceTo(0.8)
    ctx = detector.GetMyContextFromRoot(sim.get_context())
    assert detector.GetOutputPort("bounce_count").Eval(ctx)[0] == len(times)
    # Each impact's ringing leaves the thresholds several times (several spikes, one bounce counted).
    for t_imp, speed in zip(times, speeds):
        s = np.array([sensor.signal(t, t_imp, speed) for t in t_imp + np.arange(0, 0.03, 1e-3)])
        outside = np.concatenate([[0], (np.abs(s) > 0.3).astype(int)])
        assert np.sum(np.diff(outside) == 1) >= 3, (t_imp, speed)


@pytest.mark.parametrize("window, order", [(11, 2), (15, 2), (21, 3)])
def test_savitzky_golay_is_exact_on_polynomial_motion(window, order):
    sg = SavitzkyGolayVelocityEstimator(window=window, polyorder=order)
    t = np.arange(window) * sg.period
    pos = 0.002 + 0.3 * t - 2.0 * t**2
    assert sg.position_coeffs @ pos == pytest.approx(pos[-1], abs=1e-12)
    assert sg.velocity_coeffs @ pos == pytest.approx(0.3 - 4.0 * t[-1], abs=1e-9)


@pytest.mark.parametrize("window, order", [(11, 2), (15, 2), (21, 3)])
def test_savitzky_golay_system_is_exact_on_sampled_polynomial_motion(window, order):
    """Closed form: once the window is full, the filter's output after the sample at t_k is
    (x(t_k), x'(t_k)) of a motion x polynomial of degree <= polyorder."""
    coeffs = [0.002, 0.3, -2.0, 15.0][:order + 1]
    times = np.linspace(0.0, 0.1, 11)
    poly = np.polynomial.Polynomial(coeffs)
    # Cubic Hermite pieces with the exact slopes reproduce a polynomial of degree <= 3 exactly.
    motion = PiecewisePolynomial.CubicHermite(times, poly(times).reshape(1, -1),
                                              poly.deriv()(times).reshape(1, -1))
    builder = DiagramBuilder()
    source = builder.AddSystem(TrajectorySource(motion))
    sg = builder.AddSystem(SavitzkyGolayVelocityEstimator(window=window, polyorder=order))
    builder.Connect(source.get_output_port(), sg.GetInputPort("position"))
    simulator = Simulator(builder.Build())
    t_last = (window + 20) * sg.period
    simulator.AdvanceTo(t_last + 0.5 * sg.period)
    estimate = sg.GetOutputPort("piston_estimate").Eval(sg.GetMyContextFromRoot(
        simulator.get_context()))
    x = motion.value(t_last)[0, 0]
    v = motion.EvalDerivative(t_last, 1)[0, 0]
    assert estimate[0] == pytest.approx(x, abs=1e-9)
    assert estimate[1] == pytest.approx(v, abs=1e-6)


@pytest.mark.parametrize("enabled, feedforward, delay", [(True, True, 2e-3), (True, False, 0.0),
                                                         (False, True, 2e-3), (True, True, 5e-3)])
def test_pid_linear_system_is_its_sample_update(enabled, feedforward, delay):
    """The Drake `LinearSystem` the PID runs as makes the same step as `PistonPID.sample_update`
    (the law is linear, so A and B read off unit vectors reproduce it for any state and input)."""
    params = JugglerParams()
    pid = PistonPID(params, PistonActuator(params), PIDGains(kp=0.2, ki=4.0, kd=0.01, kv=0.1,
                                                              kvi=0.5, kvd=1e-4),
                    enabled=enabled, feedforward=feedforward, estimate_delay=delay)
    builder = DiagramBuilder()
    reference = builder.AddSystem(ConstantVectorSource([0.004, 0.3, -20.0]))
    estimate = builder.AddSystem(ConstantVectorSource([0.0035, 0.25]))
    builder.AddSystem(pid)
    builder.Connect(reference.get_output_port(), pid.GetInputPort("piston_reference"))
    builder.Connect(estimate.get_output_port(), pid.GetInputPort("piston_estimate"))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    law = pid.GetSubsystemByName("pid")
    law_context = law.GetMyMutableContextFromRoot(context)
    x = np.random.default_rng(7).normal(size=law_context.get_discrete_state_vector().size())
    law_context.SetDiscreteState(x)
    stepped = law.EvalUniquePeriodicDiscreteUpdate(law_context).get_vector().CopyToVector()
    expected = pid.sample_update(x, np.array([0.004, 0.3, -20.0, 0.0035, 0.25]))
    assert stepped == pytest.approx(expected, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("window, order", [(3, 3), (5, 0), (4.5, 2)])
def test_savitzky_golay_rejects_bad_settings(window, order):
    with pytest.raises(ValueError, match="window|polyorder"):
        SavitzkyGolayVelocityEstimator(window=window, polyorder=order)


@pytest.mark.slow
def test_external_pid_tracks_the_ramp_better_than_the_internal_pd():
    pd_only, pid = ramp_response(False), ramp_response(True)
    assert pid["max_position_error"] < 0.3 * pd_only["max_position_error"]
    assert pd_only["max_position_error"] > 1e-3  # figure 5: the built-in PD lags visibly
    both = np.concatenate([pd_only["x21"], pid["x21"]])
    assert np.all(np.abs(both) <= JugglerParams().x21_max)


# -- system identification ---------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("truth", [JugglerParams(), JugglerParams(a_fu=-0.5, a_fd=0.4, e=0.7)],
                         ids=["table_I", "other"])
def test_sysid_recovers_the_parameters_within_two_standard_errors(truth):
    """Rate over seeds: each estimate within two standard errors in at least 3 of 4 seeds (a
    two-sigma interval holds 95 % of the time)."""
    hits = {name: 0 for name in ("a_fu", "a_fd", "e")}
    seeds = (1, 2, 3, 4)
    for seed in seeds:
        result = identify(simulate_mocap(truth, drop_heights=(0.55, 0.45, 0.35), seed=seed))
        for name in hits:
            est = getattr(result, name)
            assert est["n"] >= 5
            assert 0 < est["normalised_residual"] < 0.1
            hits[name] += abs(est["mean"] - getattr(truth, name)) <= 2 * est["standard_error"]
    assert all(n >= len(seeds) - 1 for n in hits.values()), hits
    assert "Norm Res." in format_table(result)


def test_sysid_fits_are_exact_without_noise():
    truth = JugglerParams()
    result = identify(simulate_mocap(truth, drop_heights=(0.5,), noise=0.0))
    assert result.a_fu["mean"] == pytest.approx(truth.a_fu, abs=1e-6)
    assert result.a_fd["mean"] == pytest.approx(truth.a_fd, abs=1e-6)
    assert result.e["mean"] == pytest.approx(truth.e, abs=1e-6)


@pytest.mark.parametrize("kwargs, word", [(dict(drop_heights=(0.9,)), "drop height"),
                                          (dict(rate=-5), "rate"), (dict(noise=float("nan")), "noise"),
                                          (dict(drop_heights=()), "empty")])
def test_sysid_rejects_bad_settings(kwargs, word):
    with pytest.raises(ValueError, match=word):
        simulate_mocap(**kwargs)
