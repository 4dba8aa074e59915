"""The web UI in real headless Chromium against a real service (uvicorn on loopback, SQLite, a
``paloc worker`` process, the real engine) on a small simulated sequence: sign in, upload a bag
and a map with progress (and a dropped connection), start runs and watch them finish, the run
page's metrics and plots, the 3D viewer drawing the recorded scene, and the compare page.

The tests run in file order and share one service and one browser. Screenshots go to a
temporary directory, or to ``$PALOC_WEB_SCREENSHOTS`` (``docs/screenshots`` refreshes the
committed ones).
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
from helpers.service import Service, initial_pose, start_service, stop_service

pytestmark = pytest.mark.browser
USER, PASSWORD = "alice", "alice-password"
CANVAS_STD_FLOOR = 10.0  # grey levels in the middle of the viewer; a blank canvas is ~0


@pytest.fixture(scope="module")
def sim(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from paloc.sim.simulate import SimConfig, simulate_sequence

    out = tmp_path_factory.mktemp("sim") / "mcr"
    simulate_sequence(
        SimConfig(scene="mcr", platform="handheld", lidar="vlp16", seconds=8, seed=1), out
    )
    return out


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Service]:
    service, _ = start_service(tmp_path_factory.mktemp("web") / "svc")
    try:
        service.start_worker()
        service.cli("admin", "create-user", USER, "--role", "member", "--password", PASSWORD)
        yield service
    finally:
        stop_service(service)


@pytest.fixture(scope="module")
def browser(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Browser]:
    browser = Browser(tmp_path_factory.mktemp("chromium"))
    try:
        yield browser
    finally:
        browser.close()


@pytest.fixture(scope="module")
def shots(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return Path(os.environ.get("PALOC_WEB_SCREENSHOTS") or tmp_path_factory.mktemp("shots"))


@pytest.fixture(scope="module")
def state() -> dict:
    """What earlier tests created (run ids), for the later ones."""
    return {}


@pytest.fixture(autouse=True)
def no_page_exceptions(browser: Browser) -> Iterator[None]:
    """Every test also fails on an uncaught exception in the page's scripts."""
    browser.events.clear()
    yield
    browser.eval("1")  # collect the events that arrived last
    assert browser.exceptions() == []


def drifting_copy(gt: Path, target: Path) -> Path:
    """A stand-in SLAM estimate: ground truth with a slow drift and a little noise."""
    rows = np.loadtxt(gt)
    elapsed = rows[:, :1] - rows[0, 0]
    rows[:, 1:4] += elapsed * [0.04, -0.03, 0.01]
    rows[:, 1:4] += np.random.default_rng(7).normal(0, 0.005, (len(rows), 3))
    np.savetxt(target, rows, fmt="%.9f")
    return target


def token(browser: Browser) -> str:
    return browser.eval("localStorage.getItem('paloc.token')")


def api_client(browser: Browser, service: Service) -> httpx.Client:
    """The API as the signed-in user of the page."""
    return httpx.Client(
        base_url=f"{service.url}/api/v1", headers={"Authorization": f"Bearer {token(browser)}"}
    )


def open_page(browser: Browser, service: Service, hash_: str) -> None:
    browser.goto(f"{service.url}/#/{hash_}")
    browser.wait(
        f"document.getElementById('app').dataset.page === '{hash_.split('/')[0]}'"
        " && document.getElementById('app').dataset.ready === '1'",
        what=hash_,
    )


def test_sign_in(browser: Browser, service: Service, shots: Path) -> None:
    browser.goto(f"{service.url}/")
    browser.wait("location.hash === '#/login' && document.getElementById('login-user')")
    browser.type("#login-user", USER)
    browser.type("#login-pass", "wrong")
    browser.click("#login-submit")
    assert "wrong username or password" in browser.wait(
        "!document.getElementById('banner').hidden && document.getElementById('banner').textContent"
    )
    browser.screenshot(shots / "sign-in.png")
    browser.type("#login-pass", PASSWORD)
    browser.click("#login-submit")
    assert browser.wait("document.getElementById('username')?.textContent") == USER
    assert token(browser).startswith("paloc_")


def upload_rows(browser: Browser) -> dict:
    return browser.eval(
        "Object.fromEntries([...document.querySelectorAll('.upload')].map(r =>"
        " [r.dataset.file, {state: r.dataset.state || 'uploading', width:"
        " parseFloat(r.querySelector('.bar > div').style.width),"
        " status: r.children[2].textContent}]))"
    )


