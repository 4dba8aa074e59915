"""The recording plays in a real browser: viser's prebuilt client and a ``.viser`` file served
over plain HTTP (as the web service does), opened in headless Chromium with software WebGL,
must draw a non-blank scene."""

from __future__ import annotations

import functools
import http.server
import io
import shutil
import threading

import numpy as np
import pytest

from helpers.viewer import write_run

pytestmark = pytest.mark.browser


@pytest.fixture
def static_site(tmp_path):
    """An HTTP server on 127.0.0.1 with viser's index.html and a recording side by side."""
    from paloc.viewer.client import client_dir
    from paloc.viewer.recording import record_scene
    from paloc.viewer.scene_options import SceneOptions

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


def _canvas_std(png: bytes) -> float:
    """Pixel standard deviation of the central region (no toast, no playback bar)."""
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("L"), dtype=float)
    assert img.shape == (600, 960)
    return float(img[120:-120, 240:-240].std())


FLOOR = 10.0  # grey levels; a blank canvas is 0


def test_recording_renders_in_chromium(static_site, tmp_path):
    from paloc.viewer.chromium import find_chromium
    from paloc.viewer.client import playback_url
    from paloc.viewer.screenshot import screenshot

    assert find_chromium() is not None, (
        "no chromium: apt-get install -y --no-install-recommends chromium (scripts/test.sh does)"
    )
    # the scene fades in while it loads, slower on a busy machine: wait for it (the bound only
    # stops a hang; at load 5 it takes tens of seconds)
    scene = screenshot(
        playback_url(static_site, "runs/scene.viser"),
        tmp_path / "scene.png",
        960,
        600,
        settle=4,
        timeout=300,
        ready=lambda png: _canvas_std(png) > FLOOR,
    )
    assert _canvas_std(scene.read_bytes()) > FLOOR
    # the same client without a recording is an empty canvas: the floor above means something
    empty = screenshot(
        f"{static_site}/index.html?playbackPath=missing.viser",
        tmp_path / "empty.png",
        960,
        600,
        settle=4,
    )
    assert _canvas_std(empty.read_bytes()) < 1.0


def test_viser_notices_do_not_cover_the_legend(static_site):
    """viser's "software WebGL" notice opens top left, where the legend is: it is moved."""
    import time

    from paloc.viewer.chromium import Chromium
    from paloc.viewer.client import playback_url
    from paloc.viewer.legend import PANEL_ID

    rect = (
        "(() => {{ const e = document.querySelector({sel!r}); if (!e) return null;"
        " const r = e.getBoundingClientRect(); return [r.left, r.top, r.right, r.bottom]; }})()"
    )
    with Chromium(width=1280, height=800) as browser:
        browser.page.call("Page.navigate", url=playback_url(static_site, "runs/scene.viser"))
        deadline, boxes = time.monotonic() + 300, (None, None)
        while time.monotonic() < deadline and None in boxes:
            boxes = tuple(
                browser.page.call(
                    "Runtime.evaluate", expression=rect.format(sel=sel), returnByValue=True
                )["result"].get("value")
                for sel in (f"#{PANEL_ID}", ".mantine-Notification-root")
            )
            time.sleep(0.5)
    legend, notice = boxes
    assert legend is not None and notice is not None, boxes
    apart = (
        notice[0] >= legend[2]
        or notice[2] <= legend[0]
        or notice[1] >= legend[3]
        or notice[3] <= legend[1]
    )
    assert apart, (legend, notice)
