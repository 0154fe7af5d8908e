"""Campaigns: thousands of seeded trials of the hoop rig or the juggler, scheduled by Dask.

A campaign is `CampaignSettings` (kind, trials per sweep point, seed, the sweep); each trial is a
pure function of (settings, trial index), so the table is the same on one worker or on ten.
`run_campaign` runs the trials that are missing on a local Dask cluster or an existing one and
hands back each row as it finishes; `summarize` gives success rates with 95 % Wilson intervals
per sweep point; `outcome_figure` plots them. ``drake-hoop campaign`` stores the rows as they come
(``drake_hoop.app.campaign``).

Modules
-------
settings
    `CampaignSettings`, the kinds, the bounds, `trial_seed`.
trials
    The trial functions (the only calls into the hoop and juggler libraries).
report
    The table's columns and text form, `wilson_interval`, `summarize`, `outcome_figure`.
runner
    `run_campaign` on Dask, `run_robustness_campaign` (``robustness()``'s summary).
robustness
    `robustness`, the rig's seeded Monte Carlo of one hoop task.
plans
    `portable_plan` / `restore_plan`: plans as picklable data for the workers.

May import: ``drake_hoop.hoop``, ``drake_hoop.juggler`` and the shared bottom layers.
"""

from .plans import portable_plan, restore_plan
from .report import columns, format_row, outcome_figure, parse_row, summarize, wilson_interval
from .runner import (MAX_WORKERS, CampaignResult, dask_client, run_campaign,
                     run_robustness_campaign)
from .settings import KINDS, MAX_TRIALS, CampaignSettings, trial_seed
from .robustness import robustness
from .trials import run_trial, trial_inputs

__all__ = [
    "KINDS", "MAX_TRIALS", "MAX_WORKERS", "CampaignSettings", "CampaignResult", "trial_seed",
    "trial_inputs", "run_trial", "run_campaign", "run_robustness_campaign", "dask_client",
    "columns", "format_row", "parse_row", "wilson_interval", "summarize", "outcome_figure",
    "robustness", "portable_plan", "restore_plan",
]
