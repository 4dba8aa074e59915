"""The run page and the 3D viewer show how good the ground truth is, read back from Chromium.

A real service (API + ``paloc worker``) computes a run with a stand-in engine that writes the
synthetic run of ``helpers.viewer.write_run``: 300 frames at 10 Hz with a bridged stretch
(frames 200-214) and a few lost frames at the end, a degraded verdict. The worker publishes it
and records its scene as it does for real runs. Then, from the DOM and the scene:

- the run page: title, favicon, the verdict before the results, the degeneracy plot's
  certification bar and the top view in the certification's colours, times in the user's
  locale with UTC on hover, keyboard navigation of the runs list;
- the viewer: the legend over the scene names the colours and the frame counts; the recorded
  scene's trajectory carries the status colours frame by frame; the rendered canvas shows the
  certified green and the bridged amber (the scene fades in and grows, so it is polled).
"""

from __future__ import annotations

import base64
import io
import json
import os
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest

from helpers.browser import Browser
from helpers.service import Service, start_service, stop_service, write_small_bag
from helpers.viewer import BRIDGED, LOST, trajectory_rgb, write_run
from paloc_server.client import Client

pytestmark = pytest.mark.browser
STATUS_HEX = {"certified": "#3fb56b", "bridged": "#f0a202", "lost": "#d64545"}
N = 300


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Service, str, int]]:
    root = tmp_path_factory.mktemp("quality-views")
    run_dir = write_run(root / "src", n=N, spacing=0.25)
    service, token = start_service(
        root / "svc",
        PALOC_ENGINE="helpers.service:synthetic_engine",
        PALOC_TEST_SYNTHETIC_RUN=str(run_dir),
    )
    try:
        service.start_worker()
        client = Client(service.url, token)
        seq = client.upload(write_small_bag(root / "s.bag"), "sequence")
        prior = client.upload(run_dir.parent / "prior.pcd", "map")
        run = client.create_run(seq["resource_id"], prior["resource_id"])
        done = client.wait(run["id"], timeout_s=300)
        assert done["state"] == "succeeded", done
        assert done["quality"]["verdict"] == "degraded"
        yield service, token, run["id"]
    finally:
        stop_service(service)


@pytest.fixture(scope="module")
def browser(served, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Browser]:  # type: ignore[no-untyped-def]
    service, token, _ = served
    browser = Browser(tmp_path_factory.mktemp("chromium"), width=1400, height=900)
    try:
        browser.goto(f"{service.url}/#/login")
        browser.wait("document.getElementById('login-user')")
        browser.eval(f"localStorage.setItem('paloc.token', '{token}')")
        yield browser
    finally:
        browser.close()


SLOW_S = 180.0  # software WebGL on a loaded machine: the viewer page can block for long


def slow_eval(browser: Browser, expression: str):  # type: ignore[no-untyped-def]
    """``browser.eval`` with a timeout long enough for the viewer page's slowest frames."""
    result = browser.call(
        "Runtime.evaluate",
        timeout=SLOW_S,
        expression=expression,
        awaitPromise=True,
        returnByValue=True,
    )
    assert "exceptionDetails" not in result, result
    return result["result"].get("value")


@pytest.fixture(autouse=True)
def no_page_exceptions(browser: Browser) -> Iterator[None]:
    browser.events.clear()
    yield
    slow_eval(browser, "1")
    assert browser.exceptions() == []


def shots() -> Path | None:
    where = os.environ.get("PALOC_WEB_SCREENSHOTS")
    return Path(where) if where else None


