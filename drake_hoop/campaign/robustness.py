"""The rig's seeded Monte Carlo as a robustness campaign: `robustness`.

Trials run in worker processes (Drake's Python `MonteCarloSimulation` is serial under the GIL);
the table of trials is that of ``drake-hoop campaign robustness``.
"""

from __future__ import annotations

import os
from typing import Callable

from ..checks import check_instance, check_integer, check_positive, check_probability
from ..hoop.rig.config import RigConfig, check_task
from .runner import one_worker_count, run_robustness_campaign

__all__ = ["robustness"]


def robustness(task, trials: int = 100, seed: int = 0, processes: int | None = None, *,
               workers: int | None = None, plan=None, config: RigConfig | None = None,
               mismatch: float = 0.05,
               dropout_probability: float = 0.05,
               on_trial: Callable[[dict], None] | None = None) -> dict:
    """Seeded Monte Carlo of the rig loop: noise, dropped frames and model mismatch.

    Trial i draws `draw_perturbation` ``(seed, i)``: the camera's own noise seed, 5 % dropped
    frames, and the true plant's I, b, Rb and c_o scaled by up to +-``mismatch``; the EKF and
    the controllers keep the nominal model. The trials run as a robustness campaign
    (`drake_hoop.campaign.run_robustness_campaign`) on a local Dask cluster of ``workers``
    worker processes; the result does not depend on the number of workers.

    Parameters
    ----------
    task : LoopTask or ThrowTask
    trials : int
        Number of trials (>= 1).
    seed : int
        Seed of the whole sweep (>= 0).
    processes : int, optional
        The older name of ``workers`` (either may be given).
    workers : int, optional
        Worker processes (>= 1); ``os.cpu_count()`` by default, 1 runs in this process (the
        ``--workers`` of ``drake-hoop robustness``).
    plan : optional
        The task's plan; ``task.plan()`` (its defaults) if omitted.
    config : RigConfig, optional
        The unperturbed settings (latency, noise, motor ...).
    mismatch : float
        The parameter spread: largest relative error of I, b, Rb and c_o (0.05).
    dropout_probability : float
        Probability of a dropped frame (0.05).
    on_trial : callable, optional
        Called with each trial's campaign row (``trial``, ``success``, ...) as it finishes
        (e.g. to draw a progress bar).

    Returns
    -------
    dict
        ``task``, ``trials``, ``seed``, ``success_rate``, ``ci95`` (its Wilson interval),
        ``successes``, ``config``, ``outcomes``
        (per trial: perturbation drawn, success, failure reason, tracking error, frames) and
        ``seconds``.
    """
    task = check_task(task)
    trials = check_integer("trials", trials, minimum=1)
    seed = check_integer("seed", seed, minimum=0)
    workers = one_worker_count(workers, processes) or os.cpu_count() or 1
    mismatch = check_positive("mismatch", mismatch, allow_zero=True)
    if not mismatch < 1.0:
        raise ValueError(f"mismatch must be in [0, 1), got {mismatch!r}")
    dropout_probability = check_probability("dropout_probability", dropout_probability)
    config = check_instance("config", config if config is not None else RigConfig(),
                            RigConfig, "a RigConfig")
    result = run_robustness_campaign(task, trials, seed, workers=workers, plan=plan,
                                     config=config,
                                     mismatch=mismatch, dropout_probability=dropout_probability,
                                     progress=on_trial)
    return dict(result, task=task.name)
