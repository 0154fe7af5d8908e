"""``drake-hoop demo``: run everything worth seeing and write one page, ``out/index.html``."""

from __future__ import annotations

__all__ = ["register", "run_demo"]


def run_demo(args) -> int:
    """Run the demo stages (for now the drop)."""
    from .hoop.commands import run_drop

    args.psi0, args.psi_dot0, args.u, args.t_final = 2.6, 3.0, 0.0, 1.0
    return run_drop(args)


def register(subparsers) -> None:
    """Add ``demo`` to ``subparsers``."""
    p = subparsers.add_parser("demo", help="run the full demo and write out/index.html")
    p.add_argument("--out", default="out", help="output directory")
    p.set_defaults(func=run_demo)