def test_the_run_page_puts_the_verdict_first_and_colours_by_certification(served, browser):  # type: ignore[no-untyped-def]
    service, _, ident = served
    browser.goto(f"{service.url}/#/run/{ident}")
    browser.wait("document.querySelector('#plot-degeneracy rect.strip')", what="the plots")
    assert browser.eval("document.title") == f"Run #{ident} · degraded · PALoc-GT"
    assert browser.eval("document.querySelector('link[rel=icon]').getAttribute('href')") == (
        "favicon.svg"
    )
    assert httpx.get(f"{service.url}/favicon.svg").text.startswith("<svg")
    # the verdict comes before every result
    order = browser.eval(
        "(() => { const v = document.getElementById('run-verdict');"
        " const r = document.getElementById('results');"
        " return !!(v.compareDocumentPosition(r) & Node.DOCUMENT_POSITION_FOLLOWING); })()"
    )
    assert order is True
    assert browser.eval("document.getElementById('run-verdict').dataset.verdict") == "degraded"
    coverage = f"{(N - len(BRIDGED) - len(LOST)) / N * 100:.1f} % of frames (pass needs 99.0 %)"
    assert coverage in browser.eval("document.getElementById('verdict-coverage').textContent")
    # the degeneracy plot's certification bar: one rect per stretch, in the timeline's colours
    strip = browser.eval(
        "Array.from(document.querySelectorAll('#plot-degeneracy rect.strip')).map((r) =>"
        " [r.dataset.status, r.getAttribute('fill')])"
    )
    assert [s for s, _ in strip] == ["certified", "bridged", "certified", "lost", "certified"]
    assert all(fill == STATUS_HEX[s] for s, fill in strip)
    # the top view: the ground truth drawn per status in the same colours
    lines = browser.eval(
        "Array.from(document.querySelectorAll('#plot-top polyline')).map((p) =>"
        " [p.dataset.series, p.getAttribute('stroke'), p.getAttribute('points').split(' ').length])"
    )
    by_series: dict[str, list] = {}
    for name, stroke, count in lines:
        by_series.setdefault(name, []).append((stroke, count))
    for status, hex_color in STATUS_HEX.items():
        drawn = by_series[f"ground truth: {status}"]
        assert all(stroke == hex_color for stroke, _ in drawn)
    bridged_points = sum(c for _, c in by_series["ground truth: bridged"])
    assert bridged_points == len(BRIDGED) + 1  # its frames and the one it joins
    assert "ground truth: lost" in browser.eval("document.querySelector('#plot-top').textContent")
    # times in the user's locale, UTC on hover
    utc = browser.eval("document.querySelector('#run-status time').getAttribute('title')")
    assert utc.endswith(" UTC") and utc[:4].isdigit()
    assert browser.eval("document.getElementById('page-loading')") is None
    if shots():
        browser.screenshot(shots() / "run-quality.png", full_page=True)


def test_the_runs_list_works_from_the_keyboard(served, browser):  # type: ignore[no-untyped-def]
    service, _, ident = served
    browser.goto(f"{service.url}/#/runs")
    row = f"document.querySelector('tr[data-run=\"{ident}\"]')"
    browser.wait(row, what="the run's row")
    assert browser.eval("document.title") == "Runs · PALoc-GT"
    assert browser.eval(f"{row}.tabIndex") == 0
    assert browser.eval("document.querySelector('#runs th').getAttribute('scope')") == "col"
    browser.eval(f"{row}.focus()")
    browser.call(
        "Input.dispatchKeyEvent",
        type="keyDown",
        key="Enter",
        code="Enter",
        windowsVirtualKeyCode=13,
    )
    browser.call(
        "Input.dispatchKeyEvent", type="keyUp", key="Enter", code="Enter", windowsVirtualKeyCode=13
    )
    # the hash is "#/runs" until the key is handled: wait for the run's, not for any hash
    assert browser.wait(f"location.hash === '#/run/{ident}'", what="the run's page") is True
    browser.wait("document.getElementById('run-verdict')")


def _colour_pixels(png: bytes, kind: str, legend: list[float]) -> int:
    """Pixels of the 3D view (not the legend, not the player bar) that read as the certified
    green or the bridged amber. By hue, not by exact value: the client shades lines a little
    (antialiasing, its colour transform)."""
    from PIL import Image

    rgb = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=int).copy()
    x, y, w, h = (int(round(v)) for v in legend)
    rgb[max(y - 2, 0) : y + h + 2, max(x - 2, 0) : x + w + 2] = 0
    r, g, b = np.moveaxis(rgb[:-60], 2, 0)
    if kind == "certified":
        hit = (g > 150) & (g - r > 60) & (g - b > 40)
    else:  # amber: strong red and green, little blue
        hit = (r > 180) & (g > 110) & (g < 215) & (r - b > 130) & (r > g + 20)
    return int(hit.sum())