def test_upload_with_progress_and_a_dropped_connection(
    browser: Browser, service: Service, sim: Path, tmp_path: Path, shots: Path
) -> None:
    open_page(browser, service, "data")
    notes = tmp_path / "notes.txt"
    notes.write_text("not a bag")
    fake = tmp_path / "garbage.bag"
    fake.write_bytes(b"\0" * 4096)
    browser.drop_files("#drop", [notes, fake])
    browser.wait(
        "document.querySelectorAll('.upload[data-state=failed]').length === 2",
        what="both bad files rejected",
    )
    rows = upload_rows(browser)
    assert "not a sequence" in rows["notes.txt"]["status"]
    assert "garbage.bag" in rows["garbage.bag"]["status"]  # the reader's reason, named
    assert "not a" in rows["garbage.bag"]["status"].lower()

    # 8 MB/s makes the 51 MB bag take seconds, so the connection can drop in the middle
    browser.throttle_upload(8e6)
    browser.drop_files("#drop", [sim / "sequence.bag", sim / "map.pcd"])
    browser.wait(
        'parseFloat(document.querySelector(\'.upload[data-file="sequence.bag"]'
        " .bar > div').style.width) > 15",
        what="bag upload under way",
    )
    browser.screenshot(shots / "upload-progress.png")
    browser.offline(True)
    browser.wait(
        "document.querySelector('.upload[data-file=\"sequence.bag\"]')"
        ".textContent.includes('connection lost')",
        what="lost-connection message",
    )
    lost_at = upload_rows(browser)["sequence.bag"]["width"]
    browser.offline(False)
    browser.throttle_upload(-1)
    browser.wait(
        "document.querySelectorAll('.upload[data-state=complete]').length === 2",
        timeout=90,
        what="bag and map uploaded",
    )
    assert 15 < lost_at < 100
    # it went on from the bytes the server kept, not from zero
    resumed_at = int(
        browser.eval(
            "document.querySelector('.upload[data-file=\"sequence.bag\"]').dataset.resumedAt"
        )
    )
    assert resumed_at >= 0.15 * (sim / "sequence.bag").stat().st_size
    # the metadata the server's readers found, in the listing
    listing = browser.wait(
        "document.getElementById('maps') && document.getElementById('listing').textContent"
    )
    assert "scans" in listing and "/velodyne_points" in listing and "points" in listing
    browser.screenshot(shots / "sequences-and-maps.png", full_page=True)
    with api_client(browser, service) as client:
        uploads = client.get("/uploads").json()
    bag = next(u for u in uploads if u["filename"] == "sequence.bag")
    assert bag["state"] == "complete" and bag["offset"] == (sim / "sequence.bag").stat().st_size


def start_run(
    browser: Browser,
    service: Service,
    sim: Path,
    preset: str,
    overrides: dict,
    shot: Path | None = None,
) -> int:
    open_page(browser, service, "new")
    pose = " ".join(f"{v:.9g}" for v in initial_pose(sim))
    browser.eval(f"document.getElementById('run-preset').value = {json.dumps(preset)}")
    browser.type("#run-pose", pose)
    browser.type("#run-overrides", json.dumps(overrides))
    if shot:
        browser.screenshot(shot)
    browser.click("#run-submit")
    return int(browser.wait("location.hash.startsWith('#/run/') && location.hash.slice(6)"))


