"""``drake-hoop juggle`` and ``drake-hoop sysid``, and `run_demo` for the demo page.

``juggle`` writes ``juggle.json`` (per-impact errors, tracking start, piston range), ``juggle.npz``
(t, x, z, r, j and more, with the samples just before and after each impact) and the figures;
``sysid`` writes the Table I analogue (``sysid.json``, ``sysid.md``) and a figure.
"""

from __future__ import annotations

import math
from pathlib import Path

from .cli import add_hidden_alias, add_out_option, print_summary, stage
from .options import integer, real

#: Upper bound of ``juggle --n-periods`` (a run of this many periods takes well under a minute).
MAX_PERIODS = 400

__all__ = ["register", "juggle", "sysid", "run_demo", "write_juggle_outputs", "write_sysid_outputs"]


def write_juggle_outputs(run, out: Path, *, figures: bool = True, extra_runs: dict | None = None) -> list:
    """Write ``juggle.json``, ``juggle.npz`` and the PNGs of ``run`` into ``out``; return the paths.

    Parameters
    ----------
    run : JugglerRun
        The run to write.
    out : Path
        The folder to write into.
    figures : bool, optional
        Also draw and save the PNGs (True by default).
    extra_runs : dict of str to JugglerRun, optional
        Further runs, by label, drawn beside ``run`` in the impact error figure.
    """
    import numpy as np

    from .io import save_figure, save_npz, write_json
    from ..juggler import figures as figs
    from ..juggler.summary import run_summary

    out = Path(out)
    summary = run_summary(run)
    payload = dict(summary, impacts=run.impacts)
    files = []
    path = out / "juggle.json"
    write_json(path, payload)
    files.append(str(path))
    tr = run.trajectory
    path = out / "juggle.npz"
    arrays = dict(t=tr.t, x=tr.state, z=tr.signals["z"], r=tr.signals["reference"], j=tr.j,
                  mode=tr.mode, piston_reference=tr.signals["piston_reference"],
                  impact_times=np.array([r["t"] for r in run.impacts]),
                  reference_impact_times=run.reference_impacts)
    for name in ("bounce_signal", "bounce_detected", "piston_estimate"):
        if name in tr.signals:
            arrays[name] = tr.signals[name]
    save_npz(path, **arrays)
    files.append(str(path))
    if figures:
        named = [(figs.tracking_figure(run), "juggle_tracking.png"),
                 (figs.zoom_figure(run), "juggle_zoom.png"),
                 (figs.piston_figure(run), "juggle_piston.png"),
                 (figs.friction_effect_figure(run.setup.plant_params), "juggle_friction.png")]
        runs = {f"{run.setup.policy}": run}
        runs.update(extra_runs or {})
        named.append((figs.impact_error_figure(runs, "Impact errors against the reference"),
                      "juggle_errors.png"))
        if "bounce_signal" in tr.signals:
            named.append((figs.bounce_figure(run), "juggle_bounces.png"))
        files += [str(save_figure(fig, out / name)) for fig, name in named]
    return files


def write_sysid_outputs(data, result, out: Path, *, figures: bool = True) -> list:
    """Write ``sysid.json``, ``sysid.md`` and ``sysid.png``; return the paths.

    Parameters
    ----------
    data : MocapData
        The recordings identified.
    result : SysIdResult
        The identification of ``data``.
    out : Path
        The folder to write into.
    figures : bool, optional
        Also draw and save the figure (True by default).
    """
    from .io import save_figure, write_json, write_text
    from ..juggler import figures as figs
    from ..juggler.sysid import format_table, table_rows

    out = Path(out)
    files = []
    path = out / "sysid.json"
    write_json(path, dict(table=table_rows(result), rate_hz=data.rate, noise_m=data.noise,
                          drops=len(data.drops)))
    files.append(str(path))
    path = out / "sysid.md"
    write_text(path, "# System identification (Table I analogue)\n\n"
               f"Simulated {data.rate:g} Hz motion capture, noise {data.noise * 1e3:g} mm, "
               f"{len(data.drops)} drops.\n\n" + format_table(result))
    files.append(str(path))
    if figures:
        files.append(str(save_figure(figs.sysid_figure(data, result), out / "sysid.png")))
    return files


