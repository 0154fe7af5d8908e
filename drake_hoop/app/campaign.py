"""``drake-hoop campaign KIND``: a campaign of trials on Dask, stored as the trials finish.

Files in ``--out``:

- ``trials.csv``: one row per finished trial (`drake_hoop.campaign.columns`: ``trial``,
  ``success`` (1/0), ``failure_reason``, ``wall_s``, ``worker`` and the trial's inputs and
  outputs). Rows are appended and flushed as trials finish, in the order they finish; a complete
  campaign leaves them sorted by trial. A partial last line (a crash mid-write) is dropped when
  the table is read.
- ``campaign.json``: the settings, ``status`` (running, complete, interrupted), the success rate
  with its 95 % Wilson interval overall and per sweep point. What measures the runs rather than
  the campaign is its record in ``timings.json`` (`drake_hoop.app.io.TIMING_KEYS`), so that a
  rerun's ``campaign.json`` is the same bytes: the counts (trials ``computed`` by this run and
  ``reused`` from the table), and ``runs``, one entry per run of the command into the folder
  (start time, status, trials computed and reused, wall time, trials per second, the workers);
  a rerun adds its entry and keeps the earlier ones, and ``wall_s``, ``trials_per_second`` and
  ``workers`` sum up the runs that computed trials.
- ``campaign.png``: success rate with its interval per sweep point.

Nothing is written before the cluster answers (an unreachable scheduler leaves the folder
untouched). Running the same command again computes only the trials missing from ``trials.csv``; a larger
``--trials`` extends the campaign. A folder that holds a campaign with other settings is refused
(exit 2) rather than mixed or overwritten. Ctrl-C keeps the finished rows, prints
``interrupted`` and exits 130.
"""

from __future__ import annotations

import argparse
import csv
import datetime
import dataclasses
import io
import json
import os
import pathlib
import sys
import time

from .cli import add_hidden_alias, add_out_option, print_summary

__all__ = ["register", "register_robustness", "run_campaign_command", "run_robustness_command",
           "read_table", "TableWriter", "Progress", "LIMITS"]

TABLE, RECORD, FIGURE = "trials.csv", "campaign.json", "campaign.png"

#: The bounds of `drake_hoop.campaign` the options check, written out so that building the
#: parser imports no numpy or Dask (a test checks them against the library's).
LIMITS = {"MAX_TRIALS": 100_000, "MAX_WORKERS": 256, "MAX_JUGGLE_PERIODS": 100,
          "MAX_LATENCY_PERIODS": 25, "MAX_SPREAD": 0.5, "PERIOD_RANGE": (0.1, 2.0)}
MAX_TRIALS, MAX_WORKERS = LIMITS["MAX_TRIALS"], LIMITS["MAX_WORKERS"]
MAX_JUGGLE_PERIODS, MAX_LATENCY_PERIODS = LIMITS["MAX_JUGGLE_PERIODS"], LIMITS["MAX_LATENCY_PERIODS"]
MAX_SPREAD, PERIOD_RANGE = LIMITS["MAX_SPREAD"], LIMITS["PERIOD_RANGE"]

#: Exit code after Ctrl-C (128 + SIGINT).
INTERRUPTED = 130


