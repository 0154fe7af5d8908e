"""``drake-hoop campaign KIND``: a campaign of trials on Dask, stored as the trials finish.

Files in ``--out``:

- ``trials.csv``: one row per finished trial (`drake_hoop.campaign.columns`: ``trial``,
  ``success`` (1/0), ``failure_reason``, ``wall_s``, ``worker`` and the trial's inputs and
  outputs). Rows are appended and flushed as trials finish, in the order they finish; a complete
  campaign leaves them sorted by trial. A partial last line (a crash mid-write) is dropped when
  the table is read.
- ``campaign.json``: the settings, ``status`` (running, complete, interrupted), the counts (trials
  ``computed`` by this run and ``reused`` from the table), the success rate with its 95 % Wilson
  interval overall and per sweep point, wall time, trials per second, the workers.
- ``campaign.png``: success rate with its interval per sweep point.

Running the same command again computes only the trials missing from ``trials.csv``; a larger
``--trials`` extends the campaign. A folder that holds a campaign with other settings is refused
(exit 2) rather than mixed or overwritten. Ctrl-C keeps the finished rows, prints
``interrupted`` and exits 130.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import io
import os
import pathlib
import sys
import time

from .io import output_dir, save_figure, write_json
from ..campaign import (MAX_TRIALS, MAX_WORKERS, CampaignSettings, columns, format_row,
                        outcome_figure, parse_row, run_campaign, summarize)
from ..campaign.settings import (MAX_JUGGLE_PERIODS, MAX_LATENCY_PERIODS, MAX_SPREAD,
                                 PERIOD_RANGE)

__all__ = ["register", "register_robustness", "run_campaign_command", "run_robustness_command",
           "read_table", "TableWriter", "Progress"]

TABLE, RECORD, FIGURE = "trials.csv", "campaign.json", "campaign.png"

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
    path = pathlib.Path(path)
    if not path.exists():
        return []
    data = path.read_bytes()
    whole = data[:data.rfind(b"\n") + 1]
    if len(whole) != len(data):
        os.truncate(path, len(whole))
    lines = whole.decode("utf-8").splitlines()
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

    def __init__(self, path, settings: CampaignSettings):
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
    if not record.exists():
        if table.exists():
            raise ValueError(f"--out {str(out)!r} has a {TABLE} but no {RECORD}: not a campaign "
                             f"folder; use another --out")
        return
    import json

    try:
        there = CampaignSettings.from_description(json.loads(record.read_text())["settings"])
    except (ValueError, KeyError, TypeError) as err:
        raise ValueError(f"--out {str(out)!r}: {RECORD} is not a campaign record ({err}); use "
                         f"another --out") from None
    old, new = there.identity(), settings.identity()
    if old != new:
        differ = "; ".join(f"{k}: {old.get(k)!r} there, {new.get(k)!r} now"
                           for k in sorted(set(old) | set(new)) if old.get(k) != new.get(k))
        raise ValueError(f"--out {str(out)!r} holds a campaign with other settings ({differ}); "
                         f"rerun with its settings to resume it, or use another --out")


def _record(settings, rows, *, status, computed, reused, wall_s, workers, cluster) -> dict:
    summary = summarize(settings, rows)
    return {"settings": settings.describe(), "status": status,
            "counts": {"total": settings.total_trials, "finished": summary["finished"],
                       "missing": settings.total_trials - summary["finished"],
                       "computed": computed, "reused": reused,
                       "rows_beyond_trials": len(rows) - summary["finished"]},
            "success": summary["overall"], "groups": summary["groups"],
            "failure_reasons": summary["failure_reasons"], "wall_s": wall_s,
            "trials_per_second": computed / wall_s if computed and wall_s > 0 else None,
            "workers": {"count": len(workers), "addresses": workers}, "cluster": cluster,
            "files": {"table": TABLE, "figure": FIGURE}}


def execute(settings, out, *, scheduler=None, workers=None, stream=None) -> tuple:
    """Run (or resume) ``settings`` into the folder ``out``; return (exit code, record).

    Writes the files of the module docstring; Ctrl-C is exit code `INTERRUPTED`.
    """
    stream = stream if stream is not None else sys.stdout
    out = output_dir(out)
    _check_same_campaign(out, settings)
    done = read_table(out / TABLE, settings)
    cluster = scheduler or f"local ({workers or os.cpu_count() or 1} workers)"
    reused = sum(r["trial"] < settings.total_trials for r in done)
    print(f"[campaign {settings.kind}] {settings.total_trials} trials: {reused} in {TABLE}, "
          f"{settings.total_trials - reused} to compute on {cluster}", file=stream, flush=True)
    start = time.perf_counter()
    base = dict(reused=reused, cluster=cluster)
    write_json(out / RECORD, _record(settings, done, status="running", computed=0, wall_s=0.0,
                                     workers=[], **base))
    finished = [r for r in done if r["trial"] < settings.total_trials]
    bar = Progress(f"campaign {settings.kind}", settings.total_trials, done=len(finished),
                   ok=sum(bool(r["success"]) for r in finished))
    writer = TableWriter(out / TABLE, settings)
    new_rows = []

    def on_row(row):
        writer.append(row)
        new_rows.append(row)
        bar.update(row)

    try:
        result = run_campaign(settings, done=done, scheduler=scheduler, workers=workers,
                              on_row=on_row)
    except KeyboardInterrupt:
        writer.close()
        rows = done + new_rows
        write_json(out / RECORD, _record(settings, rows, status="interrupted",
                                         computed=len(new_rows), wall_s=time.perf_counter() - start,
                                         workers=sorted({r["worker"] for r in new_rows}), **base))
        return INTERRUPTED, None
    writer.close()
    rows = result.rows + [r for r in done if r["trial"] >= settings.total_trials]
    _write_sorted(out / TABLE, settings, rows)
    record = _record(settings, rows, status="complete", computed=result.computed,
                     wall_s=result.wall_s, workers=result.workers, **base)
    write_json(out / RECORD, record)
    save_figure(outcome_figure(settings, summarize(settings, rows)), out / FIGURE)
    return 0, record


def _print_record(record, out, stream) -> None:
    s, c = record["success"], record["counts"]
    low, high = s["wilson_95"]
    rate = record["trials_per_second"]
    print(f"  success {s['successes']}/{s['trials']} = {s['success_rate']:.3f} "
          f"(95 % {low:.3f} to {high:.3f}); computed {c['computed']}, reused {c['reused']}"
          + (f", {rate:.2f} trials/s on {record['workers']['count']} workers" if rate else ""),
          file=stream)
    for g in record["groups"]:
        point = ", ".join(f"{k} {g[k]}" for k in g if k not in (
            "trials", "successes", "success_rate", "wilson_95", "worst_timing_error_s"))
        print(f"  {point}: {g['successes']}/{g['trials']} (95 % {g['wilson_95'][0]:.2f} to "
              f"{g['wilson_95'][1]:.2f})", file=stream)
    print(f"wrote {out / TABLE}, {out / RECORD}, {out / FIGURE}", file=stream)


def settings_from_args(args) -> CampaignSettings:
    """The campaign's settings from the parsed options of ``campaign KIND``."""
    names = ("trials", "seed", "task", "latency_periods", "latencies", "mismatch", "spreads",
             "dropout_probability", "periods", "juggle_periods", "layer")
    values = {n: getattr(args, n) for n in names if getattr(args, n, None) is not None}
    if getattr(args, "no_compensation", False):
        values["compensate_delay"] = False
    hardware = rig_settings_from_args(args)
    if hardware:
        values["hardware"] = hardware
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
    settings = settings_from_args(args)
    try:
        code, record = execute(settings, args.out, scheduler=args.scheduler, workers=args.workers)
    except ConnectionError as err:
        print(f"drake-hoop campaign: error: {err}", file=sys.stderr)
        return 1
    if code == INTERRUPTED:
        print("interrupted", file=sys.stderr)
        return code
    _print_record(record, pathlib.Path(args.out), sys.stdout)
    return 0


