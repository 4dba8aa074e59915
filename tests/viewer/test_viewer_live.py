"""``paloc view``: the live server answers HTTP with viser's client, its frame slider drives the
scene, and ``--record`` writes a recording."""

from __future__ import annotations

import subprocess
import sys
import time
import urllib.request

import numpy as np
import pytest
from typer.testing import CliRunner

from helpers.viewer import write_run


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    return write_run(tmp_path_factory.mktemp("live"), n=120, spacing=1.0)


def _wait_for_url(proc: subprocess.Popen, timeout: float = 60.0) -> str:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            if proc.poll() is not None:
                raise AssertionError(f"paloc view exited {proc.returncode}: {proc.stderr.read()}")
            continue
        if line.startswith("viewer: "):
            return line.split()[1]
    raise AssertionError("paloc view printed no URL")


def test_paloc_view_serves_the_client(run_dir):
    cmd = [sys.executable, "-m", "paloc.cli", "view", str(run_dir), "--port", "0"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        url = _wait_for_url(proc)
        assert url.startswith("http://127.0.0.1:") and not url.endswith(":0/")
        with urllib.request.urlopen(url, timeout=10) as response:
            assert response.status == 200
            assert b"<html" in response.read(4000).lower()
    finally:
        proc.terminate()
        proc.wait(timeout=20)


def test_frame_slider_moves_the_body_and_grows_the_trajectory(run_dir):
    from paloc.viewer.live import LiveViewer
    from paloc.viewer.run_outputs import load_run
    from paloc.viewer.scene_options import SceneOptions

    run = load_run(run_dir)
    viewer = LiveViewer(run, port=0, options=SceneOptions(max_steps=10))
    try:
        scene = viewer.scene
        from paloc.viewer.scene import prefix_blocks

        shown = [b for b, h in scene._blocks.items() if h.visible]
        assert scene.k == 119 and shown == prefix_blocks(10)  # opens on the end: 2 nodes
        viewer.slider.value = 40
        np.testing.assert_allclose(scene.body.position, run.trajectory.positions[40])
        assert scene.k == 40 and "frame 40" in viewer.info.content
        visible = [h for _, h in sorted(scene._blocks.items()) if h.visible] + [scene._tail]
        chain = np.vstack([h.points for h in visible])  # one polyline from pose 0 to pose 40
        np.testing.assert_allclose(chain[1:, 0], chain[:-1, 1], atol=1e-6)
        drawn = run.trajectory.positions - scene.origin
        np.testing.assert_allclose(chain[0, 0], drawn[0], atol=1e-4)
        np.testing.assert_allclose(chain[-1, 1], drawn[40], atol=1e-4)
        viewer.slider.value = 0
        assert not any(h.visible for h in scene._blocks.values()) and not scene._tail.visible
        viewer.playing.value = True
        time.sleep(1.0)
        assert viewer.slider.value > 0  # the play thread advances the frame
    finally:
        viewer.stop()


def test_frame_summary_reports_the_map_factor(run_dir):
    from paloc.viewer.live import frame_summary
    from paloc.viewer.run_outputs import load_run

    run = load_run(run_dir)
    text = frame_summary(run, 10)
    assert "map factor: full" in text and "s_xyz = (0.80, 1.00, 0.60)" in text
    assert "σ_xyz = (1.0, 1.0, 1.0) cm" in text


def test_paloc_view_record(run_dir, tmp_path):
    from paloc.cli import app
    from paloc.viewer.viser_file import read_viser

    out = tmp_path / "scene.viser"
    result = CliRunner().invoke(app, ["view", str(run_dir), "--record", str(out), "--steps", "20"])
    assert result.exit_code == 0, result.output
    assert f"wrote {out}" in result.output and "20 steps" in result.output
    assert read_viser(out).duration > 0


def test_paloc_view_errors_are_one_line(run_dir, tmp_path):
    cmd = [sys.executable, "-m", "paloc.cli", "view"]
    missing = subprocess.run([*cmd, str(tmp_path / "nope")], capture_output=True, text=True)
    assert missing.returncode == 2
    assert missing.stderr.strip() == f"error: {tmp_path / 'nope'}: not a run directory"
    bad = subprocess.run(
        [*cmd, str(run_dir), "--steps", "0", "--record", str(tmp_path / "x")],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2 and bad.stderr.strip() == "error: --steps: must be at least 1, got 0"


def test_colour_by_recolours_the_trajectory_and_the_legend(run_dir):
    from paloc.viewer import frame_values, palette
    from paloc.viewer.live import LiveViewer
    from paloc.viewer.run_outputs import load_run
    from paloc.viewer.scene_options import SceneOptions

    run = load_run(run_dir)
    viewer = LiveViewer(run, port=0, options=SceneOptions(max_steps=10))
    try:
        assert viewer.colour.value == "certification"
        assert "certified (120 frames)" in viewer.legend.content
        assert "verdict degraded" in viewer.legend.content
        block = viewer.scene._blocks[(0, 1)]  # the first step
        first = block.colors.copy()
        assert (first[:, 0] == palette.for_lines(palette.STATUS["certified"])).all()
        viewer.colour.value = "speed"
        colors = block.colors
        assert not np.array_equal(colors, first)
        speed = frame_values.speed(run)
        lo, hi = frame_values.robust_range(speed)
        want = palette.for_lines(palette.turbo((speed[1:] - lo) / (hi - lo)))
        np.testing.assert_array_equal(colors[:, 0], want[: len(colors)])
        assert "speed" in viewer.legend.content and "m/s" in viewer.legend.content
        viewer.colour.value = "D_e"  # values the synthetic run carries: 40 .. 89
        assert "D_e" in viewer.legend.content and "40" in viewer.legend.content
        for name in frame_values.COLOURINGS:  # every choice works, even without the data
            viewer.colour.value = name
    finally:
        viewer.stop()


def test_frame_summary_reports_the_certification(tmp_path):
    from paloc.viewer.live import frame_summary
    from paloc.viewer.run_outputs import load_run

    run = load_run(write_run(tmp_path, n=220, spacing=2.0))
    assert "status: certified" in frame_summary(run, 10)
    assert "status: bridged (no map)" in frame_summary(run, 205)


def test_full_map_detail_around_the_view(run_dir):
    from types import SimpleNamespace

    from paloc.io.map_loader import load_map
    from paloc.viewer.live import LiveViewer
    from paloc.viewer.run_outputs import load_run
    from paloc.viewer.scene import SceneOptions

    run = load_run(run_dir)
    prior = load_map(run.prior_map).points
    options = SceneOptions(max_map_points=300, max_steps=10)
    viewer = LiveViewer(run, port=0, options=options, prior_points=prior)
    try:
        assert 0 < viewer.scene.stats.prior_points <= 300 < len(prior)
        client = SimpleNamespace(camera=SimpleNamespace(look_at=np.array([0.0, 0.0, 0.0])))
        sent = viewer.detail_near(client)  # what the panel's button does for its client
        radius = viewer.scene.lod_radius
        assert sent == int((np.hypot(prior[:, 0], prior[:, 1]) <= radius).sum()) > 300
    finally:
        viewer.stop()
