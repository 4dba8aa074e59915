"""Where the map factor degenerated, on the run page: a run in the simulated corridor (the map
cannot constrain motion along it) must show partial frames in the degeneracy timeline, as
amber bands and in the mode counts, matching the run's diagnostics. The data is uploaded with
the Python client; the upload UI is tested in test_web_ui.py.
"""

from __future__ import annotations

import csv
import io
import os
from pathlib import Path

import pytest

from helpers.browser import Browser
from helpers.service import initial_pose, start_service, stop_service
from paloc_server.client import Client, sidecar_overrides

pytestmark = pytest.mark.browser
AMBER = "#f6c667"  # MODE_COLORS.partial in web/js/views.js


def test_corridor_run_shows_partial_frames(tmp_path: Path) -> None:
    from paloc.sim.simulate import SimConfig, simulate_sequence

    sim = tmp_path / "corridor"
    simulate_sequence(
        SimConfig(scene="corridor", platform="handheld", lidar="vlp16", seconds=8, seed=1), sim
    )
    service, token = start_service(tmp_path / "svc")
    browser = None
    try:
        service.start_worker()
        client = Client(service.url, token)
        bag = sim / "sequence.bag"
        seq = client.upload(bag, "sequence")["resource_id"]
        prior = client.upload(sim / "map.pcd", "map")["resource_id"]
        run = client.create_run(seq, prior, "vlp16", sidecar_overrides(bag), initial_pose(sim))
        run = client.wait(run["id"], poll_s=1.0, timeout_s=300)
        assert run["state"] == "succeeded", run
        diag = client.http.get(f"/api/v1/runs/{run['id']}/artifacts/diagnostics").text
        partial = sum(r["map_mode"] == "partial" for r in csv.DictReader(io.StringIO(diag)))
        assert partial > 0  # the premise: the corridor degenerates

        browser = Browser(tmp_path / "chromium")
        browser.goto(f"{service.url}/#/login")
        browser.wait("document.getElementById('login-user')")
        browser.eval(f"localStorage.setItem('paloc.token', '{token}')")
        browser.goto(f"{service.url}/#/run/{run['id']}")
        counts = browser.wait(
            "document.getElementById('mode-counts')?.textContent", what="degeneracy timeline"
        )
        assert f"partial: {partial}" in counts
        amber = browser.eval(
            f"document.querySelectorAll('#plot-degeneracy rect[fill=\"{AMBER}\"]').length"
        )
        assert amber >= 1
        shots = os.environ.get("PALOC_WEB_SCREENSHOTS")
        if shots:
            browser.eval("document.getElementById('diagnostics').scrollIntoView()")
            browser.screenshot(Path(shots) / "run-corridor.png")
        assert browser.exceptions() == []
    finally:
        if browser is not None:
            browser.close()
        stop_service(service)
