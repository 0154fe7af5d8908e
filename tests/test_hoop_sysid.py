"""Hoop system identification: the simulated rig run, the fit of I, b, c_o, the command, and the
identified parameters driving Task 1 on the true plant."""

import json

import numpy as np
import pytest

from drake_hoop.hoop import Hoop, HoopParams, rolling_coefficients
from drake_hoop.hoop.rig.config import RigConfig
from drake_hoop.hoop.analysis.sysid import (DEFAULT_AMPLITUDE, EXCITATIONS, MAX_DURATION,
                                            MIN_DURATION, HoopExperiment, excitation_signal,
                                            format_table, identify_hoop, simulate_hoop_experiment,
                                            table_rows)

NAMES = ("I", "b", "c_o")

#: Truths to identify: Table 1, the rig's identified set, and one far from both.
TRUTHS = {
    "table1": HoopParams(),
    "rig": HoopParams.identified(),
    "far": HoopParams(Ro=0.12, Ri=0.05, Rb=0.01, I=2.6e-6, m=0.05, b=5e-6, c_o=0.06),
}


def known_part(truth: HoopParams) -> HoopParams:
    """What a rig's user knows before identifying: the geometry and mass, Table 1's I and b."""
    return truth.replace(I=HoopParams().I, b=HoopParams().b, c_o=None)


def true_value(truth, name):
    return rolling_coefficients(truth, Hoop.OUTER).c if name == "c_o" else getattr(truth, name)


# -- the excitation -----------------------------------------------------------------------------------
@pytest.mark.parametrize("excitation", EXCITATIONS)
@pytest.mark.parametrize("amplitude", [0.0, 2.5])
def test_excitation_is_bounded_by_its_amplitude(excitation, amplitude):
    u = excitation_signal(excitation, 1000, 0.02, amplitude, seed=3)
    assert u.shape == (1000,) and np.all(np.isfinite(u))
    assert np.max(np.abs(u)) <= amplitude + 1e-12
    if amplitude > 0:
        assert np.max(np.abs(u)) > 0.9 * amplitude


def test_prbs_is_binary_with_five_tick_bits_and_a_seeded_start():
    u = excitation_signal("prbs", 1000, 0.02, 3.0, seed=1)
    assert set(np.unique(u)) == {-3.0, 3.0}
    assert np.all(u.reshape(-1, 5) == u.reshape(-1, 5)[:, :1])  # held for 5 ticks
    assert abs(u.mean()) < 0.5  # a maximum-length sequence is nearly balanced
    assert not np.array_equal(u, excitation_signal("prbs", 1000, 0.02, 3.0, seed=2))


@pytest.mark.parametrize("kwargs, match", [
    (dict(excitation="step"), "excitation must be one of"),
    (dict(n_ticks=0), "n_ticks"), (dict(n_ticks=True), "n_ticks"),
    (dict(period=-0.02), "period"), (dict(amplitude=-1.0), "amplitude"),
    (dict(amplitude="big"), "amplitude"), (dict(amplitude="2"), "amplitude must be a number"),
    (dict(amplitude=True), "amplitude must be a number"), (dict(seed=-1), "seed"),
])
def test_excitation_rejects_bad_arguments(kwargs, match):
    args = dict(excitation="chirp", n_ticks=100, period=0.02, amplitude=1.0, seed=0)
    with pytest.raises(ValueError, match=match):
        excitation_signal(**{**args, **kwargs})


# -- the experiment -------------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, match", [
    (dict(excitation="sine"), "excitation must be one of"),
    (dict(duration=MIN_DURATION / 2), r"duration must be in \[5, 120\]"),
    (dict(duration=MAX_DURATION + 1), "duration must be in"),
    (dict(duration="20"), "duration must be a number"),
    (dict(duration=float("nan")), "duration"),
    (dict(seed=-1), "seed"), (dict(seed=1.5), "seed"), (dict(seed=True), "seed"),
    (dict(params="table1"), "params must be a HoopParams"),
    (dict(config={"period": 0.02}), "config must be a RigConfig"),
    (dict(amplitude=-2.0), "amplitude"),
])
def test_experiment_rejects_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        simulate_hoop_experiment(**kwargs)


@pytest.fixture(scope="module")
def chirp_run():
    """A short chirp on Table 1 and its fit (shared by the checks of the record and result)."""
    record = simulate_hoop_experiment(HoopParams(), "chirp", MIN_DURATION, seed=0)
    return record, identify_hoop(record)


