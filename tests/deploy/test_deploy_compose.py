"""The compose file and the image, checked without a docker engine (none runs in CI):
Debian's ``docker-compose`` validates and resolves docker/compose.yaml, and the Dockerfile is
checked to install through scripts/install.sh, so the image gets the same Debian packages and
the same pip install as the README's set-up."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from typing import Any

import pytest
import yaml

from helpers.service import REPO

COMPOSE = REPO / "docker" / "compose.yaml"
DOCKERFILE = REPO / "docker" / "Dockerfile"
INSTALL = REPO / "scripts" / "install.sh"
PACKAGES = REPO / "scripts" / "system-packages.txt"
SERVICES = {"api", "worker", "postgres", "redis"}


def resolved(**env: str) -> dict[str, Any]:
    """``docker-compose config`` output: validated against its schema, variables filled in."""
    binary = shutil.which("docker-compose")
    assert binary, "docker-compose missing: apt-get install docker-compose (scripts/test.sh does)"
    clean = {
        k: v for k, v in os.environ.items() if not k.startswith(("PALOC_", "POSTGRES_", "COMPOSE_"))
    }
    result = subprocess.run(
        [binary, "-f", str(COMPOSE), "config"],
        capture_output=True,
        text=True,
        timeout=60,
        env={**clean, **env},
        cwd=COMPOSE.parent,
    )
    assert result.returncode == 0, result.stderr
    return yaml.safe_load(result.stdout)


@pytest.fixture(scope="module")
def config() -> dict[str, Any]:
    return resolved()


def test_compose_file_is_valid_with_the_expected_services(config: dict[str, Any]) -> None:
    assert set(config["services"]) == SERVICES


def test_every_service_has_a_health_check(config: dict[str, Any]) -> None:
    checks = {name: service["healthcheck"]["test"] for name, service in config["services"].items()}
    assert "pg_isready" in " ".join(checks["postgres"])
    assert checks["redis"] == ["CMD", "redis-cli", "ping"]
    assert "/healthz" in " ".join(checks["api"])
    assert checks["worker"] == ["CMD", "paloc", "worker", "--healthcheck"]


def test_start_order_waits_for_healthy_dependencies(config: dict[str, Any]) -> None:
    services = config["services"]
    assert services["api"]["depends_on"] == {
        "postgres": {"condition": "service_healthy"},
        "redis": {"condition": "service_healthy"},
    }
    assert {name: dep["condition"] for name, dep in services["worker"]["depends_on"].items()} == {
        "postgres": "service_healthy",
        "redis": "service_healthy",
        "api": "service_healthy",
    }


def test_api_and_workers_share_one_image_and_the_artifact_volume(config: dict[str, Any]) -> None:
    api, worker = config["services"]["api"], config["services"]["worker"]
    assert api["image"] == worker["image"] and api["build"] == worker["build"]
    assert api["build"]["dockerfile"] == "docker/Dockerfile"
    for service in (api, worker):
        env = service["environment"]
        assert f"storage:{env['PALOC_STORAGE_ROOT']}:rw" in service["volumes"]
        assert env["PALOC_DATABASE_URL"].startswith("postgresql://")
        assert env["PALOC_DATABASE_URL"].endswith("@postgres:5432/paloc")
        assert env["PALOC_REDIS_URL"] == "redis://redis:6379/0"
    assert api["command"] == ["serve", "--workers", "0"]
    assert worker["command"] == ["worker"]
    assert "storage" in config["volumes"]
    assert worker["stop_signal"] == "SIGTERM"  # hands the run in progress back


def test_configuration_comes_from_the_environment() -> None:
    config = resolved(
        PALOC_WORKERS="5",
        POSTGRES_PASSWORD="s3cret",
        PALOC_LOG_FORMAT="plain",
        PALOC_FORWARDED_ALLOW_IPS="10.0.0.0/8",
        PALOC_PUBLISH="0.0.0.0:9000",
    )
    api, worker = config["services"]["api"], config["services"]["worker"]
    assert worker["deploy"]["replicas"] == 5
    assert ":s3cret@postgres" in api["environment"]["PALOC_DATABASE_URL"]
    assert config["services"]["postgres"]["environment"]["POSTGRES_PASSWORD"] == "s3cret"
    assert worker["environment"]["PALOC_LOG_FORMAT"] == "plain"
    assert api["environment"]["PALOC_FORWARDED_ALLOW_IPS"] == "10.0.0.0/8"
    assert api["ports"] == ["0.0.0.0:9000:8000/tcp"]
    # every image can come from elsewhere (a mirror, or local stand-ins)
    local = resolved(
        PALOC_BASE_IMAGE="local/python:3.11",
        POSTGRES_IMAGE="local/postgres:15",
        REDIS_IMAGE="local/redis:7",
    )["services"]
    assert local["api"]["build"]["args"]["BASE"] == "local/python:3.11"
    assert local["postgres"]["image"] == "local/postgres:15"
    assert local["redis"]["image"] == "local/redis:7"
    assert config["services"]["api"]["build"]["args"]["BASE"] == "python:3.11-slim-bookworm"


def test_broken_compose_file_is_rejected(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """The validation can fail: a misspelled key is an error, not ignored."""
    broken = tmp_path / "compose.yaml"
    broken.write_text(COMPOSE.read_text().replace("healthcheck:", "healtcheck:", 1))
    result = subprocess.run(
        ["docker-compose", "-f", str(broken), "config", "-q"],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,
    )
    assert result.returncode != 0
    assert "healtcheck" in result.stderr


def package_list() -> list[str]:
    return [
        line.strip()
        for line in PACKAGES.read_text().splitlines()
        if line.strip() and not line.startswith("#")
    ]


def test_image_installs_through_the_readme_installer() -> None:
    instructions = [
        line for line in DOCKERFILE.read_text().splitlines() if line and not line.startswith("#")
    ]
    text = "\n".join(instructions).replace("\\\n", " ")  # one line per instruction
    # the public base for users, replaceable by a local one (scripts/docker-local-images.sh)
    assert instructions[:2] == ["ARG BASE=python:3.11-slim-bookworm", "FROM ${BASE}"]
    assert re.search(r"^RUN .*bash scripts/install\.sh", text, re.M)
    assert (
        "COPY scripts/install.sh scripts/system-packages.txt scripts/constraints.txt scripts/"
        in text
    )
    # nothing else installs packages, so the image cannot drift from install.sh
    assert not re.search(r"apt-get install|apt install|pip install|\bconda\b", text)
    assert re.search(r"^USER (?!root|0\b)\w+", text, re.M)
    assert 'ENTRYPOINT ["paloc"]' in text


def test_installer_reads_the_shared_package_list_named_in_the_readme() -> None:
    install = INSTALL.read_text()
    assert "scripts/system-packages.txt" in install
    assert not re.search(r"SYSTEM_PACKAGES=\(", install)  # no second, hard-coded list
    packages = package_list()
    assert packages == ["libusb-1.0-0", "libgomp1", "libegl1", "libgl1", "libx11-6"]
    readme = (REPO / "README.md").read_text()
    setup = readme[readme.index("## Set-up") : readme.index("## Using it")]
    assert all(f"`{pkg}`" in setup for pkg in packages)


def test_installer_installs_the_list(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """install.sh, run with apt stubbed out, asks apt for exactly the listed packages."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    calls = tmp_path / "calls"
    for tool in ("dpkg-query", "apt-get", "sudo"):
        stub = bin_dir / tool
        stub.write_text(
            f'#!/bin/sh\necho "{tool} $*" >> {calls}\n'
            + ("exit 1\n" if tool == "dpkg-query" else "exit 0\n")
        )
        stub.chmod(0o755)
    # stop after the apt step: the venv and pip part is what the suite itself runs on
    script = tmp_path / "scripts" / "install.sh"
    script.parent.mkdir()
    body = INSTALL.read_text().split('PYTHON="${PYTHON:-python3.11}"')[0]
    script.write_text(body)
    shutil.copy(PACKAGES, script.parent / PACKAGES.name)
    env = {"PATH": f"{bin_dir}:{os.environ['PATH']}", "HOME": str(tmp_path)}
    subprocess.run(["bash", str(script)], check=True, env=env, timeout=60)
    installs = [line for line in calls.read_text().splitlines() if " install " in line]
    assert len(installs) == 1
    assert installs[0].split()[-len(package_list()) :] == package_list()