# -- the table ----------------------------------------------------------------------------------------
def read_table(path, settings: CampaignSettings) -> list:
    """The finished rows of ``path`` (none if it does not exist); a partial last line is dropped
    and cut from the file, so that appending goes on from a whole row.

    Parameters
    ----------
    path : str or Path
        The campaign's table (CSV).
    settings : CampaignSettings
        The campaign; the table's header must be the columns of its kind.

    Raises
    ------
    ValueError
        If the header is not this kind's or a line other than the last is not a row.
    """
    from ..campaign import columns, parse_row

    path = pathlib.Path(path)
    if not path.exists():
        return []
    data = path.read_bytes()
    whole = data[:data.rfind(b"\n") + 1]
    if len(whole) != len(data):
        os.truncate(path, len(whole))
    try:
        lines = whole.decode("utf-8").splitlines()
    except UnicodeDecodeError as err:
        raise ValueError(f"{path} is not a UTF-8 text table (byte {err.start}: {err.reason}); "
                         f"use another --out") from None
    if not lines:
        return []
    header = next(csv.reader([lines[0]]))
    if header != columns(settings):
        raise ValueError(f"{path} has the columns {header}, not those of a {settings.kind} "
                         f"campaign; use another --out")
    rows, seen = [], set()
    for number, line in enumerate(lines[1:], start=2):
        try:
            row = parse_row(settings, next(csv.reader([line])))
        except (ValueError, StopIteration) as err:
            raise ValueError(f"{path} line {number} is not a row of this campaign ({err}); "
                             f"use another --out") from None
        if row["trial"] not in seen:
            seen.add(row["trial"])
            rows.append(row)
    return rows


class TableWriter:
    """Appends rows to the table, each flushed at once (synced to disk at most once a second).

    Parameters
    ----------
    path : str or Path
        The table (CSV) to append to; a missing or empty file is started with the header.
    settings : CampaignSettings
        The campaign, whose kind sets the columns.
    """

    def __init__(self, path, settings):
        from ..campaign import columns

        self.path, self.settings = pathlib.Path(path), settings
        new = not self.path.exists() or self.path.stat().st_size == 0
        self.file = open(self.path, "a", newline="", encoding="utf-8")
        self.writer = csv.writer(self.file, lineterminator="\n")
        self.synced = time.monotonic()
        if new:
            self.writer.writerow(columns(settings))
            self.file.flush()

    def append(self, row: dict) -> None:
        """Write one row and flush it."""
        from ..campaign import format_row

        self.writer.writerow(format_row(self.settings, row))
        self.file.flush()
        if time.monotonic() - self.synced > 1.0:
            os.fsync(self.file.fileno())
            self.synced = time.monotonic()

    def close(self) -> None:
        """Flush, sync and close."""
        self.file.flush()
        os.fsync(self.file.fileno())
        self.file.close()


def _write_sorted(path, settings, rows) -> None:
    """Rewrite the table sorted by trial (atomically: the old one stays until the new is whole)."""
    from .io import atomic_write
    from ..campaign import columns, format_row

    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(columns(settings))
    for row in sorted(rows, key=lambda r: r["trial"]):
        writer.writerow(format_row(settings, row))
    with atomic_write(path, "w") as f:
        f.write(text.getvalue())


class Progress:
    """Trials done: a bar redrawn in place on a terminal, otherwise one line a minute.

    Parameters
    ----------
    label : str
        Shown at the start of the line.
    total : int
        The campaign's number of trials.
    done, ok : int, optional
        Trials already finished before this run, and how many of them succeeded (0 by default);
        the rate and the time left count only the trials run here.
    stream : file-like, optional
        Where the progress goes; `sys.stderr` by default.
    width : int, optional
        The bar's length, characters (30 by default).
    """

    def __init__(self, label, total, done=0, ok=0, stream=None, width=30):
        self.label, self.total, self.width = label, total, width
        self.done, self.ok, self.computed = done, ok, 0
        self.stream = stream if stream is not None else sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.start = self.last = time.monotonic()

    def update(self, row) -> None:
        """Count one finished trial and show the progress when due."""
        self.done += 1
        self.computed += 1
        self.ok += bool(row["success"])
        now = time.monotonic()
        if self.tty or now - self.last >= 60.0 or self.done == self.total:
            self.last = now
            self.show(now)

    def show(self, now) -> None:
        """Write the progress line."""
        elapsed = now - self.start
        rate = self.computed / elapsed if elapsed > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else float("nan")
        filled = int(self.width * self.done / self.total)
        line = (f"{self.label} [{'#' * filled}{'.' * (self.width - filled)}] "
                f"{self.done}/{self.total} ok {self.ok}, {rate:.2f} trials/s, "
                f"elapsed {elapsed:.0f} s, eta {eta:.0f} s")
        end = "" if self.tty and self.done < self.total else "\n"
        self.stream.write(("\r" if self.tty else "") + line + end)
        self.stream.flush()


