"""The rig's fidelity options: camera rounding and geometry, the drive's clip and u limit, drive
identification, the identified preset and the truth's spin model."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from drake_hoop.hoop import HoopParams, RigConfig
from drake_hoop.hoop.analysis.drive import identify_drive, simulate_drive_experiment
from drake_hoop.hoop.rig.camera import Camera, image_homography
from drake_hoop.hoop.rig.motor import EulerSpeedCommand, SpeedCommandIntegrator
from drake_hoop.hoop.rig.perturbation import draw_perturbation, perturbed_config

RIG_RADIUS = 0.0881
GEOMETRY = dict(pixel_size=0.4627e-3, image_size=(480.0, 480.0), hoop_centre_px=(239.24, 241.27),
                image_tilt=math.radians(0.47))


def _psi_errors(camera, psis):
    return np.array([camera.measure(i, p, RIG_RADIUS)[1] - p for i, p in enumerate(psis)])


def test_round_pixels_is_an_alias_of_pixel_rounding_round():
    psis = np.linspace(-3.0, 3.0, 301)
    alias = _psi_errors(Camera(pixel_noise=0.0, round_pixels=True), psis)
    named = _psi_errors(Camera(pixel_noise=0.0, pixel_rounding="round"), psis)
    assert np.array_equal(alias, named)
    with pytest.raises(ValueError, match="round_pixels=True means pixel_rounding='round'"):
        Camera(round_pixels=True, pixel_rounding="floor")
    with pytest.raises(ValueError, match="pixel_rounding must be one of"):
        Camera(pixel_rounding="ceil")


@pytest.mark.parametrize("geometry", [{}, GEOMETRY], ids=["plain", "rig-geometry"])
def test_floor_rounding_biases_the_centroid_by_half_a_pixel(geometry):
    # At psi = 0 (ball at the bottom) the image x axis is tangential: truncating x takes half a
    # pixel off on average, psi biased by about -0.5 px / r (closed form, to the tilt's share).
    camera = Camera(pixel_noise=1.0, pixel_rounding="floor", seed=3, **geometry)
    exact = Camera(pixel_noise=1.0, pixel_rounding="none", seed=3, **geometry)
    psis = np.zeros(4000)
    bias = np.mean(_psi_errors(camera, psis) - _psi_errors(exact, psis))
    expected = -0.5 * camera.pixel_size / RIG_RADIUS
    assert bias == pytest.approx(expected, rel=0.1)


def test_a_ball_outside_the_image_is_a_lost_frame():
    camera = Camera(pixel_noise=0.0, pixel_size=0.4627e-3, image_size=(100.0, 480.0))
    inside, outside = camera.measure(0, 0.0, RIG_RADIUS), camera.measure(1, math.pi / 2, RIG_RADIUS)
    assert inside[3] == 1.0 and outside[3] == 0.0


def test_a_wrong_calibration_moves_the_measured_angle():
    true = image_homography(GEOMETRY["pixel_size"], GEOMETRY["hoop_centre_px"],
                            GEOMETRY["image_tilt"])
    wrong = true.copy()
    wrong[0, 2] += 2.0  # the centre believed 2 px off along x
    exact = Camera(pixel_noise=0.0, **GEOMETRY)
    off = Camera(pixel_noise=0.0, calibration=wrong, **GEOMETRY)
    assert _psi_errors(exact, [0.0])[0] == pytest.approx(0.0, abs=1e-12)
    # at the bottom x is tangential (psi grows towards +x): a centre believed 2 px towards +x
    # puts the ball 2 px towards -x of it
    assert _psi_errors(off, [0.0])[0] == pytest.approx(-2 * 0.4627e-3 / RIG_RADIUS, rel=0.02)


def _speed_after(command, u, t):
    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantVectorSource([u]))
    block = builder.AddSystem(command)
    builder.Connect(source.get_output_port(0), block.GetInputPort("hoop_acceleration"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(t)
    context = block.GetMyContextFromRoot(simulator.get_context())
    return block.GetOutputPort("speed_command").Eval(context)[0]


@pytest.mark.parametrize("make", [lambda **kw: SpeedCommandIntegrator(**kw),
                                  lambda **kw: EulerSpeedCommand(0.02, **kw)],
                         ids=["exact", "euler"])
def test_the_output_clip_winds_up_and_the_state_clip_does_not(make):
    # 2 s at 100 rad/s^2 then clipped at 108: the command is 108 either way
    for clip in ("state", "output"):
        assert _speed_after(make(max_speed=108.0, speed_clip=clip), 100.0, 2.0) == 108.0
    # the u limit acts before the integral: 1 s of 500 rad/s^2 limited to 300 gives 300 rad/s
    # (the Euler staircase has taken 49 steps of 0.02 s at 1 s)
    limited = _speed_after(make(u_limit=300.0), 500.0, 1.0)
    assert limited == pytest.approx(300.0, rel=0.03)
    with pytest.raises(ValueError, match="speed_clip must be one of"):
        make(speed_clip="both")


def test_the_output_clip_holds_the_wound_up_integral():
    command = EulerSpeedCommand(0.02, max_speed=108.0, speed_clip="output")
    context = command.CreateDefaultContext()
    command.set_speed(context, 150.0)  # wound up beyond the limit
    assert command.GetOutputPort("speed_command").Eval(context)[0] == 108.0
    assert context.get_discrete_state(0).GetAtIndex(0) == 150.0


def test_identify_drive_recovers_the_truth_within_two_standard_errors_at_a_rate():
    # 20 seeds; a 2-sigma interval covers the truth 95 % of the time for an unbiased fit with
    # honest standard errors: at least 15 of 20 (a binomial tail below 0.5 % at 95 %)
    covered = {"time_constant": 0, "gain": 0}
    truth = {"time_constant": 0.015, "gain": 0.97}
    for seed in range(20):
        fit = identify_drive(simulate_drive_experiment(seed=seed, duration=4.0, **truth))
        for name, value in truth.items():
            e = fit.estimates[name]
            covered[name] += abs(e["value"] - value) < 2 * e["standard_error"]
    assert covered["time_constant"] >= 15 and covered["gain"] >= 15, covered


def test_the_identified_preset_is_the_rigs_and_is_recorded():
    config = RigConfig.identified()
    described = config.describe()
    assert described["pixel_rounding"] == "floor" and described["speed_clip"] == "output"
    assert described["max_hoop_speed"] == 108.0 and described["command_u_limit"] == 300.0
    assert described["lost_ball_frames"] == 1 and described["speed_command"] == "euler"
    assert described["hoop_centre_px"] == [239.24, 241.27]
    assert RigConfig.identified(lost_ball_frames=None).lost_ball_frames is None


@pytest.mark.parametrize("settings, says", [
    (dict(pixel_rounding="ceil"), "pixel_rounding must be one of"),
    (dict(image_size=(480.0, -1.0)), "image_size must be two positive numbers"),
    (dict(speed_clip="wind"), "speed_clip must be one of"),
    (dict(command_u_limit=0.0), "command_u_limit must be finite and > 0"),
    (dict(truth_spin="sticky"), "truth_spin must be one of"),
    (dict(calibration_error=(0.0, 0.0, 0.0)), "calibration_error"),
])
def test_bad_fidelity_settings_are_value_errors_naming_them(settings, says):
    with pytest.raises(ValueError, match=says):
        RigConfig(**settings)


def test_the_truth_spin_reaches_the_perturbed_plant_with_its_own_gravity_coefficient():
    model = HoopParams.identified()
    p = draw_perturbation(0, 0)
    config = perturbed_config(RigConfig(truth_spin="physical"), model, p)
    truth = config.plant_params
    assert truth.spin == "physical"
    expected = model.m * model.g * (model.Ro - model.Rb) * p["c_o_factor"]
    assert truth.c_o == pytest.approx(expected, rel=1e-12)


def test_the_calibration_draw_is_off_by_default_and_leaves_the_other_draws_alone():
    plain, drawn = draw_perturbation(4, 7), draw_perturbation(4, 7, calibration=1.0)
    assert "calibration_error" not in plain
    assert {k: drawn[k] for k in plain} == plain
    config = perturbed_config(RigConfig(), HoopParams(), drawn)
    assert config.calibration_error == tuple(drawn["calibration_error"])


def test_the_robustness_options_set_the_identified_rig_and_the_spins():
    from drake_hoop.app.campaign import settings_from_args
    from drake_hoop.app.cli import build_parser

    args = build_parser().parse_args(["robustness", "task2", "--rig", "identified",
                                      "--truth-spin", "physical", "--model-spin", "physical",
                                      "--dropout-probability", "0", "--calibration", "0.5"])
    args.kind = "robustness"
    settings = settings_from_args(args)
    assert settings.model == "identified" and settings.model_spin == "physical"
    assert settings.hardware["truth_spin"] == "physical"
    assert settings.hardware["pixel_rounding"] == "floor"
    assert settings.dropout_probability == 0.0 and settings.calibration == 0.5
    assert settings.model_params() == HoopParams.identified(spin="physical")
    config = RigConfig(**settings.hardware)
    assert config.speed_clip == "output" and config.truth_spin == "physical"


@pytest.mark.parametrize("argv, says", [
    (["robustness", "task1", "--rig", "bogus"], "--rig: invalid choice"),
    (["robustness", "task1", "--truth-spin", "sticky"], "--truth-spin: invalid choice"),
    (["task1", "--rig", "bogus"], "--rig: invalid choice"),
])
def test_bad_fidelity_options_are_one_line_errors(argv, says, capsys):
    from drake_hoop.app.cli import main

    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
    assert says in capsys.readouterr().err