def juggle(args) -> int:
    """The ``juggle`` subcommand: one closed-loop run and its outputs."""
    from .io import output_dir
    from ..juggler.loop import JugglerSetup, run_juggler
    from ..juggler.summary import run_summary
    from ..juggler.params import JugglerParams

    if args.n_periods > MAX_PERIODS:
        raise ValueError(f"--n-periods must be at most {MAX_PERIODS}, got {args.n_periods}")
    out = output_dir(args.out)
    true_e = args.restitution_true
    plant_params = JugglerParams() if true_e is None else JugglerParams().replace(e=true_e)
    with stage("set up"):
        setup = JugglerSetup(period=args.period, layer=args.layer, plant_params=plant_params,
                             controller_params=JugglerParams(), policy=args.policy,
                             estimate_restitution=args.estimate_restitution, seed=args.seed,
                             delta=args.delta, peak_length=args.peak_length)
    with stage(f"simulate {args.layer} loop, T_r = {args.period} s"):
        hook = None
        if getattr(args, "meshcat", False):
            from .live_view import live_meshcat_hook  # live Meshcat, paced to real time

            hook = live_meshcat_hook
        run = run_juggler(setup, n_periods=args.n_periods, builder_hook=hook)
    extra = {}
    if args.compare:
        other = "clipped_ramp" if args.policy == "planned" else "planned"
        with stage(f"simulate the {other} piston reference for comparison"):
            extra[other] = run_juggler(setup, n_periods=args.n_periods, policy=other)
    with stage("write outputs"):
        write_juggle_outputs(run, out, extra_runs=extra)
    print_summary(_juggle_rows(run_summary(run)))
    return 0


def _juggle_rows(s) -> list:
    """The ``juggle`` summary as (name, value) rows."""
    eps = s["epsilon_tracking"]["epsilon"]
    short = "the run is too short after impact 5 (use more --n-periods)"
    bounds = s["bounds"] if isinstance(s["bounds"], dict) else {"": s["bounds"]}
    return ([("epsilon after impact 5", eps if eps is not None and math.isfinite(eps) else short),
             ("tracking from impact", s["tracking_from_impact"])]
            + [(f"bound {k}".strip(), v) for k, v in bounds.items()]
            + [("piston range (mm)", f"{s['piston_range_m'][0] * 1e3:.2f} to "
                                     f"{s['piston_range_m'][1] * 1e3:.2f}"),
               ("steady timing offset (ms)", s["steady_timing_offset_s"] * 1e3)])


def sysid(args) -> int:
    """The ``sysid`` subcommand: simulate motion capture, identify, write the Table I analogue."""
    from .io import output_dir
    from ..juggler.params import JugglerParams
    from ..juggler.sysid import format_table, identify, simulate_mocap

    out = output_dir(args.out)
    with stage(f"simulate {args.rate:g} Hz motion capture"):
        data = simulate_mocap(JugglerParams(), rate=args.rate, noise=args.noise, seed=args.seed)
    with stage("fit arcs and impacts"):
        result = identify(data)
    with stage("write outputs"):
        write_sysid_outputs(data, result, out)
    print(format_table(result))
    return 0


def run_demo(out_dir, quick: bool = False) -> dict:
    """Write the juggle and sysid outputs for the demo page into ``out_dir``.

    Runs the ideal loop at T_r = 0.2 s (with the clipped ramp for comparison), the implementation
    layer, the restitution mismatch without and with online estimation, the ramp responses and the
    system identification.

    Parameters
    ----------
    out_dir : str or Path
        The output folder (created if needed).
    quick : bool, optional
        Shorter runs (6 periods instead of 10, three drops instead of six for the identification);
        False by default.

    Returns
    -------
    dict
        ``summary`` (numbers per run) and ``files`` (paths written).
    """
    from .io import jsonable, output_dir, save_figure, write_json
    from ..juggler import figures as figs
    from ..juggler.hardware import ramp_response
    from ..juggler.loop import JugglerSetup, run_juggler
    from ..juggler.summary import run_summary
    from ..juggler.params import JugglerParams
    from ..juggler.sysid import identify, simulate_mocap, table_rows

    out = output_dir(out_dir)
    n = 6 if quick else 10
    files, summary = [], {}
    with stage("juggle: ideal loop, T_r = 0.2 s"):
        run = run_juggler(JugglerSetup(period=0.2), n_periods=n)
        ramp = run_juggler(JugglerSetup(period=0.2, policy="clipped_ramp"), n_periods=n)
        files += write_juggle_outputs(run, out, extra_runs={"clipped_ramp": ramp})
        summary["ideal_0.2"] = run_summary(run)
        summary["ideal_0.2_clipped_ramp"] = run_summary(ramp)
    with stage("juggle: implementation layer, T_r = 0.2 s"):
        hw = run_juggler(JugglerSetup(period=0.2, layer="hardware"), n_periods=n)
        files.append(str(save_figure(figs.tracking_figure(hw), out / "juggle_hardware_tracking.png")))
        summary["hardware_0.2"] = run_summary(hw)
    with stage("juggle: restitution 0.70 against 0.742, without and with estimation"):
        truth = JugglerParams(e=0.70)
        runs = {}
        for est in (False, True):
            r = run_juggler(JugglerSetup(period=0.2, plant_params=truth,
                                         controller_params=JugglerParams(),
                                         estimate_restitution=est), n_periods=max(n, 10))
            label = "estimated e" if est else "assumed e = 0.742"
            runs[label] = r
            summary["restitution_" + ("estimated" if est else "fixed")] = run_summary(r)
        files.append(str(save_figure(figs.impact_error_figure(runs, "True e = 0.70"),
                                     out / "juggle_restitution.png")))
    with stage("ramp responses (figures 5, 6)"):
        pd_only, pid = ramp_response(False), ramp_response(True)
        files.append(str(save_figure(figs.ramp_response_figure(pd_only, pid),
                                     out / "juggle_ramps.png")))
        summary["ramp"] = dict(pd_max_position_error_m=pd_only["max_position_error"],
                               pid_max_position_error_m=pid["max_position_error"],
                               pd_max_velocity_error_m_s=pd_only["max_velocity_error"],
                               pid_max_velocity_error_m_s=pid["max_velocity_error"])
    with stage("system identification"):
        data = simulate_mocap(drop_heights=(0.5, 0.4, 0.3) if quick else
                              (0.55, 0.5, 0.45, 0.4, 0.35, 0.3))
        result = identify(data)
        files += write_sysid_outputs(data, result, out)
        summary["sysid"] = table_rows(result)
    path = out / "juggler_summary.json"
    write_json(path, summary)
    files.append(str(path))
    return dict(summary=jsonable(summary), files=files)