# -- the command ----------------------------------------------------------------------------------
def _check_same_campaign(out, settings) -> None:
    """Refuse a folder that holds another campaign (or a table without its record)."""
    record, table = out / RECORD, out / TABLE
    for name in (TABLE, RECORD, FIGURE):
        if (out / name).is_dir():
            raise ValueError(f"--out {str(out)!r} has a folder named {name} where the campaign "
                             f"writes that file; use another --out")
    if not record.exists():
        if table.exists():
            raise ValueError(f"--out {str(out)!r} has a {TABLE} but no {RECORD}: not a campaign "
                             f"folder; use another --out")
        return
    from ..campaign import CampaignSettings

    try:
        there = CampaignSettings.from_description(
            json.loads(record.read_text(encoding="utf-8"))["settings"])
    except (ValueError, KeyError, TypeError) as err:
        raise ValueError(f"--out {str(out)!r}: {RECORD} is not a campaign record ({err}); use "
                         f"another --out") from None
    old, new = there.identity(), settings.identity()
    if old != new:
        differ = "; ".join(f"{k}: {old.get(k)!r} there, {new.get(k)!r} now"
                           for k in sorted(set(old) | set(new)) if old.get(k) != new.get(k))
        raise ValueError(f"--out {str(out)!r} holds a campaign with other settings ({differ}); "
                         f"rerun with its settings to resume it, or use another --out")


def _earlier_runs(out) -> list:
    """The ``runs`` of the folder's campaign (none in a new folder): kept in ``timings.json``
    under ``campaign.json`` (`drake_hoop.app.io.TIMING_KEYS`)."""
    try:
        runs = json.loads((out / "timings.json").read_text())[RECORD].get("runs", [])
    except (OSError, ValueError, AttributeError, KeyError, TypeError):
        return []
    return [r for r in runs if isinstance(r, dict)] if isinstance(runs, list) else []


def _record(settings, rows, *, status, computed, reused, wall_s, workers, cluster, started,
            earlier=()) -> dict:
    """The ``campaign.json`` content: this run (``computed`` ... ``started``) added to the
    ``earlier`` runs, whose work the totals keep."""
    from ..campaign import summarize

    summary = summarize(settings, rows)
    run = {"started": started, "status": status, "computed": computed, "reused": reused,
           "wall_s": wall_s,
           "trials_per_second": computed / wall_s if computed and wall_s > 0 else None,
           "workers": {"count": len(workers), "addresses": list(workers)}, "cluster": cluster}
    runs = [*earlier, run]
    working = [r for r in runs if r.get("computed")]
    total_computed = sum(r["computed"] for r in working)
    total_wall = sum(r.get("wall_s") or 0.0 for r in working)
    addresses = sorted({a for r in working for a in r.get("workers", {}).get("addresses", [])})
    return {"settings": settings.describe(), "status": status,
            "counts": {"total": settings.total_trials, "finished": summary["finished"],
                       "missing": settings.total_trials - summary["finished"],
                       "computed": computed, "reused": reused,
                       "computed_in_all_runs": total_computed,
                       "rows_beyond_trials": len(rows) - summary["finished"]},
            "success": summary["overall"], "groups": summary["groups"],
            "failure_reasons": summary["failure_reasons"], "wall_s": total_wall,
            "trials_per_second": total_computed / total_wall if total_wall > 0 else None,
            "workers": {"count": len(addresses), "addresses": addresses}, "cluster": cluster,
            "runs": runs, "files": {"table": TABLE, "figure": FIGURE}}


