"""Subcommands of ``drake-hoop`` for the double hoop: ``drop`` (and the tasks, registered below)."""

from __future__ import annotations

import pathlib

import numpy as np

from ..cli import stage
from .figures import plot_drop
from .params import HoopParams
from .plant import Mode
from .simulate import simulate_hoop

__all__ = ["register", "run_drop", "run_task1", "run_task2"]


def _out_dir(path) -> pathlib.Path:
    out = pathlib.Path(path)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {str(out)!r} exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    return out


def run_drop(args) -> int:
    """``drake-hoop drop``: simulate a drop, print the events, write drop.npz and drop.png."""
    out = _out_dir(args.out)
    params = HoopParams()
    with stage("simulation"):
        trajectory = simulate_hoop([0.0, 0.0, args.psi0, args.psi_dot0], mode=Mode.OUTER,
                                   u=args.u, t_final=args.t_final, params=params)
    for t, a, b in trajectory.events:
        print(f"  t = {t:.6f} s: {Mode(a).name} -> {Mode(b).name}")
    trajectory.save_npz(out / "drop.npz")
    with stage("figure"):
        plot_drop(trajectory, params, out / "drop.png")
    print(f"wrote {out / 'drop.npz'} and {out / 'drop.png'}")
    return 0


def _finite(text: str) -> float:
    import argparse

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not np.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def _nonnegative(text: str) -> float:
    import argparse

    value = _finite(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}")
    return value


def _positive(text: str) -> float:
    import argparse

    value = _finite(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return value


def _knots(text: str) -> int:
    import argparse

    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 5, got {text!r}") from None
    if value < 5:
        raise argparse.ArgumentTypeError(f"expected an integer >= 5, got {text!r}")
    return value


def _add_task_options(p) -> None:
    """Options shared by ``task1`` and ``task2``."""
    p.add_argument("--out", default="out", help="output directory")
    p.add_argument("--loop", choices=("ideal", "hardware"), default="ideal",
                   help="ideal: continuous full-state feedback; hardware: the sampled loop of "
                        "drake_hoop.hoop.hardware")
    p.add_argument("--meshcat", action="store_true", help="attach a Meshcat visualiser")
    p.add_argument("--quick", action="store_true", help="coarse, fast settings")


def run_task1(args) -> int:
    """``drake-hoop task1``: plan and stabilise the loop-the-loop, write the files of issue 3."""
    from .control import run_task1_outputs

    result = run_task1_outputs(_out_dir(args.out), quick=args.quick, u_max=args.u_max,
                               t_max=args.t_max, knots=args.knots, psi0=args.psi0,
                               loop=args.loop, meshcat=args.meshcat, args=args)
    s = result["summary"]
    print(f"  plan: Tf = {s['plan']['Tf']:.3f} s, cost = {s['plan']['cost']:.1f}; "
          f"FB completed: {s['feedback']['completed_loop']}, "
          f"FF left the hoop: {s['feedforward']['left_hoop']}")
    print("wrote " + ", ".join(result["files"].values()))
    return 0


def run_task2(args) -> int:
    """``drake-hoop task2``: throw the ball onto the inner hoop and balance it, write issue 4's files."""
    from .control import run_task2_outputs

    result = run_task2_outputs(_out_dir(args.out), quick=args.quick, u_max=args.u_max,
                               t_max=args.t_max, knots=args.knots, psi0=args.psi0,
                               loop=args.loop, meshcat=args.meshcat, args=args)
    s = result["summary"]
    c = s["closed_loop"]
    print(f"  release psi = {s['release']['psi']:.4f} rad, psi_dot = {s['release']['psi_dot']:.3f} "
          f"rad/s, theta_dot_des = {s['theta_dot_des']:.3f} rad/s; landed: {c['landed']}, "
          f"stayed on the inner hoop: {c['stayed_on_inner']}")
    print("wrote " + ", ".join(result["files"].values()))
    return 0


def _register_tasks(subparsers) -> None:
    """Add ``task1`` and ``task2``."""
    p = subparsers.add_parser("task1", help="Task 1: roll the ball once around the outer hoop")
    p.add_argument("--u-max", type=_positive, default=100.0, help="input bound, rad/s^2")
    p.add_argument("--t-max", type=_positive, default=3.0, help="bound on the final time, s")
    p.add_argument("--knots", type=_knots, default=None, help="collocation knots (51; 31 quick)")
    p.add_argument("--psi0", type=_finite, default=0.05,
                   help="initial ball angle of the FB and FF runs, rad")
    _add_task_options(p)
    p.set_defaults(func=run_task1)

    p = subparsers.add_parser("task2", help="Task 2: throw the ball onto the inner hoop, balance it")
    p.add_argument("--u-max", type=_positive, default=100.0, help="input bound, rad/s^2")
    p.add_argument("--t-max", type=_positive, default=3.0, help="bound on the release time, s")
    p.add_argument("--knots", type=_knots, default=None, help="collocation knots (51; 31 quick)")
    p.add_argument("--psi0", type=_finite, default=0.0, help="initial ball angle, rad")
    _add_task_options(p)
    p.set_defaults(func=run_task2)


def register(subparsers) -> None:
    """Add the double-hoop subcommands to ``subparsers``."""
    p = subparsers.add_parser("drop", help="drop the ball from the outer hoop and watch the modes")
    p.add_argument("--psi0", type=_finite, default=2.6, help="initial ball angle, rad (0 = bottom)")
    p.add_argument("--psi-dot0", type=_finite, default=3.0, help="initial ball rate, rad/s")
    p.add_argument("--u", type=_finite, default=0.0, help="constant hoop acceleration, rad/s^2")
    p.add_argument("--t-final", type=_nonnegative, default=1.0, help="duration, s (>= 0)")
    p.add_argument("--out", default="out", help="output directory")
    p.set_defaults(func=run_drop)
    from .hardware import register_robustness  # issue 5: drake-hoop robustness task1|task2

    register_robustness(subparsers)
    _register_tasks(subparsers)
