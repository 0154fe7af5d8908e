"""More rolling tasks on the loop's machinery: the swing (`SWING`), loops either way (`LOOP` with
``loops`` and ``direction``), a task made of via-points (the README's example), and their
commands ``drake-hoop swing`` and ``drake-hoop task1 --loops --direction``."""

import json
import math
import re

import numpy as np
import pytest

from drake_hoop.app.cli import main
from drake_hoop.hoop import (LOOP, SWING, RigConfig, SwingTask, ViaPoint, judge_swing,
                             run_rig, run_loop, solve_rolling_ocp, swing_summary)
from drake_hoop.hoop.analysis.figures import plot_task1
from drake_hoop.hoop.rig.config import check_task
from drake_hoop.hoop.control.swing import SWING_AMPLITUDE_TOLERANCE, plan_peak

AMPLITUDE = math.radians(70.0)
X0 = [0.0, 0.0, 0.05, 0.0]  # the perturbed start of the task figures

#: Bounds of the ideal TVLQR runs from X0: |peak - amplitude| and the state at the end, rad, rad/s.
PEAK_BOUND = 0.02
REST_BOUND = 1e-3


@pytest.fixture(scope="module")
def swing_plan():
    return SWING.plan(AMPLITUDE)


@pytest.fixture(scope="module")
def swing_run(swing_plan):
    return SWING.run(swing_plan, x0=X0)


# -- the swing ----------------------------------------------------------------------------------

def test_the_swing_task_is_a_loop_task_the_rig_accepts(swing_plan):
    assert isinstance(SWING, SwingTask) and SWING.name == "swing"
    assert check_task(SWING) is SWING
    assert SWING.psi_target(swing_plan) == pytest.approx(AMPLITUDE, abs=1e-6)
    # on the rig its controllers saturate at the motor's limit, as the loop's do
    config = RigConfig()
    assert config.controller_saturation == config.motor_max_acceleration


@pytest.mark.slow
def test_the_stabilised_swing_reaches_the_amplitude_and_ends_at_rest_at_the_bottom(swing_plan,
                                                                                    swing_run):
    trajectory, summary = swing_run
    assert summary["completed_swing"] and not summary["left_hoop"]
    assert abs(summary["amplitude_error"]) <= PEAK_BOUND
    assert summary["peak_time"] == pytest.approx(swing_plan.Tf / 2, abs=0.1)
    assert np.max(np.abs(list(summary["final_error"].values()))) <= REST_BOUND
    assert SWING.judge(trajectory, swing_plan)[:2] == (True, "")
    # This plan's Tf sits a rounding error below t_max: the record still ends in order at t_final.
    assert np.all(np.diff(trajectory.t) >= 0)
    assert trajectory.t[-1] == pytest.approx(swing_plan.Tf + 2.0, abs=1e-12)


@pytest.mark.slow
def test_a_negative_amplitude_swings_the_other_way():
    plan = SWING.plan(-AMPLITUDE)
    trajectory, summary = SWING.run(plan, x0=[0.0, 0.0, -0.05, 0.0])
    assert summary["completed_swing"]
    assert summary["peak_psi"] == pytest.approx(-AMPLITUDE, abs=PEAK_BOUND)
    assert summary["peak_time"] == pytest.approx(plan.Tf / 2, abs=0.1)
    assert SWING.judge(trajectory, plan)[0]


@pytest.mark.parametrize("fraction, says", [(0.25, "missed the amplitude"),
                                            (0.6, "did not come back to rest")])
def test_the_judge_says_why_a_cut_short_swing_failed(swing_plan, fraction, says):
    trajectory, _ = run_loop(swing_plan, t_final=fraction * swing_plan.Tf)
    ok, reason, summary = judge_swing(trajectory, swing_plan)
    assert not ok and says in reason
    assert not summary["completed_swing"]


@pytest.mark.parametrize("kwargs, name", [
    (dict(amplitude=float("nan")), "amplitude"), (dict(amplitude="1"), "amplitude"),
    (dict(amplitude=1.0, amplitude_tolerance=0.0), "amplitude_tolerance"),
    (dict(amplitude=1.0, rest_tolerance=-1.0), "rest_tolerance"),
])
def test_bad_swing_summary_arguments_are_named(swing_plan, kwargs, name):
    trajectory, _ = run_loop(swing_plan, t_final=0.1)
    with pytest.raises(ValueError, match=name):
        swing_summary(trajectory, **kwargs)


def test_plan_peak_is_the_planned_amplitude(swing_plan):
    assert plan_peak(swing_plan) == pytest.approx(AMPLITUDE, abs=1e-6)


@pytest.mark.slow
def test_the_swing_figure_carries_its_title_and_marks_the_amplitude(swing_plan, swing_run):
    trajectory, _ = swing_run
    fig = plot_task1(swing_plan, trajectory, trajectory, title=SWING.title(swing_plan),
                     psi_marks=(AMPLITUDE,))
    assert fig._suptitle.get_text().startswith("Swing to psi = 70.0 deg")
    psi_axis = fig.axes[2]
    assert any(np.allclose(line.get_ydata(), AMPLITUDE) for line in psi_axis.get_lines())


