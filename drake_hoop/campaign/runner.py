"""Running a campaign's trials on Dask (`dask.distributed`): a local cluster or an existing one.

Dask does the scheduling: trials are tasks (one per trial, at most a window of them queued at a
time so that a campaign of any size keeps the scheduler light), a worker that dies takes its
running trial with it and the scheduler reruns the trial elsewhere; a trial that fails every
attempt is a failed row, not a lost campaign. Results come back as they finish (``on_row``), so a
caller can store each row at once and a campaign cut short keeps every finished trial.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
import signal
import threading
import time
from typing import Callable

from ..checks import check_integer
from .report import summarize, wilson_interval
from .settings import CampaignSettings
from .trials import OUTPUT_COLUMNS, rig_overrides, prepare_context, run_trial, trial_inputs

__all__ = ["CampaignResult", "MAX_WORKERS", "CONNECT_TIMEOUT_S", "run_campaign", "run_robustness_campaign",
           "dask_client", "robustness_outcome"]

#: Upper bound on the workers of a local cluster.
MAX_WORKERS = 256
#: How long a connection to a given scheduler is tried before it counts as unreachable, s.
CONNECT_TIMEOUT_S = 10.0

#: Queued trials per worker thread: enough to keep every worker busy between two results.
_WINDOW_PER_THREAD = 8


@dataclasses.dataclass
class CampaignResult:
    """A campaign's rows (sorted by trial) and how they came about.

    Parameters
    ----------
    settings : CampaignSettings
        The campaign that was run.
    rows : list of dict
        Every trial of the campaign, reused and computed.
    computed, reused : int
        Trials run now, and trials taken from ``done``.
    wall_s : float
        Wall time of this run, s.
    workers : list of str
        The Dask workers' addresses (of the cluster while it ran; empty if nothing was computed).
    summary : dict
        `summarize` of the rows.
    """

    settings: CampaignSettings
    rows: list
    computed: int
    reused: int
    wall_s: float
    workers: list
    summary: dict

    @property
    def trials_per_second(self) -> float | None:
        """Trials computed per second of wall time (None when none were computed)."""
        return self.computed / self.wall_s if self.computed and self.wall_s > 0 else None


def _worker_trial(settings, index, context):
    """`run_trial` on a Dask worker, with the worker's address in the row."""
    from distributed import get_worker

    row = run_trial(settings, index, context)
    try:
        row["worker"] = get_worker().address
    except ValueError:  # not on a worker (a client's local execution)
        row["worker"] = "local"
    return row


def _lost_row(settings, index, err) -> dict:
    """The row of a trial that Dask could not finish (its workers died every attempt)."""
    return {"trial": index, "success": False, "wall_s": None, "worker": "",
            "failure_reason": " ".join(f"lost: {type(err).__name__}: {err}".split())[:500],
            **trial_inputs(settings, index), **dict.fromkeys(OUTPUT_COLUMNS[settings.kind])}


@contextlib.contextmanager
def dask_client(client=None, scheduler: str | None = None, workers: int | None = None):
    """A Dask client: ``client`` as given, one connected to ``scheduler``, or a local cluster of
    ``workers`` single-threaded worker processes (all cores by default); closed on exit if made
    here.

    Parameters
    ----------
    client : distributed.Client, optional
        A client to use as it is (not closed here).
    scheduler : str, optional
        Address of a running Dask scheduler, e.g. ``tcp://127.0.0.1:8786`` (connection timeout
        `CONNECT_TIMEOUT_S`, 10 s).
    workers : int, optional
        Number of local single-threaded worker processes, 1 to `MAX_WORKERS` (256); the machine's
        core count by default.

    Raises
    ------
    ValueError
        If ``workers`` is not in [1, `MAX_WORKERS`] or ``scheduler`` is not a Dask address.
    ConnectionError
        If the scheduler cannot be reached.
    """
    if client is not None:
        yield client
        return
    from distributed import Client

    if scheduler is not None:
        if not isinstance(scheduler, str) or "://" not in scheduler and ":" not in scheduler:
            raise ValueError(f"scheduler must be a Dask address like tcp://127.0.0.1:8786, got "
                             f"{scheduler!r}")
        try:
            made = Client(scheduler, timeout=f"{CONNECT_TIMEOUT_S}s")
        except (OSError, TimeoutError) as err:
            raise ConnectionError(f"cannot reach the Dask scheduler {scheduler}: {err}") from None
        with contextlib.closing(made):
            yield made
        return
    workers = os.cpu_count() or 1 if workers is None else workers
    workers = check_integer("workers", workers, minimum=1, maximum=MAX_WORKERS)
    with _local_cluster(workers) as cluster, Client(cluster) as made:
        yield made


