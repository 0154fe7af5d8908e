"""Figures of the juggler: analogues of the paper's figures 4-7, 9 and 10, and the comparisons added here.

Every function returns a `matplotlib.figure.Figure` built from package results; the app layer saves it
(`drake_hoop.app.io.save_figure`). pyplot is imported inside each function and the backend is left
to the caller.
"""

from __future__ import annotations

import numpy as np

from .ballistics import flight_state
from .params import JugglerParams

__all__ = ["friction_effect_figure", "tracking_figure", "bounce_figure", "zoom_figure", "piston_figure",
           "ramp_response_figure", "impact_error_figure", "sysid_figure"]

#: The legends' place: outside the axes, at the upper right.
_LEGEND = dict(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))


def _label_time_plot(ax, ylabel: str, title: str) -> None:
    """Label a plot over time: t (s) across, ``ylabel`` up, ``title``, and the legend outside."""
    ax.set_xlabel("t (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(**_LEGEND)


def friction_effect_figure(params: JugglerParams | None = None, period: float = 0.4,
                           n_bounces: int = 4):
    """Figure 4: a frictionless reference bouncing every ``period`` and the ball with friction.

    Both leave the (still) piston at ``gamma period / 2`` at every impact; with friction the ball
    comes back after ``v K`` instead, so its impacts drift ahead of the reference's.

    Parameters
    ----------
    params : JugglerParams, optional
        The ball's parameters (gravity and friction); Table I by default.
    period : float, optional
        The frictionless reference's bounce period, s (0.4 by default).
    n_bounces : int, optional
        How many reference periods to draw (4 by default).
    """
    p = params if params is not None else JugglerParams()
    import matplotlib.pyplot as plt

    v = p.gamma * period / 2
    t = np.linspace(0, n_bounces * period, 2000)
    ref = np.array([v * (s % period) - 0.5 * p.gamma * (s % period) ** 2 for s in t])
    flight = v * p.K
    ball = np.array([flight_state(0.0, v, s % flight, p.g_u, p.g_d)[0] for s in t])
    fig, ax = plt.subplots(figsize=(7, 3.2), layout="constrained")
    ax.plot(t, ref, "r--", label="reference without friction")
    ax.plot(t, ball, "b-", label="ball with friction $a_{fu}$, $a_{fd}$")
    ax.plot(t, 0 * t, "k-.", label="piston")
    _label_time_plot(ax, "height (m)", f"Friction shortens each flight: {flight:.3f} s instead of "
                                       f"{period:.3f} s (fig. 4)")
    return fig


def tracking_figure(run, title: str | None = None):
    """Figure 7: reference r1 and ball height x11 over the run, with the piston.

    Parameters
    ----------
    run : JugglerRun
        The run (with the ``reference`` signal).
    title : str, optional
        The axes' title; by default one naming the period and the layer.
    """
    import matplotlib.pyplot as plt

    tr = run.trajectory
    fig, ax = plt.subplots(figsize=(8, 3.2), layout="constrained")
    ax.plot(tr.t, tr.signals["reference"][:, 0], "r--", label="reference $r_1$")
    ax.plot(tr.t, tr.column("x11"), "b-", label="ball $x_{11}$")
    ax.plot(tr.t, tr.column("x21"), "g-", lw=0.8, label="piston $x_{21}$")
    _label_time_plot(ax, "height (m)", title or (f"Tracking, T_r = {run.setup.period} s, "
                                                 f"{run.setup.layer} loop (fig. 7)"))
    return fig


def bounce_figure(run, thresholds: tuple = (-0.3, 0.3)):
    """Figure 8: the bounce signal, the detector's thresholded output and the true impact times.

    Needs an implementation-layer run (signals ``bounce_signal`` and ``bounce_detected``).

    Parameters
    ----------
    run : JugglerRun
        An implementation-layer run.
    thresholds : (float, float), optional
        The detector's thresholds drawn over the signal, V ((-0.3, 0.3) by default, those of
        `BounceDetector`).
    """
    import matplotlib.pyplot as plt

    tr = run.trajectory
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 3.6), sharex=True, layout="constrained")
    top.plot(tr.t, tr.signals["bounce_signal"][:, 0], lw=0.6, label="bounce signal (V)")
    for level in thresholds:
        top.axhline(level, color="0.5", lw=0.6, ls=":")
    top.set_ylabel("V")
    top.legend(**_LEGEND)
    bottom.step(tr.t, tr.signals["bounce_detected"][:, 0], where="post", lw=0.8,
                label="outside the thresholds")
    for row in run.impacts:
        bottom.axvline(row["t"], color="r", lw=0.5, alpha=0.6)
    bottom.set_ylabel("detector")
    bottom.set_xlabel("t (s)")
    bottom.legend(**_LEGEND)
    top.set_title(f"Bounce signal and detection, T_r = {run.setup.period} s (fig. 8; red: impacts)")
    return fig


def zoom_figure(run, n_impacts: int = 3):
    """Figure 9: close-up of the first impacts, ball against reference.

    Parameters
    ----------
    run : JugglerRun
        The run.
    n_impacts : int, optional
        How many of the first impacts to show (3 by default); the plot ends half a period after the
        last of them.
    """
    import matplotlib.pyplot as plt

    tr = run.trajectory
    times = [r["t"] for r in run.impacts[:n_impacts]]
    t_end = (times[-1] if times else tr.t[-1]) + 0.5 * run.setup.period
    keep = tr.t <= t_end
    fig, ax = plt.subplots(figsize=(7, 3.2), layout="constrained")
    ax.plot(tr.t[keep], tr.signals["reference"][keep, 0], "r--", label="reference $r_1$")
    ax.plot(tr.t[keep], tr.column("x11")[keep], "b-", label="ball $x_{11}$")
    for i, t in enumerate(times):
        ax.axvline(t, color="0.6", lw=0.7)
        ax.annotate(f"impact {i + 1}", (t, ax.get_ylim()[1] * 0.9), fontsize=7, rotation=90)
    _label_time_plot(ax, "height (m)", "Convergence in three impacts (fig. 9)")
    return fig