#: ``drake-hoop juggle``: its line in ``drake-hoop --help`` and its own description.
JUGGLE_SUMMARY = 'juggler: closed-loop tracking run (the juggler paper)'
JUGGLE_DESCRIPTION = """\
Drop the ball onto the 1-DOF juggler and track the bouncing reference of period --period with
the hybrid controller of Tian, Koessler and Sanfelice for --n-periods periods; write juggle.json
(every impact's errors, epsilon-tracking), juggle.npz (the record), the figures juggle_*.png and
the replay juggle.html."""


def register(subparsers) -> None:
    """Add ``juggle`` and ``sysid`` to the ``drake-hoop`` command line."""
    p = subparsers.add_parser("juggle", help=JUGGLE_SUMMARY, description=JUGGLE_DESCRIPTION)
    p.add_argument("--period", type=real(), default=0.2,
                   help="reference period T_r, s, from 0.1 (then --delta below 0.1) up to the "
                        "period whose apex reaches the rod's top (default: 0.2)")
    p.add_argument("--delta", type=real(), default=0.1,
                   help="delta of (16): minimum time after the next impact to the one after, s "
                        "(< the period) (default: 0.1)")
    p.add_argument("--layer", choices=("ideal", "hardware"), default="ideal",
                   help="impact events from the plant, or the 1 kHz implementation layer")
    p.add_argument("--restitution-true", type=real(), default=None,
                   help="the plant's restitution (default: the controller's 0.742)")
    p.add_argument("--estimate-restitution", action="store_true",
                   help="estimate the restitution online from the impacts")
    p.add_argument("--policy", choices=("planned", "clipped_ramp", "ramp"), default="planned",
                   help="piston reference")
    p.add_argument("--n-periods", type=integer(), default=10, metavar="N",
                   help=f"number of reference periods to simulate after the drop, 1 to "
                        f"{MAX_PERIODS}")
    add_hidden_alias(p, "--periods", "n_periods", type=integer())
    p.add_argument("--compare", action="store_true",
                   help="also run the other piston reference and plot both")
    p.add_argument("--seed", type=integer(), default=0, help="noise seed (hardware layer), >= 0")
    p.add_argument("--peak-length", type=real(), default=0.1,
                   help="bounce detector's peak length, s (hardware layer; below the period, e.g. "
                        "0.08 at --period 0.1)")
    p.add_argument("--meshcat", action="store_true",
                   help="watch the run live in Meshcat (prints the URL; plays in real time)")
    add_out_option(p, "juggle.json, juggle.npz, juggle_*.png, juggle.html")
    p.set_defaults(func=juggle)
    q = subparsers.add_parser(
        "sysid", help="juggler: identify a_fu, a_fd, e (Table I analogue)",
        description="Simulate motion capture of ball drops on the juggler, fit the friction "
                    "accelerations a_fu, a_fd and the restitution e from the arcs and impacts, "
                    "and write the Table I analogue as sysid.json and sysid.md, and sysid.png.")
    q.add_argument("--rate", type=real(), default=200.0,
                   help="motion-capture rate, Hz (> 0; at most 1e6 samples per drop)")
    q.add_argument("--noise", type=real(), default=1e-4,
                   help="standard deviation of the measured height, m")
    q.add_argument("--seed", type=integer(), default=0, help="seed of the measurement noise, >= 0")
    add_out_option(q, "sysid.json, sysid.md, sysid.png")
    q.set_defaults(func=sysid)
