"""Campaigns on Dask: settings, seeded trial inputs, the table and its resumption, Wilson intervals,
a real scheduler with two workers, Ctrl-C, and the robustness shorthand."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from drake_hoop.campaign import (CampaignSettings, columns, format_row, parse_row, run_trial,
                                 summarize, trial_inputs, wilson_interval)

# A cheap campaign: the juggler's hardware layer, 2 periods after the drop, 2 reference periods.
CHEAP = ["juggle", "--periods", "0.2,0.3", "--juggle-periods", "2", "--trials", "3"]
CHEAP_SETTINGS = CampaignSettings(kind="juggle", periods=(0.2, 0.3), juggle_periods=2, trials=3)
PYTHON = sys.executable


def _table(path) -> list:
    """trials.csv sorted by trial, without the columns that depend on where and how fast."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    for row in rows:
        del row["wall_s"], row["worker"]
    return sorted(rows, key=lambda r: int(r["trial"]))


# -- settings and inputs --------------------------------------------------------------------------
@pytest.mark.parametrize("changes, word", [
    ({"kind": "sweep"}, "kind must be one of"),
    ({"trials": 0}, "trials must be an integer"),
    ({"trials": True}, "trials must be an integer"),
    ({"trials": 100_001}, "trials must be an integer in \\[1, 100000\\]"),
    ({"kind": "latency", "trials": 10_000}, "at most 100000 trials in all"),
    ({"seed": -1}, "seed must be an integer >= 0"),
    ({"task": "task3"}, "task must be one of"),
    ({"compensate_delay": "no"}, "compensate_delay must be True or False"),
    ({"latencies": (0, 30)}, "latencies\\[1\\] must be an integer in \\[0, 25\\]"),
    ({"latencies": ()}, "latencies must hold at least one value"),
    ({"latencies": "012"}, "latencies must be a list"),
    ({"spreads": (0.1, 0.1)}, "spreads must not repeat"),
    ({"spreads": (0.6,)}, "spreads\\[0\\] must be in \\[0, 0.5\\]"),
    ({"periods": (0.05,)}, "periods\\[0\\] must be in \\[0.1, 2.0\\]"),
    ({"mismatch": float("nan")}, "mismatch must be finite"),
    ({"dropout_probability": 1.0}, "dropout_probability must be in \\[0, 1\\)"),
    ({"juggle_periods": 0}, "juggle_periods must be an integer"),
    ({"hardware": "x"}, "hardware must be a dict"),
])
def test_settings_reject_bad_values_naming_them(changes, word):
    with pytest.raises(ValueError, match=word):
        CampaignSettings(**changes)


@pytest.mark.parametrize("kind, points", [("robustness", 1), ("latency", 14), ("spread", 4),
                                          ("juggle", 3)])
def test_trials_cycle_through_the_points_and_settings_round_trip(kind, points):
    settings = CampaignSettings(kind=kind, trials=5)
    assert len(settings.points()) == points and settings.total_trials == 5 * points
    assert [settings.point_of(i) for i in range(points + 1)] == \
        [(i, 0) for i in range(points)] + [(0, 1)]
    again = CampaignSettings.from_description(json.loads(json.dumps(settings.describe())))
    assert again.identity() == settings.identity() and again.token() == settings.token()
    assert settings.replace(trials=50).identity() == settings.identity()


def test_robustness_inputs_are_todays_perturbations():
    from drake_hoop.hoop.rig.perturbation import draw_perturbation

    settings = CampaignSettings(kind="robustness", trials=20, seed=7)
    for i in range(20):
        drawn = draw_perturbation(7, i)
        inputs = trial_inputs(settings, i)
        assert {k: inputs[k] for k in drawn if k != "trial"} == \
            {k: v for k, v in drawn.items() if k != "trial"}


@pytest.mark.parametrize("kind, seed_column", [("latency", "camera_seed"), ("spread", "camera_seed"),
                                               ("juggle", "juggler_seed")])
