"""The rig loop in simulation: camera, motor, EKF, both tasks through the loop, robustness."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, ZeroOrderHold

from drake_hoop.hoop.rig.camera import Camera, psi_noise_std
from drake_hoop.hoop.rig.estimation import DelayCompensatedEKF
from drake_hoop.hoop.rig.rolling_model import rolling_step
from drake_hoop.hoop.rig.motor import DEFAULT_MOTOR_TIME_CONSTANT, Motor, SpeedCommandIntegrator
from drake_hoop.hoop import LOOP, THROW
from drake_hoop.hoop.model.params import Hoop, HoopParams, rolling_coefficients
from drake_hoop.hoop.model.plant import HoopPlant, Mode
from drake_hoop.hoop.model.simulate import FunctionSource
from drake_hoop.hybrid import simulate_hybrid

T = 0.02
SIGMA_OUTER = psi_noise_std(HoopParams().Ro - HoopParams().Rb)


# -- camera -------------------------------------------------------------------------------------------
def _camera_run(camera, x0=(0.0, 0.0, 1.0, -2.0), t_final=0.5):
    """The plant swinging freely (u = 0) filmed by ``camera``; returns the trajectory."""
    builder = DiagramBuilder()
    plant = builder.AddSystem(HoopPlant())
    builder.AddSystem(camera)
    zero = builder.AddSystem(ConstantVectorSource([0.0]))
    builder.Connect(zero.get_output_port(), plant.get_input_port())
    builder.Connect(plant.GetOutputPort("state"), camera.GetInputPort("state"))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant.set_initial_state(plant.GetMyMutableContextFromRoot(context), x0)
    signals = {n: camera.GetOutputPort(n) for n in ("psi_measured", "frame_valid", "frame_time",
                                                     "r_measured")}
    return simulate_hybrid(diagram, plant, t_final, context=context, signals=signals)


@pytest.mark.parametrize("latency", [0, 1, 2, 3])
def test_camera_delivers_the_frame_taken_latency_periods_earlier(latency):
    trajectory = _camera_run(Camera(latency_periods=latency, pixel_noise=0.0))
    t = trajectory.t
    inside = (t % T > 2e-3) & (t % T < T - 2e-3)  # away from the tick instants
    frame_time = trajectory.signals["frame_time"][inside, 0]
    expected = (np.floor(t[inside] / T + 1e-6) - latency) * T
    np.testing.assert_allclose(frame_time, expected, atol=1e-9)
    valid = trajectory.signals["frame_valid"][inside, 0]
    assert np.all(valid[frame_time < 0] == 0) and np.all(valid[frame_time >= 0] == 1)
    psi_then = np.interp(frame_time[frame_time >= 0], t, trajectory.column("psi"))
    np.testing.assert_allclose(trajectory.signals["psi_measured"][inside, 0][frame_time >= 0],
                               psi_then, atol=1e-6)


def test_camera_noise_matches_the_stated_pixel_noise_and_is_seeded():
    camera = Camera(seed=3)
    errors = np.array([camera.measure(k, 0.7, 0.0881)[1] - 0.7 for k in range(4000)])
    assert camera.psi_std(0.0881) == pytest.approx(0.4e-3 / 0.0881)
    assert np.std(errors) == pytest.approx(camera.psi_std(0.0881), rel=0.05)
    assert abs(np.mean(errors)) < 0.1 * camera.psi_std(0.0881)
    again = np.array([Camera(seed=3).measure(k, 0.7, 0.0881)[1] - 0.7 for k in range(10)])
    np.testing.assert_array_equal(errors[:10], again)
    other = np.array([Camera(seed=4).measure(k, 0.7, 0.0881)[1] - 0.7 for k in range(10)])
    assert not np.allclose(errors[:10], other)


def test_camera_dropouts_and_outliers_at_their_probabilities():
    camera = Camera(dropout_probability=0.05, outlier_probability=0.02, seed=1)
    frames = np.array([camera.measure(k, 0.0, 0.0881) for k in range(20000)])
    valid = frames[:, 3] > 0.5
    assert np.mean(~valid) == pytest.approx(0.05, abs=0.006)
    outliers = np.abs(frames[valid, 1]) > 0.1
    assert np.mean(outliers) == pytest.approx(0.02, abs=0.004)


@pytest.mark.parametrize("kwargs, word", [
    ({"period": 0.0}, "period"), ({"latency_periods": -1}, "latency_periods"),
    ({"latency_periods": 1.5}, "latency_periods"), ({"dropout_probability": 1.0}, "dropout"),
    ({"outlier_probability": -0.1}, "outlier"), ({"pixel_noise": -1.0}, "pixel_noise"),
    ({"seed": -2}, "seed"),
])
def test_camera_rejects_bad_settings(kwargs, word):
    with pytest.raises(ValueError, match=word):
        Camera(**kwargs)


# -- motor --------------------------------------------------------------------------------------------
def _motor_response(command, time_constant=0.01, max_acceleration=300.0, t=0.01):
    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantVectorSource([command]))
    motor = builder.AddSystem(Motor(time_constant, max_acceleration))
    builder.Connect(source.get_output_port(), motor.GetInputPort("speed_command"))
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(t)
    context = motor.GetMyContextFromRoot(simulator.get_context())
    return motor.GetOutputPort("speed").Eval(context)[0]


@pytest.mark.parametrize("time_constant", [0.005, 0.01, 0.03])
def test_motor_is_a_first_order_lag(time_constant):
    speed = _motor_response(1.0, time_constant, 1e6, t=time_constant)
    assert speed == pytest.approx(1 - math.exp(-1), rel=1e-3)


def test_motor_respects_its_acceleration_limit():
    # 100 rad/s demanded: the lag alone would give 100 / 0.01 = 1e4 rad/s^2; the limit is 300.
    assert _motor_response(100.0, 0.01, 300.0, t=0.05) == pytest.approx(300.0 * 0.05, rel=1e-3)


def test_speed_command_integrator_integrates_u():
    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantVectorSource([40.0]))
    integrator = builder.AddSystem(SpeedCommandIntegrator(initial_speed=1.0))
    builder.Connect(source.get_output_port(), integrator.GetInputPort("hoop_acceleration"))
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(0.25)
    context = integrator.GetMyContextFromRoot(simulator.get_context())
    assert integrator.GetOutputPort("speed_command").Eval(context)[0] == pytest.approx(11.0)


@pytest.mark.parametrize("kwargs", [{"time_constant": 0.0}, {"max_acceleration": -1.0},
                                    {"initial_speed": float("nan")}])
def test_motor_rejects_bad_settings(kwargs):
    with pytest.raises(ValueError):
        Motor(**kwargs)


# -- EKF ----------------------------------------------------------------------------------------------
def test_ekf_jacobian_is_the_autodiff_linearisation_of_the_rolling_model():
    coeffs = rolling_coefficients(HoopParams(), Hoop.OUTER)
    x, u, h = np.array([0.3, 1.0, 2.0, -4.0]), 20.0, 1e-3
    _, P = rolling_step(x, u, coeffs, h, 1, np.eye(4))
    F = np.empty((4, 4))
    for i in range(4):
        dx = np.zeros(4)
        dx[i] = 1e-6
        plus, _ = rolling_step(x + dx, u, coeffs, h, 1)
        minus, _ = rolling_step(x - dx, u, coeffs, h, 1)
        F[:, i] = (plus - minus) / 2e-6
    np.testing.assert_allclose(P, F @ F.T, atol=1e-8)


def _open_loop_ekf(latency=2, compensate=True, u_amplitude=20.0, seed=1, outliers=0.0,
                   t_final=3.0, motor=None, motor_time_constant=None):
    """Rolling plant under an open-loop held input, camera, EKF; errors at the ticks.

    ``motor``: drive the plant through the speed command and this `Motor` (speed mode) instead
    of applying u directly; ``motor_time_constant``: the EKF's motor model.
    """
    builder = DiagramBuilder()
    plant = builder.AddSystem(HoopPlant())
    camera = builder.AddSystem(Camera(latency_periods=latency, seed=seed,
                                      outlier_probability=outliers))
    ekf = builder.AddSystem(DelayCompensatedEKF(latency_periods=latency,
                                                compensate_delay=compensate,
                                                motor_time_constant=motor_time_constant))
    source = builder.AddSystem(FunctionSource(lambda t: [u_amplitude * math.sin(2 * math.pi * t)]))
    hold = builder.AddSystem(ZeroOrderHold(T, 1))
    builder.Connect(source.get_output_port(), hold.get_input_port())
    if motor is None:
        builder.Connect(hold.get_output_port(), plant.get_input_port())
    else:
        integrator = builder.AddSystem(SpeedCommandIntegrator())
        builder.AddSystem(motor)
        builder.Connect(hold.get_output_port(), integrator.GetInputPort("hoop_acceleration"))
        builder.Connect(integrator.GetOutputPort("speed_command"),
                        motor.GetInputPort("speed_command"))
        builder.Connect(motor.GetOutputPort("hoop_acceleration"), plant.get_input_port())
    builder.Connect(hold.get_output_port(), ekf.GetInputPort("hoop_acceleration"))
    builder.Connect(plant.GetOutputPort("state"), camera.GetInputPort("state"))
    for name in ("psi_measured", "r_measured", "frame_valid"):
        builder.Connect(camera.GetOutputPort(name), ekf.GetInputPort(name))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant.set_initial_state(plant.GetMyMutableContextFromRoot(context), [0, 0, 0.8, 0.0])
    ekf.set_initial_estimate(ekf.GetMyMutableContextFromRoot(context), [0, 0, 0.75, 0.0])
    trajectory = simulate_hybrid(diagram, plant, t_final, context=context, accuracy=1e-6, signals={
        "x_hat": ekf.GetOutputPort("state_estimate"),
        "x_delayed": ekf.GetOutputPort("delayed_estimate"),
        "counts": ekf.GetOutputPort("frame_counts")})
    ticks = np.arange(int(0.2 / T), int(t_final / T) - 1)
    after = ticks * T + 0.5 * T  # mid-period: the outputs hold tick k's result
    psi = trajectory.column("psi")
    lag = ekf.lag
    delayed = np.interp(after, trajectory.t, trajectory.signals["x_delayed"][:, 2]) - \
        np.interp((ticks - lag) * T, trajectory.t, psi)
    now = np.interp(after, trajectory.t, trajectory.signals["x_hat"][:, 2]) - \
        np.interp(ticks * T, trajectory.t, psi)
    return delayed, now, trajectory


def test_ekf_psi_error_stays_under_three_sigma_on_the_rolling_model():
    delayed, now, trajectory = _open_loop_ekf()
    assert set(trajectory.mode) == {Mode.OUTER}
    assert np.max(np.abs(delayed)) < 3 * SIGMA_OUTER
    assert np.sqrt(np.mean(delayed**2)) < SIGMA_OUTER  # the filter averages the noise down
    # The compensated estimate carries the Euler error of (33)-(34) but stays within ~10 sigma.
    assert np.max(np.abs(now)) < 10 * SIGMA_OUTER


@pytest.mark.slow
def test_ekf_delay_compensation_beats_treating_frames_as_current():
    _, with_comp, _ = _open_loop_ekf(compensate=True)
    _, without, _ = _open_loop_ekf(compensate=False)
    rms = lambda e: float(np.sqrt(np.mean(e**2)))  # noqa: E731
    assert rms(with_comp) < 0.25 * rms(without)


def test_ekf_gate_rejects_outliers_and_keeps_tracking():
    delayed, _, trajectory = _open_loop_ekf(outliers=0.1, seed=5)
    used, missing, rejected, _ = trajectory.signals["counts"][-1]
    assert rejected >= 8  # about 15 outliers in 150 frames, most far outside the gate
    assert np.max(np.abs(delayed)) < 6 * SIGMA_OUTER


def test_ekf_tracks_through_flights_and_landings():
    # A violent open-loop input throws the ball off the outer hoop and onto the inner one.
    delayed, _, trajectory = _open_loop_ekf(u_amplitude=60.0)
    assert {Mode.FREE, Mode.INNER} <= set(trajectory.mode)
    assert trajectory.signals["counts"][-1][3] > 5  # flight frames were used
    assert np.sqrt(np.mean(delayed**2)) < 2 * SIGMA_OUTER


@pytest.mark.slow
def test_ekf_motor_model_predicts_the_lagging_hoop_speed():
    # The plant driven through the speed-mode motor (tau = 10 ms) with the ball thrown onto the
    # inner hoop: integrating u (the paper) puts theta_dot up to u tau = 0.6 rad/s ahead of the
    # hoop; the motor model predicts the hoop's speed from the commands sent, up to the
    # integrator's accuracy.
    errors = {}
    for model in (None, DEFAULT_MOTOR_TIME_CONSTANT):
        _, _, trajectory = _open_loop_ekf(u_amplitude=60.0, motor=Motor(),
                                          motor_time_constant=model)
        assert {Mode.FREE, Mode.INNER} <= set(trajectory.mode)
        ticks = np.arange(int(0.2 / T), int(3.0 / T) - 1)
        estimate = np.interp(ticks * T + 0.5 * T, trajectory.t, trajectory.signals["x_hat"][:, 1])
        errors[model] = np.max(np.abs(
            estimate - np.interp(ticks * T, trajectory.t, trajectory.column("theta_dot"))))
    assert errors[None] > 0.4
    assert errors[DEFAULT_MOTOR_TIME_CONSTANT] < 1e-5


def test_ekf_motor_model_helpers_off_and_on():
    ekf = DelayCompensatedEKF()
    assert ekf.motor_time_constant is None
    assert ekf.hoop_accelerations(20.0, 0.3, T, 10) == 20.0
    assert ekf.speed_lag_after(0.3, 20.0, T) == 0.0
    lagged = DelayCompensatedEKF(motor_time_constant=0.01)
    accelerations = lagged.hoop_accelerations(20.0, 0.3, T, 10)
    theta_dot = lagged.hoop_motion(0.0, 1.0, 20.0, 0.3, T)[1]
    assert T * np.mean(accelerations) == pytest.approx(theta_dot - 1.0, rel=1e-12)
    # The lag relaxes to u tau, and the speed gained is u T minus the lag's growth.
    assert lagged.speed_lag_after(0.3, 20.0, 1.0) == pytest.approx(0.2)
    assert theta_dot - 1.0 == pytest.approx(
        20.0 * T - (lagged.speed_lag_after(0.3, 20.0, T) - 0.3), rel=1e-12)


@pytest.mark.parametrize("kwargs, word", [
    ({"flight_model": "guess"}, "flight_model"), ({"latency_periods": -1}, "latency_periods"),
    ({"gate": 0.0}, "gate"), ({"filter_substeps": 0}, "filter_substeps"),
    ({"initial_state": [0, 0, 0]}, "initial_state"), ({"process_noise": -1}, "process_noise"),
    ({"motor_time_constant": 0.0}, "motor_time_constant"),
])
def test_ekf_rejects_bad_settings(kwargs, word):
    with pytest.raises(ValueError, match=word):
        DelayCompensatedEKF(**kwargs)


# -- the full loop --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def loop_plan():
    from drake_hoop.hoop.planning.plans import plan_loop

    return plan_loop()


@pytest.fixture(scope="module")
def task1_runs(loop_plan):
    from drake_hoop.hoop.rig import RigConfig, run_rig

    return {comp: run_rig(LOOP, loop_plan, RigConfig(compensate_delay=comp, seed=0))
            for comp in (True, False)}


@pytest.mark.slow
def test_task1_through_the_full_loop_completes_the_loop(task1_runs):
    trajectory, summary = task1_runs[True]
    assert summary["success"], summary["failure_reason"]
    assert summary["task_summary"]["completed_loop"]
    assert set(trajectory.mode) == {Mode.OUTER}
    estimation = summary["estimation"]
    assert estimation["sigma_psi"] == pytest.approx(SIGMA_OUTER)
    # The filtered psi (the frame's time) stays under 3 noise sigma after the first 0.2 s.
    assert estimation["delayed"]["max_sigma"] < 3.0
    assert summary["frames"]["used"] > 150 and summary["latency_s"] == pytest.approx(0.04)
    # The plant got the motor's lagged, limited acceleration, not the command.
    u_cmd, u_motor = trajectory.signals["u_command"][:, 0], trajectory.signals["u_motor"][:, 0]
    assert np.max(np.abs(u_motor)) <= summary["motor"]["max_acceleration"] + 1e-9
    assert np.max(np.abs(u_cmd - u_motor)) > 1.0


def test_turning_compensation_off_makes_tracking_worse(task1_runs):
    on, off = task1_runs[True][1], task1_runs[False][1]
    assert off["tracking"]["psi_rms"] > 1.3 * on["tracking"]["psi_rms"]
    assert off["estimation"]["compensated"]["rms"] > 3 * on["estimation"]["compensated"]["rms"]


def test_build_rig_diagram_names_its_blocks_and_calls_the_hook(loop_plan):
    from drake_hoop.hoop.rig import RigConfig, build_rig_diagram

    seen = {}
    diagram, parts = build_rig_diagram(LOOP, loop_plan,
                                            builder_hook=lambda b, p: seen.update(p))
    for name in ("plant", "camera", "ekf", "controller", "speed_command", "motor"):
        assert name in seen and name in parts
    dot = diagram.GetGraphvizString(max_depth=1)
    for name in ("camera", "ekf", "controller", "speed_command", "motor", "hoop"):
        assert name in dot
    # The EKF's motor model is the motor's own time constant (one setting), or off.
    config = RigConfig(motor_time_constant=0.02)
    _, parts = build_rig_diagram(LOOP, loop_plan, config)
    assert parts["ekf"].motor_time_constant == parts["motor"].time_constant == 0.02
    _, parts = build_rig_diagram(LOOP, loop_plan,
                                      config.replace(estimator_motor_model=False))
    assert parts["ekf"].motor_time_constant is None
    with pytest.raises(ValueError, match="task"):
        build_rig_diagram("task3", loop_plan)


@pytest.mark.slow
def test_without_compensation_the_loop_fails_at_80_ms_where_the_compensated_one_succeeds(
        loop_plan):
    # Seed 0, latencies 40 to 120 ms: uncompensated, the default loop completes at 40 ms
    # (tracking 17 times worse) and leaves the hoop from 60 ms on; compensated it completes.
    from drake_hoop.hoop.rig import RigConfig, run_rig

    on, off = (run_rig(LOOP, loop_plan, RigConfig(latency_periods=4, seed=0,
                                                           compensate_delay=comp))[1]
               for comp in (True, False))
    assert on["success"], on["failure_reason"]
    assert not off["success"] and "left the outer hoop" in off["failure_reason"]


def test_balancing_probe_on_the_inner_hoop_through_the_loop(loop_plan):
    from drake_hoop.hoop import make_balance_controller
    from drake_hoop.hoop.control.loops import balance_outcome
    from drake_hoop.hoop.rig import RigConfig, run_rig

    _, summary = run_rig(
        THROW, loop_plan, RigConfig(), x0=[0.0, 0.0, math.pi + 0.05, 0.0], t_final=2.0,
        controller=make_balance_controller(HoopParams(), period=T), success=balance_outcome,
        initial_mode=Mode.INNER)
    assert summary["success"], summary["failure_reason"]


# -- robustness ---------------------------------------------------------------------------------------
def test_perturbations_are_seeded_and_within_five_percent():
    from drake_hoop.hoop.rig import draw_perturbation

    draws = [draw_perturbation(7, i) for i in range(50)]
    assert draws == [draw_perturbation(7, i) for i in range(50)]
    assert draws != [draw_perturbation(8, i) for i in range(50)]
    factors = np.array([[d["I_factor"], d["b_factor"], d["Rb_factor"]] for d in draws])
    assert np.all(np.abs(factors - 1) <= 0.05) and np.max(np.abs(factors - 1)) > 0.04
    assert all(d["dropout_probability"] == 0.05 for d in draws)


@pytest.mark.slow
def test_robustness_runs_trials_in_processes_and_reports_each(loop_plan):
    from drake_hoop.campaign import robustness

    reported = []
    result = robustness(LOOP, trials=4, seed=1, processes=2, plan=loop_plan,
                        on_trial=reported.append)
    assert result["trials"] == 4 and len(result["outcomes"]) == 4
    assert result["success_rate"] == result["successes"] / 4
    assert result["success_rate"] >= 0.75
    assert [o["perturbation"]["trial"] for o in result["outcomes"]] == [0, 1, 2, 3]
    assert all(o["frames_dropped"] > 0 for o in result["outcomes"] if o["success"])
    # on_trial saw every trial's row once, as each finished.
    assert sorted(row["trial"] for row in reported) == [0, 1, 2, 3]
    assert sum(row["success"] for row in reported) == result["successes"]


@pytest.mark.parametrize("kwargs, word", [({"trials": 0}, "trials"), ({"seed": -1}, "seed"),
                                          ({"processes": 0}, "processes"),
                                          ({"mismatch": 1.5}, "mismatch")])
def test_robustness_rejects_bad_arguments(kwargs, word):
    from drake_hoop.campaign import robustness

    with pytest.raises(ValueError, match=word):
        robustness(LOOP, **kwargs)
    with pytest.raises(ValueError, match="task"):
        robustness("task9")


@pytest.mark.slow
def test_robustness_command_writes_the_json(tmp_path):
    from drake_hoop.app.cli import main

    code = main(["robustness", "task1", "--trials", "1", "--seed", "2", "--processes", "1",
                 "--param-spread", "0.1", "--speed-command", "euler", "--max-hoop-speed", "108",
                 "--round-pixels", "--lost-ball-frames", "10", "--out", str(tmp_path)])
    assert code == 0
    data = json.loads((tmp_path / "robustness.json").read_text())
    assert data["trials"] == 1 and 0.0 <= data["success_rate"] <= 1.0
    low, high = data["ci95"]
    assert 0.0 <= low <= data["success_rate"] <= high <= 1.0
    assert data["param_spread"] == 0.1
    config = data["config"]
    assert (config["speed_command"], config["max_hoop_speed"], config["round_pixels"],
            config["lost_ball_frames"]) == ("euler", 108.0, True, 10)
    outcome = data["outcomes"][0]
    assert {"success", "failure_reason", "perturbation"} <= set(outcome)
    assert outcome["perturbation"]["trial"] == 0
    assert abs(outcome["perturbation"]["c_o_factor"] - 1) <= 0.1


@pytest.mark.parametrize("option", [["--speed-command", "rk4"], ["--max-hoop-speed", "fast"],
                                    ["--param-spread", "0.9"], ["--lost-ball-frames", "0"]])
def test_robustness_command_rejects_bad_rig_options(option, capsys):
    from drake_hoop.app.cli import main

    with pytest.raises(SystemExit) as exit_:
        main(["robustness", "task1", *option])
    assert exit_.value.code == 2 and option[0] in capsys.readouterr().err


# -- Task 2 -------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def throw_plan():
    from drake_hoop.hoop.planning.plans import plan_throw

    return plan_throw()


def test_task2_through_the_full_loop_lands_and_balances_at_40_ms(throw_plan):
    from drake_hoop.hoop.rig import RigConfig, run_rig

    trajectory, summary = run_rig(THROW, throw_plan, RigConfig())
    assert summary["success"], summary["failure_reason"]
    task = summary["task_summary"]
    assert task["landed"] and task["stayed_on_inner"]
    assert abs(task["landing_psi"] - math.pi) < 0.2
    assert abs((trajectory.column("psi")[-1] - math.pi + math.pi) % (2 * math.pi) - math.pi) < 0.1
    # The supervisor switched on the *estimated* mode: the estimate saw all three modes.
    assert {1, 2, 3} <= set(np.round(trajectory.signals["mode_hat"][:, 0]).astype(int))


@pytest.mark.slow
def test_task2_through_the_full_loop_at_100_ms_lands_always_and_balances_for_half_the_seeds(
        throw_plan):
    # The outcome at one latency depends on the camera's noise draw, so it is a rate over four
    # seeds: at 100 ms every throw lands on the inner hoop and at least two of four balance (the
    # balancing at 50 Hz is the limit there, not the throw).
    from drake_hoop.hoop.rig import RigConfig, run_rig

    outcomes = [run_rig(THROW, throw_plan, RigConfig(latency_periods=5, seed=seed))[1]
                for seed in range(4)]
    reasons = [s["failure_reason"] for s in outcomes]
    assert all(s["task_summary"]["landed"] for s in outcomes), reasons
    assert sum(s["success"] for s in outcomes) >= 2, reasons


@pytest.mark.slow
def test_task2_at_the_plans_u_max_lands_and_with_the_motor_model_balances(throw_plan):
    # Rates over three camera seeds at 40 ms with the controllers saturated at the plan's
    # 100 rad/s^2: with the paper's estimator (theta_dot the integral of u) the ball still lands
    # on the inner hoop in at least two; with the EKF's motor model it also balances in at least
    # two.
    from drake_hoop.hoop.rig import RigConfig, run_rig

    def runs(motor_model):
        return [run_rig(THROW, throw_plan, RigConfig(
            seed=seed, controller_u_max=100.0, estimator_motor_model=motor_model))[1]
            for seed in range(3)]

    assert sum(s["task_summary"]["landed"] for s in runs(False)) >= 2
    with_model = runs(True)
    assert sum(s["success"] for s in with_model) >= 2, [s["failure_reason"] for s in with_model]


@pytest.mark.slow
@pytest.mark.parametrize("motor_model", [False, True])
def test_task2_lands_near_the_top_with_or_without_the_ekf_motor_model(throw_plan, motor_model):
    # Rates over three camera seeds at 40 ms: with or without the EKF's motor model every throw
    # lands, on average within 0.1 rad of the top of the inner hoop; with the model at least two
    # of three also balance (without it the landing rate is off by the motor's lag and most fall
    # off).
    from drake_hoop.hoop.rig import RigConfig, run_rig

    outcomes = [run_rig(THROW, throw_plan, RigConfig(
        seed=seed, estimator_motor_model=motor_model))[1] for seed in range(3)]
    reasons = [s["failure_reason"] for s in outcomes]
    assert all(s["task_summary"]["landed"] for s in outcomes), reasons
    if motor_model:
        assert sum(s["success"] for s in outcomes) >= 2, reasons
    errors = [abs(s["task_summary"]["landing_psi"] - math.pi) for s in outcomes
              if s["task_summary"].get("landing_psi") is not None]
    assert len(errors) >= 2 and np.mean(errors) < 0.1, errors


def test_run_task_rig_writes_the_png_and_returns_the_block(throw_plan, tmp_path):
    from types import SimpleNamespace

    from drake_hoop.app.tasks import run_task_rig

    block = run_task_rig("task2", throw_plan, SimpleNamespace(seed=3), tmp_path)
    assert (tmp_path / "task2_hardware.png").stat().st_size > 10_000
    for key in ("success", "estimation", "frames", "latency_s", "motor", "camera"):
        assert key in block
    assert block["motor"] == {"time_constant_s": 0.01, "max_acceleration": 300.0}
    json.dumps(block)  # JSON-ready


# -- rig options ----------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, word", [
    ({"compensate_delay": "no"}, "compensate_delay"), ({"compensate_delay": 1}, "compensate_delay"),
    ({"estimator_motor_model": "yes"}, "estimator_motor_model"),
    ({"round_pixels": "True"}, "round_pixels"), ({"landing_speed_match": 0}, "landing_speed_match"),
    ({"speed_command": "rk4"}, "speed_command"), ({"speed_command": None}, "speed_command"),
    ({"max_hoop_speed": 0.0}, "max_hoop_speed"), ({"max_hoop_speed": "108"}, "max_hoop_speed"),
    ({"max_hoop_speed": float("inf")}, "max_hoop_speed"),
    ({"lost_ball_frames": 0}, "lost_ball_frames"), ({"lost_ball_frames": 2.5}, "lost_ball_frames"),
    ({"lost_ball_frames": True}, "lost_ball_frames"),
    ({"camera_blackout": (0.5, 0.2)}, "camera_blackout"),
    ({"camera_blackout": (-1.0, 1.0)}, "camera_blackout"),
    ({"camera_blackout": "0.5"}, "camera_blackout"), ({"camera_blackout": (0.1,)}, "camera_blackout"),
    ({"latency_periods": 1.5}, "latency_periods"), ({"plant_params": "identified"}, "plant_params"),
    ({"capture_gain": -1.0}, "capture_gain"),
])
def test_rig_config_rejects_bad_settings_naming_them(kwargs, word):
    from drake_hoop.hoop.rig import RigConfig

    with pytest.raises(ValueError, match=word):
        RigConfig(**kwargs)


def test_rig_config_keeps_valid_settings_and_describes_them():
    from drake_hoop.hoop.rig import RigConfig

    config = RigConfig(latency_periods=0, speed_command="euler", max_hoop_speed=108,
                            round_pixels=True, lost_ball_frames=5, camera_blackout=[0.5, 1.0])
    assert config.latency_periods == 0 and config.max_hoop_speed == 108.0
    assert config.camera_blackout == (0.5, 1.0)
    described = config.describe()
    for key in ("speed_command", "max_hoop_speed", "round_pixels", "lost_ball_frames",
                "camera_blackout", "landing_speed_match"):
        assert key in described
    json.dumps(described)


def test_a_wrong_object_as_config_is_a_value_error(loop_plan):
    from drake_hoop.hoop.rig import build_rig_diagram, run_rig

    for call in (build_rig_diagram, run_rig):
        with pytest.raises(ValueError, match="config must be a RigConfig"):
            call(LOOP, loop_plan, {"latency_periods": 2})


def test_latency_zero_from_the_command_line_stays_zero():
    from types import SimpleNamespace

    from drake_hoop.app.tasks import rig_config_from_args

    assert rig_config_from_args(SimpleNamespace(latency_periods=0)).latency_periods == 0
    assert rig_config_from_args(SimpleNamespace()).latency_periods == 2
    with pytest.raises(ValueError, match="latency_periods"):
        rig_config_from_args(SimpleNamespace(latency_periods="2"))


def _speed_commands(u, t_final, max_speed=None, samples=400):
    """(t, exact, euler): both speed commands driven by the constant ``u`` from rest."""
    from drake_hoop.hoop.rig.motor import make_speed_command

    out = {}
    for kind in ("exact", "euler"):
        builder = DiagramBuilder()
        source = builder.AddSystem(ConstantVectorSource([u]))
        command = builder.AddSystem(make_speed_command(kind, period=T, max_speed=max_speed))
        builder.Connect(source.get_output_port(), command.GetInputPort("hoop_acceleration"))
        simulator = Simulator(builder.Build())
        context = command.GetMyContextFromRoot(simulator.get_context())
        t = np.linspace(0.0, t_final, samples, endpoint=False) + 0.5 * t_final / samples
        values = []
        for ti in t:
            simulator.AdvanceTo(ti)
            values.append(command.GetOutputPort("speed_command").Eval(context)[0])
        out[kind] = np.array(values)
    return t, out["exact"], out["euler"]


def test_euler_staircase_lags_the_exact_integral_by_half_a_period():
    # Closed form for a constant u: exact = u t, Euler = u T floor(t / T); the mean gap over
    # whole periods is u T / 2, i.e. half a period of lag.
    t, exact, euler = _speed_commands(40.0, 0.4)
    np.testing.assert_allclose(exact, 40.0 * t, rtol=1e-6)
    np.testing.assert_allclose(euler, 40.0 * T * np.floor(t / T + 1e-9), atol=1e-9)
    assert np.mean(exact - euler) == pytest.approx(40.0 * T / 2, rel=0.02)
    assert np.all(exact >= euler - 1e-9)


@pytest.mark.parametrize("kind", ["exact", "euler"])
def test_the_speed_clip_holds(kind):
    t, exact, euler = _speed_commands(40.0, 0.5, max_speed=5.0)
    values = exact if kind == "exact" else euler
    assert np.max(values) <= 5.0 + 1e-9 and values[-1] == pytest.approx(5.0)
    t, exact, euler = _speed_commands(-40.0, 0.5, max_speed=5.0)
    values = exact if kind == "exact" else euler
    assert np.min(values) >= -5.0 - 1e-9


def test_round_pixels_puts_the_centroid_on_the_pixel_grid():
    # Closed form: with no noise the measured centre is the true one rounded to whole pixels,
    # so its image coordinates are multiples of the pixel size and within half a pixel of truth.
    size = 0.46e-3
    camera = Camera(pixel_noise=0.0, pixel_size=size, round_pixels=True)
    for k, psi in enumerate(np.linspace(-3.0, 9.0, 37)):
        _, psi_m, r_m, valid = camera.measure(k, psi, 0.0881)
        x, y = r_m * math.sin(psi_m), -r_m * math.cos(psi_m)
        for v in (x, y):
            assert abs(v / size - round(v / size)) < 1e-6
        assert abs(x - 0.0881 * math.sin(psi)) <= size / 2 + 1e-12
        assert abs(psi_m - psi) < 0.01 and valid == 1.0
    exact = Camera(pixel_noise=0.0, pixel_size=size)
    assert exact.measure(0, 0.3, 0.0881)[1] == pytest.approx(0.3)
    assert camera.measure(0, 0.3, 0.0881)[1] != pytest.approx(0.3, abs=1e-6)


def test_camera_blackout_invalidates_the_frames_in_its_window():
    camera = Camera(blackout=(0.1, 0.2))
    valid = [camera.measure(k, 0.0, 0.0881)[3] for k in range(15)]
    assert valid == [1.0] * 5 + [0.0] * 5 + [1.0] * 5


@pytest.fixture(scope="module")
def blackout_runs(loop_plan):
    from drake_hoop.hoop.rig import RigConfig, run_rig

    config = RigConfig(camera_blackout=(0.5, 10.0))
    return {n: run_rig(LOOP, loop_plan, config.replace(lost_ball_frames=n), t_final=1.2)
            for n in (None, 5)}


def test_blackout_with_lost_ball_frames_stops_the_motor_and_says_so(blackout_runs):
    trajectory, summary = blackout_runs[5]
    lost = summary["lost_ball"]
    # Frames from 0.5 s on are black and arrive 2 periods late; the fifth in a row at 0.62 s.
    assert lost["motor_stopped"] and lost["stop_time"] == pytest.approx(0.62, abs=1e-6)
    assert "motor stopped" in summary["failure_reason"] and not summary["success"]
    speed = trajectory.signals["speed_command"][:, 0]
    after = trajectory.t > lost["stop_time"] + 0.2
    assert np.max(np.abs(trajectory.column("theta_dot")[after])) < 1e-6
    assert np.all(trajectory.signals["motor_stopped"][after, 0] == 1.0)
    assert np.max(np.abs(speed)) > 1.0  # the integrator's own command kept going
    free = blackout_runs[None][1]["lost_ball"]
    assert not free["motor_stopped"] and free["stop_time"] is None


def test_a_noiseless_camera_gives_no_infinity_in_the_summary(loop_plan):
    from drake_hoop.hoop.rig import RigConfig, run_rig

    _, summary = run_rig(LOOP, loop_plan, RigConfig(pixel_noise=0.0), t_final=0.6)
    text = json.dumps(summary, allow_nan=False)
    assert summary["estimation"]["delayed"]["rms_sigma"] is None and "Infinity" not in text


# -- Task 2's landing ------------------------------------------------------------------------------
def test_predict_touchdown_of_a_drop_onto_the_inner_hoop_is_the_free_fall_time():
    # Closed form: a ball at rest 20 mm above the top of the inner hoop (x down) falls
    # x = x0 + g t^2 / 2 and touches it at t = sqrt(2 h / g), psi = pi, polar rate 0.
    from drake_hoop.hoop.rig.landing import predict_touchdown

    params = HoopParams()
    rho = params.Ri + params.Rb
    t, psi, rate = predict_touchdown([-(rho + 0.02), 0.0, 0.0, 0.0, 0.0], params)
    assert t == pytest.approx(math.sqrt(2 * 0.02 / params.g), rel=1e-6)
    assert abs(abs(psi) - math.pi) < 1e-9 and rate == pytest.approx(0.0, abs=1e-9)
    assert predict_touchdown([0.0, 0.0, 0.0, 0.0, 0.0], params) is None  # inside already
    assert predict_touchdown([-0.3, 0.5, 0.0, 5.0, 0.0], params) is None  # flies past


def test_landing_speed_matcher_sets_the_touchdown_speed_for_the_wanted_rate():
    # The reset (20) is psi_dot+ = psi_dot- + theta_dot - s phi_dot / k: the matcher's
    # theta_dot* makes psi_dot+ the capture rate towards the top.
    from drake_hoop.hoop.model.dynamics import touchdown_psi_dot
    from drake_hoop.hoop.model.params import Hoop
    from drake_hoop.hoop.rig.landing import LandingSpeedMatcher, capture_rate, predict_touchdown

    params = HoopParams()
    inner = rolling_coefficients(params, Hoop.INNER)
    flight = [-0.07, 0.02, 0.1, -0.3, -60.0]
    for gain in (0.0, 1.0):
        matcher = LandingSpeedMatcher(params, capture_gain=gain)
        speed, t_land = matcher.touchdown_speed(flight)
        _, psi_land, rate = predict_touchdown(flight, params)
        landed = touchdown_psi_dot(rate, speed, flight[4], inner)
        wanted = -gain * capture_rate(params) * (psi_land % (2 * math.pi) - math.pi)
        assert landed == pytest.approx(wanted, abs=1e-9) and t_land > 0


def test_perturbations_draw_c_o_within_the_spread():
    from drake_hoop.hoop.rig import RigConfig, draw_perturbation, perturbed_config
    from drake_hoop.hoop.model.params import Hoop

    draws = [draw_perturbation(3, i, mismatch=0.1) for i in range(40)]
    c_o = np.array([d["c_o_factor"] for d in draws])
    assert np.all(np.abs(c_o - 1) <= 0.1) and np.max(np.abs(c_o - 1)) > 0.08
    # The other draws are those of the I, b, Rb perturbation alone.
    assert draws[0]["camera_seed"] == draw_perturbation(3, 0, mismatch=0.1)["camera_seed"]
    model = HoopParams.identified()
    truth = perturbed_config(RigConfig(), model, draws[0]).plant_params
    assert truth.c_o == pytest.approx(model.c_o * draws[0]["c_o_factor"])
    nominal = HoopParams()
    truth = perturbed_config(RigConfig(), nominal, draws[1]).plant_params
    assert truth.c_o == pytest.approx(
        rolling_coefficients(nominal, Hoop.OUTER).c * draws[1]["c_o_factor"])


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2])
def test_task2_robustness_at_the_default_spread_over_seeds(throw_plan, seed):
    # A rate over 6 perturbed trials per seed (5 % spread of I, b, Rb, c_o, 5 % dropped
    # frames): at least 5 of 6 balance.
    from drake_hoop.campaign import robustness

    result = robustness(THROW, trials=6, seed=seed, processes=2, plan=throw_plan)
    assert result["successes"] >= 5, [o["failure_reason"] for o in result["outcomes"]]
    low, high = result["ci95"]
    assert low <= result["success_rate"] <= high


@pytest.mark.slow
@pytest.mark.parametrize("margin", [None, 1.0])
def test_figure_6_on_the_rig_the_feedforward_fails_and_the_tvlqr_completes(loop_plan, margin,
                                                                          tmp_path):
    # The identified rig as the true plant, motor lag and camera: the TVLQR completes the loop
    # and the planned input alone does not. With a guard margin of 1 m/s^2 the planned input
    # leaves the outer hoop (on the real rig at about 1.2 s); the default plan's margin keeps
    # the ball on the hoop, but without feedback it does not come to rest at the bottom.
    from types import SimpleNamespace

    from drake_hoop.app.tasks import run_rolling_rig
    from drake_hoop.hoop.planning.plans import plan_loop

    plan = loop_plan if margin is None else plan_loop(guard_margin=margin)
    blocks = run_rolling_rig("task1", plan, SimpleNamespace(seed=0), tmp_path)
    assert blocks["hardware"]["success"], blocks["hardware"]["failure_reason"]
    ff = blocks["feedforward_hardware"]
    assert not ff["success"]
    if margin is None:
        assert not ff["left_hoop"] and "did not come to rest" in ff["failure_reason"]
    else:
        assert ff["left_hoop"] and 0.8 < ff["left_hoop_time"] < plan.Tf
    assert {"completed_loop", "left_hoop", "left_hoop_time", "final_error"} <= set(ff)
    assert (tmp_path / "task1_feedforward_hardware.png").stat().st_size > 10_000
    json.dumps(blocks)


#: The rig's drive and camera as built: the 50 Hz forward-Euler staircase of the speed command,
#: the 108 rad/s speed clip and whole-pixel centroids.
RIG_AS_BUILT = {"speed_command": "euler", "max_hoop_speed": 108.0, "round_pixels": True}


@pytest.mark.slow
@pytest.mark.parametrize("seed, drive", [(1, {}), (2, RIG_AS_BUILT)])
def test_task1_robustness_at_a_ten_percent_spread_over_seeds(loop_plan, seed, drive):
    # A rate over 6 perturbed trials per seed (10 % spread of I, b, Rb, c_o, 5 % dropped frames;
    # the second with the rig's drive and camera as built): at least 5 of 6 go round and come
    # to rest at the bottom.
    from drake_hoop.campaign import robustness
    from drake_hoop.hoop.rig import RigConfig

    result = robustness(LOOP, trials=6, seed=seed, processes=2, plan=loop_plan,
                        config=RigConfig(**drive), mismatch=0.10)
    assert result["successes"] >= 5, [o["failure_reason"] for o in result["outcomes"]]