def test_the_viewer_shows_the_certification_and_its_legend(served, browser, tmp_path):  # type: ignore[no-untyped-def]
    from paloc.viewer import palette
    from paloc.viewer.run_outputs import load_run
    from paloc.viewer.viser_file import read_viser

    service, token, ident = served
    link = httpx.get(
        f"{service.url}/api/v1/runs/{ident}/viewer", headers={"Authorization": f"Bearer {token}"}
    ).json()
    # the scene itself: every trajectory segment in its frame's status colour
    scene = tmp_path / "scene.viser"
    scene.write_bytes(httpx.get(f"{service.url}{link['scene_url']}").content)
    positions = load_run(write_run(tmp_path / "same", n=N, spacing=0.25)).trajectory.positions
    rgb = trajectory_rgb(read_viser(scene), positions)  # the run the service was given
    pose = np.arange(1, N)
    for status, frames in (("bridged", BRIDGED), ("lost", LOST)):
        assert (rgb[np.isin(pose, frames)] == palette.for_lines(palette.STATUS[status])).all()
    certified = ~np.isin(pose, [*BRIDGED, *LOST])
    assert (rgb[certified] == palette.for_lines(palette.STATUS["certified"])).all()

    browser.goto(f"{service.url}{link['viewer_url']}")
    browser.call("Runtime.evaluate", timeout=SLOW_S, expression="1")  # the page is up
    legend, deadline = None, time.monotonic() + SLOW_S
    while not legend and time.monotonic() < deadline:  # the scene's script builds the legend
        legend = slow_eval(
            browser,
            "document.getElementById('paloc-legend') && Array.from("
            "document.querySelectorAll('#paloc-legend .pl-row')).map("
            "(r) => [r.dataset.key, r.dataset.color, r.textContent])",
        )
        time.sleep(0.5)
    assert legend, "no legend over the viewer"
    entries = {key: (color, text) for key, color, text in legend}
    for status, hex_color in STATUS_HEX.items():
        assert entries[status][0] == hex_color
    assert entries["certified"][1] == f"certified ({N - len(BRIDGED) - len(LOST)} frames)"
    assert entries["bridged"][1] == f"bridged ({len(BRIDGED)} frames)"
    assert entries["lost"][1] == f"lost ({len(LOST)} frames)"
    assert "weak-direction" in entries and "map-height" in entries and "odometry" in entries
    title = slow_eval(browser, "document.querySelector('#paloc-legend .pl-title').textContent")
    assert title == "Trajectory: verdict degraded"
    # the rendered canvas: green and amber trajectory pixels (playback grows the trajectory up
    # to the bridged stretch at 20 s of 30 s; the scene fades in while loading)
    deadline, green, amber = time.monotonic() + 600, 0, 0  # the bound only stops a hang
    while time.monotonic() < deadline:
        slow_eval(
            browser,
            "document.querySelectorAll('.mantine-Notification-closeButton')"
            ".forEach((b) => b.click())",
        )
        png = base64.b64decode(
            browser.call("Page.captureScreenshot", timeout=SLOW_S, format="png")["data"]
        )
        box = slow_eval(
            browser,
            "(() => { const r = document.getElementById('paloc-legend')"
            ".getBoundingClientRect(); return [r.x, r.y, r.width, r.height];"
            " })()",
        )
        green = _colour_pixels(png, "certified", box)
        amber = _colour_pixels(png, "bridged", box)
        if green > 200 and amber > 30:
            break
        time.sleep(2)
    (tmp_path / "viewer.png").write_bytes(png)
    assert green > 200 and amber > 30, (green, amber, tmp_path / "viewer.png")
    if shots():  # for the docs: the map has faded in fully a few seconds later
        time.sleep(6)
        png = base64.b64decode(
            browser.call("Page.captureScreenshot", timeout=SLOW_S, format="png")["data"]
        )
        (shots() / "viewer-quality.png").write_bytes(png)
        (shots() / "viewer-quality.json").write_text(json.dumps(legend, indent=1))