def _local_cluster(workers):
    """A local cluster whose worker processes ignore Ctrl-C: it reaches the whole process group,
    and the caller, not each worker, stops the campaign (and the cluster with it). The
    scheduler's HTTP routes take a free port (the default 8787 may be another cluster's)."""
    from distributed import LocalCluster

    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:  # the spawned workers inherit the ignored SIGINT
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                            dashboard_address=":0", silence_logs=logging.ERROR)
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)


def _done_rows(settings, done) -> dict:
    rows = {}
    for row in done or ():
        index = row["trial"]
        if 0 <= index < settings.total_trials and index not in rows:
            rows[index] = row
    return rows


def run_campaign(settings: CampaignSettings, *, done=(), client=None, scheduler: str | None = None,
                 workers: int | None = None, plan=None, on_row: Callable | None = None,
                 retries: int = 2) -> CampaignResult:
    """Run the campaign's missing trials on Dask; return every row.

    Parameters
    ----------
    settings : CampaignSettings
    done : iterable of dict, optional
        Rows already finished (e.g. read back from a table); their trials are not run again.
    client : distributed.Client, optional
        Run on this client's cluster.
    scheduler : str, optional
        Or connect to the Dask scheduler at this address (``tcp://host:port``).
    workers : int, optional
        Or start a local cluster of this many worker processes (all cores by default).
    plan : optional
        Rig kinds: the task's plan (``task.plan()`` by default, planned only if a trial
        is missing).
    on_row : callable, optional
        ``on_row(row)`` with each computed row as it finishes (in the caller's process).
    retries : int
        Extra attempts of a trial whose task raised outside the trial function.

    Returns
    -------
    CampaignResult
    """
    if not isinstance(settings, CampaignSettings):
        raise ValueError(f"settings must be a CampaignSettings, got {settings!r}")
    retries = check_integer("retries", retries)
    start = time.perf_counter()
    reused = _done_rows(settings, done)
    missing = [i for i in range(settings.total_trials) if i not in reused]
    computed, seen_workers = [], []
    if missing:
        context = prepare_context(settings, plan)
        with dask_client(client, scheduler, workers) as dask:
            seen_workers = sorted(dask.scheduler_info()["workers"])
            computed = _compute(dask, settings, context, missing, on_row, retries)
            seen_workers = sorted(set(seen_workers) | set(dask.scheduler_info()["workers"]))
    rows = sorted(list(reused.values()) + computed, key=lambda r: r["trial"])
    return CampaignResult(settings, rows, len(computed), len(reused), time.perf_counter() - start,
                          seen_workers, summarize(settings, rows))


def _compute(dask, settings, context, missing, on_row, retries) -> list:
    """Submit the missing trials a window at a time; collect the rows as they finish."""
    from distributed import as_completed

    threads = sum(dask.nthreads().values()) or 1
    window = max(16, _WINDOW_PER_THREAD * threads)
    # In a list (a scattered dict is one Dask key per entry, named by its keys), under a fresh key
    # (by content, a rerun on the same client would share the key the last run is releasing).
    [shared] = dask.scatter([context], broadcast=True, hash=False)
    token = settings.token()
    queue = iter(missing)
    index_of, rows = {}, []

    def submit(index):
        future = dask.submit(_worker_trial, settings, index, shared, retries=retries,
                             key=f"campaign-{token}-trial-{index}", pure=False)
        index_of[future.key] = index
        return future

    pending = as_completed([submit(i) for _, i in zip(range(window), queue)])
    try:
        for future in pending:
            index = index_of.pop(future.key)
            try:
                row = future.result()
            except Exception as err:  # noqa: BLE001 - e.g. KilledWorker: this trial, not all
                row = _lost_row(settings, index, err)
            future.release()
            rows.append(row)
            if on_row is not None:
                on_row(row)
            following = next(queue, None)
            if following is not None:
                pending.add(submit(following))
    finally:
        left = list(pending.futures) if hasattr(pending, "futures") else []
        if left:
            dask.cancel(left)
    return rows


