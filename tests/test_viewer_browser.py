"""The recording plays in a real browser: viser's prebuilt client and a ``.viser`` file served
over plain HTTP (as the web service does), opened in headless Chromium with software WebGL,
must draw a non-blank scene."""

from __future__ import annotations

import functools
import http.server
import shutil
import threading

import numpy as np
import pytest
from test_viewer_scene import write_run

pytestmark = pytest.mark.browser


@pytest.fixture
def static_site(tmp_path):
    """An HTTP server on 127.0.0.1 with viser's index.html and a recording side by side."""
    from paloc.viewer.client import client_dir
    from paloc.viewer.recording import record_scene
    from paloc.viewer.scene import SceneOptions

    site = tmp_path / "site"
    shutil.copytree(client_dir(), site)
    run = write_run(tmp_path, n=200, spacing=0.4)
    record_scene(run, site / "runs" / "scene.viser", options=SceneOptions(max_steps=40))
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(site))
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{httpd.server_address[1]}"
    finally:
        httpd.shutdown()
        httpd.server_close()


def _canvas_std(png_path, width: int, height: int) -> float:
    """Pixel standard deviation of the central region (no toast, no playback bar)."""
    from PIL import Image

    img = np.asarray(Image.open(png_path).convert("L"), dtype=float)
    assert img.shape == (height, width)
    return float(img[height // 5 : -height // 5, width // 4 : -width // 4].std())


def test_recording_renders_in_chromium(static_site, tmp_path):
    from paloc.viewer.client import playback_url
    from paloc.viewer.screenshot import find_chromium, screenshot

    if find_chromium() is None:
        pytest.skip("no chromium (apt-get install -y --no-install-recommends chromium)")
    scene = tmp_path / "scene.png"
    screenshot(playback_url(static_site, "runs/scene.viser"), scene, 960, 600, settle=6)
    assert _canvas_std(scene, 960, 600) > 10.0
    # the same client without a recording is an empty canvas: the floor above means something
    empty = tmp_path / "empty.png"
    screenshot(f"{static_site}/index.html?playbackPath=missing.viser", empty, 960, 600, settle=3)
    assert _canvas_std(empty, 960, 600) < 3.0