@pytest.mark.slow
def test_the_swing_through_the_rig_loop_succeeds_on_most_seeds(swing_plan):
    """Camera noise, 40 ms latency, EKF, motor: at least 2 of 3 seeds succeed (stated bound)."""
    outcomes = [run_rig(SWING, swing_plan, RigConfig(seed=seed))[1]
                for seed in range(3)]
    assert sum(o["success"] for o in outcomes) >= 2, [o["failure_reason"] for o in outcomes]
    for o in outcomes:
        assert o["task"] == "swing" and "peak_psi" in o["task_summary"]


# -- loops either way -----------------------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("loops, direction", [(2, -1), (1, 1)])
def test_loops_either_way_are_stabilised_and_judged_against_their_own_target(loops, direction):
    plan = LOOP.plan(knots=31, loops=loops, direction=direction)
    target = direction * 2 * math.pi * loops
    assert LOOP.psi_target(plan) == pytest.approx(target, abs=1e-6)
    trajectory, summary = LOOP.run(plan, x0=[0.0, 0.0, 0.05 * direction, 0.0])
    ok, reason, judged = LOOP.judge(trajectory, plan)
    assert ok, reason
    assert summary["completed_loop"] and judged["completed_loop"]
    assert abs(summary["final_error"]["psi"]) <= REST_BOUND
    assert trajectory.column("psi")[-1] == pytest.approx(target, abs=REST_BOUND)


@pytest.mark.slow
def test_a_run_judged_against_the_other_direction_fails(loop_plan):
    """The judge follows the plan's target: Task 1's run is no +1 loop."""
    trajectory, _ = LOOP.run(loop_plan, x0=X0)
    mirrored = LOOP.plan(knots=31, direction=1)
    assert LOOP.judge(trajectory, loop_plan)[0]
    ok, reason, _ = LOOP.judge(trajectory, mirrored)
    assert not ok and "final psi error -12.566" in reason


# -- a task of via-points: the README's example ---------------------------------------------------

@pytest.mark.slow
def test_the_readme_example_rolls_there_and_back():
    plan = solve_rolling_ocp(
        np.zeros(4),                                 # x(0): at rest at the bottom
        {1: 0.0, 2: 0.0, 3: 0.0},                    # x(Tf): hoop still, ball at rest, bottom
        via_points=[ViaPoint(1 / 3, ((2, 1.2),)),    # psi = +1.2 rad at a free time,
                    ViaPoint(2 / 3, ((2, -1.2),))],  # then psi = -1.2 rad
        task="roll there and back")
    record, summary = run_loop(plan, x0=X0)          # TVLQR along it, then the hold at psi = 0
    knots = [ViaPoint(f, ()).knot(plan.knots) for f in (1 / 3, 2 / 3)]
    np.testing.assert_allclose(plan.x_knots[knots, 2], [1.2, -1.2], atol=1e-6)
    psi = record.column("psi")
    at_via = np.interp(plan.t_knots[knots], record.t, psi)
    np.testing.assert_allclose(at_via, [1.2, -1.2], atol=0.1)  # tracked from the offset start
    assert not summary["left_hoop"]
    assert np.max(np.abs(list(summary["final_error"].values()))) <= REST_BOUND


# -- the commands ---------------------------------------------------------------------------------

@pytest.mark.slow
def test_the_swing_command_writes_its_files(tmp_path, capsys):
    assert main(["swing", "--amplitude", "-60", "--quick", "--out", str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    assert re.search(r"^  FB peak psi \(deg\): +-(59|60)\.", printed, re.M), printed
    summary = json.loads((tmp_path / "swing.json").read_text())
    assert summary["target"]["psi"] == pytest.approx(math.radians(-60), abs=1e-6)
    assert summary["target"]["amplitude"] == pytest.approx(math.radians(-60))
    assert summary["feedback"]["success"] and summary["feedback"]["completed_swing"]
    assert abs(summary["feedback"]["amplitude_error"]) <= SWING_AMPLITUDE_TOLERANCE
    for name in ("swing_plan", "swing_feedback", "swing_feedforward"):
        with np.load(tmp_path / f"{name}.npz") as data:
            assert np.all(np.diff(data["t"]) >= 0)
        assert (tmp_path / f"{name}.html").exists() or name == "swing_plan"
    assert (tmp_path / "swing.png").read_bytes().startswith(b"\x89PNG")


@pytest.mark.slow
def test_task1_plus_one_direction_is_judged_against_plus_two_pi(tmp_path):
    assert main(["task1", "--direction", "+1", "--quick", "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "task1.json").read_text())
    assert summary["target"] == {"loops": 1, "direction": 1,
                                 "psi": pytest.approx(2 * math.pi, abs=1e-6)}
    assert summary["feedback"]["success"] and summary["feedback"]["completed_loop"]


# Bad --amplitude, --loops and --direction: one line, exit 2, in test_bad_input's table.


@pytest.mark.parametrize("command, says", [("swing", "84.1"), ("task1", "1 to 4")])
def test_the_bounds_are_in_the_help(command, says, capsys):
    with pytest.raises(SystemExit):
        main([command, "--help"])
    assert says in " ".join(capsys.readouterr().out.split())