def execute(settings, out, *, scheduler=None, workers=None, stream=None) -> tuple:
    """Run (or resume) ``settings`` into the folder ``out``; return (exit code, record).

    Writes the files of the module docstring; Ctrl-C is exit code `INTERRUPTED`.
    """
    from .io import note_written, output_dir, save_figure, write_json
    from ..campaign import outcome_figure, run_campaign, summarize

    stream = stream if stream is not None else sys.stdout
    out = output_dir(out)
    _check_same_campaign(out, settings)
    earlier = _earlier_runs(out)
    started = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    done = read_table(out / TABLE, settings)
    cluster = scheduler or f"local ({workers or os.cpu_count() or 1} workers)"
    reused = sum(r["trial"] < settings.total_trials for r in done)
    print(f"[campaign {settings.kind}] {settings.total_trials} trials: {reused} in {TABLE}, "
          f"{settings.total_trials - reused} to compute on {cluster}", file=stream, flush=True)
    start = time.perf_counter()
    base = dict(reused=reused, cluster=cluster, started=started, earlier=earlier)
    finished = [r for r in done if r["trial"] < settings.total_trials]
    bar = Progress(f"campaign {settings.kind}", settings.total_trials, done=len(finished),
                   ok=sum(bool(r["success"]) for r in finished))
    writer, new_rows = None, []

    def on_start(addresses):
        # Only once the cluster answers: an unreachable scheduler leaves the folder untouched.
        nonlocal writer
        write_json(out / RECORD, _record(settings, done, status="running", computed=0,
                                         wall_s=0.0, workers=addresses, **base))
        writer = TableWriter(out / TABLE, settings)

    def on_row(row):
        writer.append(row)
        new_rows.append(row)
        bar.update(row)

    try:
        result = run_campaign(settings, done=done, scheduler=scheduler, workers=workers,
                              on_row=on_row, on_start=on_start)
    except KeyboardInterrupt:
        if writer is None:
            raise  # nothing written yet
        writer.close()
        note_written(out / TABLE)
        rows = done + new_rows
        write_json(out / RECORD, _record(settings, rows, status="interrupted",
                                         computed=len(new_rows), wall_s=time.perf_counter() - start,
                                         workers=sorted({r["worker"] for r in new_rows}), **base))
        return INTERRUPTED, None
    except BaseException:
        if writer is not None:
            writer.close()
        raise
    if writer is not None:
        writer.close()
    rows = result.rows + [r for r in done if r["trial"] >= settings.total_trials]
    _write_sorted(out / TABLE, settings, rows)
    record = _record(settings, rows, status="complete", computed=result.computed,
                     wall_s=result.wall_s, workers=result.workers, **base)
    write_json(out / RECORD, record)
    save_figure(outcome_figure(settings, summarize(settings, rows)), out / FIGURE)
    return 0, record


def _print_record(record, stream) -> None:
    s, c, run = record["success"], record["counts"], record["runs"][-1]
    low, high = s["wilson_95"]
    rows = [("success", f"{s['successes']}/{s['trials']} = {s['success_rate']:.3f} "
                        f"(95 % {low:.3f} to {high:.3f})"),
            ("trials", f"computed {c['computed']}, reused {c['reused']}")]
    if run["trials_per_second"]:
        rows.append(("speed", f"{run['trials_per_second']:.2f} trials/s on "
                              f"{run['workers']['count']} workers"))
    for g in record["groups"]:
        point = ", ".join(f"{k} {g[k]}" for k in g if k not in (
            "trials", "successes", "success_rate", "wilson_95", "worst_timing_error_s"))
        rows.append((point, f"{g['successes']}/{g['trials']} (95 % {g['wilson_95'][0]:.2f} to "
                            f"{g['wilson_95'][1]:.2f})"))
    print_summary(rows, stream)


def settings_from_args(args):
    """The campaign's settings from the parsed options of ``campaign KIND``."""
    names = ("trials", "seed", "task", "latency_periods", "latencies", "mismatch", "spreads",
             "dropout_probability", "periods", "juggle_periods", "layer")
    values = {n: getattr(args, n) for n in names if getattr(args, n, None) is not None}
    if getattr(args, "no_compensation", False):
        values["compensate_delay"] = False
    hardware = rig_settings_from_args(args)
    if hardware:
        values["hardware"] = hardware
    from ..campaign import CampaignSettings

    if getattr(args, "rig", None) == "identified":
        values["model"] = "identified"
    for name in ("model_spin", "calibration"):
        if getattr(args, name, None) is not None:
            values[name] = getattr(args, name)
    return CampaignSettings(kind=args.kind, **values)


