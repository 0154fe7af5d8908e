"""The committed diagram pictures match the closed loops the code builds."""

from __future__ import annotations

import shutil

import pytest

from drake_hoop.app import pictures as diagrams


def test_normalised_source_does_not_depend_on_earlier_systems():
    from pydrake.systems.primitives import ConstantVectorSource

    first = diagrams.graphviz_source(diagrams.build_diagram("juggler_ideal"))
    _ = [ConstantVectorSource([1.0]) for _ in range(7)]  # shifts Drake's system ids
    second = diagrams.graphviz_source(diagrams.build_diagram("juggler_ideal"))
    assert first == second
    assert "s1" not in first.split("\n", 1)[0] and first.startswith("digraph _1 {")
    assert "name=plant" in first and "name=controller" in first


def test_normalize_renumbers_ids_in_order():
    text = ("digraph _42 {\nsubgraph cluster42diagram {\ns57 [label=x];  \ns60 [label=y];\n"
            "s60:y0:e -> s57:u0:w\ns57:y0:e -> s60:u0:w\n}\n}")
    assert diagrams.normalize_graphviz(text) == (
        "digraph _1 {\nsubgraph cluster1diagram {\ns2 [label=x];\ns3 [label=y];\n"
        "s2:y0:e -> s3:u0:w\ns3:y0:e -> s2:u0:w\n}\n}\n")


@pytest.mark.parametrize("name", list(diagrams.DIAGRAMS))
def test_committed_picture_matches_the_built_diagram(name):
    dot_path = diagrams.DEFAULT_DIR / f"{name}.dot"
    svg_path = diagrams.DEFAULT_DIR / f"{name}.svg"
    built = diagrams.graphviz_source(diagrams.build_diagram(name))
    assert dot_path.exists() and svg_path.exists(), f"run `make diagrams` to draw {name}"
    assert dot_path.read_text(encoding="utf-8") == built, (
        f"diagrams/{name}.dot is out of date with the code: run `make diagrams` and commit")
    svg = svg_path.read_text(encoding="utf-8")
    assert svg.lstrip().startswith("<?xml") and "<svg" in svg
    assert "name=" + name.split("_")[0] in svg or "name=plant" in svg or "name=hoop" in svg


@pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz's dot is not installed")
def test_render_writes_svg(tmp_path):
    svg = diagrams.render_svg("digraph g { a -> b }", tmp_path / "g.svg")
    assert "<svg" in svg.read_text()
    with pytest.raises(RuntimeError, match="dot failed"):
        diagrams.render_svg("digraph { a -> }", tmp_path / "bad.svg")
    with pytest.raises(ValueError, match="unknown diagram"):
        diagrams.build_diagram("nope")
