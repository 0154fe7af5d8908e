"""Subcommands of ``drake-hoop`` for the double hoop: ``drop`` (and the tasks, registered below)."""

from __future__ import annotations

import pathlib

import numpy as np

from ..cli import stage
from .figures import plot_drop
from .params import HoopParams
from .plant import Mode
from .simulate import simulate_hoop

__all__ = ["register", "run_drop"]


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
