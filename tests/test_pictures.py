"""The pictures as their readers expect them: no text cut off at the size the code writes, one unit
style, the input u on the task figures, distinct titles for the rig runs, the campaign plot's
latency in ms with its key outside the data; the hybrid time domain plot of both systems; replay
pages with a title, a key and the simulated time; notebooks that write only into OUT; and the
demo page's links to the notebooks."""

from __future__ import annotations

import ast
import html
import json
import pathlib
import re

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.text  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _drawn_texts(fig):
    """Every non-empty text the figure draws, with its window extent (after a draw)."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    drawn = set()
    for ax in fig.axes:
        for axis in ax._axis_map.values():
            if ax.axison and axis.get_visible():  # axis("off") draws no ticks
                for tick in axis._update_ticks():
                    drawn.update(id(label) for label in (tick.label1, tick.label2)
                                 if label.get_visible())
    ticks = {id(t) for ax in fig.axes for axis in ax._axis_map.values()
             for t in axis.get_ticklabels(which="both")}
    # A 3-D axes places its tick labels by its own projection at draw time; their window
    # extents are not where they are drawn, so only its labels and title are checked.
    ticks_3d = {id(t) for ax in fig.axes if ax.name == "3d" for axis in ax._axis_map.values()
                for t in axis.get_ticklabels(which="both")}
    texts = []
    for text in fig.findobj(matplotlib.text.Text):
        if not text.get_visible() or not text.get_text().strip():
            continue
        if (id(text) in ticks and id(text) not in drawn) or id(text) in ticks_3d:
            continue  # a tick label outside the view (not drawn), or of a 3-D axes
        texts.append((text.get_text(), text.get_window_extent(renderer)))
    return texts


def assert_no_clipped_text(fig, dpi=120):
    """Every text the figure draws lies inside the figure (to a pixel), at ``dpi``."""
    fig.set_dpi(dpi)
    box = fig.bbox
    clipped = [(text, extent.bounds) for text, extent in _drawn_texts(fig)
               if extent.x0 < box.x0 - 1 or extent.y0 < box.y0 - 1
               or extent.x1 > box.x1 + 1 or extent.y1 > box.y1 + 1]
    assert not clipped, f"text outside the {box.width:.0f}x{box.height:.0f} figure: {clipped}"


def _labels(fig) -> list[str]:
    return [ax.get_xlabel() for ax in fig.axes] + [ax.get_ylabel() for ax in fig.axes]


@pytest.fixture(scope="module")
def juggle_run():
    from drake_hoop.juggler import JugglerSetup, run_juggler

    return run_juggler(JugglerSetup(period=0.2), n_periods=4)


@pytest.fixture(scope="module")
def drop():
    from drake_hoop.hoop import Mode, simulate_hoop

    return simulate_hoop([0.0, 0.0, 2.6, 3.0], mode=Mode.OUTER, u=0.0, t_final=1.0)


def _juggler_figures(run):
    from drake_hoop.juggler import figures as F

    return {"tracking": F.tracking_figure(run), "zoom": F.zoom_figure(run),
            "piston": F.piston_figure(run), "friction": F.friction_effect_figure(
                run.setup.plant_params),
            "impact_errors": F.impact_error_figure({"planned": run}, "Impact errors")}


def test_the_juggler_figures_cut_no_text_off(juggle_run):
    for name, fig in _juggler_figures(juggle_run).items():
        assert_no_clipped_text(fig), name
        assert fig.get_layout_engine() is not None, f"{name} has no layout engine"
        plt.close(fig)


def test_the_drop_figure_cuts_no_text_off_and_says_units_one_way(drop):
    from drake_hoop.hoop import HoopParams
    from drake_hoop.hoop.analysis.figures import plot_drop

    fig = plot_drop(drop, HoopParams())
    assert_no_clipped_text(fig)
    labels = " ".join(_labels(fig))
    assert "t (s)" in labels and "[" not in labels
    plt.close(fig)


def _campaign_summary(kind):
    groups = []
    for latency in (0, 2, 4):
        for on in (True, False):
            groups.append({"latency_periods": latency, "compensate_delay": on, "trials": 4,
                           "successes": 3, "success_rate": 0.75 if on else 0.25,
                           "wilson_95": [0.3, 0.95] if on else [0.05, 0.7], "spread": 0.1,
                           "period": 0.2, "task": "task1"})
    if kind != "latency":
        groups = [g for g in groups if g["compensate_delay"] and g["latency_periods"] == 0]
    return {"groups": groups, "finished": 4 * len(groups)}


@pytest.mark.parametrize("kind", ["latency", "spread", "juggle", "robustness"])
def test_the_campaign_figure_cuts_no_text_off(kind):
    from drake_hoop.campaign import CampaignSettings, outcome_figure

    settings = CampaignSettings(kind=kind, trials=4)
    fig = outcome_figure(settings, _campaign_summary(kind))
    assert_no_clipped_text(fig, dpi=110)
    plt.close(fig)


def test_the_latency_plot_is_in_ms_its_series_apart_and_its_key_outside_the_data():
    from drake_hoop.campaign import CampaignSettings, outcome_figure

    settings = CampaignSettings(kind="latency", task="task1", trials=4, latencies=(0, 2, 4))
    fig = outcome_figure(settings, _campaign_summary("latency"))
    ax = fig.axes[0]
    assert ax.get_xlabel() == "camera latency (ms)"
    on, off = (bars.lines[0].get_xdata() for bars in ax.containers)
    centres = (np.asarray(on) + np.asarray(off)) / 2
    assert np.allclose(centres, [0.0, 40.0, 80.0])  # 20 ms control periods
    assert np.all(np.abs(np.asarray(on) - np.asarray(off)) > 1.0)  # side by side
    assert not ax.get_legend() and fig.legends  # the key is the figure's, below the axes
    fig.canvas.draw()
    key = fig.legends[0].get_window_extent()
    assert key.y1 <= ax.get_window_extent().y0
    plt.close(fig)


@pytest.mark.parametrize("package", ["drake_hoop.hoop", "drake_hoop.juggler"])
def test_both_systems_export_the_hybrid_time_domain_plot(package):
    import importlib

    from drake_hoop.figures_hybrid import plot_hybrid_time_domain

    assert importlib.import_module(package).plot_hybrid_time_domain is plot_hybrid_time_domain


def test_flow_intervals_split_a_record_at_its_jumps():
    from drake_hoop.figures_hybrid import flow_intervals

    assert flow_intervals([0, 0, 1, 1, 1, 3]) == [slice(0, 2), slice(2, 5), slice(5, 6)]
    with pytest.raises(ValueError, match="non-empty"):
        flow_intervals([])


@pytest.mark.parametrize("system", ["hoop", "juggler"])
def test_the_hybrid_time_domain_plot_draws_every_flow_and_jump(system, drop, juggle_run):
    from drake_hoop.figures_hybrid import plot_hybrid_time_domain

    record, columns = (drop, ("psi", "r")) if system == "hoop" else (
        juggle_run.trajectory, ("x11", "x21"))
    jumps = int(record.j[-1] - record.j[0])
    assert jumps >= 2
    fig = plot_hybrid_time_domain(record, columns)
    domain, *panels = fig.axes
    assert len(panels) == 2 and [p.get_zlabel() for p in panels] == list(columns)
    dashed = [line for line in domain.lines if line.get_linestyle() == "--"]
    assert len(dashed) == jumps and len(domain.lines) == 2 * jumps + 1
    assert domain.get_xlabel() == "t (s)"
    for panel in panels:  # one flow line and one jump line per jump, plus the first flow
        assert len(panel.lines) == 2 * jumps + 1
    assert_no_clipped_text(fig, dpi=100)
    with pytest.raises(ValueError, match="no state column 'nope'"):
        plot_hybrid_time_domain(record, ("nope",))
    plt.close(fig)


def test_a_replay_page_has_a_title_a_key_and_a_time_readout(tmp_path, drop):
    from drake_hoop.app.replays import replay_hoop
    from drake_hoop.viz.page import HOOP_KEY, OVERLAY_ID

    page = replay_hoop(drop, tmp_path / "drop.html").read_text()
    assert "<title>drop: the double hoop</title>" in page and "Drake MeshCat" not in page
    assert f"id={OVERLAY_ID}" in page and "viewer.animator.time" in page
    for _, _, meaning in HOOP_KEY:
        assert html.escape(meaning) in page
    assert page.rstrip().endswith("</html>")


def test_annotate_page_refuses_what_is_not_a_page():
    from drake_hoop.viz.page import annotate_page

    with pytest.raises(ValueError, match="no </body>"):
        annotate_page("<html>", "title")


@pytest.mark.slow
def test_the_task_figures_show_the_input_and_cut_no_text_off(tmp_path):
    from drake_hoop.hoop import plan_loop, plan_throw, run_loop, run_throw
    from drake_hoop.hoop.analysis.figures import plot_task1, plot_task2

    plan = plan_loop(knots=31)
    fb, _ = run_loop(plan, feedback=True, x0=[0.0, 0.0, 0.05, 0.0])
    ff, _ = run_loop(plan, feedback=False, x0=[0.0, 0.0, 0.05, 0.0])
    throw = plan_throw(knots=31)
    closed, _ = run_throw(throw, t_final=throw.landing.time + 0.5)
    for fig in (plot_task1(plan, fb, ff), plot_task2(throw, closed)):
        assert any("u = " in label for label in _labels(fig)), _labels(fig)
        assert not any("[" in label for label in _labels(fig))
        assert_no_clipped_text(fig)
        plt.close(fig)


@pytest.mark.slow
def test_the_two_rig_figures_of_a_task_have_their_own_titles(tmp_path):
    from drake_hoop.app.cli import main

    assert main(["task1", "--quick", "--loop", "rig", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "task1.json").read_text())
    assert data["hardware"]["png"] != data["feedforward_hardware"]["png"]
    from drake_hoop.hoop.analysis.figures import plot_rig
    from drake_hoop.hybrid import HybridTrajectory

    titles = []
    for block in ("hardware", "feedforward_hardware"):
        record = HybridTrajectory.load_npz(data[block]["npz"])
        summary = data["hardware"] if block == "hardware" else dict(
            data["hardware"], success=data[block]["success"],
            failure_reason=data[block]["failure_reason"])
        label = "TVLQR" if block == "hardware" else "planned input alone (FF)"
        fig = plot_rig(record, summary, controller=label)
        titles.append(fig.axes[0].get_title())
        assert_no_clipped_text(fig, dpi=110)
        plt.close(fig)
    assert titles[0] != titles[1] and "TVLQR" in titles[0]


# -- notebooks ------------------------------------------------------------------------------------
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
#: Calls that write a file: their path must be under OUT.
_WRITES = {"savefig", "replay_hoop", "replay_juggler", "write_replay", "write_text", "write_json",
           "save_npz", "save_figure", "open", "to_csv", "save", "savez", "write_bytes"}


def _code(path) -> list[str]:
    cells = json.loads(path.read_text())["cells"]
    return ["".join(c["source"]) for c in cells if c["cell_type"] == "code"]


def _markdown(path) -> str:
    cells = json.loads(path.read_text())["cells"]
    return "\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "markdown")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_a_notebook_writes_only_under_out(path):
    code = "\n".join(_code(path))
    assert re.search(r"^OUT = notebook_output\(\)", code, re.M), "no OUT at the top"
    assert 'Path("' not in code and "'..'" not in code and '".."' not in code
    tree = ast.parse("\n".join(line for line in code.splitlines()
                               if not line.lstrip().startswith(("%", "!"))))
    for call in (n for n in ast.walk(tree) if isinstance(n, ast.Call)):
        name = getattr(call.func, "attr", getattr(call.func, "id", ""))
        if name in _WRITES:
            where = [ast.unparse(a) for a in call.args]
            assert any(w.startswith("OUT /") for w in where), (
                f"{path.name} writes outside OUT: {ast.unparse(call)}")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_a_notebook_says_how_long_it_takes_and_how_to_make_it_quick(path):
    head = json.loads(path.read_text())["cells"][0]
    text = "".join(head["source"])
    assert head["cell_type"] == "markdown"
    assert re.search(r"about \d+ s", text) and "DRAKE_HOOP_QUICK=1" in text, text[-400:]
    assert "OUT" in text


def test_the_notebook_output_folder_follows_drake_hoop_out(tmp_path, monkeypatch):
    from drake_hoop.app.io import notebook_output

    monkeypatch.setenv("DRAKE_HOOP_OUT", str(tmp_path / "mine"))
    assert notebook_output() == tmp_path / "mine" / "notebooks" and notebook_output().is_dir()
    monkeypatch.delenv("DRAKE_HOOP_OUT")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert notebook_output() == tmp_path / "home" / "drake-hoop-out" / "notebooks"


def test_the_demo_page_links_the_rendered_notebooks(tmp_path):
    from drake_hoop.app.demo import NOTEBOOKS as LISTED
    from drake_hoop.app.demo import write_index

    assert set(LISTED) == {p.stem for p in NOTEBOOKS}
    (tmp_path / "notebooks").mkdir()
    (tmp_path / "notebooks" / "hoop.html").write_text("<html></html>")
    page = write_index(tmp_path, [], 1.0).read_text()
    assert '<a href="notebooks/hoop.html">hoop</a>' in page
    assert "make notebooks" in page and "juggler" in page.split("Not rendered yet")[1]
