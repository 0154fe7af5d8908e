"""``drake-hoop demo``: run everything worth seeing and write one page, ``OUT/index.html``.

Stages, each with a progress line: the drop (the hybrid hoop's modes), Task 1 (the loop), Task 2
(the throw onto the inner hoop), the rig loop of both tasks, the juggler and its system ID,
and the diagram pictures. Each stage writes into its own folder ``OUT/<stage>/``: its figures, its
records (``.npz``), its summary (``.json``) and a Meshcat replay (``<name>.html``) for every
recorded run, made from the records by `drake_hoop.viz`. The page shows, per stage, the summary
numbers, the figures, the replays (embedded, playing offline) and the closed loop's diagram.

A stage that fails is shown as failed on the page (with its error) and the demo carries on; the
command then exits 1.
"""

from __future__ import annotations

import dataclasses
import datetime
import html
import math
import os
import pathlib
import sys
import time
import traceback

from .cli import add_out_option
from .cli import stage as progress

__all__ = ["register", "run_demo", "run_full_demo", "Stage", "STAGES", "NOTEBOOKS", "write_index"]


@dataclasses.dataclass
class Stage:
    """One section of the demo page.

    Parameters
    ----------
    key : str
        Folder name under the output directory.
    title : str
        Heading of the section.
    story : str
        One paragraph shown above the results.
    diagrams : tuple of str, optional
        Names of `drake_hoop.app.pictures.DIAGRAMS` pictured in this section; none by default.
    status : str, optional
        ``"done"``, ``"failed"`` or ``"skipped"``; ``"pending"`` (the default) before the stage
        runs.
    seconds : float, optional
        Wall-clock time the stage took, s (shown for a stage done or failed); 0 by default.
    summary : dict, optional
        Numbers shown in the table (nested dicts are flattened).
    files : list of Path, optional
        Everything the stage wrote.
    error : str, optional
        The traceback of a failed stage, shown on the page; empty by default.
    """

    key: str
    title: str
    story: str
    diagrams: tuple = ()
    status: str = "pending"
    seconds: float = 0.0
    summary: dict = dataclasses.field(default_factory=dict)
    files: list = dataclasses.field(default_factory=list)
    error: str = ""


def _stages() -> list[Stage]:
    return [
        Stage("drop", "The hybrid hoop: a drop",
              "The hoops stand still; the ball starts high on the outer hoop, too slow to stay on "
              "it, falls (S1 to S2), lands on the inner hoop (S3), rolls off and lands back on the "
              "outer hoop. Colours are the modes: blue outer, red free fall, green inner."),
        Stage("task1", "Task 1: roll the ball around the outer hoop",
              "Direct collocation plans the loop (OCP (25)); a time-varying LQR stabilises it. "
              "The feedback run starts from a perturbed ball angle; the feedforward run (the "
              "planned input alone) shows why feedback is needed. The hardware run closes the "
              "same loop through the camera, the motor and the delay-compensated estimator.",
              ("task1_ideal", "task1_hardware")),
        Stage("task2", "Task 2: throw the ball onto the inner hoop",
              "Swing the ball up, release it at the planned state, let it fly onto the top of the "
              "inner hoop and balance it there; ideal loop and rig loop.",
              ("task2_ideal", "task2_hardware")),
        Stage("hardware", "Robustness of the rig loop",
              "A seeded Monte Carlo of Task 1 through the rig loop: camera noise, 5 % dropped "
              "frames and up to 5 % error in the ball's I, b and Rb (the controllers keep the "
              "nominal model)."),
        Stage("juggler", "The 1-DOF juggler and its system ID",
              "The juggler paper: the hybrid controller bounces the ball on the piston so that it tracks "
              "the reference (the translucent ghost), then the apparatus parameters are "
              "identified from the runs.", ("juggler_ideal", "juggler_hardware")),
    ]


#: The stage keys in order (for ``--only``).
STAGES = tuple(stage.key for stage in _stages())