def run_robustness_campaign(task, trials: int = 100, seed: int = 0, processes: int | None = None,
                            *, plan=None, config=None, mismatch: float = 0.05,
                            dropout_probability: float = 0.05, progress=None,
                            client=None, scheduler: str | None = None) -> dict:
    """The rig's Monte Carlo as a robustness campaign, with ``robustness()``'s summary dict.

    Trial i draws ``draw_perturbation(seed, i, mismatch, dropout_probability)``, so the outcomes
    depend on (seed, i) only, not on the workers.

    Parameters
    ----------
    task : {"task1", "task2"} or LoopTask or ThrowTask
    trials, seed : int
        Trials (>= 1) and the campaign's seed (>= 0).
    processes : int, optional
        Workers of the local Dask cluster (all cores by default).
    plan : optional
        The task's plan (planned with its defaults if omitted).
    config : RigConfig, optional
        The unperturbed settings; its latency and compensation become the campaign's.
    mismatch, dropout_probability : float
        The perturbation's largest relative error of I, b, Rb and its frame-drop probability.
    progress : callable, optional
        ``progress(row)`` with each trial's row as it finishes (``row["success"]``, ...).
    client, scheduler
        Run on an existing Dask cluster instead (see `run_campaign`).

    Returns
    -------
    dict
        ``task``, ``trials``, ``seed``, ``success_rate``, ``ci95`` (its 95 % Wilson interval),
        ``successes``, ``param_spread`` (= ``mismatch``), ``mismatch``,
        ``dropout_probability``, ``processes``, ``config``, ``outcomes`` (per trial: the
        perturbation drawn, success, failure reason, tracking error, frames, seconds) and
        ``seconds``.
    """
    from ..hoop.rig.config import RigConfig
    from ..hoop.control.tasks import LOOP, THROW

    if task in (LOOP, THROW):
        task = "task1" if task is LOOP else "task2"
    if processes is not None:
        check_integer("processes", processes, minimum=1, maximum=MAX_WORKERS)
    config = config if config is not None else RigConfig()
    if not isinstance(config, RigConfig):
        raise ValueError(f"config must be a RigConfig, got {config!r}")
    settings = CampaignSettings(kind="robustness", task=task, trials=trials, seed=seed,
                                mismatch=mismatch, dropout_probability=dropout_probability,
                                latency_periods=config.latency_periods,
                                compensate_delay=config.compensate_delay,
                                hardware=rig_overrides(config))
    result = run_campaign(settings, client=client, scheduler=scheduler, workers=processes,
                          plan=plan, on_row=progress)
    outcomes = [robustness_outcome(row) for row in result.rows]
    successes = sum(o["success"] for o in outcomes)
    return {"task": task, "trials": settings.trials, "seed": settings.seed,
            "success_rate": successes / settings.trials,
            "ci95": list(wilson_interval(successes, settings.trials)), "successes": successes,
            "param_spread": settings.mismatch,
            "mismatch": settings.mismatch, "dropout_probability": settings.dropout_probability,
            "processes": len(result.workers), "config": config.describe(),
            "outcomes": outcomes, "seconds": result.wall_s}


def robustness_outcome(row) -> dict:
    """A row as one of ``robustness()``'s outcomes."""
    perturbation = {"trial": row["trial"], **{k: row[k] for k in (
        "camera_seed", "I_factor", "b_factor", "Rb_factor", "c_o_factor", "dropout_probability")
        if k in row}}
    return {"success": row["success"], "failure_reason": row["failure_reason"],
            "tracking_psi_rms": row.get("tracking_psi_rms"),
            "frames_dropped": row.get("frames_dropped"),
            "frames_rejected": row.get("frames_rejected"),
            "perturbation": perturbation, "seconds": row["wall_s"], "worker": row["worker"]}
