"""The ``drake-hoop roa`` subcommand: certified regions of attraction and the Task-1 funnel.

``drake-hoop roa balance|hold|funnel --out DIR`` writes ``DIR/roa.json`` and a picture:
``roa_balance.png`` / ``roa_hold.png`` (the certified ellipse's psi-psi_dot slice over the
simulated samples) or ``funnel.png`` (the funnel's psi band around the plan).
"""

from __future__ import annotations

from .cli import add_out_option, print_summary, stage
from .options import integer, real

__all__ = ["register", "run_roa", "SAMPLE_COUNTS"]

#: Validation runs (inside, boundary, slice) and funnel search (samples, levels): full and quick.
SAMPLE_COUNTS = {
    False: {"inside": 10, "boundary": 10, "grid": 30, "funnel_samples": 8, "funnel_levels": 6},
    True: {"inside": 3, "boundary": 3, "grid": 8, "funnel_samples": 2, "funnel_levels": 2},
}


def _stationary(args, counts) -> dict:
    from .io import save_figure
    from ..hoop.analysis.falsification import validate_region
    from ..hoop.analysis.regions import balance_region, hold_region
    from ..hoop.analysis.region_figures import plot_region

    certify = balance_region if args.region == "balance" else hold_region
    with stage(f"SOS certificate ({args.region})"):
        region = certify(solver=args.solver)
    print_summary([("rho", region.rho), ("certified", region.certified),
                   ("solver", region.solver), ("solve time (s)", region.solve_time)])
    with stage("validation on the hybrid plant"):
        validation = validate_region(region, inside=counts["inside"], boundary=counts["boundary"],
                                     grid=counts["grid"], seed=args.seed)
    print_summary([(f"{kind} converged", f"{c['converged']}/{c['total']}")
                   for kind, c in validation["counts"].items()]
                  + [("coverage of the converged slice samples", validation["coverage"])])
    with stage("figure"):
        save_figure(plot_region(region, validation), args.out / f"roa_{args.region}.png")
    return {**region.to_dict(), "validation": validation}


def _funnel(args, counts) -> dict:
    from .io import save_figure
    from ..hoop.planning.plans import plan_loop
    from ..hoop.analysis.falsification import loop_funnel
    from ..hoop.analysis.region_figures import plot_funnel

    with stage("planning the loop"):
        plan = plan_loop(knots=31 if args.quick else 51)
    with stage("funnel search"):
        funnel = loop_funnel(plan, samples=counts["funnel_samples"],
                             iterations=counts["funnel_levels"], seed=args.seed)
    print_summary([("rho(0)", funnel.rho0), ("search", funnel.search)])
    with stage("figure"):
        save_figure(plot_funnel(funnel), args.out / "funnel.png")
    return funnel.to_dict()


def run_roa(args) -> int:
    """``drake-hoop roa REGION``: certify (or search) the region, validate it, write the files."""
    from .io import output_dir, quick_mode, write_json

    args.out = output_dir(args.out)
    args.quick = quick_mode(args.quick)
    counts = SAMPLE_COUNTS[args.quick]
    record = _funnel(args, counts) if args.region == "funnel" else _stationary(args, counts)
    write_json(args.out / "roa.json", {"region": args.region, "quick": args.quick,
                                       "sample_counts": counts, **record})
    return 0


#: ``drake-hoop roa``: its line in ``drake-hoop --help`` and its own description.
ROA_SUMMARY = 'certified regions of attraction (SOS) and the Task-1 funnel'
ROA_DESCRIPTION = """\
Certify a region of attraction of the balancing (inner hoop top) or the holding (outer hoop
bottom) LQR by a sum-of-squares program, or search the funnel of Task 1's TVLQR, validate it by
simulations of the hybrid plant, and write roa.json and roa_balance.png, roa_hold.png or
funnel.png."""


def register(subparsers) -> None:
    """Add the ``roa`` subcommand."""
    p = subparsers.add_parser("roa", help=ROA_SUMMARY, description=ROA_DESCRIPTION)
    p.add_argument("region", choices=("balance", "hold", "funnel"),
                   help="balance (inner hoop top), hold (outer hoop bottom) or funnel (Task 1)")
    add_out_option(p, "roa.json and the region's picture")
    p.add_argument("--solver", choices=("Clarabel", "CSDP", "SCS"), default=None,
                   help="SDP solver (default: the first available)")
    p.add_argument("--seed", type=integer(), default=0, help="seed of the validation samples")
    p.add_argument("--quick", action="store_true", help="few samples, fast")
    p.set_defaults(func=run_roa)
