"""Seeded Monte Carlo of the rig loop: camera noise, dropped frames and model mismatch.

Trials run in worker processes (Drake's Python `MonteCarloSimulation` is serial under the GIL).
Plans hold Drake trajectories, which do not pickle; they travel to the workers as knot data.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Callable

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

from ...checks import check_instance, check_integer, check_positive, check_probability
from ..params import Hoop, HoopParams, rolling_coefficients
from .loop import HardwareConfig, check_task

__all__ = ["draw_perturbation", "perturbed_config", "portable_plan", "restore_plan", "robustness"]


def draw_perturbation(seed: int, trial: int, mismatch: float = 0.05,
                      dropout_probability: float = 0.05) -> dict:
    """The perturbation of one robustness trial, drawn from ``default_rng((seed, trial))``.

    I, b, Rb and the outer-hoop gravity coefficient c_o of the true plant are scaled by
    independent factors uniform in [1 - mismatch, 1 + mismatch] (``mismatch`` is the relative
    parameter spread); the camera gets its own seed (noise, dropouts) and drops frames with
    ``dropout_probability``. (The c_o factor is drawn last, so that the other draws are those
    of a perturbation of I, b and Rb alone.)
    """
    rng = np.random.default_rng((int(seed), int(trial)))
    factors = rng.uniform(1 - mismatch, 1 + mismatch, size=3)
    camera_seed = int(rng.integers(0, 2**31 - 1))
    c_o_factor = float(rng.uniform(1 - mismatch, 1 + mismatch))
    return {"trial": int(trial), "camera_seed": camera_seed,
            "I_factor": float(factors[0]), "b_factor": float(factors[1]),
            "Rb_factor": float(factors[2]), "c_o_factor": c_o_factor,
            "dropout_probability": float(dropout_probability)}


def perturbed_config(base: HardwareConfig, model: HoopParams, p: dict) -> HardwareConfig:
    """``base`` with the true plant of perturbation ``p`` (a `draw_perturbation` result) around
    ``model``, and its camera seed and frame-drop probability.

    The true c_o is the model's outer gravity coefficient (its ``c_o``, or m g (Ro - Rb))
    times ``p["c_o_factor"]`` (1 if absent)."""
    c_o = rolling_coefficients(model, Hoop.OUTER).c * p.get("c_o_factor", 1.0)
    truth = model.replace(I=model.I * p["I_factor"], b=model.b * p["b_factor"],
                          Rb=model.Rb * p["Rb_factor"],
                          c_o=c_o if (model.c_o is not None or "c_o_factor" in p) else None)
    return base.replace(plant_params=truth, seed=p["camera_seed"],
                        dropout_probability=p["dropout_probability"])


def portable_plan(value):
    """A plan (or any value holding trajectories) as plain picklable data: Drake trajectories do
    not pickle. `restore_plan` inverts it."""
    if isinstance(value, PiecewisePolynomial):
        breaks = np.array(value.get_segment_times())
        degree = max(value.getSegmentPolynomialDegree(i) for i in range(value.get_number_of_segments()))
        values = np.hstack([value.value(t) for t in breaks])
        if degree <= 1:
            return ("__pp_foh__", breaks, values)
        if degree == 3:
            slopes = np.hstack([value.derivative(1).value(t) for t in breaks])
            return ("__pp_hermite__", breaks, values, slopes)
        raise TypeError(f"cannot ship a PiecewisePolynomial of degree {degree}")
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        fields = {}
        for f in dataclasses.fields(value):
            v = getattr(value, f.name)
            fields[f.name] = None if f.name == "model" else portable_plan(v)
        return ("__dataclass__", type(value), fields)
    if isinstance(value, dict):
        return {k: portable_plan(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)) and not isinstance(value, str):
        return type(value)(portable_plan(v) for v in value)
    return value


def restore_plan(value):
    """The value `portable_plan` made, with its trajectories rebuilt."""
    if isinstance(value, tuple) and value and isinstance(value[0], str):
        tag = value[0]
        if tag == "__pp_foh__":
            return PiecewisePolynomial.FirstOrderHold(value[1], value[2])
        if tag == "__pp_hermite__":
            return PiecewisePolynomial.CubicHermite(value[1], value[2], value[3])
        if tag == "__dataclass__":
            cls, fields = value[1], value[2]
            return cls(**{k: restore_plan(v) for k, v in fields.items()})
    if isinstance(value, dict):
        return {k: restore_plan(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)) and not isinstance(value, str):
        return type(value)(restore_plan(v) for v in value)
    return value


def robustness(task, trials: int = 100, seed: int = 0, processes: int | None = None, *,
               workers: int | None = None, plan=None, config: HardwareConfig | None = None,
               mismatch: float = 0.05,
               dropout_probability: float = 0.05,
               on_trial: Callable[[dict], None] | None = None) -> dict:
    """Seeded Monte Carlo of the hardware loop: noise, dropped frames and model mismatch.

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
    config : HardwareConfig, optional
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
    from ...campaign.runner import one_worker_count

    workers = one_worker_count(workers, processes) or os.cpu_count() or 1
    mismatch = check_positive("mismatch", mismatch, allow_zero=True)
    if not mismatch < 1.0:
        raise ValueError(f"mismatch must be in [0, 1), got {mismatch!r}")
    dropout_probability = check_probability("dropout_probability", dropout_probability)
    config = check_instance("config", config if config is not None else HardwareConfig(),
                            HardwareConfig, "a HardwareConfig")
    from ...campaign import run_robustness_campaign  # the campaign layer runs the trials

    result = run_robustness_campaign(task, trials, seed, workers=workers, plan=plan, config=config,
                                     mismatch=mismatch, dropout_probability=dropout_probability,
                                     progress=on_trial)
    return dict(result, task=task.name)