@pytest.mark.slow
def test_record_is_what_a_rig_logs(chirp_run):
    record, _ = chirp_run
    n = 250  # 5 s at 50 Hz
    for name in ("t", "commanded_acceleration", "hoop_speed", "psi_measured"):
        assert getattr(record, name).shape == (n,)
    assert np.allclose(np.diff(record.t), 0.02)
    assert np.all(np.isfinite(record.psi_measured))  # no dropped frames by default
    assert np.allclose(record.commanded_acceleration,
                       excitation_signal("chirp", n, 0.02, DEFAULT_AMPLITUDE["chirp"]))
    # The hoop speed follows the integrated command through the motor's 10 ms lag.
    command = np.concatenate([[0.0], np.cumsum(record.commanded_acceleration)[:-1] * 0.02])
    assert np.max(np.abs(record.hoop_speed - command)) < 0.1
    # psi stays well inside S1 and its noise is the camera's on the outer rolling radius.
    assert np.max(np.abs(record.psi_measured)) < 1.0
    assert record.psi_std == pytest.approx(0.4e-3 / (HoopParams().Ro - HoopParams().Rb))


def test_fit_reports_estimates_errors_and_a_white_residual(chirp_run):
    record, result = chirp_run
    assert result.identified and result.message == ""
    for name in NAMES:
        est = result.estimates[name]
        assert est["value"] > 0 and 0 < est["standard_error"] < 0.1 * est["value"]
        assert est["truth"] == true_value(HoopParams(), name)
    # The residual is the camera noise: its std within 10 % of the camera's psi noise.
    assert result.residual_std == pytest.approx(record.psi_std, rel=0.1)
    assert 0 < result.normalised_residual < 0.2
    p = result.params
    assert (p.I, p.b, p.c_o) == tuple(result.estimates[n]["value"] for n in NAMES)
    assert (p.Ro, p.Ri, p.Rb, p.m, p.g) == (0.0958, 0.0438, 0.0077, 0.032, 9.81)


def test_table_and_rows(chirp_run):
    _, result = chirp_run
    text = format_table(result)
    for label in ("Estimate", "Std error", "Truth", "Within 2 std errors", "Norm. residual"):
        assert label in text
    rows = table_rows(result)
    assert [r["parameter"] for r in rows] == list(NAMES)
    assert all(isinstance(r["within_2_standard_errors"], bool) for r in rows)
    json.dumps(rows)  # JSON-ready as it is


def test_identify_rejects_what_is_not_a_record():
    with pytest.raises(ValueError, match="record must be a HoopExperiment"):
        identify_hoop({"t": [0.0]})


def test_identify_needs_frames(chirp_run):
    record, _ = chirp_run
    blind = HoopExperiment(**{**record.__dict__, "psi_measured": np.full(record.t.size, np.nan)})
    with pytest.raises(ValueError, match="0 valid frames"):
        identify_hoop(blind)
    with pytest.raises(ValueError, match="params must be a HoopParams"):
        identify_hoop(record, params={"I": 1e-6})


@pytest.mark.parametrize("excitation", EXCITATIONS)
def test_no_excitation_identifies_nothing_and_says_so(excitation):
    """With the hoop at rest psi never moves: the Jacobian is zero, the Fisher information
    singular, and every parameter is flagged instead of given a number."""
    record = simulate_hoop_experiment(HoopParams(), excitation, MIN_DURATION, seed=0,
                                      amplitude=0.0)
    result = identify_hoop(record)
    assert not result.identified and result.params is None
    assert "singular" in result.message and all(n in result.message for n in NAMES)
    for name in NAMES:
        est = result.estimates[name]
        assert est["identifiable"] is False and est["value"] is None
        assert est["standard_error"] is None
        assert not result.within(name)
    assert np.all(result.singular_values == 0.0)
    assert "not identifiable" in format_table(result)


@pytest.mark.slow
def test_too_strong_an_excitation_throws_the_ball_off_and_says_so():
    with pytest.raises(ValueError, match="threw the ball off the outer hoop at t = .*smaller "
                                         "amplitude"):
        simulate_hoop_experiment(HoopParams(), "prbs", MIN_DURATION, seed=0, amplitude=60.0)


# -- recovery of known truths ---------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("excitation", EXCITATIONS)
@pytest.mark.parametrize("truth_name", list(TRUTHS))
def test_noise_free_run_recovers_the_truth_exactly(excitation, truth_name):
    """Without pixel noise the fit model (RK4 on the same drive) and the Drake run agree: the
    estimates match the truth to 1e-4 relative, a check of the fit model against the plant."""
    truth = TRUTHS[truth_name]
    record = simulate_hoop_experiment(truth, excitation, 10.0, seed=0,
                                      config=RigConfig(pixel_noise=0.0))
    result = identify_hoop(record, known_part(truth))
    for name in NAMES:
        assert result.estimates[name]["value"] == pytest.approx(true_value(truth, name), rel=1e-4)


#: Seeds of the rate test, and the bound: of the 9 (truth, seed) runs per excitation, at least
#: 7 (78 %) have each parameter within 2 standard errors (nominally 95 % would).
SEEDS = range(3)
MIN_WITHIN = 7


