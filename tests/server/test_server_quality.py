"""The quality verdict through the service, with the real engine on a 12 s simulated VLP-16
walk: a scan burst from a displaced pose (frames 40-49) makes a degraded run, which must show
as degraded in ``GET /runs/{id}``, the run list, ``paloc submit --wait`` (exit 3 and the
verdict line), ``--min-coverage`` and ``paloc score``; the undisturbed walk shows pass; a
solver that keeps failing still finishes the run, every frame with a pose, and it shows as
fail. The run page and the runs list are read back from Chromium's DOM."""

from __future__ import annotations

import csv
import itertools
import json
import os
import subprocess
from pathlib import Path

import pytest

from helpers.browser import Browser
from helpers.engine import BURST, burst_bag
from helpers.service import PALOC, REPO, Service, noisy_copy, start_service, stop_service
from paloc_server.client import Client

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def sim(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from paloc.sim.simulate import SimConfig, simulate_sequence

    out = tmp_path_factory.mktemp("sim") / "mcr"
    simulate_sequence(
        SimConfig(
            scene="mcr", platform="handheld", lidar="vlp16", seconds=12, seed=3,
            map_resolution=0.05,
        ),
        out,
    )  # fmt: skip
    burst_bag(out, out / "burst", BURST)
    return out


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    svc, token = start_service(tmp_path_factory.mktemp("svc"), "sqlite")
    svc.start_worker()
    yield svc, token
    stop_service(svc)


def imu_sets(sim: Path) -> list[str]:
    """The simulated IMU's noise, as the engine tests configure it."""
    noise = json.loads((sim / "metadata.json").read_text())["noise"]["imu"]
    return [
        "--set", f"imu.acc_noise={noise['acc_noise_density']}",
        "--set", f"imu.gyr_noise={noise['gyro_noise_density']}",
    ]  # fmt: skip


def submit(
    service: tuple[Service, str], bag: Path, sim: Path, out: Path, *extra: str
) -> subprocess.CompletedProcess[str]:
    svc, token = service
    return subprocess.run(
        [
            *PALOC, "submit", str(bag), "--map", str(sim / "map.pcd"), "--server", svc.url,
            "--token", token, "--preset", "vlp16", "--wait", "--out", str(out),
            "--timeout", "600", *imu_sets(sim), *extra,
        ],
        capture_output=True, text=True, timeout=900, cwd=REPO,
    )  # fmt: skip


def run_id(result: subprocess.CompletedProcess[str]) -> int:
    return int(result.stdout.split("run ")[1].split()[0])


def statuses(diagnostics: Path) -> list[str]:
    with open(diagnostics, newline="") as handle:
        return [r["status"] for r in csv.DictReader(handle) if int(r["frame"]) >= 0]


@pytest.fixture(scope="module")
def degraded(service, sim: Path, tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    out = tmp_path_factory.mktemp("degraded")
    result = submit(service, sim / "burst" / "sequence.bag", sim, out)
    return result, out


@pytest.fixture(scope="module")
def passed(service, sim: Path, tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    out = tmp_path_factory.mktemp("pass")
    return submit(service, sim / "sequence.bag", sim, out, "--set", "input.stop=3.0"), out


def test_submit_wait_exits_3_with_the_verdict_line_on_a_degraded_run(degraded) -> None:
    result, out = degraded
    assert result.returncode == 3, result.stderr[-3000:]
    status = statuses(out / "diagnostics.csv")  # the results were downloaded all the same
    a, b = BURST
    assert status[a:b] == ["bridged"] * (b - a)  # the premise: the burst was bridged
    coverage = status.count("certified") / len(status)
    assert 0.9 <= coverage < 0.99
    line = f"run {run_id(result)}: quality DEGRADED: {coverage * 100:.1f} % of frames certified"
    assert line in result.stderr
    assert f"bridged: frames {a}-{b - 1}" in result.stderr
    assert "error: the ground truth is degraded" in result.stderr
    assert "Traceback" not in result.stderr


def test_the_api_and_the_run_list_show_the_degraded_verdict(service, degraded) -> None:
    svc, token = service
    result, out = degraded
    client = Client(svc.url, token)
    run = client.run(run_id(result))
    status = statuses(out / "diagnostics.csv")
    quality = run["quality"]
    assert run["state"] == "succeeded" and run["engine_status"] == "finished"
    assert quality["verdict"] == "degraded"
    assert quality["certified_coverage"] == pytest.approx(
        status.count("certified") / len(status), abs=1e-5
    )
    assert quality["frames"] == {s: status.count(s) for s in ("certified", "bridged", "lost")}
    assert [s["frames"] for s in quality["segments"]] == [[BURST[0], BURST[1] - 1]]
    assert quality["longest_gap_s"] == pytest.approx(1.0, abs=0.05)
    assert any("coverage" in reason for reason in quality["reasons"])
    assert quality["thresholds"]["pass_coverage"] == 0.99
    ids = lambda **query: [r["id"] for r in client.get("/runs", params=query)]  # noqa: E731
    assert run["id"] in ids(verdict="degraded")
    assert run["id"] not in ids(verdict="pass") and run["id"] not in ids(verdict="none")
    listed = next(r for r in client.get("/runs") if r["id"] == run["id"])
    assert listed["quality"]["verdict"] == "degraded"
    bad = client.http.get("/api/v1/runs", params={"verdict": "excellent"})
    assert bad.status_code == 422 and "verdict" in bad.text


def test_a_clean_run_shows_pass_and_sorts_after_the_degraded_one(service, degraded, passed):
    svc, token = service
    result, _ = passed
    assert result.returncode == 0, result.stderr[-3000:]
    ident = run_id(result)
    assert f"run {ident}: quality PASS: 100.0 % of frames certified" in result.stdout
    client = Client(svc.url, token)
    run = client.run(ident)
    assert run["quality"]["verdict"] == "pass" and run["quality"]["segments"] == []
    assert [r["id"] for r in client.get("/runs", params={"verdict": "pass"})] == [ident]
    worst_first = [r["id"] for r in client.get("/runs", params={"sort": "verdict"})]
    assert worst_first.index(run_id(degraded[0])) < worst_first.index(ident)
    lowest_first = [r["id"] for r in client.get("/runs", params={"sort": "coverage"})]
    assert lowest_first.index(run_id(degraded[0])) < lowest_first.index(ident)


def test_min_coverage_fails_the_submit_whatever_the_verdict(service, sim: Path, tmp_path):
    """A shorter burst run (55 frames, 10 bridged) that its own thresholds call degraded:
    --allow-degraded accepts the verdict, --min-coverage 0.9 still refuses the coverage."""
    result = submit(
        service, sim / "burst" / "sequence.bag", sim, tmp_path,
        "--set", "input.stop=5.45", "--set", "quality.degraded_coverage=0.8",
        "--allow-degraded", "--min-coverage", "0.9",
    )  # fmt: skip
    assert result.returncode == 4, result.stderr[-3000:]
    status = statuses(tmp_path / "diagnostics.csv")
    coverage = status.count("certified") / len(status)
    assert 0.8 <= coverage < 0.9
    assert f"quality DEGRADED: {coverage * 100:.1f} %" in result.stderr
    errors = [line for line in result.stderr.splitlines() if line.startswith("error:")]
    assert errors == [
        f"error: certified coverage {coverage * 100:.1f} % is below --min-coverage 0.9"
    ]
    svc, token = service
    run = Client(svc.url, token).run(run_id(result))
    assert run["quality"]["thresholds"]["degraded_coverage"] == 0.8


def test_score_against_a_degraded_run_uses_its_certified_poses_and_says_so(
    service, sim: Path, degraded, tmp_path: Path
) -> None:
    svc, token = service
    result, out = degraded
    ident = run_id(result)
    estimate = noisy_copy(sim / "gt_scans.tum", tmp_path / "slam.tum", 0.01)

    def score(*extra: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [*PALOC, "score", str(estimate), "--run", str(ident), "--server", svc.url,
             "--token", token, "--json", *extra],
            capture_output=True, text=True, timeout=300, cwd=REPO,
        )  # fmt: skip

    status = statuses(out / "diagnostics.csv")
    certified = score()
    assert certified.returncode == 0, certified.stderr
    report = json.loads(certified.stdout[: certified.stdout.rindex("}") + 1])
    note = report["ground_truth"]
    assert note["frames"] == "certified" and note["verdict"] == "degraded"
    assert (note["poses"], note["total"]) == (status.count("certified"), len(status))
    assert report["trajectory"]["association"]["matched"] == status.count("certified")
    assert (
        f"warning: run {ident}'s ground truth is DEGRADED "
        f"({status.count('certified') / len(status) * 100:.1f} % of its frames certified); "
        f"scored against {note['poses']} of its {note['total']} poses (the certified ones)"
    ) in certified.stderr
    every = score("--all-frames")
    assert every.returncode == 0, every.stderr
    assert "uncertified ones included" in every.stderr
    client = Client(svc.url, token)
    board = client.get(f"/sequences/{client.run(ident)['sequence_id']}/leaderboard")
    assert {e["ground_truth_verdict"] for e in board} == {"degraded"}


def test_a_run_whose_solver_keeps_failing_finishes_and_shows_fail(
    sim: Path, tmp_path: Path
) -> None:
    """The solver fails on every update from the 30th on: the graph goes on in segments that keep
    the predicted poses, the frames from the failure on are not certified, and the service
    shows a finished run whose verdict is fail, with the solver's failure as the reason."""
    svc, token = start_service(
        tmp_path / "svc", "sqlite", PALOC_ENGINE="helpers.service:solver_failing_engine"
    )
    try:
        svc.start_worker()
        result = submit((svc, token), sim / "sequence.bag", sim, tmp_path / "out",
                        "--set", "input.stop=3.5")  # fmt: skip
        assert result.returncode == 4, result.stderr[-3000:]
        run = Client(svc.url, token).run(run_id(result))
        assert run["state"] == "succeeded" and run["engine_status"] == "finished"
        quality = run["quality"]
        assert quality["verdict"] == "fail" and quality["ended_early"] is None
        line = next(line for line in result.stderr.splitlines() if "quality FAIL" in line)
        assert line.startswith(f"run {run['id']}: quality FAIL")
        assert "the solver failed at frame" in result.stderr
        lines = (tmp_path / "out" / "trajectory.tum").read_text().splitlines()
        trajectory = [line for line in lines if not line.startswith("#")]
        assert len(trajectory) == sum(quality["frames"].values()) >= 34  # every frame's pose
        assert quality["frames"]["certified"] < 30
    finally:
        stop_service(svc)


STATUS_COLORS = {"certified": "#3fb56b", "bridged": "#f0a202", "lost": "#d64545"}  # views.js
WARN = "rgb(178, 106, 0)"  # --warn in web/style.css


@pytest.mark.browser
def test_the_run_page_and_the_runs_list_show_the_verdict_and_its_bands(
    service, degraded, passed, tmp_path: Path
) -> None:
    svc, token = service
    ident, clean = run_id(degraded[0]), run_id(passed[0])
    status = statuses(degraded[1] / "diagnostics.csv")
    frame, expected = 0, []
    for kind, group in itertools.groupby(status):
        count = len(list(group))
        expected.append([kind, f"{frame}-{frame + count - 1}", STATUS_COLORS[kind]])
        frame += count
    browser = Browser(tmp_path / "chromium")
    try:
        browser.goto(f"{svc.url}/#/login")
        browser.wait("document.getElementById('login-user')")
        browser.eval(f"localStorage.setItem('paloc.token', '{token}')")
        browser.goto(f"{svc.url}/#/run/{ident}")
        badge = "document.querySelector('#run-status .verdict')"
        assert browser.wait(f"{badge}?.textContent", what="the verdict badge") == "degraded"
        assert browser.eval(f"getComputedStyle({badge}).color") == WARN
        state = browser.eval("document.querySelector('#run-status .state').className")
        assert state == "state succeeded uncertified"  # not the green of a plain success
        coverage = f"{status.count('certified') / len(status) * 100:.1f} %"
        assert coverage in browser.eval("document.getElementById('verdict-coverage').textContent")
        reasons = browser.eval("document.getElementById('verdict-reasons').textContent")
        assert f"certified coverage {coverage}" in reasons
        bands = browser.wait(
            "document.querySelectorAll('#quality-timeline rect').length && Array.from("
            "document.querySelectorAll('#quality-timeline rect')).map((r) => [r.dataset.status,"
            " r.dataset.frames, r.getAttribute('fill')])",
            what="the certification timeline",
        )
        assert sorted(bands) == sorted(expected)
        bridged = browser.eval(
            "(() => { const r = document.querySelector('#quality-timeline "
            "rect[data-status=bridged]'); return [+r.getAttribute('x'), "
            "+r.getAttribute('width')]; })()"
        )
        a, b = BURST
        assert bridged == pytest.approx([1000 * a / len(status), 1000 * (b - a) / len(status)],
                                        abs=1.0)  # fmt: skip
        counts = browser.eval("document.getElementById('quality-counts').textContent")
        assert f"bridged: {status.count('bridged')}" in counts
        shots = os.environ.get("PALOC_WEB_SCREENSHOTS")
        if shots:
            browser.screenshot(Path(shots) / "run-degraded.png")
        browser.goto(f"{svc.url}/#/runs")
        row = "document.querySelector('tr[data-run=\"{}\"]')"
        assert browser.wait(f"{row.format(ident)}?.dataset.verdict") == "degraded"
        assert browser.wait(f"{row.format(clean)}?.dataset.verdict") == "pass"
        assert browser.eval(f"{row.format(clean)}.querySelector('.verdict').textContent") == "pass"
        assert coverage in browser.eval(f"{row.format(ident)}.textContent")
        if shots:
            browser.screenshot(Path(shots) / "runs-verdict.png")
        assert browser.exceptions() == []
    finally:
        browser.close()
