"""Figures of the double hoop: the drop plot and drawing helpers for the hoop geometry."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .plant import Mode  # noqa: E402

__all__ = ["plot_drop", "draw_hoops", "MODE_COLORS"]

#: One colour per mode, shared by every figure and the Meshcat views.
MODE_COLORS = {Mode.OUTER: "tab:blue", Mode.FREE: "tab:red", Mode.INNER: "tab:green"}


def draw_hoops(ax, params, theta: float = 0.0):
    """Draw both hoops (and a marker showing the rotation ``theta``) on ``ax``, x to the right.

    The paper's x axis points down; plots use right = y, up = -x so that the bottom is down.
    """
    s = np.linspace(0, 2 * np.pi, 200)
    for radius in (params.Ro, params.Ri):
        ax.plot(radius * np.sin(s), -radius * np.cos(s), color="0.3", lw=1.5)
    ax.plot([0, params.Ro * np.sin(theta)], [0, -params.Ro * np.cos(theta)], color="0.6", lw=0.8)
    ax.set_aspect("equal")
    ax.set_xlim(-1.15 * params.Ro, 1.15 * params.Ro)
    ax.set_ylim(-1.15 * params.Ro, 1.15 * params.Ro)
    ax.axis("off")


def ball_xy(trajectory):
    """The ball centre in plot coordinates (right, up) for each sample of a hoop trajectory."""
    psi, r = trajectory.column("psi"), trajectory.column("r")
    return r * np.sin(psi), -r * np.cos(psi)


def plot_drop(trajectory, params, path=None):
    """psi, r and mode against time, and the ball's path in the hoops, coloured by mode.

    Parameters
    ----------
    trajectory : HybridTrajectory
    params : HoopParams
    path : str or Path, optional
        Where to save the PNG; the figure is returned either way.
    """
    fig = plt.figure(figsize=(10, 5.5), layout="constrained")
    grid = fig.add_gridspec(3, 2, width_ratios=[1.6, 1])
    axes = [fig.add_subplot(grid[i, 0]) for i in range(3)]
    t = trajectory.t
    for ax, name, label in zip(axes[:2], ("psi", "r"), (r"$\psi$ [rad]", r"$r$ [m]")):
        ax.plot(t, trajectory.column(name), color="k", lw=1)
        ax.set_ylabel(label)
    axes[2].step(t, trajectory.mode, where="post", color="k")
    axes[2].set_yticks([m.value for m in Mode], [f"{m.name} (S{m.value})" for m in Mode])
    axes[2].set_xlabel("t [s]")
    for tj, _, _ in trajectory.events:
        for ax in axes:
            ax.axvline(tj, color="0.8", lw=0.8, zorder=0)
    ax = fig.add_subplot(grid[:, 1])
    draw_hoops(ax, params)
    x, y = ball_xy(trajectory)
    for mode, color in MODE_COLORS.items():
        sel = np.where(trajectory.mode == mode, 1.0, np.nan)
        ax.plot(x * sel, y * sel, color=color, lw=1.5, label=mode.name.lower())
    ax.legend(loc="upper right", fontsize=8, frameon=False)
    fig.suptitle("Ball in a double hoop: a drop")
    if path is not None:
        fig.savefig(path, dpi=120)
        plt.close(fig)
    return fig