#: The rig options of ``drake-hoop robustness`` and the `RigConfig` settings they set.
_RIG_HARDWARE_OPTIONS = ("speed_command", "max_hoop_speed", "lost_ball_frames", "truth_spin")


def rig_settings_from_args(args) -> dict:
    """The `RigConfig` settings the rig options (``--rig identified``: `RigConfig.identified`,
    then ``--speed-command``, ``--max-hoop-speed``, ``--round-pixels``, ``--lost-ball-frames``,
    ``--truth-spin``) set."""
    hardware = {}
    if getattr(args, "rig", None) == "identified":
        from ..campaign.trials import rig_overrides
        from ..hoop.rig.config import RigConfig

        hardware.update(rig_overrides(RigConfig.identified()))
    hardware.update({n: getattr(args, n) for n in _RIG_HARDWARE_OPTIONS
                     if getattr(args, n, None) is not None})
    if getattr(args, "round_pixels", False):
        hardware["round_pixels"] = True
    return hardware


def run_campaign_command(args) -> int:
    """``drake-hoop campaign KIND``: run or resume the campaign into ``--out``."""
    return _campaign(args)[0]


def _campaign(args) -> tuple:
    """Run the campaign of ``args``; (exit code, its record, or None when interrupted)."""
    settings = settings_from_args(args)
    # An unreachable scheduler is a ConnectionError: the command line's exit code 1.
    code, record = execute(settings, args.out, scheduler=args.scheduler, workers=args.workers)
    if code == INTERRUPTED:
        print("interrupted", file=sys.stderr)
        return code, None
    _print_record(record, sys.stdout)
    return 0, record


def run_robustness_command(args) -> int:
    """``drake-hoop robustness TASK``: ``campaign robustness --task TASK``, and
    ``robustness.json`` (the summary of `run_robustness_campaign`'s form)."""
    args.kind, args.scheduler = "robustness", getattr(args, "scheduler", None)
    code, record = _campaign(args)
    if code == 0:
        from .io import write_json
        from ..campaign.runner import robustness_outcome

        out = pathlib.Path(args.out)
        settings = settings_from_args(args)
        outcomes = [robustness_outcome(r) for r in read_table(out / TABLE, settings)]
        from ..campaign import wilson_interval
        from ..hoop.rig.config import RigConfig

        successes = record["success"]["successes"]
        config = RigConfig(latency_periods=settings.latency_periods,
                           compensate_delay=settings.compensate_delay, **settings.hardware)
        write_json(out / "robustness.json", {
            "task": settings.task, "trials": settings.trials, "seed": settings.seed,
            "success_rate": record["success"]["success_rate"],
            "ci95": list(wilson_interval(successes, settings.trials)),
            "successes": successes, "param_spread": settings.mismatch,
            "mismatch": settings.mismatch, "config": config.describe(),
            "model": dataclasses.asdict(settings.model_params()),
            "dropout_probability": settings.dropout_probability,
            "workers": record["workers"]["count"], "processes": record["workers"]["count"],
            "outcomes": outcomes, "seconds": record["wall_s"]})
    return code


# -- options ------------------------------------------------------------------------------------
from .options import bounded_integer as _integer  # noqa: E402 - the option types
from .options import bounded_number as _number  # noqa: E402
from .options import list_of as _list_of  # noqa: E402
from .options import scheduler as _scheduler  # noqa: E402


