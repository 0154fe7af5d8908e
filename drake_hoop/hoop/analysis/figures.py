"""Figures of the double hoop: the drop plot, the task figures (paper figs. 6 and 7) and drawing helpers."""

from __future__ import annotations

import numpy as np

from ..model.plant import Mode
from ..rig.camera import tick_index

__all__ = ["plot_drop", "draw_hoops", "ball_xy", "MODE_COLORS", "plot_task1", "plot_task2",
           "plot_rig", "PLAN_COLORS"]

#: One colour per mode, shared by every figure and the Meshcat views.
MODE_COLORS = {Mode.OUTER: "tab:blue", Mode.FREE: "tab:red", Mode.INNER: "tab:green"}


def draw_hoops(ax, params, theta: float = 0.0):
    """Draw both hoops (and a marker showing the rotation ``theta``) on ``ax``, x to the right.

    The paper's x axis points down; plots use right = y, up = -x so that the bottom is down.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        The axes to draw on (set to equal aspect, without axes, limits 1.15 Ro).
    params : HoopParams
        The hoop radii ``Ro`` and ``Ri``, m.
    theta : float, optional
        The hoop angle the marker shows, rad (0 by default: pointing down).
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


def plot_drop(trajectory, params):
    """psi, r and mode against time, and the ball's path in the hoops, coloured by mode.

    Parameters
    ----------
    trajectory : HybridTrajectory
    params : HoopParams
    """
    import matplotlib.pyplot as plt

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
    return fig


#: Colours of the nominal plan and the closed-loop runs in the task figures.
PLAN_COLORS = {"plan": "k", "feedback": "tab:blue", "feedforward": "tab:orange",
               "closed loop": "tab:blue"}

_STATE_LABELS = (r"$\theta$ [rad]", r"$\dot\theta$ [rad/s]", r"$\psi$ [rad]",
                 r"$\dot\psi$ [rad/s]")


def _ball_at(t_query, t, x, r):
    """Ball centre (plot coordinates) at time ``t_query`` from samples, or None past the end."""
    if t_query > t[-1] + 1e-9:
        return None
    i = min(int(np.searchsorted(t, t_query)), len(t) - 1)
    return r[i] * np.sin(x[i, 2]), -r[i] * np.cos(x[i, 2]), x[i, 0]


def _plan_states(plan, dt=1e-3):
    t, x, u = plan.sample(dt)
    return t, x, np.full(t.size, plan.params.Ro - plan.params.Rb)


def _time_plots(fig, grid, plan, runs, instants):
    """theta, theta_dot, psi, psi_dot of the plan and the runs against time, instants as dots."""
    t_plan, x_plan, _ = _plan_states(plan)
    axes = []
    for i, label in enumerate(_STATE_LABELS):
        ax = fig.add_subplot(grid[i // 2, i % 2])
        ax.plot(t_plan, x_plan[:, i], color=PLAN_COLORS["plan"], lw=1.2, ls="--", label="plan")
        for name, traj in runs.items():
            ax.plot(traj.t, traj.state[:, i], color=PLAN_COLORS.get(name, None), lw=1, label=name)
        for tq in instants:
            if tq <= plan.Tf:
                ax.plot(tq, plan.x_traj.value(tq)[i, 0], "o", color="tab:green", ms=4)
        ax.set_ylabel(label)
        axes.append(ax)
    for ax in axes[2:]:
        ax.set_xlabel("t [s]")
    axes[0].legend(fontsize=8, frameon=False)
    return axes


def _strip(fig, grid_row, plan, runs, instants, params):
    """A row of hoop drawings with the ball of the plan and of each run at ``instants``."""
    import matplotlib.pyplot as plt

    t_plan, x_plan, r_plan = _plan_states(plan)
    sub = grid_row.subgridspec(1, len(instants))
    for k, tq in enumerate(instants):
        ax = fig.add_subplot(sub[0, k])
        here = _ball_at(tq, t_plan, x_plan, r_plan)
        if here is None:  # past the plan's end: show the hoop as the first run has it
            first = next(iter(runs.values()))
            theta = _ball_at(min(tq, first.t[-1]), first.t, first.state, first.column("r"))[2]
        else:
            theta = here[2]
        draw_hoops(ax, params, theta=theta)
        ax.set_title(f"t = {tq:.2f} s", fontsize=8)
        if here is not None:
            ax.add_patch(plt.Circle(here[:2], params.Rb, fill=False, color=PLAN_COLORS["plan"],
                                    lw=1.2, ls="--"))
        for name, traj in runs.items():
            ball = _ball_at(tq, traj.t, traj.state, traj.column("r"))
            if ball is not None:
                ax.add_patch(plt.Circle(ball[:2], params.Rb, alpha=0.6,
                                        color=PLAN_COLORS.get(name, "tab:gray")))


def _travel_instants(plan, count):
    """``count`` instants of the plan evenly spaced in the ball's travel (cumulative |d psi|), so
    that the strip shows the ball all the way round rather than bunched where it lingers."""
    t, x, _ = plan.sample(1e-3)
    travel = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(x[:, 2])))])
    return [float(np.interp(s, travel, t)) for s in np.linspace(0.0, travel[-1], count)]


def plot_task1(plan, feedback, feedforward, instants=None, *, title=None,
               psi_marks=()):
    """The figure-6 analogue: plan, feedback (FB) and feedforward (FF) runs of a rolling task (the
    loop by default; any plan on the outer hoop, e.g. a swing, with its own ``title``).

    Top: theta, theta_dot, psi, psi_dot against time (plan dashed); green dots mark the instants of
    the strip below, which draws the ball of the plan (outline) and of each run in the hoop.

    Parameters
    ----------
    plan : PlannedTrajectory
    feedback, feedforward : HybridTrajectory
    instants : sequence of float, optional
        Times of the strip (seven, evenly spaced in the ball's travel, by default).
    title : str, optional
        The figure's title (Task 1's by default).
    psi_marks : sequence of float
        Angles to mark on the psi panel (e.g. a swing's amplitude), rad.
    """
    import matplotlib.pyplot as plt

    instants = list(_travel_instants(plan, 7) if instants is None else instants)
    fig = plt.figure(figsize=(11, 8), layout="constrained")
    grid = fig.add_gridspec(3, 2, height_ratios=[1, 1, 0.9])
    runs = {"feedback": feedback, "feedforward": feedforward}
    axes = _time_plots(fig, grid, plan, runs, instants)
    for psi in psi_marks:
        axes[2].axhline(psi, color="tab:green", lw=0.8, ls=":", zorder=0)
    _strip(fig, grid[2, :], plan, runs, instants, plan.params)
    fig.suptitle(title if title is not None else
                 f"Task 1, loop-the-loop: plan (Tf = {plan.Tf:.2f} s), FB and FF")
    return fig


def _path_by_mode(ax, trajectory, params):
    """The ball's path in the hoops, one colour per mode."""
    draw_hoops(ax, params)
    x, y = ball_xy(trajectory)
    for mode, color in MODE_COLORS.items():
        sel = np.where(trajectory.mode == mode, 1.0, np.nan)
        ax.plot(x * sel, y * sel, color=color, lw=1.5, label=f"{mode.name.lower()} (S{mode.value})")
    ax.plot(x[-1], y[-1], "o", color=MODE_COLORS[Mode(int(trajectory.mode[-1]))], ms=6)
    ax.legend(loc="upper right", fontsize=7, frameon=False)


def plot_task2(plan, closed_loop, instants=None):
    """The figure-7 analogue: the throw plan against the closed loop, and the ball's path.

    Top left: theta, theta_dot, psi, psi_dot of the plan (dashed, up to the release at Tf) and
    of the closed loop (throw, flight, balancing); vertical lines at the release and the landing.
    Top right: the ball's path in the hoops coloured by mode (S1 blue, S2 red, S3 green).
    Bottom: the ball of the plan (outline) and of the closed loop at ``instants``.

    Parameters
    ----------
    plan : PlannedThrow
    closed_loop : HybridTrajectory
    instants : sequence of float, optional
        Five instants evenly spaced in the ball's travel over the plan and one just after the
        landing by default.
    """
    import matplotlib.pyplot as plt

    landing = [t for t, a, b in closed_loop.events if b == Mode.INNER]
    if instants is None:
        instants = _travel_instants(plan, 5)
        instants.append(landing[0] + 0.3 if landing else plan.Tf + 0.3)
    fig = plt.figure(figsize=(13, 8), layout="constrained")
    grid = fig.add_gridspec(3, 3, height_ratios=[1, 1, 0.9], width_ratios=[1, 1, 1.1])
    runs = {"closed loop": closed_loop}
    axes = _time_plots(fig, grid, plan, runs, instants)
    for ax in axes:
        for tj, _, _ in closed_loop.events:
            ax.axvline(tj, color="0.75", lw=0.8, zorder=0)
    _path_by_mode(fig.add_subplot(grid[:2, 2]), closed_loop, plan.params)
    _strip(fig, grid[2, :], plan, runs, instants, plan.params)
    fig.suptitle("Task 2, throw onto the inner hoop: plan (to the release) and closed loop")
    return fig


def plot_rig(trajectory, summary: dict, plan=None):
    """The rig loop's figure: psi (truth, camera frames, the EKF's compensated estimate, the
    plan), the estimate's error against the noise band, commanded and delivered u, true and
    estimated mode.

    Parameters
    ----------
    trajectory : HybridTrajectory
        A `run_rig` run.
    summary : dict
        Its summary.
    plan : optional
        The nominal trajectory to draw.
    """
    import matplotlib.pyplot as plt

    t = trajectory.t
    T = summary["period_s"]
    lag = summary["latency_periods"] if summary["compensate_delay"] else 0
    fig, axes = plt.subplots(4, 1, figsize=(9, 9), sharex=True, layout="constrained")
    ax = axes[0]
    ax.plot(t, trajectory.column("psi"), color="k", lw=1.2, label="true psi")
    valid = trajectory.signals["frame_valid"][:, 0] > 0.5
    ax.plot(t[valid], trajectory.signals["psi_measured"][valid, 0], ".", ms=2, color="tab:orange",
            label=f"camera frame ({summary['latency_s'] * 1e3:.0f} ms late)")
    ax.plot(t, trajectory.signals["x_hat"][:, 2], color="tab:blue", lw=1, label="EKF x[k]")
    if plan is not None:
        tp, xp, _ = plan.sample(0.01)
        ax.plot(tp, xp[:, 2], "--", color="0.5", lw=1, label="plan psi*")
    ax.set_ylabel("psi [rad]")
    ax.legend(fontsize=8, loc="best")
    ax.set_title(f"{summary['task']} through the rig loop: "
                 f"{'success' if summary['success'] else 'FAILED: ' + summary['failure_reason']}",
                 fontsize=10)
    ax = axes[1]
    est = summary.get("estimation", {})
    sigma = est.get("sigma_psi", float("nan"))
    ticks = np.array([tick_index(ti, T) for ti in t])
    psi_frame_time = np.interp((ticks - lag) * T, t, trajectory.column("psi"))
    ax.plot(t, (trajectory.signals["x_delayed"][:, 2] - psi_frame_time) / sigma, color="tab:blue",
            lw=0.8, label="filtered x[k-L] - truth")
    psi_tick_time = np.interp(ticks * T, t, trajectory.column("psi"))
    ax.plot(t, (trajectory.signals["x_hat"][:, 2] - psi_tick_time) / sigma,
            color="tab:purple", lw=0.8, alpha=0.7, label="compensated x[k] - truth")
    ax.axhline(3, color="r", lw=0.8, ls=":")
    ax.axhline(-3, color="r", lw=0.8, ls=":", label="3 sigma")
    ax.set_ylim(-10, 10)
    ax.set_ylabel("psi error [sigma]")
    ax.legend(fontsize=8, loc="upper right")
    ax = axes[2]
    ax.plot(t, trajectory.signals["u_command"][:, 0], color="tab:green", lw=1, label="u commanded")
    ax.plot(t, trajectory.signals["u_motor"][:, 0], color="k", lw=0.8, label="motor theta_ddot")
    ax.set_ylabel("u [rad/s^2]")
    ax.legend(fontsize=8)
    ax = axes[3]
    ax.step(t, trajectory.mode, where="post", color="k", label="true mode")
    ax.step(t, trajectory.signals["mode_hat"][:, 0] + 0.05, where="post", color="tab:blue",
            label="estimated mode")
    ax.set_yticks([m.value for m in Mode], [m.name for m in Mode])
    ax.set_xlabel("t [s]")
    ax.legend(fontsize=8)
    return fig