# -- the stages -------------------------------------------------------------------------------------
def _stage_drop(out: pathlib.Path, quick: bool) -> dict:
    from .io import save_figure, save_npz
    from ..hoop.analysis.figures import plot_drop
    from ..hoop.model.params import HoopParams
    from ..hoop.model.plant import Mode
    from ..hoop.model.simulate import simulate_hoop

    params = HoopParams()
    t_final = 0.6 if quick else 1.5
    trajectory = simulate_hoop([0.0, 0.0, 2.6, 3.0], Mode.OUTER, u=0.0, t_final=t_final,
                               params=params)
    save_npz(out / "drop.npz", **trajectory.arrays())
    save_figure(plot_drop(trajectory, params), out / "drop.png")
    events = [f"t = {t:.4f} s: {Mode(a).name} -> {Mode(b).name}" for t, a, b in trajectory.events]
    return {"summary": {"t_final_s": t_final, "mode_changes": len(events),
                        "events": "; ".join(events)}}


def _stage_task(name):
    def run(out: pathlib.Path, quick: bool) -> dict:
        from . import tasks

        # The rig loop rides along in the same stage (its block lands in the task's JSON).
        return getattr(tasks, f"run_{name}_outputs")(out, quick=quick, loop="rig")
    return run


#: Monte Carlo trials of the robustness stage (quick, full) and its Dask workers.
ROBUSTNESS_TRIALS = (2, 12)
ROBUSTNESS_WORKERS = (1, 2)


def _stage_rig(out: pathlib.Path, quick: bool) -> dict:
    from .io import write_json
    from ..campaign import robustness
    from ..hoop.control.tasks import LOOP

    result = robustness(LOOP, trials=ROBUSTNESS_TRIALS[not quick],
                        workers=ROBUSTNESS_WORKERS[not quick])
    result["task"] = "task1"
    path = out / "robustness.json"
    write_json(path, result)
    summary = {k: result[k] for k in ("task", "trials", "successes", "success_rate", "mismatch",
                                      "dropout_probability", "seed", "seconds") if k in result}
    failures = [o.get("failure_reason") for o in result.get("outcomes", []) if not o["success"]]
    if failures:
        summary["failures"] = "; ".join(str(f) for f in failures[:5])
    return {"summary": summary, "files": [path]}


def _stage_juggler(out: pathlib.Path, quick: bool) -> dict:
    from .juggler import run_demo as run_juggler_demo

    result = run_juggler_demo(out, quick=quick)
    return result if isinstance(result, dict) else {"summary": {"result": result}}


_RUNNERS = {"drop": _stage_drop, "task1": _stage_task("task1"),
            "task2": _stage_task("task2"),
            "hardware": _stage_rig, "juggler": _stage_juggler}


def _copy_diagrams(out: pathlib.Path, stream) -> list[pathlib.Path]:
    """The closed-loop pictures into ``out``: the committed SVGs, else rendered now (needs dot)."""
    from . import pictures as diagrams
    from .io import copy_file

    out.mkdir(parents=True, exist_ok=True)
    copied = []
    for name in diagrams.DIAGRAMS:
        committed = diagrams.DEFAULT_DIR / f"{name}.svg"
        if committed.exists():
            copied.append(copy_file(committed, out / committed.name))
            continue
        try:
            copied.append(diagrams.write_diagram(name, out)[1])
        except Exception as err:  # a loop not buildable yet: the page says so
            print(f"  diagram {name}: not drawn ({type(err).__name__}: {err})", file=stream)
    return copied


# -- the page ----------------------------------------------------------------------------------------
def _flatten(summary, prefix="") -> list[tuple[str, str]]:
    rows = []
    for key, value in summary.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            rows += _flatten(value, name + ".")
        elif isinstance(value, (list, tuple)) and len(value) > 8:
            rows.append((name, f"[{len(value)} values]"))
        else:
            rows.append((name, _format(value)))
    return rows