def test_inputs_are_a_function_of_settings_and_index_with_common_draws_across_points(kind,
                                                                                   seed_column):
    settings = CampaignSettings(kind=kind, trials=6, seed=3)
    count = len(settings.points())
    first = [trial_inputs(settings, i) for i in range(settings.total_trials)]
    assert first == [trial_inputs(settings, i) for i in range(settings.total_trials)]
    other = [trial_inputs(settings.replace(seed=4), i) for i in range(settings.total_trials)]
    assert [r[seed_column] for r in first] != [r[seed_column] for r in other]
    for replicate in range(6):  # one replicate: the same draws at every point
        seeds = {first[replicate * count + k][seed_column] for k in range(count)}
        assert len(seeds) == 1
    assert len({r[seed_column] for r in first}) == 6  # different replicates: different draws


# -- Wilson interval and summary -----------------------------------------------------------------------
@pytest.mark.parametrize("k, n, low, high", [
    # Closed form (p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n), z = 1.96 (textbook
    # values: 0 of 10 -> [0, 0.2775], 5 of 10 -> [0.2366, 0.7634], 10 of 10 -> [0.7225, 1]).
    (0, 10, 0.0, 0.27753), (5, 10, 0.23659, 0.76341), (10, 10, 0.72247, 1.0),
    (81, 100, 0.72221, 0.87485),
])
def test_wilson_interval_matches_its_closed_form(k, n, low, high):
    got = wilson_interval(k, n)
    assert got == pytest.approx((low, high), abs=2e-5)


def test_summary_counts_per_point_and_ignores_rows_beyond_the_trials():
    settings = CampaignSettings(kind="spread", spreads=(0.0, 0.1), trials=2)
    rows = [{"trial": i, "success": i % 2 == 0, "failure_reason": "" if i % 2 == 0 else
             f"fell off at t = {i}.0 s"} for i in range(6)]
    s = summarize(settings, rows)
    assert s["finished"] == 4 and s["overall"]["successes"] == 2
    assert [g["spread"] for g in s["groups"]] == [0.0, 0.1]
    assert [g["successes"] for g in s["groups"]] == [2, 0]
    assert s["failure_reasons"] == {"fell off": 2}


# -- the table ------------------------------------------------------------------------------------------
def test_a_row_round_trips_through_its_text_fields():
    row = run_trial(CHEAP_SETTINGS, 1, {"key": None})
    row["worker"] = "tcp://127.0.0.1:1"
    fields = format_row(CHEAP_SETTINGS, row)
    assert len(fields) == len(columns(CHEAP_SETTINGS))
    assert parse_row(CHEAP_SETTINGS, fields) == row


def test_a_trial_that_raises_is_a_failed_row_with_its_error(monkeypatch):
    from drake_hoop.campaign import trials

    def broken(settings, inputs, context):
        raise RuntimeError("solver\nexploded")

    monkeypatch.setattr(trials, "_juggle_outcome", broken)
    row = run_trial(CHEAP_SETTINGS, 0, {"key": None})
    assert row["success"] is False and row["failure_reason"] == "RuntimeError: solver exploded"
    assert row["max_timing_error_s"] is None and row["period"] == 0.2


def _write_rows(path, settings, count):
    from drake_hoop.app.campaign import TableWriter

    writer = TableWriter(path, settings)
    for i in range(count):
        writer.append({"trial": i, "success": True, "failure_reason": "", "wall_s": 0.5,
                       "worker": "w", **trial_inputs(settings, i)})
    writer.close()


