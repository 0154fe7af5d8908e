"""A hybrid arc drawn on its hybrid time domain: the state over (t, j), flows and jumps marked.

The hybrid-systems convention of Goebel, Sanfelice and Teel (*Hybrid Dynamical Systems*) and of
the HyEQ Toolbox's ``plotHybrid``: a solution is defined on a hybrid time domain, a union of
intervals [t_j, t_{j+1}] x {j}; it flows along each interval and jumps from (t_{j+1}, j) to
(t_{j+1}, j + 1). `plot_hybrid_time_domain` draws the domain itself (j against t) and each chosen
state component over (t, j) in 3-D: flows as solid lines, jumps as dashed lines from the value
just before (hollow circle) to the value just after (filled circle). Every record of a run
(`drake_hoop.hybrid.HybridTrajectory`: ``t``, ``j``, ``state``, ``state_names``) carries what it
needs. Importing this module does not load pyplot; drawing does.
"""

from __future__ import annotations

import numpy as np

__all__ = ["plot_hybrid_time_domain", "flow_intervals"]


def flow_intervals(j) -> list[slice]:
    """The sample ranges of each flow of a record: consecutive samples with the same jump count.

    A jump lies between the last sample of one range and the first of the next (both at the
    jump's time).
    """
    j = np.asarray(j)
    if j.ndim != 1 or j.size == 0:
        raise ValueError(f"j must be a non-empty 1-D array, got shape {j.shape}")
    cuts = np.flatnonzero(np.diff(j) != 0) + 1
    bounds = np.concatenate(([0], cuts, [j.size]))
    return [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]


def _columns(record, columns) -> list[tuple[int, str]]:
    """(index, name) of the state columns to draw: ``columns`` by name or index, else the first
    two."""
    names = tuple(getattr(record, "state_names", ()) or ())
    width = np.asarray(record.state).shape[1]
    names = names if len(names) == width else tuple(f"x{k + 1}" for k in range(width))
    chosen = columns if columns is not None else range(min(2, width))
    picked = []
    for c in chosen:
        if isinstance(c, str):
            if c not in names:
                raise ValueError(f"no state column {c!r}; columns are {', '.join(names)}")
            c = names.index(c)
        if not 0 <= int(c) < width:
            raise ValueError(f"state column {c!r} out of range 0 to {width - 1}")
        picked.append((int(c), names[int(c)]))
    if not picked:
        raise ValueError("columns must name at least one state column")
    return picked


def plot_hybrid_time_domain(record, columns=None, title: str | None = None):
    """The hybrid time domain of ``record`` and its state over (t, j), flows and jumps marked.

    Parameters
    ----------
    record : HybridTrajectory
        Any record with ``t``, ``j`` and ``state`` (and ``state_names``): a hoop or juggler run.
    columns : sequence of str or int, optional
        The state components drawn over (t, j), by name (e.g. ``("psi", "r")`` for the hoop,
        ``("x11", "x21")`` for the juggler) or index; the first two by default.
    title : str, optional
        The figure's title (``"Hybrid time domain, J jumps"`` by default).

    Returns
    -------
    matplotlib.figure.Figure
        One panel with the domain (j against t), one 3-D panel per column.
    """
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.ticker import MaxNLocator

    t, j = np.asarray(record.t, dtype=float), np.asarray(record.j)
    state = np.asarray(record.state, dtype=float)
    if state.ndim != 2 or state.shape[0] != t.size or j.shape != t.shape:
        raise ValueError(f"t {t.shape}, j {j.shape} and state {state.shape} must have one row "
                         "per sample")
    picked = _columns(record, columns)
    flows = flow_intervals(j)
    fig = plt.figure(figsize=(4.2 + 4.6 * len(picked), 4.4), layout="constrained")
    domain = fig.add_subplot(1, 1 + len(picked), 1)
    for k, flow in enumerate(flows):
        domain.plot(t[flow][[0, -1]], j[flow][[0, -1]], "-", color="C0", lw=2)
        if k + 1 < len(flows):
            after = flows[k + 1].start
            domain.plot([t[after - 1], t[after]], [j[after - 1], j[after]], "--", color="C3")
    domain.set_xlabel("t (s)")
    domain.set_ylabel("j (jumps)")
    domain.yaxis.set_major_locator(MaxNLocator(integer=True))
    domain.set_title("hybrid time domain")
    for panel, (column, name) in enumerate(picked, start=2):
        ax = fig.add_subplot(1, 1 + len(picked), panel, projection="3d")
        ax.set_box_aspect(None, zoom=0.85)  # room for the z label, which the layout leaves out
        x = state[:, column]
        for k, flow in enumerate(flows):
            ax.plot(t[flow], j[flow], x[flow], "-", color="C0", lw=1.2)
            if k + 1 < len(flows):
                before, after = flows[k].stop - 1, flows[k + 1].start
                ax.plot([t[before], t[after]], [j[before], j[after]], [x[before], x[after]],
                        "--", color="C3", lw=1)
                ax.scatter([t[before]], [j[before]], [x[before]], facecolors="none",
                           edgecolors="C3", s=18)
                ax.scatter([t[after]], [j[after]], [x[after]], color="C3", s=14)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("j")
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_zlabel(name, labelpad=10)
        ax.set_title(f"{name} over (t, j)")
    key = [Line2D([], [], color="C0", lw=2, label="flow"),
           Line2D([], [], color="C3", ls="--", label="jump"),
           Line2D([], [], color="C3", marker="o", mfc="none", ls="", label="just before a jump"),
           Line2D([], [], color="C3", marker="o", ls="", label="just after a jump")]
    fig.legend(handles=key, loc="outside lower center", ncols=4, frameon=False)
    jumps = len(flows) - 1
    fig.suptitle(title or f"Hybrid time domain, {jumps} jump{'s' if jumps != 1 else ''}")
    return fig