def _format(value) -> str:
    if isinstance(value, bool) or value is None:
        return str(value)
    import numpy as np

    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return f"{v:.4g}" if math.isfinite(v) else str(v)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_format(v) for v in value) + "]"
    return str(value)


def _relative(path: pathlib.Path, root: pathlib.Path) -> str:
    return pathlib.Path(os.path.relpath(path, root)).as_posix()


#: Rows of the summary table shown before the fold.
_HEADLINE_ROWS = 28


def _section(stage: Stage, root: pathlib.Path) -> str:
    esc = html.escape
    parts = [f'<section id="{stage.key}"><h2>{esc(stage.title)}</h2>',
             f'<p class="status {stage.status}">{stage.status}'
             f'{f" in {stage.seconds:.1f} s" if stage.status in ("done", "failed") else ""}</p>',
             f"<p>{esc(stage.story)}</p>"]
    if stage.error:
        parts.append(f"<pre class=error>{esc(stage.error)}</pre>")
    if stage.summary:
        rows = _flatten(stage.summary)
        table = lambda rows: "".join(f"<tr><th>{esc(k)}</th><td>{esc(v)}</td></tr>"  # noqa: E731
                                     for k, v in rows)
        # Headline numbers: the first two levels of the summary; the settings and the deeper
        # blocks go into a fold so the page stays readable.
        headline = [(k, v) for k, v in rows if k.count(".") <= 1 and not v.startswith("/")]
        parts.append(f"<h3>Summary</h3><table>{table(headline[:_HEADLINE_ROWS])}</table>")
        if len(headline) < len(rows) or len(headline) > _HEADLINE_ROWS:
            parts.append(f"<details><summary>all {len(rows)} numbers</summary>"
                         f"<table>{table(rows)}</table></details>")
    files = [f for f in stage.files if f.exists()]
    figures = [f for f in files if f.suffix.lower() in (".png", ".svg", ".jpg")]
    replays = [f for f in files if f.suffix.lower() == ".html"]
    others = [f for f in files if f not in figures and f not in replays]
    if figures:
        parts.append("<h3>Figures</h3>")
        parts += [f'<figure><img src="{esc(_relative(f, root))}" alt="{esc(f.stem)}">'
                  f"<figcaption>{esc(f.name)}</figcaption></figure>" for f in figures]
    if replays:
        parts.append("<h3>Meshcat replays</h3><div class=replays>")
        # Lazy frames: each replay is a WebGL page, and browsers limit live WebGL contexts.
        parts += [f'<div class=replay><iframe loading="lazy" src="{esc(_relative(f, root))}" '
                  f'width="420" height="420"></iframe><br><a href="{esc(_relative(f, root))}">'
                  f"{esc(f.name)}</a> (opens on its own, offline)</div>" for f in replays]
        parts.append("</div>")
    diagrams = [root / "diagrams" / f"{name}.svg" for name in stage.diagrams]
    if stage.diagrams:
        parts.append("<h3>Diagram</h3>")
        for name, svg in zip(stage.diagrams, diagrams):
            if svg.exists():
                parts.append(f'<figure><a href="{esc(_relative(svg, root))}"><img class=diagram '
                             f'src="{esc(_relative(svg, root))}" alt="{esc(name)}"></a>'
                             f"<figcaption>{esc(name)}</figcaption></figure>")
            else:
                parts.append(f"<p>{esc(name)}: no picture yet.</p>")
    if others:
        links = ", ".join(f'<a href="{esc(_relative(f, root))}">{esc(f.name)}</a>' for f in others)
        parts.append(f"<h3>Data</h3><p>{links}</p>")
    parts.append("</section>")
    return "\n".join(parts)