def test_reading_drops_a_partial_last_line_and_refuses_a_broken_one(tmp_path):
    from drake_hoop.app.campaign import read_table

    path = tmp_path / "trials.csv"
    _write_rows(path, CHEAP_SETTINGS, 3)
    whole = path.read_bytes()
    path.write_bytes(whole + b"3,1,,0.5,w,0.3,1,18")  # a crash mid-row
    rows = read_table(path, CHEAP_SETTINGS)
    assert [r["trial"] for r in rows] == [0, 1, 2] and path.read_bytes() == whole
    path.write_bytes(whole.replace(b"\n1,1,", b"\n1,maybe,"))
    with pytest.raises(ValueError, match="line 3 is not a row"):
        read_table(path, CHEAP_SETTINGS)
    with pytest.raises(ValueError, match="not those of a robustness campaign"):
        read_table(path, CampaignSettings())


def test_a_folder_with_other_settings_is_refused(tmp_path):
    from drake_hoop.app.campaign import _check_same_campaign

    (tmp_path / "campaign.json").write_text(json.dumps({"settings": CHEAP_SETTINGS.describe()}))
    _check_same_campaign(tmp_path, CHEAP_SETTINGS.replace(trials=10))  # longer: the same campaign
    with pytest.raises(ValueError, match="other settings \\(seed: 0 there, 1 now\\)"):
        _check_same_campaign(tmp_path, CHEAP_SETTINGS.replace(seed=1))


@pytest.mark.parametrize("argv, word", [
    (["campaign", "juggle", "--trials", "0"], "--trials: expected an integer in [1, 100000]"),
    (["campaign", "juggle", "--trials", "100001"], "expected an integer in [1, 100000]"),
    (["campaign", "juggle", "--trials", "x"], "expected an integer"),
    (["campaign", "juggle", "--periods", "0.2,,0.3"], "expected a comma-separated list"),
    (["campaign", "latency", "--latencies", "0,99"], "expected an integer in [0, 25]"),
    (["campaign", "spread", "--spreads", "nan"], "expected a number in [0, 0.5]"),
    (["campaign", "juggle", "--workers", "0"], "--workers: expected an integer in [1, 256]"),
    (["campaign", "latency", "--trials", "10000"], "at most 100000 trials in all"),
    (["campaign", "sweep"], "invalid choice"),
])
def test_bad_command_lines_are_one_line_and_exit_2(argv, word, capsys, tmp_path):
    from drake_hoop.app.cli import main

    with pytest.raises(SystemExit) as stop:
        code = main(argv + ["--out", str(tmp_path)])
        raise SystemExit(code)
    err = capsys.readouterr().err.strip()
    assert stop.value.code == 2 and word in err and len(err.splitlines()) == 1, err


def test_the_help_states_the_bound_on_trials(capsys):
    from drake_hoop.app.cli import main

    with pytest.raises(SystemExit):
        main(["campaign", "robustness", "--help"])
    assert "at most 100000 in all" in " ".join(capsys.readouterr().out.split())


# -- a real cluster ---------------------------------------------------------------------------------------
def _start(argv, log):
    return subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)


def _stop(processes):
    for p in processes:  # the process group: a worker's nanny and its worker process
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGTERM)
    for p in processes:
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()


@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory, request):
    """A `dask scheduler` and two `dask worker` processes on localhost (free ports), stopped at
    the end."""
    from distributed import Client

    here = tmp_path_factory.mktemp("cluster")
    log = open(here / "cluster.log", "w")
    processes = []
    request.addfinalizer(lambda: (_stop(processes), log.close()))
    info = here / "scheduler.json"
    processes.append(_start([PYTHON, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                             "--port", "0", "--no-dashboard", "--dashboard-address", ":0",
                             "--scheduler-file", str(info)], log))
    deadline = time.monotonic() + 60
    while not info.exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    address = json.loads(info.read_text())["address"]
    for name in ("w1", "w2"):
        processes.append(_start([PYTHON, "-m", "distributed.cli.dask_worker", address,
                                 "--nthreads", "1", "--name", name, "--no-dashboard",
                                 "--host", "127.0.0.1"], log))
    with Client(address, timeout="30s") as client:
        client.wait_for_workers(2, timeout=120)
        workers = sorted(client.scheduler_info()["workers"])
    return address, workers


