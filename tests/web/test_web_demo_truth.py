"""The demo run's ATE against the simulator's exact ground truth, through the API and on the
run page.

``paloc serve --demo`` runs on a prepared demo directory (a small bag, the synthetic run's
prior map, ``metadata.json`` and a ``gt_scans.tum``: the synthetic trajectory displaced by a
known error per pose), with a stand-in engine that writes the synthetic run of
``helpers.viewer.write_run``. So the ATE the service reports must be the RMSE and max of those
known errors, exactly; a run of another (not simulated) sequence has none (404).
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest

from helpers.browser import Browser
from helpers.service import (
    PALOC,
    Service,
    service_env,
    stop_service,
    wait_for,
    write_small_bag,
)
from helpers.viewer import write_run
from paloc.core.trajectory import Trajectory
from paloc.io.trajectory_io import read_tum, write_tum
from paloc_server.client import Client

N = 120


def known_errors(n: int) -> np.ndarray:
    """Per-pose displacement of the ground truth: 2 to 12 mm, in a turning direction."""
    k = np.arange(n)
    size = 0.002 + 0.01 * (k % 7) / 6
    return size[:, None] * np.column_stack([np.cos(0.3 * k), np.sin(0.3 * k), np.zeros(n)])


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Service, Client, dict]]:
    root = tmp_path_factory.mktemp("demo-truth")
    run_dir = write_run(root / "src", n=N, spacing=0.5)
    data = root / "demo"
    data.mkdir()
    (data / "metadata.json").write_text(json.dumps({"format": "paloc-sim/1"}))
    write_small_bag(data / "sequence.bag")
    shutil.copy(root / "src" / "prior.pcd", data / "map.pcd")
    traj = read_tum(run_dir / "trajectory.tum")
    errors = known_errors(len(traj))
    write_tum(data / "gt_scans.tum", Trajectory(traj.timestamps, traj.positions + errors,
                                                traj.quaternions))  # fmt: skip
    norms = np.linalg.norm(errors, axis=1)
    expected = {"rmse_m": float(np.sqrt(np.mean(norms**2))), "max_m": float(norms.max())}
    env = service_env(
        root / "data",
        PALOC_ENGINE="helpers.service:synthetic_engine",
        PALOC_TEST_SYNTHETIC_RUN=str(run_dir),
    )
    service = Service(root, env)
    service.start_api(
        command=[*PALOC, "serve", "--demo", "--demo-dir", str(data), "--host", "127.0.0.1",
                 "--port", str(service.port), "--workers", "1"],
    )  # fmt: skip
    try:
        client = Client.sign_in(service.url, "demo", "demo-password")
        run = wait_for(lambda: client.http.get("/api/v1/runs").json(), 60, 0.5, "the demo run")
        done = client.wait(run[0]["id"], timeout_s=300)
        assert done["state"] == "succeeded", done
        yield service, client, {"run": done, **expected}
    finally:
        stop_service(service)


def test_the_api_scores_the_demo_run_against_the_simulator_truth(demo) -> None:  # type: ignore[no-untyped-def]
    service, client, known = demo
    run = known["run"]
    sequence = client.http.get(f"/api/v1/sequences/{run['sequence_id']}").json()
    assert sequence["info"]["simulator_ground_truth"]["file"] == "gt_scans.tum"
    ate = client.http.get(f"/api/v1/runs/{run['id']}/simulator-truth").json()
    assert ate["alignment"] == "none" and ate["poses"] == ate["estimate_poses"] == N
    assert ate["rmse_m"] == pytest.approx(known["rmse_m"], abs=1e-6)
    assert ate["max_m"] == pytest.approx(known["max_m"], abs=1e-6)
    # a sequence that was not simulated has no simulator ground truth
    other = client.upload(write_small_bag(service.root / "other.bag", scans=6), "sequence")
    fresh = client.create_run(other["resource_id"], run["map_id"])
    missing = client.http.get(f"/api/v1/runs/{fresh['id']}/simulator-truth")
    assert missing.status_code == 404 and "no simulator ground truth" in missing.json()["detail"]
    assert httpx.get(f"{service.url}/api/v1/runs/{run['id']}/simulator-truth").status_code == 401


@pytest.mark.browser
def test_the_run_page_shows_the_ate_against_the_simulator_truth(demo, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    service, client, known = demo
    token = client.http.headers["Authorization"].removeprefix("Bearer ")
    browser = Browser(tmp_path / "chromium", width=1400, height=900)
    try:
        browser.sign_in(service.url, token)
        browser.goto(f"{service.url}/#/run/{known['run']['id']}")
        browser.wait("document.querySelector('#simulator-ate strong')", what="the demo's ATE")
        text = browser.eval("document.querySelector('#simulator-ate strong').textContent")
        assert text == (
            f"ATE vs simulator ground truth: {known['rmse_m'] * 1000:.1f} mm "
            f"(max {known['max_m'] * 1000:.1f} mm)"
        )
        assert float(browser.eval("document.getElementById('simulator-ate').dataset.rmseM")) == (
            pytest.approx(known["rmse_m"], abs=1e-6)
        )
        first = browser.eval(  # the ATE comes before the rest of the results
            "document.getElementById('results').firstElementChild.id"
        )
        assert first == "simulator-ate"
        assert browser.exceptions() == []
    finally:
        browser.close()
