"""Benchmark of campaigns on Dask: trials per second with 1 and 2 workers, and Dask's cost per trial.

The same cheap campaign (the juggler's hardware layer, a few periods per trial) runs three ways:
a plain loop of `run_trial` in this process (the baseline), a local Dask cluster of 1 worker and
one of 2 workers. Each cluster is started and warmed up (one trial per worker: the imports of
Drake) before the clock starts, so the numbers are the steady rate, not the start-up. Prints
trials per second, the 2-worker speed-up over 1 worker (target >= 1.7 on 2 cores; the cores are
shared, so a busy machine gets less) and the overhead per trial of Dask against the plain loop.
Run: ``python benchmarks/bench_campaign.py [trials]``.
"""

from __future__ import annotations

import sys
import time

from drake_hoop.campaign import CampaignSettings, dask_client, run_campaign, run_trial

SPEEDUP_TARGET = 1.7


def _settings(trials_per_point: int) -> CampaignSettings:
    return CampaignSettings(kind="juggle", periods=(0.2, 0.3), juggle_periods=3,
                            trials=trials_per_point, seed=11)


def _plain_loop(settings) -> float:
    start = time.perf_counter()
    for index in range(settings.total_trials):
        run_trial(settings, index, {"key": None})
    return time.perf_counter() - start


def _on_dask(settings, workers: int) -> float:
    with dask_client(workers=workers) as client:
        warm = settings.replace(seed=settings.seed + 1, trials=workers)
        run_campaign(warm, client=client)  # every worker imports Drake once
        start = time.perf_counter()
        result = run_campaign(settings, client=client)
        elapsed = time.perf_counter() - start
    assert result.computed == settings.total_trials
    return elapsed


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    trials = int(argv[0]) if argv else 24
    settings = _settings(max(1, trials // 2))
    n = settings.total_trials
    run_trial(settings, 0, {"key": None})  # this process's imports, outside the clock
    plain = _plain_loop(settings)
    one = _on_dask(settings, 1)
    two = _on_dask(settings, 2)
    print(f"{n} juggle trials (hardware layer, 3 periods each)")
    print(f"  plain loop      {plain:7.2f} s  {n / plain:6.2f} trials/s  (baseline)")
    print(f"  Dask, 1 worker  {one:7.2f} s  {n / one:6.2f} trials/s  ratio {plain / one:.2f}")
    print(f"  Dask, 2 workers {two:7.2f} s  {n / two:6.2f} trials/s  ratio {plain / two:.2f}")
    speedup = one / two
    print(f"  speed-up 2 workers / 1 worker: {speedup:.2f} (target >= {SPEEDUP_TARGET})")
    print(f"  Dask overhead per trial (1 worker - plain loop): {(one - plain) / n * 1e3:+.1f} ms "
          f"of {plain / n * 1e3:.0f} ms per trial")
    return 0 if speedup >= SPEEDUP_TARGET else 1


if __name__ == "__main__":
    sys.exit(main())