def run_robustness_command(args) -> int:
    """``drake-hoop robustness TASK``: ``campaign robustness --task TASK``, and
    ``robustness.json`` (the summary of `run_robustness_campaign`'s form)."""
    args.kind, args.scheduler = "robustness", getattr(args, "scheduler", None)
    code = run_campaign_command(args)
    if code == 0:
        import json

        from ..campaign.runner import robustness_outcome

        out = pathlib.Path(args.out)
        record = json.loads((out / RECORD).read_text())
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
            "processes": record["workers"]["count"], "outcomes": outcomes,
            "seconds": record["wall_s"]})
        print(f"wrote {out / 'robustness.json'}")
    return code


# -- options ------------------------------------------------------------------------------------
def _bounded(convert, what, minimum, maximum):
    """The argparse type of a ``convert``-ible value in [minimum, maximum] (NaN fails too)."""
    bounds = f"[{minimum:g}, {maximum:g}]" if convert is float else f"[{minimum}, {maximum}]"

    def parse(text):
        try:
            value = convert(text)
        except ValueError:
            value = None
        if value is None or not minimum <= value <= maximum:
            raise argparse.ArgumentTypeError(
                f"expected {what} in {bounds}, got {text!r}")
        return value

    return parse


def _integer(minimum, maximum):
    return _bounded(int, "an integer", minimum, maximum)