def test_start_runs_and_watch_them_finish(
    browser: Browser, service: Service, sim: Path, state: dict, shots: Path
) -> None:
    extrinsic = json.loads((sim / "metadata.json").read_text())["T_imu_lidar"]
    overrides = {"input": {"T_imu_lidar": extrinsic}}
    first = start_run(browser, service, sim, "vlp16", overrides, shots / "new-run.png")
    second = start_run(browser, service, sim, "", overrides)
    bad = start_run(browser, service, sim, "vlp16", {"input": {"lidar_topic": "/no/such/topic"}})
    browser.eval("performance.clearResourceTimings()")
    open_page(browser, service, "runs")
    seen = set()
    browser.wait(f"document.querySelector('tr[data-run=\"{first}\"]')")
    # the runs list updates itself: watch the states go by (three engine runs one after the
    # other: minutes on a loaded 2-core machine)
    deadline = time.monotonic() + 600
    while time.monotonic() < deadline:
        states = browser.eval(
            "Object.fromEntries([...document.querySelectorAll('tr[data-run]')]"
            ".map(r => [r.dataset.run, r.dataset.state]))"
        )
        seen.update(states.values())
        localizing = browser.eval("!!document.querySelector('tr[data-stage=localizing]')")
        if localizing and "runs_shot" not in state:
            browser.screenshot(shots / "runs.png")
            state["runs_shot"] = True
        if all(states.get(str(i)) in ("succeeded", "failed") for i in (first, second, bad)):
            break
        browser.eval("new Promise(r => setTimeout(r, 300))")
    else:
        raise AssertionError(f"runs did not finish: {states}")
    assert states[str(first)] == states[str(second)] == "succeeded"
    assert states[str(bad)] == "failed"
    assert {"queued", "running"} & seen
    # the updates were pushed by the event stream: the list was fetched once, not polled
    fetched = browser.eval(
        "performance.getEntriesByType('resource')"
        ".filter(e => e.name.includes('/api/v1/runs?')).length"
    )
    assert fetched == 1, fetched
    # the list says so when its event stream is lost, then recovers (EventSource reconnects)
    browser.offline(True)
    assert "lost the connection" in browser.wait(
        "!document.getElementById('banner').hidden && document.getElementById('banner')"
        ".textContent",
        what="lost-connection banner",
    )
    browser.offline(False)
    browser.wait("document.getElementById('banner').hidden", what="banner cleared")
    state.update(first=first, second=second)
    # a failed run shows why, and the page stays usable
    open_page(browser, service, f"run/{bad}")
    message = browser.wait("document.getElementById('run-error')?.textContent")
    assert "/no/such/topic" in message
    assert browser.eval("!!document.querySelector('#nav a[href=\"#/runs\"]')")


def test_run_page_metrics_and_plots(
    browser: Browser, service: Service, sim: Path, state: dict, tmp_path: Path, shots: Path
) -> None:
    run = state["first"]
    open_page(browser, service, f"run/{run}")
    browser.wait(
        "document.getElementById('metrics') && document.getElementById('plot-top')"
        " .querySelector('polyline')",
        timeout=30,
        what="results",
    )
    metrics = browser.eval("document.getElementById('metrics').textContent")
    assert "frames" in metrics and "map factor full / partial / skipped" in metrics
    # the top view draws the ground truth (and odometry); the diagnostics draw the timeline
    assert browser.eval("document.querySelectorAll('#plot-top polyline').length") >= 2
    bands = browser.eval("document.querySelectorAll('#plot-degeneracy rect[opacity]').length")
    assert bands >= 1
    assert "full" in browser.eval("document.getElementById('mode-counts').textContent")
    # hover shows values
    browser.eval(
        "(() => { const s = document.querySelector('#plot-fitness svg');"
        " const r = s.getBoundingClientRect(); s.dispatchEvent(new MouseEvent("
        "'mousemove', {clientX: r.x + r.width / 2, clientY: r.y + r.height / 2,"
        " bubbles: true})); })()"
    )
    assert "fitness" in browser.eval("document.querySelector('#plot-fitness .tip').textContent")
    # score a stand-in SLAM trajectory in the page: its metrics and trajectory appear
    estimate = drifting_copy(sim / "gt_scans.tum", tmp_path / "slam.tum")
    browser.set_files("#score-file", [estimate])
    browser.type("#score-label", "drifting-slam")
    browser.click("#score-form button")
    table = browser.wait(
        "document.querySelector('#evaluations table')?.textContent",
        timeout=60,
        what="evaluation table",
    )
    assert "drifting-slam" in table and " cm" in table
    assert browser.eval("document.querySelectorAll('#plot-top polyline').length") >= 3
    # the drifting estimate's error over time, drawn from the aligned trajectory: its mean is
    # the evaluator's ATE mean (same stamps, so the nearest-pose pairing is the evaluator's)
    assert browser.eval("document.querySelectorAll('#plot-error polyline').length") == 1
    summary = browser.eval("document.querySelector('#plot-error .error-summary').textContent")
    shown_mean = float(summary.split("mean ")[1].split(" cm")[0])
    with api_client(browser, service) as client:
        evaluation = client.get(f"/runs/{run}/evaluations").json()[0]
    ape = evaluation["report"]["trajectory"]["ape"]["translation"]
    assert shown_mean == pytest.approx(ape["mean"] * 100, abs=0.02)
    downloads = browser.eval("document.getElementById('downloads').textContent")
    assert "trajectory.tum" in downloads and "diagnostics.csv" in downloads
    assert "scene.viser" in downloads
    # the ground truth at 100 Hz as CSV from the form: the download the browser is handed
    browser.eval(
        "window.__downloads = []; HTMLAnchorElement.prototype.click = function () {"
        " window.__downloads.push([this.download, this.href]); }"
    )
    browser.type("#export-rate", "100")
    browser.click("#export-form button")
    name = browser.wait("window.__downloads[0]?.[0]", timeout=60, what="the export download")
    assert name == f"run{run}_ground_truth_imu.csv"
    text = browser.eval("fetch(window.__downloads[0][1]).then((r) => r.text())")
    rows = [r for r in text.splitlines() if not r.startswith("#")]
    assert rows[0].startswith("t,x,y,z,qx,qy,qz,qw,sigma_x_m") and len(rows) > 100
    # the certificate opens as a page of its own, renders and prints to PDF
    browser.eval("window.__opened = []; window.open = (url) => { window.__opened.push(url); }")
    browser.eval(  # a real click event: anchors' click() records downloads since the export
        "document.getElementById('certificate-link').dispatchEvent("
        "new MouseEvent('click', {bubbles: true, cancelable: true}))"
    )
    page_url = browser.wait("window.__opened[0]", timeout=60, what="the certificate")
    with api_client(browser, service) as client:
        log = client.get(f"/runs/{run}/logs").text
    shown = browser.eval("document.getElementById('run-log').textContent")
    assert shown == (log or "(the engine wrote nothing to its log)")
    browser.screenshot(shots / "run.png", full_page=True)
    browser.goto(page_url)
    browser.wait("document.getElementById('verdict')", what="the certificate's verdict")
    text = browser.eval("document.body.textContent")
    assert "Ground-truth certificate: run " in text and "sha256" in text and "config hash" in text
    assert browser.eval("document.querySelectorAll('svg.top line').length") > 10
    browser.screenshot(shots / "certificate.png", full_page=True)
    pdf = base64.b64decode(browser.call("Page.printToPDF", preferCSSPageSize=True)["data"])
    assert pdf.startswith(b"%PDF") and len(pdf) > 10_000