def _add_cluster_options(p, trials_default) -> None:
    p.add_argument("--trials", type=_integer(1, MAX_TRIALS), default=trials_default,
                   help=f"trials at each point of the sweep (at most {MAX_TRIALS} in all); a "
                        f"larger value extends an existing campaign")
    p.add_argument("--seed", type=_integer(0, 2**32 - 1), default=0, help="seed of the campaign")
    p.add_argument("--workers", type=_integer(1, MAX_WORKERS), default=None,
                   help=f"worker processes of the local Dask cluster, <= {MAX_WORKERS} "
                        f"(default: one per core)")
    add_hidden_alias(p, "--processes", "workers", type=_integer(1, MAX_WORKERS))
    p.add_argument("--scheduler", type=_scheduler, default=None, metavar="ADDRESS",
                   help="run on the existing Dask cluster of this scheduler, e.g. "
                        "tcp://127.0.0.1:8786 (default: a local cluster)")
    add_out_option(p, "trials.csv, campaign.json, campaign.png; rerunning into it resumes the "
                      "campaign")


def _add_rig_options(p, sweep: str) -> None:
    p.add_argument("--task", choices=("task1", "task2"), default="task1", help="hoop task")
    p.add_argument("--dropout-probability", type=_number(0.0, 0.99), default=None,
                   help="probability of a dropped camera frame (default: 0.05)")
    if sweep != "latency":
        p.add_argument("--latency-periods", type=_integer(0, MAX_LATENCY_PERIODS), default=None,
                       help="camera latency in 20 ms control periods (default: 2)")
        p.add_argument("--no-compensation", action="store_true",
                       help="turn the EKF's delay compensation off")
    if sweep != "spread":
        _add_mismatch_option(p)
    _add_fidelity_options(p)


def _add_mismatch_option(p) -> None:
    """``--mismatch F`` (also ``--param-spread``): the parameter spread of the true plant."""
    p.add_argument("--mismatch", type=_number(0.0, MAX_SPREAD), default=None, metavar="F",
                   help=f"parameter spread: largest relative error of I, b, Rb and c_o of the "
                        f"true plant, <= {MAX_SPREAD:g} (default: 0.05)")
    add_hidden_alias(p, "--param-spread", "mismatch", type=_number(0.0, MAX_SPREAD))


#: ``drake-hoop campaign``: its line in ``drake-hoop --help`` and its own description.
CAMPAIGN_SUMMARY = 'many seeded trials on a Dask cluster (local or --scheduler), resumable'
CAMPAIGN_DESCRIPTION = """\
Run a campaign of seeded trials on a Dask cluster (a local one, or the cluster of --scheduler),
store each trial in trials.csv as it finishes, and write campaign.json and campaign.png;
rerunning the same command into the same --out computes only the missing trials."""


def register(subparsers) -> None:
    """Add ``campaign robustness|latency|spread|juggle`` to the ``drake-hoop`` subcommands."""
    p = subparsers.add_parser("campaign", help=CAMPAIGN_SUMMARY, description=CAMPAIGN_DESCRIPTION)
    kinds = p.add_subparsers(dest="kind", required=True, metavar="KIND",
                             parser_class=type(p))
    r = kinds.add_parser("robustness", help="the task through the rig loop: noise, dropped "
                                            "frames, I, b, Rb off by up to --mismatch")
    _add_rig_options(r, "robustness")
    _add_cluster_options(r, 100)
    lat = kinds.add_parser("latency", help="success against camera latency, compensation on "
                                           "and off")
    lat.add_argument("--latencies", type=_list_of(_integer(0, MAX_LATENCY_PERIODS)), default=None,
                     help="list of latencies in 20 ms control periods (default: 0,1,2,3,4,5,6)")
    _add_rig_options(lat, "latency")
    _add_cluster_options(lat, 20)
    s = kinds.add_parser("spread", help="success against the parameter spread of I, b, Rb, c_o")
    s.add_argument("--spreads", type=_list_of(_number(0.0, MAX_SPREAD)), default=None,
                   help=f"list of parameter spreads (values of --mismatch), each <= "
                        f"{MAX_SPREAD:g} (default: 0,0.05,0.1,0.2)")
    _add_rig_options(s, "spread")
    _add_cluster_options(s, 20)
    j = kinds.add_parser("juggle", help="the juggler's tracking against period and seed")
    j.add_argument("--periods", type=_list_of(_number(*PERIOD_RANGE)), default=None,
                   help=f"list of reference periods T_r, s, each in [{PERIOD_RANGE[0]:g}, "
                        f"{PERIOD_RANGE[1]:g}] (default: 0.2,0.3,0.4)")
    j.add_argument("--n-periods", dest="juggle_periods", metavar="N",
                   type=_integer(1, MAX_JUGGLE_PERIODS), default=None,
                   help=f"number of periods simulated after the first impact, 1 to "
                        f"{MAX_JUGGLE_PERIODS} (default: 10)")
    add_hidden_alias(j, "--juggle-periods", "juggle_periods",
                     type=_integer(1, MAX_JUGGLE_PERIODS))
    j.add_argument("--layer", choices=("ideal", "hardware"), default=None,
                   help="the juggler's loop (hardware: the seed sets its noise) (default: ideal)")
    _add_cluster_options(j, 20)
    for q in (r, lat, s, j):
        q.set_defaults(func=run_campaign_command)


