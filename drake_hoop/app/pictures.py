"""Pictures of the closed loops: Graphviz SVGs of the Drake diagrams the code builds.

``python -m drake_hoop.app.pictures diagrams [--out DIR]`` (what ``make diagrams`` runs) builds each closed
loop of `DIAGRAMS`, takes ``diagram.GetGraphvizString(max_depth=...)``, stores the normalised
Graphviz source as ``DIR/<name>.dot`` and renders ``DIR/<name>.svg`` with Graphviz's ``dot``.
``--check`` only compares: it fails when a committed ``.dot`` no longer matches the diagram the code
builds (the SVG bytes depend on the Graphviz version, the source does not).

Drake numbers the systems of a process in creation order and writes those numbers into the
Graphviz ids, so `normalize_graphviz` renumbers them in order of appearance.
"""

from __future__ import annotations

import argparse
import pathlib
import re
import shutil
import subprocess
import sys

from .cli import stage
from .io import write_text
from ..hoop.control.loops import build_loop_diagram, build_throw_diagram
from ..hoop.planning.plans import plan_loop, plan_throw
from ..hoop.rig import build_rig_diagram
from ..hoop.control.tasks import LOOP, THROW
from ..juggler.loop import build_juggler_diagram

__all__ = ["DIAGRAMS", "DEFAULT_DIR", "build_diagram", "graphviz_source", "normalize_graphviz",
           "write_diagram", "write_all", "check_all", "main"]

#: Where the committed pictures live.
DEFAULT_DIR = pathlib.Path(__file__).resolve().parents[2] / "diagrams"

#: Depth of nested diagrams drawn: 2 opens the subdiagrams the loops are made of (e.g. a hardware
#: layer) without drawing the inside of Drake's own primitives.
MAX_DEPTH = 2


def _ideal(build, plan):
    """``build(plan())``'s diagram (the default plan; the picture shows only the structure)."""
    return lambda: build(plan())[0]


def _rig(task):
    """The rig loop of ``task`` around its default plan."""
    return lambda: build_rig_diagram(task, task.plan())[0]


def _juggler(layer):
    return lambda: build_juggler_diagram(layer=layer)[0]


#: The closed loops drawn, by file name: a function returning the built Diagram.
DIAGRAMS = {
    "task1_ideal": _ideal(build_loop_diagram, plan_loop),
    "task1_hardware": _rig(LOOP),
    "task2_ideal": _ideal(build_throw_diagram, plan_throw),
    "task2_hardware": _rig(THROW),
    "juggler_ideal": _juggler("ideal"),
    "juggler_hardware": _juggler("hardware"),
}


def build_diagram(name: str):
    """Build the closed loop ``name`` (a key of `DIAGRAMS`)."""
    try:
        builder = DIAGRAMS[name]
    except KeyError:
        raise ValueError(f"unknown diagram {name!r}; known: {', '.join(DIAGRAMS)}") from None
    return builder()


_ID = re.compile(r"(?<![A-Za-z0-9_])(_|s|clusters|cluster)(\d+)(?=[a-z]*\b|\W)")


def normalize_graphviz(text: str) -> str:
    """Renumber Drake's per-process system ids in ``text`` in order of first appearance.

    Parameters
    ----------
    text : str
        Output of ``GetGraphvizString``.

    Returns
    -------
    str
        The same graph with ids ``_1``, ``s2``, ``cluster1diagram``, ``clusters3in`` (the ports
        of a nested diagram), ... that do not depend on how
        many systems the process created before, each run of edge lines sorted (Drake's edge
        order varies between runs), trailing spaces removed, one final newline.
    """
    numbers: dict[str, int] = {}
    lines = [line.rstrip() for line in text.strip().splitlines()]
    # Number the ids of the node and cluster lines first: Drake writes those in the diagram's
    # order, but the edges in an order that changes from run to run.
    for line in sorted(lines, key=lambda line: "->" in line):
        for match in _ID.finditer(line):
            numbers.setdefault(match.group(2), len(numbers) + 1)

    def renumber(match):
        return f"{match.group(1)}{numbers[match.group(2)]}"

    lines = [_ID.sub(renumber, line) for line in lines]
    out, run = [], []
    for line in lines + [""]:
        if "->" in line:
            run.append(line)
            continue
        out += sorted(run) + [line]
        run = []
    return "\n".join(out).strip() + "\n"