def piston_figure(run, params: JugglerParams | None = None):
    """Figure 10: piston, the reference it tracks, and the paper's ramp z1, against the stroke.

    Parameters
    ----------
    run : JugglerRun
        The run (with the ``z`` and ``piston_reference`` signals).
    params : JugglerParams, optional
        The parameters whose stroke is drawn; the run's plant parameters by default.
    """
    p = params if params is not None else run.setup.plant_params
    import matplotlib.pyplot as plt

    tr = run.trajectory
    fig, ax = plt.subplots(figsize=(8, 3.2), layout="constrained")
    ax.plot(tr.t, 1e3 * tr.signals["z"][:, 0], color="0.6", lw=0.8, label="ramp $z_1$ (11)-(13)")
    ax.plot(tr.t, 1e3 * tr.signals["piston_reference"][:, 0], "k--",
            label=f"piston reference ({run.setup.policy})")
    ax.plot(tr.t, 1e3 * tr.column("x21"), "g-", label="piston $x_{21}$")
    for y in (p.x21_min, p.x21_max):
        ax.axhline(1e3 * y, color="r", lw=0.8)
    ax.set_ylim(1e3 * p.x21_min * 2.5, 1e3 * p.x21_max * 2.5)
    _label_time_plot(ax, "height (mm)", "Piston and its reference; red: the stroke (fig. 10)")
    return fig


def ramp_response_figure(pd_only: dict, with_pid: dict):
    """Figures 5 and 6: position and velocity response to a ramp, internal PD against the PID.

    Parameters
    ----------
    pd_only, with_pid : dict
        `ramp_response` results with the internal PD alone and with the external PID (arrays
        ``t``, ``reference``, ``x21``, ``x22``).
    """
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(9, 5), sharex=True, layout="constrained")
    for col, (res, name) in enumerate(((pd_only, "internal PD (fig. 5)"),
                                       (with_pid, "external PID (fig. 6)"))):
        axes[0, col].plot(res["t"], 1e3 * res["reference"][:, 0], "r--", label="ramp")
        axes[0, col].plot(res["t"], 1e3 * res["x21"], "b-", label="piston")
        axes[0, col].set_title(name)
        axes[1, col].plot(res["t"], res["reference"][:, 1], "r--", label="ramp")
        axes[1, col].plot(res["t"], res["x22"], "b-", label="piston")
        axes[1, col].set_xlabel("t (s)")
    axes[0, 0].set_ylabel("position (mm)")
    axes[1, 0].set_ylabel("velocity (m/s)")
    axes[0, 1].legend(**_LEGEND)
    return fig


def impact_error_figure(runs: dict, title: str = "Impact errors"):
    """Timing and post-impact speed error per impact for several labelled runs.

    Parameters
    ----------
    runs : dict of str to JugglerRun
        The runs by their legend label.
    title : str, optional
        The figure's title (``"Impact errors"`` by default).
    """
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.2), layout="constrained")
    for label, run in runs.items():
        idx = [r["index"] for r in run.impacts]
        axes[0].plot(idx, [1e3 * r["timing_error_s"] for r in run.impacts], "o-", ms=3, label=label)
        axes[1].plot(idx, [r["speed_error_m_s"] for r in run.impacts], "o-", ms=3, label=label)
    axes[0].set_ylabel("timing error (ms)")
    axes[1].set_ylabel("speed error (m/s)")
    for ax in axes:
        ax.set_xlabel("impact")
        ax.axhline(0, color="k", lw=0.5)
    axes[0].set_ylim(-60, 60)
    axes[1].set_ylim(-0.3, 0.3)
    axes[1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.suptitle(title)
    return fig


def sysid_figure(data, result):
    """One recording with its fitted arcs, and the per-arc estimates against the truth.

    Parameters
    ----------
    data : MocapData
        The recordings; the first drop is drawn with its fitted arcs (`fit_arcs`).
    result : SysIdResult
        The estimates from ``data`` (their per-arc ``samples`` and the ``truth``).
    """
    from .sysid import fit_arcs

    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.2), layout="constrained")
    t, h = data.drops[0]
    axes[0].plot(t, 1e3 * h, ".", ms=2, color="0.5", label="200 Hz samples")
    for arc in fit_arcs(data):
        if arc.drop == 0:
            axes[0].plot(arc.t, 1e3 * arc.value(arc.t), "r-" if arc.rising else "b-", lw=1)
    axes[0].set_xlabel("t (s)")
    axes[0].set_ylabel("height (mm)")
    axes[0].set_title("motion capture and arc fits (red rising, blue falling)")
    for k, name in enumerate(("a_fu", "a_fd")):
        vals = result.samples[name]
        axes[1].plot(np.full(len(vals), k) + 0.05 * np.random.default_rng(k).standard_normal(len(vals)),
                     vals, "o", ms=3)
        axes[1].plot([k - 0.3, k + 0.3], [getattr(result.truth, name)] * 2, "k-")
    axes[1].set_xticks([0, 1], ["a_fu", "a_fd"])
    axes[1].set_ylabel("acceleration (m/s^2)")
    axes[1].set_title("per-arc estimates; line: truth")
    return fig