@pytest.mark.slow
@pytest.mark.parametrize("excitation", EXCITATIONS)
def test_truths_are_recovered_within_two_standard_errors_at_a_stated_rate(excitation):
    within = {name: 0 for name in NAMES}
    for truth in TRUTHS.values():
        for seed in SEEDS:
            record = simulate_hoop_experiment(truth, excitation, 10.0, seed=seed)
            result = identify_hoop(record, known_part(truth))
            assert result.identified, result.message
            for name in NAMES:
                within[name] += result.within(name)
    runs = len(TRUTHS) * len(SEEDS)
    assert all(count >= MIN_WITHIN for count in within.values()), (within, runs)


# -- the command ------------------------------------------------------------------------------------------
@pytest.mark.slow
def test_command_writes_the_table_and_the_figure(tmp_path, capsys):
    from drake_hoop.app.cli import main

    out = tmp_path / "sysid"
    assert main(["hoop-sysid", "--out", str(out), "--excitation", "prbs", "--duration", "5",
                 "--seed", "1"]) == 0
    assert {p.name for p in out.iterdir()} == {"hoop_sysid.json", "hoop_sysid.md",
                                              "hoop_sysid.png"}
    data = json.loads((out / "hoop_sysid.json").read_text())
    assert [row["parameter"] for row in data["table"]] == list(NAMES)
    assert data["settings"]["excitation"] == "prbs" and data["settings"]["seed"] == 1
    assert data["identified_params"]["Rb"] == HoopParams.identified().Rb
    assert "| Estimate |" in (out / "hoop_sysid.md").read_text()
    assert "fit I, b, c_o" in capsys.readouterr().out


@pytest.mark.parametrize("argv, match", [
    (["--duration", "1"], "duration must be in [5, 120] s"),
    (["--duration", "inf"], "duration must be finite"),
    (["--duration", "x"], "invalid float value"), (["--seed", "-2"], "seed must be an integer >= 0"),
    (["--seed", "1.5"], "invalid int value"), (["--excitation", "sine"], "invalid choice"),
])
def test_command_rejects_bad_arguments(tmp_path, capsys, argv, match):
    from drake_hoop.app.cli import main

    try:
        code = main(["hoop-sysid", "--out", str(tmp_path / "out"), *argv])
    except SystemExit as exit_:  # argparse's own rejections
        code = exit_.code
    assert code == 2
    err = capsys.readouterr().err
    assert match in err and err.startswith("drake-hoop hoop-sysid: error:")
    assert len(err.strip().splitlines()) == 1


def test_command_lists_the_duration_bounds_in_help(capsys):
    from drake_hoop.app.cli import main

    with pytest.raises(SystemExit):
        main(["hoop-sysid", "--help"])
    assert "[5, 120]" in capsys.readouterr().out


# -- the identified parameters drive Task 1 on the true plant ---------------------------------------------
@pytest.mark.slow
def test_identified_params_plan_task_1_that_runs_on_the_true_plant():
    """Identify the rig (truth: `HoopParams.identified`) from a chirp, plan Task 1 with the
    estimate, and run the plan's controller on a `HoopPlant` of the truth: ideally (the plan's
    `make_loop_controller` around the true plant, wired here because `run_loop` simulates the
    plan's own parameters) and in the rig loop (`run_rig` with ``plant_params`` = truth)."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import MatrixGain

    from drake_hoop.hoop import LOOP, HoopPlant, loop_summary, make_loop_controller, plan_loop
    from drake_hoop.hoop.rig.loop import run_rig
    from drake_hoop.hybrid import simulate_hybrid

    truth = HoopParams.identified()
    result = identify_hoop(simulate_hoop_experiment(truth, "chirp", 20.0, seed=0),
                           known_part(truth))
    identified = result.params
    assert identified is not None and identified != truth
    plan = plan_loop(params=identified, knots=31)
    assert plan.params == identified

    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("hoop", HoopPlant(truth))
    selector = builder.AddNamedSystem("rolling_state", MatrixGain(np.eye(4, 8)))
    controller = builder.AddNamedSystem("controller", make_loop_controller(plan))
    builder.Connect(plant.GetOutputPort("state"), selector.get_input_port(0))
    builder.Connect(selector.get_output_port(0), controller.GetInputPort("state"))
    builder.Connect(controller.GetOutputPort("hoop_acceleration"),
                    plant.GetInputPort("hoop_acceleration"))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant.set_initial_state(plant.GetMyMutableContextFromRoot(context), [0.0, 0.0, 0.0, 0.0])
    ideal = loop_summary(simulate_hybrid(diagram, plant, plan.Tf + 2.0, context=context,
                                         accuracy=1e-6, max_step=0.01), plan.x_final[2])
    assert ideal["completed_loop"], ideal

    _, rig = run_rig(LOOP, plan, RigConfig(plant_params=truth))
    assert rig["success"], rig