_STYLE = """
body { font-family: sans-serif; max-width: 1100px; margin: 2em auto; padding: 0 1em; color: #222; }
h2 { border-bottom: 1px solid #ccc; padding-bottom: .2em; margin-top: 2em; }
table { border-collapse: collapse; font-size: 90%; }
th, td { border: 1px solid #ddd; padding: 2px 8px; text-align: left; vertical-align: top; }
th { font-weight: normal; color: #555; }
figure { display: inline-block; margin: .5em; vertical-align: top; }
img { max-width: 100%; } figure img { max-height: 640px; } img.diagram { max-height: none; }
details { margin: .5em 0; }
.replays { display: flex; flex-wrap: wrap; gap: 1em; }
iframe { border: 1px solid #ccc; }
.status { font-weight: bold; } .done { color: #2a7; } .failed { color: #c33; }
.unavailable, .skipped { color: #888; }
pre.error { background: #fee; padding: .5em; overflow-x: auto; font-size: 85%; }
"""


#: The notebooks of notebooks/ by name, with what each shows (the page links their rendered
#: pages, ``make notebooks``: ``OUT/notebooks/<name>.html``).
NOTEBOOKS = {
    "hoop": "the hybrid hoop: modes, guards, resets, a drop on its hybrid time domain",
    "task1": "Task 1: the loop-the-loop plan, its TVLQR, FB against FF",
    "task2": "Task 2: the throw onto the inner hoop and the balancing",
    "rig": "the rig loop: camera, delay-compensated EKF, motor, campaigns",
    "regions": "certified regions of attraction and the Task 1 funnel",
    "juggler": "the 1-DOF juggler: hybrid tracking, its hybrid time domain, system ID",
}


def _notebooks_section(out: pathlib.Path) -> str:
    """Links to the rendered notebooks in ``out/notebooks`` (and how to render the missing)."""
    esc = html.escape
    rows, missing = [], []
    for name, what in NOTEBOOKS.items():
        page = out / "notebooks" / f"{name}.html"
        if page.exists():
            rows.append(f'<li><a href="{esc(_relative(page, out))}">{esc(name)}</a>: '
                        f"{esc(what)}</li>")
        else:
            missing.append(name)
    note = (f"<p>Not rendered yet: {esc(', '.join(missing))}. <code>make notebooks "
            f"OUT={esc(str(out))}</code> executes every notebook into "
            f"<code>{esc(str(out / 'notebooks'))}</code>.</p>" if missing else "")
    return (f'<section id="notebooks"><h2>Notebooks</h2><ul>{"".join(rows)}</ul>{note}'
            "</section>")


def write_index(out: pathlib.Path, stages: list[Stage], total_seconds: float) -> pathlib.Path:
    """Write ``out/index.html``: one section per stage (summary, figures, replays, diagram) and
    the links to the notebooks.

    Parameters
    ----------
    out : Path
        The demo's output folder (the stages' files are linked relative to it).
    stages : list of Stage
        The sections, in page order.
    total_seconds : float
        Wall-clock time of the whole demo, s, shown at the top.
    """
    esc = html.escape
    nav = " | ".join([f'<a href="#{s.key}">{esc(s.title.split(":")[0])}</a>' for s in stages]
                     + ['<a href="#notebooks">Notebooks</a>'])
    when = datetime.datetime.now().strftime("%Y-%m-%d %H:%M")
    body = "\n".join([_section(stage, out) for stage in stages] + [_notebooks_section(out)])
    page = (f"<!DOCTYPE html>\n<html><head><meta charset='utf-8'><title>drake-hoop demo</title>"
            f"<style>{_STYLE}</style></head><body>\n<h1>drake-hoop: the ball in a double hoop and "
            f"the 1-DOF juggler</h1>\n<p>Written {when} by <code>drake-hoop demo</code> in "
            f"{total_seconds:.0f} s. {nav}</p>\n{body}\n</body></html>\n")
    from .io import write_text

    index = out / "index.html"
    return write_text(index, page)