def _add_fidelity_options(p) -> None:
    """``--rig``, ``--truth-spin``, ``--model-spin``, ``--calibration`` of ``robustness``."""
    p.add_argument("--rig", choices=("default", "identified"), default=None,
                   help="the rig: default settings, or the identified rig (RigConfig.identified, "
                        "planned on HoopParams.identified) (default: default)")
    p.add_argument("--truth-spin", choices=("paper", "physical"), default=None,
                   help="spin model of the true plant (default: the model's)")
    p.add_argument("--model-spin", choices=("paper", "physical"), default=None,
                   help="spin model the plan, the controllers and the EKF use (default: paper)")
    p.add_argument("--calibration", type=_number(0.0, 100.0), default=None,
                   help="spread of the camera homography's error drawn per trial: centre px, "
                        "tilt mrad, scale per mille (default: 0, none)")


def register_robustness(subparsers) -> None:
    """Add ``robustness TASK``, the shorthand of ``campaign robustness --task TASK``."""
    p = subparsers.add_parser(
        "robustness", help="Monte Carlo of the rig loop (campaign robustness): noise, "
                           "5 %% dropped frames, I, b, Rb, c_o off by up to --mismatch",
        description="The shorthand of `drake-hoop campaign robustness --task TASK`: seeded "
                    "trials of the task through the rig loop, each with its own camera noise, "
                    "dropped frames and a true plant off by up to --mismatch; writes the "
                    "campaign's files and robustness.json (the success rate and every trial).")
    p.add_argument("task", choices=("task1", "task2"), help="which task to run")
    _add_mismatch_option(p)
    p.add_argument("--speed-command", choices=("exact", "euler"), default=None,
                   help="the speed command: exact integral of u, or the 50 Hz Euler staircase "
                        "(default: exact)")
    p.add_argument("--max-hoop-speed", type=_number(1e-6, 1e4), default=None,
                   help="clip of the hoop's speed command, rad/s (default: no limit)")
    p.add_argument("--round-pixels", action="store_true",
                   help="round the camera's centroid to whole pixels")
    p.add_argument("--lost-ball-frames", type=_integer(1, 1000), default=None,
                   help="stop the motor after this many frames in a row without the ball "
                        "(default: never)")
    p.add_argument("--dropout-probability", type=_number(0.0, 0.99), default=None,
                   help="probability of a dropped camera frame (default: 0.05; the identified "
                        "rig stops at the first lost frame)")
    _add_fidelity_options(p)
    p.add_argument("--latency-periods", type=_integer(0, MAX_LATENCY_PERIODS), default=2,
                   help="camera latency in 20 ms control periods")
    p.add_argument("--no-compensation", action="store_true",
                   help="turn the EKF's delay compensation (33)-(34) off")
    _add_cluster_options(p, 100)
    p.set_defaults(func=run_robustness_command)