@pytest.mark.slow
def test_a_campaign_on_a_scheduler_with_two_workers_equals_the_local_run_and_resumes(
        dask_cluster, tmp_path, capsys):
    from drake_hoop.app.cli import main

    address, workers = dask_cluster
    remote, local = tmp_path / "remote", tmp_path / "local"
    assert main(["campaign"] + CHEAP + ["--scheduler", address, "--out", str(remote)]) == 0
    assert main(["campaign"] + CHEAP + ["--workers", "1", "--out", str(local)]) == 0
    with open(remote / "trials.csv", newline="") as f:
        ran_on = {row["worker"] for row in csv.DictReader(f)}
    assert ran_on == set(workers)
    assert _table(remote / "trials.csv") == _table(local / "trials.csv")
    assert len(_table(remote / "trials.csv")) == 6
    record = json.loads((remote / "campaign.json").read_text())
    assert record["counts"]["computed"] == 6 and record["workers"]["count"] == 2
    assert record["status"] == "complete" and (remote / "campaign.png").stat().st_size > 0
    capsys.readouterr()
    assert main(["campaign"] + CHEAP + ["--scheduler", address, "--out", str(remote)]) == 0
    again = json.loads((remote / "campaign.json").read_text())
    assert again["counts"]["computed"] == 0 and again["counts"]["reused"] == 6
    assert again["success"] == record["success"]
    assert "computed 0, reused 6" in capsys.readouterr().out


@pytest.mark.slow
def test_an_unreachable_scheduler_is_one_line_and_exit_1(capsys, tmp_path, monkeypatch):
    from drake_hoop.app.cli import main
    from drake_hoop.campaign import runner

    monkeypatch.setattr(runner, "CONNECT_TIMEOUT_S", 1.0)  # nothing listens there: fail fast

    code = main(["campaign"] + CHEAP + ["--scheduler", "tcp://127.0.0.1:9", "--out",
                                        str(tmp_path)])
    err = capsys.readouterr().err.strip()
    assert code == 1 and "cannot reach the Dask scheduler tcp://127.0.0.1:9" in err
    assert len(err.splitlines()) == 1