# -- the run -------------------------------------------------------------------------------------------
def _files_of(result: dict, folder: pathlib.Path) -> list[pathlib.Path]:
    """The files a stage reports (``files`` as a list or dict of paths) plus all in its folder."""
    reported = result.get("files", [])
    if isinstance(reported, dict):
        reported = list(reported.values())
    paths = [pathlib.Path(p) for p in reported if isinstance(p, (str, os.PathLike))]
    paths += [p for p in sorted(folder.rglob("*")) if p.is_file()]
    unique = []
    for p in paths:
        p = p if p.is_absolute() else (folder / p if (folder / p).exists() else p.resolve())
        if p.exists() and p.resolve() not in {u.resolve() for u in unique}:
            unique.append(p)
    return unique


def run_full_demo(out_dir="out", quick: bool = False, only=None, stream=None) -> list[Stage]:
    """Run the demo stages and write ``out_dir/index.html``.

    Parameters
    ----------
    out_dir : str or Path
        Output directory (created).
    quick : bool
        Short settings (fewer knots, shorter runs, fewer trials) for tests.
    only : iterable of str, optional
        Run only these stages (keys of `STAGES`); the others are shown as skipped.
    stream : file, optional
        Progress lines go there (stdout).

    Returns
    -------
    list of Stage
        The stages with their status, summary and files.
    """
    from .io import output_dir, write_json, written_files
    from .replays import write_replays

    stream = stream or sys.stdout
    only = set(only) if only else set(STAGES)
    unknown = only - set(STAGES)
    if unknown:
        raise ValueError(f"unknown stage(s) {sorted(unknown)}; stages are {', '.join(STAGES)}")
    out = output_dir(out_dir)
    start = time.perf_counter()
    stages = _stages()
    for stage in stages:
        if stage.key not in only:
            stage.status = "skipped"
            continue
        folder = out / stage.key
        folder.mkdir(exist_ok=True)
        began, first = time.perf_counter(), len(written_files())
        try:
            with progress(stage.key, stream):
                result = _RUNNERS[stage.key](folder, quick) or {}
                write_replays(written_files(since=first, suffix=".npz"), overwrite=True)
        except Exception:  # shown on the page; the demo carries on with the next stage
            stage.status, stage.error = "failed", traceback.format_exc(limit=6)
            print(stage.error, file=stream, flush=True)
        else:
            stage.status = "done"
            stage.summary = result.get("summary", {k: v for k, v in result.items() if k != "files"})
            stage.files = _files_of(result, folder)
            write_json(folder / "summary.json", stage.summary)
        stage.seconds = time.perf_counter() - began
    with progress("diagrams", stream):
        _copy_diagrams(out / "diagrams", stream)
    with progress("index", stream):
        write_index(out, stages, time.perf_counter() - start)
    return stages


def run_demo(args) -> int:
    """``drake-hoop demo``: the full demo; exit code 1 if a stage failed."""
    from .io import quick_mode

    quick = quick_mode(args.quick)
    stages = run_full_demo(args.out, quick=quick, only=args.only)
    failed = [s.key for s in stages if s.status == "failed"]
    if failed:
        print(f"demo: stage(s) failed: {', '.join(failed)} (see {args.out}/index.html)",
              file=sys.stderr)
        return 1
    return 0


#: ``drake-hoop demo``: its line in ``drake-hoop --help`` and its own description.
DEMO_SUMMARY = 'run the full demo and write OUT/index.html'
DEMO_DESCRIPTION = """\
Run the drop, Task 1 and Task 2 (ideal and rig loops), the rig's robustness, the juggler and its
system identification, each stage into its own folder of --out, and write one page, index.html,
with their numbers, figures, Meshcat replays and diagrams."""


def register(subparsers) -> None:
    """Add ``demo`` to ``subparsers``."""
    p = subparsers.add_parser("demo", help=DEMO_SUMMARY, description=DEMO_DESCRIPTION)
    add_out_option(p, "index.html and a folder per stage")
    p.add_argument("--quick", action="store_true",
                   help="short settings (also with DRAKE_HOOP_QUICK=1)")
    p.add_argument("--only", nargs="+", choices=STAGES, metavar="STAGE",
                   help=f"run only these stages ({', '.join(STAGES)}; default: all)")
    p.set_defaults(func=run_demo)
