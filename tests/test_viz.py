"""Meshcat views: a replay drawn by the visualizer systems, checked in a real (headless) browser."""

from __future__ import annotations

import math
import os
import pathlib
import shutil
import subprocess
import urllib.request

import numpy as np
import pytest

from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from drake_hoop import viz
from drake_hoop.app import live_view, replays
from drake_hoop.app.io import save_npz
from drake_hoop.hoop.model.params import HoopParams
from drake_hoop.hoop.model.plant import HoopPlant, Mode
from drake_hoop.hoop.model.simulate import input_source
from drake_hoop.hybrid import simulate_hybrid

CHROMIUM = shutil.which("chromium") or (os.path.exists("/usr/bin/chromium") and "/usr/bin/chromium")
WINDOW = 480  # square, so that the 2-D view's +-1.2 Ro fills the screenshot exactly


def _needs_chromium():
    if CHROMIUM:
        return
    if os.environ.get("CI"):
        pytest.fail("chromium is required in CI (.ci/run installs Debian's chromium)")
    pytest.skip("chromium is not installed (apt-get install chromium); CI runs this test")


def _screenshot(html: pathlib.Path, png: pathlib.Path, profile: pathlib.Path,
                budget_ms: int = 4000):
    """Load ``html`` in headless Chromium, let its animation run for ``budget_ms`` of virtual time."""
    for attempt in range(3):
        # A headless Chromium is seen to hang now and then at its first start on a machine (a
        # healthy shot takes about 1.5 s): retries with a fresh profile, so that a stuck browser
        # start does not read as a bad page, nor cost minutes.
        cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
               "--disable-dev-shm-usage", "--no-first-run", "--disable-background-networking",
               "--disable-component-update", "--disable-sync",
               f"--user-data-dir={profile}_{attempt}", f"--screenshot={png}",
               f"--window-size={WINDOW},{WINDOW}", f"--virtual-time-budget={budget_ms}",
               html.resolve().as_uri()]
        try:
            subprocess.run(cmd, check=True, timeout=30, stdin=subprocess.DEVNULL,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            break
        except subprocess.TimeoutExpired:
            if attempt == 2:
                raise
    from PIL import Image

    return np.asarray(Image.open(png).convert("RGB"), dtype=float)


def _to_pixels(x, z, params):
    """Screen pixel (column, row) of world point (x right, z up) in the hoop view."""
    half = 1.2 * params.Ro
    return (WINDOW / 2 * (1 + x / half), WINDOW / 2 * (1 - z / half))


def _near(image, rgb, tol=40.0):
    """Mask of pixels within ``tol`` (per channel) of ``rgb`` (0-255)."""
    return np.all(np.abs(image - np.asarray(rgb, dtype=float)) < tol, axis=-1)


def _hue(image, rgb, dh=0.03, min_saturation=0.35):
    """Mask of pixels with the hue of ``rgb`` (0-255), however shaded (the balls are lit spheres)."""
    from matplotlib.colors import rgb_to_hsv

    hsv = rgb_to_hsv(np.clip(image / 255.0, 0, 1))
    target = rgb_to_hsv(np.asarray(rgb, dtype=float) / 255.0)
    distance = np.abs((hsv[..., 0] - target[0] + 0.5) % 1.0 - 0.5)
    return (distance < dh) & (hsv[..., 1] > min_saturation) & (hsv[..., 2] > 0.1)


def _mode_rgb(mode):
    from matplotlib.colors import to_rgb

    from drake_hoop.hoop.analysis.figures import MODE_COLORS

    return np.array(to_rgb(MODE_COLORS[Mode(mode)])) * 255


def _drop_with_visualizer(tmp_path, t_final=0.6):
    """A drop simulated in a diagram with the HoopVisualizer, recorded to drop.html."""
    params = HoopParams()
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", HoopPlant(params))
    source = builder.AddNamedSystem("input", input_source(0.0))
    builder.Connect(source.get_output_port(0), plant.get_input_port(0))
    visualizer = viz.attach_meshcat(builder, {"plant": plant, "input": source})
    assert isinstance(visualizer, viz.HoopVisualizer)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant.set_initial_state(plant.GetMyMutableContextFromRoot(context), [0.4, 0.0, 2.6, 3.0])
    viz.start_recording()
    trajectory = simulate_hybrid(diagram, plant, t_final, context=context)
    html = replays.write_replay(tmp_path / "drop.html")
    return params, trajectory, html


@pytest.mark.slow
@pytest.mark.browser
def test_replay_draws_hoops_and_ball_in_chromium(tmp_path):
    _needs_chromium()
    params, trajectory, html = _drop_with_visualizer(tmp_path)
    assert html.stat().st_size > 100_000  # the page embeds the viewer: it needs no network
    assert trajectory.events, "the drop should change mode at least once"
    image = _screenshot(html, tmp_path / "shot.png", tmp_path / "profile")
    assert image.shape[:2] == (WINDOW, WINDOW)
    white = _near(image, (255, 255, 255), 8).mean()
    assert 0.4 < white < 0.99, f"page looks blank or wrong: {white:.0%} white"

    # The outer hoop: dark pixels all round its middle circle (at theta = 0.4 its markers turned).
    ring = params.Ro + 0.125 * params.Rb / 2
    angles = np.linspace(0, 2 * np.pi, 90, endpoint=False)
    cols, rows = _to_pixels(ring * np.sin(angles), -ring * np.cos(angles), params)
    dark = _near(image, (51, 51, 51), 45)
    hits = [dark[int(r) - 2:int(r) + 3, int(c) - 2:int(c) + 3].any() for c, r in zip(cols, rows)]
    assert np.mean(hits) > 0.9, f"outer hoop drawn at only {np.mean(hits):.0%} of its circle"

    # The ball: at the final recorded position, in the final mode's colour.
    theta, _, psi, _, r, _, _, _ = trajectory.state[-1]
    col, row = _to_pixels(r * np.sin(psi), -r * np.cos(psi), params)
    radius_px = params.Rb / (1.2 * params.Ro) * WINDOW / 2
    yy, xx = np.mgrid[:WINDOW, :WINDOW]
    disk = (xx - col) ** 2 + (yy - row) ** 2 < (0.6 * radius_px) ** 2
    colour = _hue(image, _mode_rgb(trajectory.mode[-1]))
    assert colour[disk].mean() > 0.5, (
        f"ball not at pixel ({col:.0f}, {row:.0f}) in mode {Mode(trajectory.mode[-1]).name}'s colour")
    # The orange rotation marker sits on the outer rim at angle theta.
    col, row = _to_pixels((params.Ro + 0.25 * params.Rb) * math.sin(theta),
                          -(params.Ro + 0.25 * params.Rb) * math.cos(theta), params)
    orange = _hue(image, (255, 127, 14))
    assert orange[int(row) - 4:int(row) + 5, int(col) - 4:int(col) + 5].any(), "no theta marker"
    # The trace: dots in more than one mode colour (the drop flies and lands).
    trace_modes = [m for m in Mode if _hue(image, _mode_rgb(m)).sum() > 20]
    assert len(trace_modes) >= 2, f"trace shows only modes {trace_modes}"


@pytest.mark.slow
@pytest.mark.browser
def test_juggler_replay_draws_piston_and_balls_in_chromium(tmp_path):
    _needs_chromium()
    t = np.linspace(0.0, 1.0, 201)
    state = np.c_[0.3 + 0.1 * t, np.zeros_like(t), 0.005 * np.ones_like(t), np.zeros_like(t)]
    reference = np.c_[0.35 * np.ones_like(t), np.zeros_like(t)]
    viz.HoopScene(viz.replay_meshcat())  # a hoop drawn before must not show in the juggler's page
    html = replays.replay_juggler(t, state, reference, tmp_path / "juggle.html")
    image = _screenshot(html, tmp_path / "shot.png", tmp_path / "profile", budget_ms=3000)
    from matplotlib.colors import to_rgb

    for name in ("tab:green", "tab:blue"):  # the piston and the ball
        count = _hue(image, np.array(to_rgb(name)) * 255).sum()
        assert count > 50, f"{name} drawn on only {count} pixels"
    ghost = _hue(image, np.array(to_rgb("tab:red")) * 255, min_saturation=0.15).sum()
    assert ghost > 30, f"reference ghost drawn on only {ghost} pixels"
    assert _hue(image, (255, 127, 14)).sum() == 0, "the hoop's orange marker leaked into the page"
    assert not viz.replay_meshcat().HasPath("/hoop")


def test_live_meshcat_server_answers_on_localhost():
    meshcat = viz.get_meshcat()
    url = meshcat.web_url()
    assert url.startswith("http://localhost:")
    with urllib.request.urlopen(url, timeout=10) as response:
        assert response.status == 200
        page = response.read().decode("utf-8", "replace")
    assert "meshcat" in page.lower()
    assert viz.get_meshcat() is meshcat  # one server per process


def test_live_run_as_builder_hook_prints_url_and_plays_in_real_time(capsys, tmp_path):
    import time

    # What the task commands do for --meshcat: builder_hook=attach_meshcat, then simulate_hybrid.
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", HoopPlant())
    source = builder.AddNamedSystem("input", input_source(0.0))
    builder.Connect(source.get_output_port(0), plant.get_input_port(0))
    visualizer = live_view.live_meshcat_hook(builder, {"plant": plant})
    assert visualizer.realtime_rate == 1.0
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant.set_initial_state(plant.GetMyMutableContextFromRoot(context), [0.0, 0.0, 0.3, 0.0])
    start = time.perf_counter()
    simulate_hybrid(diagram, plant, 0.4, context=context)
    elapsed = time.perf_counter() - start
    assert 0.38 <= elapsed < 5.0, f"0.4 s of simulation took {elapsed:.2f} s of wall time"
    printed = capsys.readouterr().out
    assert viz.get_meshcat().web_url() in printed
    # A replay made meanwhile goes through the other server and leaves the live scene alone.
    replays.replay_hoop(simulate_hoop_short(), tmp_path / "other.html")
    assert viz.get_meshcat().HasPath("/hoop/ball")
    written = live_view.finish_live(tmp_path / "live.html", wait=False)
    assert "recording is loaded" in capsys.readouterr().out
    assert written.exists() and written.stat().st_size > 100_000


def simulate_hoop_short():
    from drake_hoop.hoop.model.simulate import simulate_hoop

    return simulate_hoop([0.0, 0.0, 0.5, 0.0], t_final=0.1)


def test_simulator_target_realtime_rate_with_a_visualizer(tmp_path):
    import time

    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", HoopPlant())
    source = builder.AddNamedSystem("input", input_source(0.0))
    builder.Connect(source.get_output_port(0), plant.get_input_port(0))
    viz.attach_meshcat(builder, {"plant": plant})
    simulator = Simulator(builder.Build())
    simulator.set_target_realtime_rate(1.0)
    start = time.perf_counter()
    simulator.AdvanceTo(0.3)
    assert time.perf_counter() - start >= 0.28


def test_write_replays_for_every_record(tmp_path):
    from drake_hoop.hoop.model.simulate import simulate_hoop

    save_npz(tmp_path / "swing.npz", **simulate_hoop([0.0, 0.0, 0.5, 0.0], t_final=0.1).arrays())
    t = np.linspace(0, 0.5, 51)
    np.savez(tmp_path / "juggle.npz", t=t, x=np.c_[0.2 + 0 * t, 0 * t, 0 * t, 0 * t],
             r=np.c_[0.2 + 0 * t, 0 * t])
    np.savez(tmp_path / "plan.npz", t=t, x=np.zeros((51, 4)))  # not a record of a run
    written = replays.write_replays(tmp_path)
    assert sorted(p.name for p in written) == ["juggle.html", "swing.html"]
    assert viz.record_kind(tmp_path / "plan.npz") is None
    assert replays.write_replays(tmp_path) == written  # kept, not redone


def test_replay_hoop_from_record_and_bad_input(tmp_path):
    from drake_hoop.hoop.model.simulate import simulate_hoop

    trajectory = simulate_hoop([0.0, 0.0, 0.5, 0.0], t_final=0.2)
    path = replays.replay_hoop(trajectory, tmp_path / "swing.html")
    assert path.read_text().count("<html") >= 1
    with pytest.raises(ValueError, match="html"):
        replays.write_replay(tmp_path / "swing.png")
    with pytest.raises(ValueError, match="does not exist"):
        replays.write_replay(tmp_path / "missing" / "a.html")
    scene = viz.HoopScene(viz.get_meshcat())
    with pytest.raises(ValueError, match="state must have 8 entries"):
        scene.draw(0.0, [0.0] * 4, 1)
    with pytest.raises(ValueError, match="mode must be 1, 2 or 3"):
        scene.draw(0.0, [0.0] * 4 + [0.08, 0, 0, 0], 7)
    with pytest.raises(ValueError, match="neither a hoop plant"):
        viz.attach_meshcat(DiagramBuilder(), {"source": input_source(0.0)})
    with pytest.raises(ValueError, match="publish_period"):
        viz.HoopVisualizer(publish_period=0.0)
    with pytest.raises(ValueError, match="realtime_rate"):
        viz.HoopVisualizer(realtime_rate=-1.0)
    with pytest.raises(ValueError, match=r"state must be \(11, 4\)"):
        replays.replay_juggler(np.arange(11.0), np.zeros((11, 3)), np.zeros((11, 2)),
                           tmp_path / "j.html")


def test_every_cli_run_writes_a_replay(tmp_path, capsys):
    from drake_hoop.app.cli import main

    assert main(["drop", "--t-final", "0.3", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "drop.html").stat().st_size > 100_000
    wrote = [line for line in capsys.readouterr().out.splitlines() if line.startswith("wrote")]
    assert len(wrote) == 1 and wrote[0].endswith("drop.npz, drop.png, drop.html")


def test_attach_meshcat_to_the_juggler_loop(tmp_path):
    import functools

    from drake_hoop.juggler.loop import build_juggler_diagram

    hook = functools.partial(viz.attach_meshcat, meshcat=viz.replay_meshcat())
    diagram, parts = build_juggler_diagram("ideal", builder_hook=hook)
    visualizer = diagram.GetSubsystemByName("meshcat_visualizer")
    assert isinstance(visualizer, viz.JugglerVisualizer)
    plant = parts["plant"]
    context = diagram.CreateDefaultContext()
    plant.set_initial_state(plant.GetMyMutableContextFromRoot(context), [0.3, 0.0, 0.0, 0.0])
    viz.start_recording(viz.replay_meshcat())
    simulate_hybrid(diagram, plant, 0.4, context=context, accuracy=1e-6)  # one impact or so
    page = replays.write_replay(tmp_path / "juggle.html", viz.replay_meshcat())
    assert page.stat().st_size > 100_000
    assert viz.replay_meshcat().HasPath("/juggler/ball")