@pytest.mark.slow
def test_ctrl_c_keeps_the_finished_rows_and_a_rerun_computes_only_the_rest(tmp_path):
    out = tmp_path / "run"
    argv = [PYTHON, "-m", "drake_hoop.app.cli", "campaign"] + CHEAP[:-1] + ["4", "--workers", "2",
                                                                             "--out", str(out)]
    # A terminal's Ctrl-C: SIGINT to the whole process group (default handling, as in a shell).
    p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and p.poll() is None:
            table = out / "trials.csv"
            if table.exists() and len(table.read_text().splitlines()) >= 3:
                break
            time.sleep(0.2)
        os.killpg(p.pid, signal.SIGINT)
        _, err = p.communicate(timeout=60)
    finally:
        _stop([p])
    assert p.returncode == 130 and err.strip() == "interrupted"
    kept = _table(out / "trials.csv")
    record = json.loads((out / "campaign.json").read_text())
    assert record["status"] == "interrupted" and 2 <= len(kept) < 8
    assert record["counts"]["finished"] == len(kept)
    done = subprocess.run(argv, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    record = json.loads((out / "campaign.json").read_text())
    counts = record["counts"]
    assert (counts["reused"], counts["computed"], counts["finished"]) == (len(kept),
                                                                          8 - len(kept), 8)
    final = _table(out / "trials.csv")
    assert [int(r["trial"]) for r in final] == list(range(8)) and all(r in final for r in kept)


@pytest.mark.slow
def test_run_robustness_campaign_gives_robustness_outcomes(loop_plan):
    from drake_hoop.campaign import run_robustness_campaign
    from drake_hoop.hoop.rig.perturbation import draw_perturbation

    seen = []
    result = run_robustness_campaign("task1", trials=2, seed=1, processes=2, plan=loop_plan,
                                     progress=lambda row: seen.append(row["trial"]))
    assert sorted(seen) == [0, 1]
    assert result["trials"] == 2 and result["success_rate"] == result["successes"] / 2
    assert [o["perturbation"] for o in result["outcomes"]] == [draw_perturbation(1, i)
                                                               for i in range(2)]
    assert result["successes"] >= 1  # a rate bound: at least 1 of 2 trials (seed 1)
    assert all(o["frames_dropped"] > 0 for o in result["outcomes"] if o["success"])


@pytest.mark.parametrize("kwargs, word", [({"trials": 0}, "trials"), ({"seed": -1}, "seed"),
                                          ({"processes": 0}, "processes"),
                                          ({"mismatch": 1.5}, "mismatch"),
                                          ({"config": "x"}, "config must be a RigConfig")])
def test_run_robustness_campaign_rejects_bad_arguments_before_planning(kwargs, word):
    from drake_hoop.campaign import run_robustness_campaign

    with pytest.raises(ValueError, match=word):
        run_robustness_campaign("task1", **kwargs)


@pytest.mark.slow
def test_a_worker_killed_mid_trial_costs_that_trial_not_the_campaign(dask_cluster, tmp_path):
    from distributed import Client

    from drake_hoop.campaign import run_campaign

    address, workers = dask_cluster
    log = open(tmp_path / "doomed.log", "w")
    doomed = _start([PYTHON, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1",
                     "--name", "doomed", "--no-dashboard", "--host", "127.0.0.1"], log)
    killed = []
    try:
        with Client(address, timeout="30s") as client:
            client.wait_for_workers(3, timeout=120)
            third = (set(client.scheduler_info()["workers"]) - set(workers)).pop()

            def kill_on_first_row(row):  # the doomed worker is busy then: 3 workers, 6 trials
                if not killed:
                    busy = client.processing().get(third, ())
                    killed.append(len(busy))
                    os.killpg(doomed.pid, signal.SIGKILL)

            settings = CHEAP_SETTINGS.replace(seed=5)
            result = run_campaign(settings, client=client, on_row=kill_on_first_row)
    finally:
        _stop([doomed])
        log.close()
    assert killed and killed[0] >= 1  # it died holding a trial
    assert [r["trial"] for r in result.rows] == list(range(6))
    assert not any(r["failure_reason"].startswith("lost") for r in result.rows)
    expected = [run_trial(settings, i, {"key": None}) for i in range(6)]
    strip = lambda rows: [{k: v for k, v in r.items() if k not in ("wall_s", "worker")}  # noqa
                          for r in rows]
    assert strip(result.rows) == strip(expected)


@pytest.mark.slow
def test_the_robustness_shorthand_writes_the_campaign_and_robustness_json(tmp_path, capsys):
    from drake_hoop.app.campaign import register_robustness
    from drake_hoop.app.cli import OnelineParser

    parser = OnelineParser(prog="drake-hoop")
    register_robustness(parser.add_subparsers(dest="command", parser_class=OnelineParser))
    args = parser.parse_args(["robustness", "task1", "--trials", "1", "--seed", "2",
                              "--processes", "1", "--out", str(tmp_path)])
    assert args.func(args) == 0
    data = json.loads((tmp_path / "robustness.json").read_text())
    assert data["trials"] == 1 and 0.0 <= data["success_rate"] <= 1.0
    outcome = data["outcomes"][0]
    assert {"success", "failure_reason", "perturbation"} <= set(outcome)
    assert outcome["perturbation"]["trial"] == 0
    record = json.loads((tmp_path / "campaign.json").read_text())
    assert record["settings"]["kind"] == "robustness" and record["counts"]["computed"] == 1
