"""The 3D viewer follows a running run, read back from the scene in Chromium.

A real service (API + ``paloc worker``) computes a run with a stand-in engine
(``helpers.service:live_synthetic_engine``) that tracks the synthetic run of
``helpers.viewer.write_run`` frame by frame, writing ``live.json`` as the engine does, and holds
at frame 100, then after tracking, until the test lets it go on. So, deterministically:

- the run page of the running run links to the live viewer;
- the live link's polls answer the trajectory so far;
- the viewer's scene (viser's scene tree, not a screenshot) holds a ``/live/trajectory`` line
  of 99 segments at frame 100, coloured by the tracking state, with the current frame marker
  at frame 100; let go, the line grows to all 200 frames, the bridged stretch in amber;
- "follow the current frame" moves the camera's target to the marker;
- when the run has finished, the viewer opens the final recorded scene by itself.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest

from helpers.browser import Browser
from helpers.service import Service, start_service, stop_service, wait_for, write_small_bag
from helpers.viewer import BRIDGED, write_run
from paloc_server.client import Client

pytestmark = pytest.mark.browser
N, HOLD = 200, 100
SLOW_S = 180.0


@pytest.fixture(scope="module")
def live_run(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Service, str, int, Path]]:
    root = tmp_path_factory.mktemp("live-viewer")
    run_dir = write_run(root / "src", n=N, spacing=0.5, verdict=True)
    gate = root / "gate"
    service, token = start_service(
        root / "svc",
        PALOC_ENGINE="helpers.service:live_synthetic_engine",
        PALOC_TEST_SYNTHETIC_RUN=str(run_dir),
        PALOC_TEST_GATE=str(gate),
        PALOC_TEST_HOLD_AT=str(HOLD),
    )
    try:
        service.start_worker()
        client = Client(service.url, token)
        seq = client.upload(write_small_bag(root / "s.bag"), "sequence")
        prior = client.upload(run_dir.parent / "prior.pcd", "map")
        run = client.create_run(seq["resource_id"], prior["resource_id"])
        yield service, token, run["id"], gate
    finally:
        stop_service(service)


@pytest.fixture(scope="module")
def browser(live_run, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Browser]:  # type: ignore[no-untyped-def]
    service, token, _, _ = live_run
    browser = Browser(tmp_path_factory.mktemp("chromium"), width=1400, height=900)
    try:
        browser.sign_in(service.url, token)
        yield browser
    finally:
        browser.close()


def slow_eval(browser: Browser, expression: str):  # type: ignore[no-untyped-def]
    result = browser.call(
        "Runtime.evaluate", timeout=SLOW_S, expression=expression, awaitPromise=True,
        returnByValue=True,
    )  # fmt: skip
    assert "exceptionDetails" not in result, result
    return result["result"].get("value")


def wait_eval(browser: Browser, expression: str, timeout: float = SLOW_S, what: str = ""):  # type: ignore[no-untyped-def]
    return wait_for(lambda: slow_eval(browser, expression), timeout, 0.5, what or expression)


SCENE_LINE = (
    "(() => { const t = window.__viserSceneTree; const n = t && t.getState()['/live/trajectory'];"
    " return n ? {segments: n.message.props.points.length / 6,"
    " colors: Array.from(n.message.props.colors)} : null; })()"
)


def test_the_viewer_follows_a_running_run_and_opens_the_final_scene(live_run, browser):  # type: ignore[no-untyped-def]
    from paloc.viewer import palette

    service, token, ident, gate = live_run
    auth = {"Authorization": f"Bearer {token}"}

    link = wait_for(
        lambda: httpx.get(f"{service.url}/api/v1/runs/{ident}/viewer", headers=auth).json(),
        60, 0.2, "a viewer link",
    )  # fmt: skip
    assert link["live"] is True
    poll = link["scene_url"].replace("live.viser", "live.json")

    def live_frames() -> int:
        return (httpx.get(f"{service.url}{poll}").json()["live"] or {}).get("frames", 0)

    # the engine writes live.json before it holds (progress.json may lag by a few frames)
    wait_for(lambda: live_frames() == HOLD, 120, 0.2, "the run to reach the hold")
    answer = httpx.get(f"{service.url}{poll}").json()
    assert answer["state"] == "running" and answer["live"]["frames_total"] == N
    assert httpx.get(f"{service.url}{poll[:-8]}{'0' * 8}").status_code == 403
    # the run page links to the live viewer
    browser.goto(f"{service.url}/#/run/{ident}")
    href = browser.wait(
        "document.getElementById('live-viewer-link')?.href.includes('live.viser')"
        " && document.getElementById('live-viewer-link').href",
        what="the live viewer link",
    )
    assert "/viewer/?playbackPath=%2Fscenes%2F" in href or "/viewer/?playbackPath=/scenes/" in href

    browser.goto(href)
    line = wait_eval(browser, f"(() => {{ const l = {SCENE_LINE}; return l && l.segments; }})()")
    assert line == HOLD - 1
    panel = wait_eval(browser, "document.getElementById('paloc-live')?.dataset.frames")
    assert panel == str(HOLD)
    assert slow_eval(browser, "document.title") == f"Live: run #{ident} · PALoc-GT"
    icon = "document.querySelector('link[rel=icon]').getAttribute('href')"
    assert slow_eval(browser, icon) == "/favicon.svg"
    legend = slow_eval(
        browser,
        "Array.from(document.querySelectorAll('#paloc-legend .pl-row')).map((r) => r.dataset.key)",
    )
    assert {"registered", "bridging", "lost", "current-frame"} <= set(legend)
    # the current frame marker stands at frame 100
    marker = np.array(
        slow_eval(browser, "window.__viserMutable.nodePoseData['/live/current'].position")
    )
    xyz = np.array(answer["live"]["xyz"])
    origin = xyz[-1] - marker
    assert np.allclose(origin, np.round(origin)), origin  # a round local origin (0 here)

    status = slow_eval(browser, "document.querySelector('#paloc-live .pl-status').textContent")
    assert status == f"tracking: {HOLD} frames of {N}"
    if os.environ.get("PALOC_WEB_SCREENSHOTS"):  # docs/viewer-live.png
        time.sleep(5)  # the map fades in
        slow_eval(
            browser,
            "document.querySelectorAll('.mantine-Notification-closeButton')"
            ".forEach((b) => b.click())",
        )
        time.sleep(1)
        browser.screenshot(Path(os.environ["PALOC_WEB_SCREENSHOTS"]) / "viewer-live.png")
    # let it go on: the line grows to every frame, the bridged stretch in amber
    (gate.parent / f"{gate.name}.{HOLD}").touch()
    wait_eval(
        browser,
        f"(() => {{ const l = {SCENE_LINE}; return l && l.segments === {N - 1}; }})()",
        what="the trajectory to grow to every frame",
    )
    colors = np.array(slow_eval(browser, SCENE_LINE)["colors"]).reshape(N - 1, 2, 3)
    ends = np.arange(1, N)  # segment i ends at frame i + 1 and takes its colour
    bridged = palette.for_lines(palette.STATUS["bridged"])
    registered = palette.for_lines(palette.STATUS["certified"])
    assert (colors[np.isin(ends, BRIDGED)] == bridged).all()
    assert (colors[ends < min(BRIDGED)] == registered).all()

    # follow: the camera's target jumps to the current frame
    slow_eval(browser, "document.querySelector('#paloc-live .pl-follow').click()")
    gap = (
        "(() => { const m = window.__viserMutable; const node = m.nodeRefFromName['/live/current'];"
        " const p = node.getWorldPosition(node.position.clone());"
        " const t = m.cameraControl.getTarget(node.position.clone()); return p.distanceTo(t); })()"
    )
    wait_eval(browser, f"{gap} < 1e-3", timeout=30, what="the camera to follow")

    # finished: the viewer opens the final scene
    (gate.parent / f"{gate.name}.end").touch()
    wait_eval(browser, "location.href.includes('scene.viser')", what="the final scene")
    wait_eval(
        browser,
        "window.__viserSceneTree && Object.keys(window.__viserSceneTree.getState())"
        ".some((k) => k.startsWith('/trajectory/'))",
        what="the final scene's trajectory",
    )
    assert slow_eval(browser, "document.title") == "3D viewer · PALoc-GT"
    done = httpx.get(f"{service.url}/api/v1/runs/{ident}", headers=auth).json()
    assert done["state"] == "succeeded"
    assert "live_json" not in {a["kind"] for a in done["artifacts"]}
    final = httpx.get(f"{service.url}{poll}").json()
    assert final["live"] is None and "scene.viser" in final["viewer_url"]
    assert json.loads(json.dumps(browser.exceptions())) == []