def _number(minimum, maximum):
    return _bounded(float, "a number", minimum, maximum)


def _list_of(item):
    def parse(text):
        parts = [p.strip() for p in text.split(",")]
        if not text.strip() or any(not p for p in parts):
            raise argparse.ArgumentTypeError(f"expected a comma-separated list, got {text!r}")
        return tuple(item(p) for p in parts)

    return parse


def _add_cluster_options(p, trials_default) -> None:
    p.add_argument("--trials", type=_integer(1, MAX_TRIALS), default=trials_default,
                   help=f"trials at each point of the sweep ({trials_default}; at most "
                        f"{MAX_TRIALS} in all); a larger value extends an existing campaign")
    p.add_argument("--seed", type=_integer(0, 2**32 - 1), default=0, help="seed of the campaign (0)")
    p.add_argument("--workers", type=_integer(1, MAX_WORKERS), default=None,
                   help=f"worker processes of the local Dask cluster (all cores; <= {MAX_WORKERS})")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on the existing Dask cluster of this scheduler, e.g. "
                        "tcp://127.0.0.1:8786 (instead of a local cluster)")
    p.add_argument("--out", default="out/campaign",
                   help="output folder: trials.csv, campaign.json, campaign.png (out/campaign); "
                        "rerunning into it resumes the campaign")


def _add_rig_options(p, sweep: str) -> None:
    p.add_argument("--task", choices=("task1", "task2"), default="task1", help="hoop task (task1)")
    p.add_argument("--dropout-probability", type=_number(0.0, 0.99), default=None,
                   help="probability of a dropped camera frame (0.05)")
    if sweep != "latency":
        p.add_argument("--latency-periods", type=_integer(0, MAX_LATENCY_PERIODS), default=None,
                       help="camera latency in 20 ms control periods (2)")
        p.add_argument("--no-compensation", action="store_true",
                       help="turn the EKF's delay compensation off")
    if sweep != "spread":
        p.add_argument("--mismatch", type=_number(0.0, MAX_SPREAD), default=None,
                       help=f"largest relative error of I, b, Rb and c_o (0.05; <= {MAX_SPREAD:g})")
    _add_fidelity_options(p)


