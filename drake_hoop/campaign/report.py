"""A campaign's table and its summary: columns, rows as text and back, success rates with Wilson
intervals per sweep point, and the outcome figure.
"""

from __future__ import annotations

import math

from .settings import CampaignSettings
from .trials import INPUT_COLUMNS, OUTPUT_COLUMNS

__all__ = [
    "COMMON_COLUMNS",
    "columns",
    "format_row",
    "parse_row",
    "wilson_interval",
    "summarize",
    "outcome_figure",
]

#: The columns every table starts with.
COMMON_COLUMNS = ["trial", "success", "failure_reason", "wall_s", "worker"]

_INTEGER = {"trial", "latency_periods", "replicate", "camera_seed", "juggler_seed",
            "juggle_periods", "frames_dropped", "frames_rejected", "tracking_from_impact",
            "n_impacts"}
_BOOLEAN = {"success", "compensate_delay"}
_TEXT = {"failure_reason", "worker", "task", "layer"}

#: The two-sided 95 % normal quantile.
Z_95 = 1.959963984540054


def columns(settings: CampaignSettings) -> list:
    """The table's columns for the campaign's kind, in order."""
    return COMMON_COLUMNS + INPUT_COLUMNS[settings.kind] + OUTPUT_COLUMNS[settings.kind]


def format_row(settings: CampaignSettings, row: dict) -> list:
    """A row as the table's text fields (floats in full precision, None as empty).

    Parameters
    ----------
    settings : CampaignSettings
        The campaign, whose kind sets the table's columns (`columns`).
    row : dict
        A trial's result by column name; missing columns are written empty.
    """
    out = []
    for name in columns(settings):
        value = row.get(name)
        if value is None:
            out.append("")
        elif name in _BOOLEAN:
            out.append("1" if value else "0")
        elif isinstance(value, float):
            out.append(repr(float(value)))
        else:
            out.append(str(value))
    return out


def parse_row(settings: CampaignSettings, fields: list) -> dict:
    """The row back from its text fields.

    Parameters
    ----------
    settings : CampaignSettings
        The campaign, whose kind sets the table's columns (`columns`).
    fields : list of str
        One line of the table, split into its text fields.

    Raises
    ------
    ValueError
        If the fields are not a row of this campaign's table (count or a value).
    """
    names = columns(settings)
    if len(fields) != len(names):
        raise ValueError(f"expected {len(names)} fields, got {len(fields)}")
    row = {}
    for name, text in zip(names, fields):
        if name in _TEXT:
            row[name] = text
        elif text == "":
            row[name] = None
        elif name in _BOOLEAN:
            if text not in ("0", "1"):
                raise ValueError(f"{name} must be 0 or 1, got {text!r}")
            row[name] = text == "1"
        elif name in _INTEGER:
            row[name] = int(text)
        else:
            row[name] = float(text)
    if row["trial"] is None or row["success"] is None:
        raise ValueError("trial and success must not be empty")
    return row


def wilson_interval(successes: int, trials: int, z: float = Z_95) -> tuple:
    """The Wilson score interval of a success rate (95 % by default); (0, 1) for no trials.

    For k successes in n trials, p = k / n: centre (p + z^2 / 2n) / (1 + z^2 / n), half-width
    z sqrt(p (1 - p) / n + z^2 / 4n^2) / (1 + z^2 / n).

    Parameters
    ----------
    successes : int
        Number of successes k.
    trials : int
        Number of trials n (>= 0).
    z : float, optional
        The normal quantile of the confidence level (`Z_95`, 1.96: 95 %, by default).
    """
    if trials == 0:
        return 0.0, 1.0
    p = successes / trials
    denominator = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denominator
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denominator
    return max(0.0, centre - half), min(1.0, centre + half)


def _rate(rows) -> dict:
    n = len(rows)
    k = sum(bool(r["success"]) for r in rows)
    low, high = wilson_interval(k, n)
    return {"trials": n, "successes": k, "success_rate": k / n if n else None,
            "wilson_95": [low, high]}


def summarize(settings: CampaignSettings, rows) -> dict:
    """Counts and success rates: overall and per sweep point (with the 95 % Wilson interval).

    Only rows of the campaign's trials (index below ``settings.total_trials``) count.

    Parameters
    ----------
    settings : CampaignSettings
        The campaign (its sweep points, kind and ``total_trials``).
    rows : iterable of dict
        The trials' rows (as `parse_row` gives them).
    """
    rows = [r for r in rows if r["trial"] < settings.total_trials]
    points = settings.points()
    groups = []
    for number, point in enumerate(points):
        mine = [r for r in rows if r["trial"] % len(points) == number]
        group = dict(point, **_rate(mine))
        if settings.kind == "juggle":
            errors = [r["max_timing_error_s"] for r in mine
                      if r.get("max_timing_error_s") is not None]
            group["worst_timing_error_s"] = max(errors) if errors else None
        groups.append(group)
    failures = {}
    for r in rows:
        if not r["success"]:  # "fell off at t = 2.369 s" and "... 2.371 s" are one reason
            reason = r["failure_reason"].split(" at t =")[0]
            failures[reason] = failures.get(reason, 0) + 1
    return {"total_trials": settings.total_trials, "finished": len(rows),
            "overall": _rate(rows), "groups": groups,
            "failure_reasons": dict(sorted(failures.items(), key=lambda kv: -kv[1])[:10])}


def outcome_figure(settings: CampaignSettings, summary: dict):
    """Success rate with its 95 % Wilson interval against the sweep's variable, one series per
    variant (latency: compensation on and off); returns the matplotlib figure.

    Parameters
    ----------
    settings : CampaignSettings
        The campaign (its kind picks the x axis and the series).
    summary : dict
        Its `summarize` result.
    """
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0), layout="constrained")
    groups = summary["groups"]
    series = {"latency": [("compensation on", lambda g: g["compensate_delay"]),
                          ("compensation off", lambda g: not g["compensate_delay"])]}.get(
        settings.kind, [(None, lambda g: True)])
    x_name, x_label = {"robustness": ("task", "task"),
                       "latency": ("latency_periods", "camera latency [control periods]"),
                       "spread": ("spread", "largest relative error of I, b, Rb, c_o"),
                       "juggle": ("period", "reference period T_r [s]")}[settings.kind]
    for label, keep in series:
        mine = [g for g in groups if keep(g) and g["trials"]]
        x = list(range(len(mine))) if settings.kind == "robustness" else [g[x_name] for g in mine]
        rate = [g["success_rate"] for g in mine]
        # max(0, ...): at a rate of 0 or 1 the interval's end equals the rate up to rounding
        low = [max(0.0, g["success_rate"] - g["wilson_95"][0]) for g in mine]
        high = [max(0.0, g["wilson_95"][1] - g["success_rate"]) for g in mine]
        ax.errorbar(x, rate, yerr=[low, high], fmt="o-", capsize=4, label=label)
    if settings.kind == "robustness":
        ax.set_xticks([0], [settings.task])
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel(x_label)
    ax.set_ylabel("success rate (95 % Wilson interval)")
    per_point = ", ".join(sorted({str(g["trials"]) for g in groups}))
    ax.set_title(f"{settings.kind} campaign: {summary['finished']} trials "
                 f"({per_point} per point, seed {settings.seed})", fontsize=10)
    if settings.kind == "latency":
        ax.legend()
    ax.grid(alpha=0.3)
    return fig
