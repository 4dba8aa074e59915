"""``paloc benchmark submit`` against a real API process: the scores per sequence, and the
exit status a CI job gates on (0 scored, 1 refused, 2 bad input, 4 threshold failed, 5 quota
used up), each failure with its reason in one line on stderr."""

from __future__ import annotations

import subprocess
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from helpers.service import PALOC, REPO, Service, start_service, stop_service
from helpers.suites import estimate, ground_truth, publish_into_service, tum_text

ROWS = {"a": ground_truth(t0=100.0), "b": ground_truth(t0=500.0, bend=5.0)}


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Service, str, str]]:
    root = tmp_path_factory.mktemp("benchmark-cli")
    service, admin = start_service(root / "svc")
    try:
        member = service.create_user("member")
        runs = publish_into_service(service, "admin", ROWS)
        sequences = [
            {"name": "a", "run_id": runs["a"]},
            {"name": "b", "run_id": runs["b"], "hidden": True},
        ]
        created = httpx.post(
            f"{service.url}/api/v1/suites",
            headers={"Authorization": f"Bearer {admin}"},
            json={"name": "hall", "quota_per_day": 3, "sequences": sequences},
        )
        assert created.status_code == 201, created.text
        yield service, admin, member
    finally:
        stop_service(service)


def results(directory: Path, sigma: float, names: tuple[str, ...] = ("a", "b")) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    for seed, name in enumerate(names):
        (directory / f"{name}.tum").write_text(tum_text(estimate(ROWS[name], sigma, seed=seed)))
    return directory


def bench(service: Service, token: str, *args: str) -> subprocess.CompletedProcess[str]:
    command = [*PALOC, "benchmark", "submit", *args, "--server", service.url, "--token", token]
    return subprocess.run(
        command, env=service.env, capture_output=True, text=True, timeout=300, cwd=REPO
    )


def one_error_line(result: subprocess.CompletedProcess[str]) -> str:
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    assert "Traceback" not in result.stderr
    return lines[0]


def test_a_good_submission_prints_its_scores_and_exits_0(served, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    service, _, member = served
    good = results(tmp_path / "good", 0.01)
    done = bench(service, member, "hall", str(good), "--label", "lio", "--wait", "--max-ate", "0.1")
    assert done.returncode == 0, done.stderr
    lines = done.stdout.rstrip().splitlines()
    assert lines[0].startswith("  a: ATE 0.0") and lines[1].startswith("  b (hidden): ATE 0.0")
    assert lines[-1].startswith("submission ") and " to hall v1: score " in lines[-1]


def test_a_failed_threshold_exits_4_with_the_reason(served, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    service, admin, _ = served  # the admin has no quota
    noisy = results(tmp_path / "noisy", 0.2)
    failed = bench(service, admin, "hall", str(noisy), "--wait", "--max-ate", "0.1")
    assert failed.returncode == 4, failed.stderr
    assert "is above --max-ate 0.1 m (worst sequence" in one_error_line(failed)
    low = bench(service, admin, "hall", str(noisy), "--wait", "--min-score", "50")
    assert low.returncode == 4 and "below --min-score 50" in one_error_line(low)


def test_refusals_and_bad_input_exit_1_and_2(served, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    service, admin, _ = served
    partial = results(tmp_path / "partial", 0.01, names=("a",))
    refused = bench(service, admin, "hall", str(partial), "--wait")
    assert refused.returncode == 1
    assert "HTTP 422: submission: missing sequences: b" in one_error_line(refused)
    unknown = bench(service, admin, "nowhere", str(partial))
    assert unknown.returncode == 1 and "no benchmark named 'nowhere'" in one_error_line(unknown)
    empty = tmp_path / "empty"
    empty.mkdir()
    nothing = bench(service, admin, "hall", str(empty))
    assert nothing.returncode == 2 and "no trajectory files" in one_error_line(nothing)
    no_wait = bench(service, admin, "hall", str(partial), "--max-ate", "0.1")
    assert no_wait.returncode == 2 and "thresholds need --wait" in one_error_line(no_wait)


def test_the_quota_refusal_exits_5_with_the_reason(served, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    service, admin, _ = served
    quota_user = service.create_user("busy")
    good = results(tmp_path / "good", 0.01)
    for _ in range(3):
        assert bench(service, quota_user, "hall", str(good)).returncode == 0
    refused = bench(service, quota_user, "hall", str(good), "--wait")
    assert refused.returncode == 5
    assert "quota: 3 submissions per day to benchmark 'hall' are used up" in one_error_line(refused)