def canvas_std(png: bytes) -> float:
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("L"), dtype=float)
    h, w = img.shape
    return float(img[h // 6 : -h // 6, w // 5 : -w // 5].std())


def test_viewer_draws_the_recorded_scene(
    browser: Browser, service: Service, state: dict, shots: Path
) -> None:
    run = state["first"]
    open_page(browser, service, f"run/{run}")
    href = browser.wait(
        "document.getElementById('viewer-link')?.href.includes('playbackPath')"
        " && document.getElementById('viewer-link').href",
        what="viewer link",
    )
    assert href.startswith(f"{service.url}/viewer/?playbackPath=")
    # the scene itself needs the signature, not a token
    scene = httpx.URL(href).params["playbackPath"]
    assert httpx.get(f"{service.url}{scene}").status_code == 200
    assert httpx.get(f"{service.url}/scenes/{run}/scene.viser").status_code == 422
    tampered = scene.replace(f"/scenes/{run}/", f"/scenes/{state['second']}/")
    assert httpx.get(f"{service.url}{tampered}").status_code == 403
    browser.goto(href)
    browser.wait("document.querySelector('canvas')", timeout=60, what="viewer canvas")
    std = 0.0
    for _ in range(60):  # the client fades the scene in while it loads
        browser.eval("new Promise(r => setTimeout(r, 1000))")
        browser.eval(
            "document.querySelectorAll('.mantine-Notification-closeButton').forEach(b => b.click())"
        )
        png = browser.screenshot()
        std = canvas_std(png)
        if std > CANVAS_STD_FLOOR:
            break
    (shots / "viewer.png").write_bytes(png)
    assert std > CANVAS_STD_FLOOR, f"viewer canvas looks blank (std {std:.1f})"


def test_compare_two_runs(browser: Browser, service: Service, state: dict, shots: Path) -> None:
    first, second = state["first"], state["second"]
    open_page(browser, service, "runs")
    for run in (first, second):
        browser.click(f'input[data-run="{run}"]')
    browser.click("#compare-selected")
    browser.wait("document.getElementById('leaderboard')", timeout=60, what="compare page")
    assert browser.eval("location.hash") == f"#/compare?ids={first},{second}"
    # both runs' ground truths and the scored SLAM trajectory, overlaid
    assert browser.eval("document.querySelectorAll('#compare-top polyline').length") == 3
    metrics = browser.eval("document.getElementById('compare-metrics').textContent")
    assert f"#{second}" in metrics and " cm" in metrics
    board = browser.eval("document.getElementById('leaderboard').textContent")
    assert "drifting-slam" in board
    assert "drifting-slam" in browser.eval(
        "document.getElementById('compare-evaluations').textContent"
    )
    browser.screenshot(shots / "compare.png", full_page=True)