def graphviz_source(diagram, max_depth: int = MAX_DEPTH) -> str:
    """The normalised Graphviz source of ``diagram`` (see `normalize_graphviz`).

    Parameters
    ----------
    diagram : Diagram
        The built Drake diagram.
    max_depth : int, optional
        How many levels of nested diagrams to draw (`MAX_DEPTH`, 2, by default).
    """
    return normalize_graphviz(diagram.GetGraphvizString(max_depth=max_depth))


def _dot_binary() -> str:
    dot = shutil.which("dot")
    if dot is None:
        raise RuntimeError("Graphviz's dot is not installed (Debian: apt-get install graphviz)")
    return dot


def render_svg(source: str, path) -> pathlib.Path:
    """Render Graphviz ``source`` to the SVG file ``path`` with ``dot -Tsvg``."""
    path = pathlib.Path(path)
    result = subprocess.run([_dot_binary(), "-Tsvg"], input=source, text=True,
                            capture_output=True, timeout=120)
    if result.returncode != 0:
        raise RuntimeError(f"dot failed for {path.name}: {result.stderr.strip()}")
    return write_text(path, result.stdout)


def write_diagram(name: str, out_dir=DEFAULT_DIR) -> tuple[pathlib.Path, pathlib.Path]:
    """Build diagram ``name`` and write ``<out_dir>/<name>.dot`` and ``<name>.svg``.

    Parameters
    ----------
    name : str
        A key of `DIAGRAMS`.
    out_dir : str or Path, optional
        The folder to write into (created if needed); the repository's ``diagrams/`` by default.

    Returns
    -------
    (Path, Path)
        The ``.dot`` and ``.svg`` files.
    """
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    source = graphviz_source(build_diagram(name))
    dot_path = out_dir / f"{name}.dot"
    write_text(dot_path, source)
    return dot_path, render_svg(source, out_dir / f"{name}.svg")


def write_all(out_dir=DEFAULT_DIR, names=None, stream=None) -> list[pathlib.Path]:
    """Write the pictures of ``names`` (default all of `DIAGRAMS`); returns the SVG paths.

    Parameters
    ----------
    out_dir : str or Path, optional
        The folder to write into; the repository's ``diagrams/`` by default.
    names : iterable of str, optional
        Keys of `DIAGRAMS`; all of them by default.
    stream : file-like, optional
        Where the progress lines go (`stage`); standard output by default.
    """
    written = []
    for name in names or DIAGRAMS:
        with stage(f"diagram {name}", stream):
            written.append(write_diagram(name, out_dir)[1])
    return written


def check_all(out_dir=DEFAULT_DIR, names=None) -> dict[str, str]:
    """Compare each committed ``.dot`` with the diagram the code builds now.

    Parameters
    ----------
    out_dir : str or Path, optional
        The folder of the committed pictures; the repository's ``diagrams/`` by default.
    names : iterable of str, optional
        Keys of `DIAGRAMS`; all of them by default.

    Returns
    -------
    dict
        ``name -> problem`` for every picture that is missing or out of date (empty if all match).
    """
    out_dir = pathlib.Path(out_dir)
    problems = {}
    for name in names or DIAGRAMS:
        dot_path, svg_path = out_dir / f"{name}.dot", out_dir / f"{name}.svg"
        if not dot_path.exists() or not svg_path.exists():
            problems[name] = f"{dot_path.name} or {svg_path.name} is missing"
            continue
        if dot_path.read_text(encoding="utf-8") != graphviz_source(build_diagram(name)):
            problems[name] = f"{dot_path.name} differs from the diagram the code builds"
    return problems


def main(argv=None) -> int:
    """``python -m drake_hoop.app.pictures diagrams [--out DIR] [--check] [NAME ...]``."""
    parser = argparse.ArgumentParser(prog="python -m drake_hoop.app.pictures",
                                     description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("diagrams", help="regenerate diagrams/*.svg (and the .dot they come from)")
    p.add_argument("names", nargs="*", metavar="NAME",
                   help=f"only these ({', '.join(DIAGRAMS)})")
    p.add_argument("--out", default=str(DEFAULT_DIR), help="output directory")
    p.add_argument("--check", action="store_true",
                   help="do not write; exit 1 if a committed picture is out of date")
    args = parser.parse_args(argv)
    unknown = [name for name in args.names if name not in DIAGRAMS]
    if unknown:
        parser.error(f"unknown diagram(s) {', '.join(unknown)}; known: {', '.join(DIAGRAMS)}")
    names = args.names or None
    if args.check:
        problems = check_all(args.out, names)
        for name, problem in problems.items():
            print(f"{name}: {problem} (run `make diagrams`)", file=sys.stderr)
        return 1 if problems else 0
    for svg in write_all(args.out, names):
        print(f"wrote {svg}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
