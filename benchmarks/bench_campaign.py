"""Benchmark of campaigns on Dask: trials per second with 1 and 2 workers, and Dask's cost per trial.

The same cheap campaign (the juggler's hardware layer, a few periods per trial) runs three ways:
a plain loop of `run_trial` in this process (the baseline), a local Dask cluster of 1 worker and
one of 2 workers. Each cluster is started and warmed up (one trial per worker: the imports of
Drake) before the clock starts, so the numbers are the steady rate, not the start-up. Prints
trials per second, the 2-worker speed-up over 1 worker (target >= 1.7 on 2 cores; the cores are
shared, so a busy machine gets less), the overhead per trial of Dask against the plain loop, and
Dask's round trip of a near-empty task (the part of that overhead that is Dask's own).
Run: ``python benchmarks/bench_campaign.py [trials]``.
"""

from __future__ import annotations

import sys
import time

from drake_hoop.campaign import (CampaignSettings, dask_client, run_campaign, run_trial,
                                 trial_inputs)

SPEEDUP_TARGET = 1.7


def _settings(trials_per_point: int) -> CampaignSettings:
    return CampaignSettings(kind="juggle", periods=(0.2, 0.3), juggle_periods=3,
                            trials=trials_per_point, seed=11)


def _plain_loop(settings) -> tuple:
    start = time.perf_counter()
    rows = [run_trial(settings, index, {"key": None}) for index in range(settings.total_trials)]
    return time.perf_counter() - start, _mean_wall(rows)


def _mean_wall(rows) -> float:
    """Mean of the trials' own wall time (measured inside the trial function), s."""
    return sum(r["wall_s"] for r in rows) / len(rows)


def _round_trip(client, settings, tasks: int = 400) -> tuple:
    """Seconds per task of `trial_inputs` (tens of microseconds of work) through Dask and in a
    plain loop: what Dask adds to every trial, free of the trials' own noise."""
    from distributed import as_completed

    start = time.perf_counter()
    for index in range(tasks):
        trial_inputs(settings, index % settings.total_trials)
    plain = (time.perf_counter() - start) / tasks
    start = time.perf_counter()
    futures = [client.submit(trial_inputs, settings, index % settings.total_trials, pure=False)
               for index in range(tasks)]
    for future in as_completed(futures):
        future.result()
    return (time.perf_counter() - start) / tasks, plain


def _on_dask(settings, workers: int) -> tuple:
    with dask_client(workers=workers) as client:
        warm = settings.replace(seed=settings.seed + 1, trials=workers)
        run_campaign(warm, client=client)  # every worker imports Drake once
        start = time.perf_counter()
        result = run_campaign(settings, client=client)
        elapsed = time.perf_counter() - start
        round_trip = _round_trip(client, settings)
    lost = [r["failure_reason"] for r in result.rows if r["failure_reason"].startswith("lost")]
    if result.computed != settings.total_trials or lost:
        raise RuntimeError(f"{result.computed} of {settings.total_trials} trials; lost: {lost}")
    return elapsed, round_trip, _mean_wall(result.rows)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    trials = int(argv[0]) if argv else 24
    settings = _settings(max(1, trials // 2))
    n = settings.total_trials
    run_trial(settings, 0, {"key": None})  # this process's imports, outside the clock
    plain, plain_trial = _plain_loop(settings)
    one, (dask_task, plain_task), one_trial = _on_dask(settings, 1)
    two, _, two_trial = _on_dask(settings, 2)
    print(f"{n} juggle trials (hardware layer, 3 periods each)")
    print(f"  plain loop      {plain:7.2f} s  {n / plain:6.2f} trials/s  (baseline)")
    print(f"  Dask, 1 worker  {one:7.2f} s  {n / one:6.2f} trials/s  ratio {plain / one:.2f}")
    print(f"  Dask, 2 workers {two:7.2f} s  {n / two:6.2f} trials/s  ratio {plain / two:.2f}")
    speedup = one / two
    print(f"  speed-up 2 workers / 1 worker: {speedup:.2f} (target >= {SPEEDUP_TARGET})")
    print(f"  Dask overhead per trial (1 worker - plain loop): {(one - plain) / n * 1e3:+.1f} ms "
          f"of {plain / n * 1e3:.0f} ms per trial")
    print(f"  the trials' own time, mean: plain {plain_trial * 1e3:.0f} ms, 1 worker "
          f"{one_trial * 1e3:.0f} ms, 2 workers {two_trial * 1e3:.0f} ms")
    print(f"  Dask round trip of a near-empty task: {dask_task * 1e3:.2f} ms against "
          f"{plain_task * 1e3:.3f} ms in a plain loop (ratio {dask_task / plain_task:.0f})")
    return 0 if speedup >= SPEEDUP_TARGET else 1


if __name__ == "__main__":
    sys.exit(main())
