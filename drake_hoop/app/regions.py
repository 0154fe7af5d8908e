"""The ``drake-hoop roa`` subcommand: certified regions of attraction and the Task-1 funnel.

``drake-hoop roa balance|hold|funnel --out DIR`` writes ``DIR/roa.json`` and a picture:
``roa_balance.png`` / ``roa_hold.png`` (the certified ellipse's psi-psi_dot slice over the
simulated samples) or ``funnel.png`` (the funnel's psi band around the plan).
"""

from __future__ import annotations

from .cli import stage
from .io import output_dir, quick_mode, save_figure, write_json
from ..hoop.analysis.falsification import loop_funnel, validate_region
from ..hoop.analysis.regions import balance_region, hold_region
from ..hoop.analysis.region_figures import plot_funnel, plot_region

__all__ = ["register", "run_roa", "SAMPLE_COUNTS"]

#: Validation runs (inside, boundary, slice) and funnel search (samples, levels): full and quick.
SAMPLE_COUNTS = {
    False: {"inside": 10, "boundary": 10, "grid": 30, "funnel_samples": 8, "funnel_levels": 6},
    True: {"inside": 3, "boundary": 3, "grid": 8, "funnel_samples": 2, "funnel_levels": 2},
}


def _stationary(args, counts) -> dict:
    certify = balance_region if args.region == "balance" else hold_region
    with stage(f"SOS certificate ({args.region})"):
        region = certify(solver=args.solver)
    print(f"  rho = {region.rho:.4g}, certified = {region.certified}, {region.solver}, "
          f"{region.solve_time:.2f} s")
    with stage("validation on the hybrid plant"):
        validation = validate_region(region, inside=counts["inside"], boundary=counts["boundary"],
                                     grid=counts["grid"], seed=args.seed)
    for kind, c in validation["counts"].items():
        print(f"  {kind}: {c['converged']}/{c['total']} converged")
    print(f"  coverage of the converged slice samples: {validation['coverage']:.2f}")
    with stage("figure"):
        save_figure(plot_region(region, validation), args.out / f"roa_{args.region}.png")
    return {**region.to_dict(), "validation": validation}


def _funnel(args, counts) -> dict:
    from ..hoop.planning.plans import plan_loop

    with stage("planning the loop"):
        plan = plan_loop(knots=31 if args.quick else 51)
    with stage("funnel search"):
        funnel = loop_funnel(plan, samples=counts["funnel_samples"],
                             iterations=counts["funnel_levels"], seed=args.seed)
    print(f"  rho(0) = {funnel.rho0:.4g}; search {funnel.search}")
    with stage("figure"):
        save_figure(plot_funnel(funnel), args.out / "funnel.png")
    return funnel.to_dict()


def run_roa(args) -> int:
    """``drake-hoop roa REGION``: certify (or search) the region, validate it, write the files."""
    args.out = output_dir(args.out)
    args.quick = quick_mode(args.quick)
    counts = SAMPLE_COUNTS[args.quick]
    record = _funnel(args, counts) if args.region == "funnel" else _stationary(args, counts)
    path = write_json(args.out / "roa.json", {"region": args.region, "quick": args.quick,
                                              "sample_counts": counts, **record})
    print(f"wrote {path}")
    return 0


def register(subparsers) -> None:
    """Add the ``roa`` subcommand."""
    p = subparsers.add_parser("roa", help="certified regions of attraction (SOS) and the Task-1 "
                                          "funnel")
    p.add_argument("region", choices=("balance", "hold", "funnel"),
                   help="balance (inner hoop top), hold (outer hoop bottom) or funnel (Task 1)")
    p.add_argument("--out", default="out", help="output directory")
    p.add_argument("--solver", choices=("Clarabel", "CSDP", "SCS"), default=None,
                   help="SDP solver (the first available by default)")
    p.add_argument("--seed", type=int, default=0, help="seed of the validation samples")
    p.add_argument("--quick", action="store_true", help="few samples, fast")
    p.set_defaults(func=run_roa)
