"""Pictures of the verified regions: a stationary region's slice over its sampled outcomes, and
the funnel's psi band along the Task-1 plan.

pyplot is imported inside each function (the model layer never chooses a backend); the callers
save the returned figure.
"""

from __future__ import annotations

import numpy as np

__all__ = ["plot_region", "plot_funnel"]


def plot_region(region, validation=None):
    """The (psi, psi_dot) slice of the certified ellipse at theta_dot = 0 over sampled outcomes.

    Parameters
    ----------
    region : RegionOfAttraction
    validation : dict, optional
        From `validate_region`: each sample is drawn at its (psi, psi_dot), green if it
        converged, red if not; "o" for the slice samples, "." for volume and "x" for boundary
        samples (these have theta_dot != 0, so they are projections).

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 5), layout="constrained")
    markers = {"slice": "o", "inside": ".", "boundary": "x"}
    for sample in (validation or {}).get("samples", []):
        psi, psi_dot = sample["x0"][2], sample["x0"][3]
        ax.plot(psi, psi_dot, markers[sample["kind"]], ms=4, alpha=0.7,
                color="tab:green" if sample["converged"] else "tab:red")
    edge = region.slice_ellipse()
    ax.plot(edge[:, 0], edge[:, 1], color="k", lw=2, label=f"certified, rho = {region.rho:.3g}")
    ax.plot(region.x_eq[2], region.x_eq[3], "k+", ms=10)
    ax.plot([], [], "o", color="tab:green", label="converged")
    ax.plot([], [], "o", color="tab:red", label="failed")
    ax.set_xlabel("psi (rad)")
    ax.set_ylabel("psi_dot (rad/s)")
    ax.set_title(f"{region.name} LQR: certified region (theta_dot = 0 slice), {region.solver}")
    ax.legend(loc="upper right", fontsize=8)
    return fig


def plot_funnel(funnel):
    """The funnel's psi band over time around the plan's psi*(t), with the accepted level's runs.

    Parameters
    ----------
    funnel : Funnel

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5), layout="constrained")
    t = funnel.times
    band = np.array([funnel.psi_band(ti) for ti in t])
    ax.fill_between(t, band[:, 0], band[:, 1], color="tab:blue", alpha=0.25,
                    label=f"funnel, rho(0) = {funnel.rho0:.3g}")
    ax.plot(t, [funnel.x_nominal(ti)[2] for ti in t], color="tab:blue", lw=2, label="plan psi*(t)")
    for i, run in enumerate(funnel.runs):
        ax.plot(run[:, 0], run[:, 1], color="0.3", lw=0.8, label="runs from its boundary"
                if i == 0 else None)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("psi (rad)")
    ax.set_title("Task 1: funnel around the TVLQR (psi projection)")
    ax.legend(fontsize=8)
    return fig
