"""``drake-hoop hoop-sysid``: the hoop's identification run, the fit of I, b, c_o and its table.

Writes ``hoop_sysid.json`` (the table, the settings, the identified parameters),
``hoop_sysid.md`` (the table as Markdown) and ``hoop_sysid.png`` (measured against predicted psi).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from .cli import add_out_option, stage
from .options import integer, real

__all__ = ["register", "hoop_sysid", "write_hoop_sysid_outputs", "sysid_figure", "EXCITATIONS",
           "MIN_DURATION", "MAX_DURATION"]

#: `drake_hoop.hoop.analysis.sysid`'s excitations and duration range, written out so that the parser
#: needs no numpy (a test checks them against the library's).
EXCITATIONS = ("chirp", "prbs")
MIN_DURATION, MAX_DURATION = 5.0, 120.0


def sysid_figure(result):
    """Measured psi against the fitted model's, and their difference, over the run."""
    import matplotlib.pyplot as plt

    record = result.record
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True, layout="constrained",
                                      gridspec_kw={"height_ratios": [2, 1]})
    top.plot(record.t, record.psi_measured, ".", ms=2, color="0.5", label="camera psi")
    top.plot(record.t, result.predicted_psi, "-", lw=1, color="C0", label="fitted model (7)")
    top.set_ylabel("psi (rad)")
    top.set_title(f"Hoop identification, {record.excitation} excitation "
                  f"(norm. residual {result.normalised_residual:.3f})")
    top.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
    bottom.plot(record.t, record.psi_measured - result.predicted_psi, ".", ms=2, color="C3")
    bottom.axhline(0.0, color="k", lw=0.5)
    bottom.set_ylabel("residual (rad)")
    bottom.set_xlabel("t (s)")
    return fig


def write_hoop_sysid_outputs(result, out: Path, *, figure: bool = True) -> list:
    """Write ``hoop_sysid.json``, ``hoop_sysid.md`` and ``hoop_sysid.png``; return the paths.

    Parameters
    ----------
    result : HoopIdentification
        The identification (from `identify_hoop`), with its record.
    out : Path
        The folder to write into.
    figure : bool, optional
        Also draw and save the figure (True by default).
    """
    import numpy as np

    from .io import save_figure, write_json, write_text
    from ..hoop.analysis.sysid import format_table, table_rows

    out = Path(out)
    record = result.record
    settings = dict(excitation=record.excitation, amplitude_rad_s2=record.amplitude,
                    duration_s=float(record.t[-1] + record.period), period_s=record.period,
                    seed=record.seed, psi_noise_rad=record.psi_std,
                    frames=int(np.isfinite(record.psi_measured).sum()))
    identified = dataclasses.asdict(result.params) if result.params is not None else None
    files = [write_json(out / "hoop_sysid.json", dict(
        table=table_rows(result), settings=settings, identified_params=identified,
        message=result.message, normalised_residual=result.normalised_residual,
        residual_std_rad=result.residual_std))]
    files.append(write_text(out / "hoop_sysid.md", (
        "# Hoop system identification\n\n"
        f"Simulated rig run: {record.excitation} excitation of amplitude {record.amplitude:g} "
        f"rad/s^2 over {settings['duration_s']:g} s, camera at {1 / record.period:g} Hz with psi "
        f"noise {record.psi_std:.3g} rad, seed {record.seed}.\n\n" + format_table(result))))
    if figure:
        files.append(save_figure(sysid_figure(result), out / "hoop_sysid.png"))
    return [str(f) for f in files]


def hoop_sysid(args) -> int:
    """The ``hoop-sysid`` subcommand: simulate the run, fit, write the table and the figure."""
    # Bad values (a duration out of its range, a negative seed) are the library's ValueErrors:
    # the command line reports them as bad input (exit 2).
    from .io import output_dir
    from ..hoop.model.params import HoopParams
    from ..hoop.analysis.sysid import format_table, identify_hoop, simulate_hoop_experiment

    out = output_dir(args.out)
    with stage(f"simulate the {args.excitation} identification run ({args.duration:g} s)"):
        record = simulate_hoop_experiment(HoopParams.identified(), args.excitation,
                                          args.duration, args.seed)
    with stage("fit I, b, c_o (output error)"):
        result = identify_hoop(record, HoopParams.identified().replace(
            I=HoopParams().I, b=HoopParams().b, c_o=None))
    with stage("write outputs"):
        write_hoop_sysid_outputs(result, out)
    print(format_table(result))
    return 0


#: ``drake-hoop hoop-sysid``: its line in ``drake-hoop --help`` and its own description.
HOOP_SYSID_SUMMARY = 'hoop: identify I, b, c_o from a simulated rig run (chirp or PRBS)'
HOOP_SYSID_DESCRIPTION = """\
Simulate the rig's identification run (the rig's identified parameters as the truth, the hoop
driven in speed mode, the camera at 50 Hz with pixel noise), fit I, b and c_o of (7) by output
error, and write hoop_sysid.json, hoop_sysid.md and hoop_sysid.png."""


def register(subparsers) -> None:
    """Add ``hoop-sysid`` to the ``drake-hoop`` command line."""
    p = subparsers.add_parser("hoop-sysid", help=HOOP_SYSID_SUMMARY,
                              description=HOOP_SYSID_DESCRIPTION)
    p.add_argument("--excitation", choices=EXCITATIONS, default="chirp",
                   help="hoop acceleration excitation (default: chirp)")
    p.add_argument("--duration", type=real(), default=20.0,
                   help=f"length of the run, s, in [{MIN_DURATION:g}, {MAX_DURATION:g}] "
                        "(default: 20)")
    p.add_argument("--seed", type=integer(), default=0, help="camera noise (and PRBS) seed, >= 0")
    add_out_option(p, "hoop_sysid.json, hoop_sysid.md, hoop_sysid.png")
    p.set_defaults(func=hoop_sysid)
