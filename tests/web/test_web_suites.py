"""A benchmark in the web UI, driven in Chromium: a maintainer creates a suite of two
sequences (one with hidden ground truth) from their runs, submits a file per sequence twice,
reads the leaderboard, re-sorts and filters it, exports it, compares the two submissions
sequence by sequence; a member the hidden run is shared with sees no trace of its poses."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from helpers.browser import Browser
from helpers.service import Service, start_service, stop_service
from helpers.suites import estimate, ground_truth, publish_into_service, tum_text

pytestmark = pytest.mark.browser
ROWS = {"a": ground_truth(t0=100.0), "b": ground_truth(t0=500.0, bend=5.0)}


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Service, str, dict]]:
    service, admin = start_service(tmp_path_factory.mktemp("suites-web") / "svc")
    try:
        yield service, admin, publish_into_service(service, "admin", ROWS)
    finally:
        stop_service(service)


@pytest.fixture(scope="module")
def browser(served, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Browser]:  # type: ignore[no-untyped-def]
    service, token, _ = served
    browser = Browser(tmp_path_factory.mktemp("chromium"))
    try:
        browser.sign_in(service.url, token)
        yield browser
    finally:
        browser.close()


def screenshot(browser: Browser, name: str) -> None:
    """Into ``$PALOC_WEB_SCREENSHOTS`` when it is set (``docs/screenshots`` refreshes them)."""
    where = os.environ.get("PALOC_WEB_SCREENSHOTS")
    if where:
        browser.screenshot(Path(where) / name, full_page=True)


def results(directory: Path, sigma: float) -> list[Path]:
    directory.mkdir(parents=True)
    paths = []
    for seed, (name, rows) in enumerate(ROWS.items()):
        paths.append(directory / f"{name}.tum")
        paths[-1].write_text(tum_text(estimate(rows, sigma, seed=seed)))
    return paths


def column(browser: Browser, index: int) -> list[str]:
    return browser.eval(
        "[...document.querySelectorAll('#leaderboard tbody tr')]"
        f".map((tr) => tr.children[{index}].textContent)"
    )


def submit(browser: Browser, paths: list[Path], label: str, count: int) -> None:
    browser.set_files("#submit-files", paths)
    browser.type("#submit-label", label)
    browser.click("#submit-go")
    browser.wait(
        f"document.querySelectorAll('#leaderboard tbody tr').length === {count}",
        timeout=120,
        what=f"the leaderboard with {label}",
    )


def test_create_submit_leaderboard_compare(served, browser: Browser, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    service, admin, runs = served
    browser.goto(f"{service.url}/#/benchmarks")
    browser.wait("document.querySelector('#main, main')?.dataset.ready === '1'", what="the page")
    browser.wait("document.getElementById('suite-create')")
    browser.type("#suite-name", "hall")
    browser.type("#suite-scale", "0.05")
    browser.click("#suite-add-sequence")
    browser.eval(
        "(() => { const rows = document.querySelectorAll('.suite-seq');"
        " rows[0].querySelector('.suite-seq-name').value = 'a';"
        f" rows[0].querySelector('.suite-seq-run').value = '{runs['a']}';"
        " rows[1].querySelector('.suite-seq-name').value = 'b';"
        f" rows[1].querySelector('.suite-seq-run').value = '{runs['b']}';"
        " rows[1].querySelector('.suite-seq-hidden').checked = true; })()"
    )
    browser.click("#suite-submit")
    browser.wait("location.hash.startsWith('#/benchmark/')", what="the new benchmark's page")
    browser.wait("document.getElementById('suite-formula')", what="the benchmark")
    assert "100 * exp(-ATE / 0.05 m)" in browser.eval(
        "document.getElementById('suite-formula').textContent"
    )
    sequences = browser.eval(
        "[...document.querySelectorAll('#suite-overview tbody tr')].map((tr) => tr.textContent)"
    )
    assert sequences[0].startswith("a") and "hidden" in sequences[1]
    spec = browser.eval("document.getElementById('submit-spec').textContent")
    assert "TUM" in spec and "IMU" in spec and "Alignment: se3" in spec, spec

    submit(browser, results(tmp_path / "good", 0.01), "lio", 1)
    assert "scored" in browser.eval("document.getElementById('banner').textContent")
    submit(browser, results(tmp_path / "noisy", 0.04), "vio", 2)
    assert column(browser, 1) == ["lio", "vio"]  # best score first
    assert browser.eval("document.getElementById('suite-quota').textContent").startswith("2 of 5")
    screenshot(browser, "benchmark.png")
    browser.click("th a[data-sort='ate_rmse']")  # smallest error first: still lio
    browser.wait("document.querySelector('#lb-sort').value === 'ate_rmse'")
    browser.click("th a[data-sort='ate_rmse']")  # again: the other way round
    browser.wait("document.querySelector('#leaderboard tbody td:nth-child(2)')"
                 "?.textContent === 'vio'", what="the reversed order")  # fmt: skip
    browser.type("#lb-label", "li")
    browser.wait("document.querySelectorAll('#leaderboard tbody tr').length === 1")
    assert column(browser, 1) == ["lio"]
    # the export is the API's CSV of the board as shown
    exported = httpx.get(
        f"{service.url}/api/v1/suites/1/leaderboard?format=csv&label=li",
        headers={"Authorization": f"Bearer {admin}"},
    )
    assert exported.text.splitlines()[1].split(",")[1] == "lio"

    browser.eval("document.querySelectorAll('#suite-submissions input[type=checkbox]')"
                 ".forEach((box) => box.click())")  # fmt: skip
    browser.click("#compare-submissions")
    browser.wait("document.querySelector('#submission-compare tbody tr')", what="the comparison")
    rows = browser.eval(
        "[...document.querySelectorAll('#submission-compare tbody tr')]"
        ".map((tr) => tr.children[0].textContent)"
    )
    assert rows == ["a", "b (hidden)", "overall"]
    screenshot(browser, "benchmark-compare.png")
    assert browser.exceptions() == []


def test_a_member_sees_no_trace_of_the_hidden_ground_truth(served, browser: Browser) -> None:  # type: ignore[no-untyped-def]
    service, admin, runs = served
    member = service.create_user("member")
    headers = {"Authorization": f"Bearer {admin}"}
    shared = httpx.post(f"{service.url}/api/v1/runs/{runs['b']}/shares", headers=headers,
                        json={"username": "member"})  # fmt: skip
    assert shared.status_code == 201
    browser.sign_in(service.url, member)
    browser.goto(f"{service.url}/#/run/{runs['b']}")
    browser.wait("document.getElementById('hidden-truth')", what="the hidden-truth notice")
    assert not browser.eval("!!document.querySelector('#plot-top, #downloads, #evaluations')")
    assert browser.eval("document.getElementById('run-log').textContent") == "(not shown)"
    browser.goto(f"{service.url}/#/benchmark/1")
    browser.wait("document.querySelectorAll('#leaderboard tbody tr').length === 2")
    ground_truths = browser.eval(
        "[...document.querySelectorAll('#suite-overview tbody tr td:nth-child(2)')]"
        ".map((td) => td.textContent)"
    )
    assert ground_truths == [f"run #{runs['a']}", "hidden"]
    assert browser.exceptions() == []