def register(subparsers) -> None:
    """Add ``campaign robustness|latency|spread|juggle`` to the ``drake-hoop`` subcommands."""
    p = subparsers.add_parser(
        "campaign", help="many seeded trials on a Dask cluster (local or --scheduler), resumable")
    kinds = p.add_subparsers(dest="kind", required=True, metavar="KIND",
                             parser_class=type(p))
    r = kinds.add_parser("robustness", help="the task through the rig loop: noise, dropped "
                                            "frames, I, b, Rb off by up to --mismatch")
    _add_rig_options(r, "robustness")
    _add_cluster_options(r, 100)
    lat = kinds.add_parser("latency", help="success against camera latency, compensation on "
                                           "and off")
    lat.add_argument("--latencies", type=_list_of(_integer(0, MAX_LATENCY_PERIODS)), default=None,
                     help="latencies in 20 ms control periods (0,1,2,3,4,5,6)")
    _add_rig_options(lat, "latency")
    _add_cluster_options(lat, 20)
    s = kinds.add_parser("spread", help="success against the spread of I, b, Rb, c_o")
    s.add_argument("--spreads", type=_list_of(_number(0.0, MAX_SPREAD)), default=None,
                   help=f"largest relative errors (0,0.05,0.1,0.2; each <= {MAX_SPREAD:g})")
    _add_rig_options(s, "spread")
    _add_cluster_options(s, 20)
    j = kinds.add_parser("juggle", help="the juggler's tracking against period and seed")
    j.add_argument("--periods", type=_list_of(_number(*PERIOD_RANGE)), default=None,
                   help=f"reference periods T_r, s (0.2,0.3,0.4; each in "
                        f"[{PERIOD_RANGE[0]:g}, {PERIOD_RANGE[1]:g}])")
    j.add_argument("--juggle-periods", type=_integer(1, MAX_JUGGLE_PERIODS), default=None,
                   help=f"periods simulated after the first impact, 1 to {MAX_JUGGLE_PERIODS} (10)")
    j.add_argument("--layer", choices=("ideal", "hardware"), default=None,
                   help="the juggler's loop (hardware: the seed sets its noise)")
    _add_cluster_options(j, 20)
    for q in (r, lat, s, j):
        q.set_defaults(func=run_campaign_command)


def _add_fidelity_options(p) -> None:
    """``--rig``, ``--truth-spin``, ``--model-spin``, ``--calibration`` of ``robustness``."""
    p.add_argument("--rig", choices=("default", "identified"), default=None,
                   help="the rig: default settings, or the identified rig (RigConfig.identified, "
                        "planned on HoopParams.identified)")
    p.add_argument("--truth-spin", choices=("paper", "physical"), default=None,
                   help="spin model of the true plant (the model's)")
    p.add_argument("--model-spin", choices=("paper", "physical"), default=None,
                   help="spin model the plan, the controllers and the EKF use (paper)")
    p.add_argument("--calibration", type=_number(0.0, 100.0), default=None,
                   help="spread of the camera homography's error drawn per trial: centre px, "
                        "tilt mrad, scale per mille (0: none)")


def register_robustness(subparsers) -> None:
    """Add ``robustness TASK``, the shorthand of ``campaign robustness --task TASK``."""
    p = subparsers.add_parser(
        "robustness", help="Monte Carlo of the rig loop (campaign robustness): noise, "
                           "5 %% dropped frames, I, b, Rb, c_o off by up to --param-spread")
    p.add_argument("task", choices=("task1", "task2"), help="which task to run")
    p.add_argument("--param-spread", dest="mismatch", type=_number(0.0, MAX_SPREAD),
                   default=None, help="largest relative error of I, b, Rb and c_o of the true "
                                      f"plant (0.05; <= {MAX_SPREAD:g})")
    p.add_argument("--speed-command", choices=("exact", "euler"), default=None,
                   help="the speed command: exact integral of u, or the 50 Hz Euler staircase "
                        "(exact)")
    p.add_argument("--max-hoop-speed", type=_number(1e-6, 1e4), default=None,
                   help="clip of the hoop's speed command, rad/s (no limit)")
    p.add_argument("--round-pixels", action="store_true",
                   help="round the camera's centroid to whole pixels")
    p.add_argument("--lost-ball-frames", type=_integer(1, 1000), default=None,
                   help="stop the motor after this many frames in a row without the ball")
    p.add_argument("--dropout-probability", type=_number(0.0, 0.99), default=None,
                   help="probability of a dropped camera frame (0.05; the identified rig stops "
                        "at the first lost frame)")
    _add_fidelity_options(p)
    p.add_argument("--processes", dest="workers", type=_integer(1, MAX_WORKERS), default=None,
                   help="worker processes (all cores by default)")
    p.add_argument("--latency-periods", type=_integer(0, MAX_LATENCY_PERIODS), default=2,
                   help="camera latency in 20 ms periods (2)")
    p.add_argument("--no-compensation", action="store_true",
                   help="turn the EKF's delay compensation (33)-(34) off")
    _add_cluster_options(p, 100)
    p.set_defaults(func=run_robustness_command, out="out")
