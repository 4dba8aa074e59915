"""``paloc submit`` and ``paloc score`` turn every failure into one line and a non-zero exit:
an empty token, an unreachable server, a bad server URL, and ``--wait --timeout``, which
cancels the run it started unless ``--keep-running``."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from helpers.service import (
    PALOC,
    free_port,
    service_env,
    start_service,
    stop_service,
    wait_for,
    write_small_bag,
    write_small_map,
)
from paloc_server.client import Client


@pytest.fixture(scope="module")
def inputs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("cli")
    return write_small_bag(root / "s.bag"), write_small_map(root / "m.pcd")


def paloc(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*PALOC, *args], capture_output=True, text=True, timeout=120)


def assert_one_line_error(result: subprocess.CompletedProcess[str], code: int, words: str) -> None:
    assert result.returncode == code, (result.returncode, result.stderr)
    assert "Traceback" not in result.stderr
    lines = [line for line in result.stderr.splitlines() if line.startswith("error:")]
    assert len(lines) == 1 and words in lines[0], result.stderr


def test_empty_token_and_bad_server_are_one_line(inputs: tuple[Path, Path]) -> None:
    bag, pmap = inputs
    assert_one_line_error(
        paloc("submit", str(bag), "--map", str(pmap), "--token", ""), 2, "--token"
    )
    assert_one_line_error(paloc("score", str(bag), "--run", "1", "--token", " "), 2, "--token")
    assert_one_line_error(
        paloc("submit", str(bag), "--map", str(pmap), "--token", "t", "--server", "ftp://example"),
        2,
        "--server",
    )


def test_unreachable_server_is_one_line(inputs: tuple[Path, Path]) -> None:
    bag, pmap = inputs
    server = f"http://127.0.0.1:{free_port()}"  # nothing listens there
    assert_one_line_error(
        paloc("submit", str(bag), "--map", str(pmap), "--token", "t", "--server", server),
        1,
        "cannot reach",
    )
    assert_one_line_error(
        paloc("score", str(bag), "--run", "1", "--token", "t", "--server", server),
        1,
        "cannot reach",
    )


@pytest.mark.parametrize(
    ("setting", "words"),
    [
        ("input.T_imu_lidar=[[1000,0,0,0],[0,1000,0,0],[0,0,1000,0],[0,0,0,1]]", "orthonormal"),
        ("odometry.bogus=1", "odometry.bogus"),
        ("input.start=9", "input.stop"),
    ],
)
def test_submit_validates_set_before_uploading(
    inputs: tuple[Path, Path], setting: str, words: str
) -> None:
    """Refused before any connection: nothing listens at the server, so an upload attempt
    would say "cannot reach" instead."""
    bag, pmap = inputs
    server = f"http://127.0.0.1:{free_port()}"
    extra = ["--set", "input.stop=3"] if setting.startswith("input.start") else []
    result = paloc(
        "submit", str(bag), "--map", str(pmap), "--token", "t", "--server", server,
        "--set", setting, *extra,
    )  # fmt: skip
    assert_one_line_error(result, 2, words)
    assert "cannot reach" not in result.stderr and "uploading" not in result.stderr


def test_wait_timeout_cancels_the_run_unless_kept(
    inputs: tuple[Path, Path], tmp_path: Path
) -> None:
    bag, pmap = inputs
    service, token = start_service(
        tmp_path / "svc",
        "sqlite",
        PALOC_ENGINE="helpers.service:paced_engine",
        PALOC_TEST_JOURNAL=str(tmp_path / "journal"),
        PALOC_TEST_FRAMES="600",
        PALOC_TEST_FRAME_S="0.1",
    )
    try:
        service.start_worker()
        client = Client(service.url, token)
        common = (
            "submit",
            str(bag),
            "--map",
            str(pmap),
            "--server",
            service.url,
            "--token",
            token,
            "--wait",
            "--timeout",
            "3",
        )
        assert_one_line_error(paloc(*common), 1, "cancelled")
        first = client.get("/runs")[0]
        final = client.wait(first["id"], poll_s=0.2, timeout_s=30)
        assert final["state"] == "cancelled"
        assert_one_line_error(paloc(*common, "--keep-running"), 1, "left running")
        second = client.get("/runs")[0]
        assert second["id"] != first["id"]
        assert client.run(second["id"])["state"] in ("queued", "running")
        assert not client.run(second["id"])["cancel_requested"]
        client.cancel(second["id"])
        wait_for(
            lambda: client.run(second["id"])["state"] == "cancelled",
            30,
            what="the kept run to be cancelled at the end",
        )
    finally:
        stop_service(service)


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["", "--password", "long enough pw"], "username"),
        (["bad name", "--password", "long enough pw"], "username"),
        (["x" * 65], "username"),
        (["alice", "--password", "12345"], "--password"),
        (["alice", "--password", ""], "--password"),
        (["alice", "--role", "root"], "--role"),
    ],
)
def test_admin_create_user_has_the_apis_rules(tmp_path: Path, args: list[str], words: str) -> None:
    env = service_env(tmp_path / "data")
    result = subprocess.run(
        [*PALOC, "admin", "create-user", *args], env=env, capture_output=True, text=True,
        timeout=120,
    )  # fmt: skip
    assert_one_line_error(result, 2, words)
    assert not (tmp_path / "data" / "paloc.db").exists()  # refused before the database


def test_admin_create_user_accepts_what_the_api_accepts(tmp_path: Path) -> None:
    env = service_env(tmp_path / "data")
    result = subprocess.run(
        [*PALOC, "admin", "create-user", "alice.b@lab", "--password", "eight ch"],
        env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip()  # the first token


def test_a_sidecar_extrinsic_printed_to_a_few_decimals_is_made_rigid(tmp_path: Path) -> None:
    import json

    import numpy as np

    from paloc.core.rigid import rigid_problem
    from paloc.engine.config_loader import load_config
    from paloc_server.client import sidecar_overrides

    c, s = np.cos(0.5), np.sin(0.5)
    rounded = np.round([[c, -s, 0, 0.1], [s, c, 0, 0], [0, 0, 1, 0.2], [0, 0, 0, 1]], 4)
    (tmp_path / "metadata.json").write_text(json.dumps({"T_imu_lidar": rounded.tolist()}))
    assert rigid_problem(rounded.tolist()) is not None  # 1e-4 off: not rigid to 1e-6
    overrides = sidecar_overrides(tmp_path / "s.bag")
    T = np.asarray(overrides["input"]["T_imu_lidar"])
    assert rigid_problem(T.tolist()) is None and np.allclose(T, rounded, atol=1e-3)
    load_config(overrides=overrides)  # what the service then accepts
    scaled = (np.eye(4) * [1000, 1000, 1000, 1]).tolist()
    (tmp_path / "metadata.json").write_text(json.dumps({"T_imu_lidar": scaled}))
    assert sidecar_overrides(tmp_path / "s.bag")["input"]["T_imu_lidar"] == scaled  # refused later
