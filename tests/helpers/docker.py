"""docker/compose.yaml run by a real docker engine, for ``tests/deploy/test_deploy_docker.py``
(driven by ``scripts/deploy-check.sh``): one compose project with its own name, published
port and volumes, commands through the docker CLI, and a teardown that checks nothing is left.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import subprocess
import time
import uuid
from pathlib import Path

from helpers.service import REPO, free_port

COMPOSE_FILE = REPO / "docker" / "compose.yaml"
LABEL = "com.docker.compose.project"


class DockerError(RuntimeError):
    pass


def docker(*args: str, timeout: float = 120, check: bool = True) -> str:
    """``docker ARGS``; its stdout, or DockerError with the command and its stderr."""
    result = subprocess.run(
        ["docker", *args], capture_output=True, text=True, timeout=timeout, check=False
    )
    if check and result.returncode != 0:
        raise DockerError(f"docker {' '.join(args)}: {result.stderr.strip()[-2000:]}")
    return result.stdout


def engine_reason() -> str | None:
    """Why no docker engine can be used here, or None when one answers."""
    if not shutil.which("docker"):
        return "no docker CLI"
    try:
        docker("info", "--format", "{{.ServerVersion}}", timeout=20)
    except (DockerError, subprocess.TimeoutExpired) as error:
        return f"no docker engine answers ({str(error).splitlines()[-1][:160]})"
    return None


def compose_command() -> list[str]:
    """``docker compose`` (v2) where the plugin exists, else Debian's ``docker-compose``."""
    probe = subprocess.run(["docker", "compose", "version"], capture_output=True, check=False)
    if probe.returncode == 0:
        return ["docker", "compose"]
    if shutil.which("docker-compose"):
        return ["docker-compose"]
    raise DockerError("neither `docker compose` nor docker-compose is installed")


class Compose:
    """One compose project of docker/compose.yaml; ``env`` fills the compose variables."""

    def __init__(self, env: dict[str, str]):
        self.project = f"paloccheck{uuid.uuid4().hex[:8]}"
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        clean = {
            k: v
            for k, v in os.environ.items()
            if not k.startswith(("PALOC_", "POSTGRES_", "COMPOSE_", "REDIS_"))
        }
        self.env = {
            **clean,
            "COMPOSE_PROJECT_NAME": self.project,
            "PALOC_PUBLISH": f"127.0.0.1:{self.port}",
            **env,
        }
        self.command = [*compose_command(), "-f", str(COMPOSE_FILE)]

    def run(self, *args: str, timeout: float = 300) -> str:
        result = subprocess.run(
            [*self.command, *args],
            capture_output=True,
            text=True,
            timeout=timeout,
            env=self.env,
            cwd=COMPOSE_FILE.parent,
            check=False,
        )
        if result.returncode != 0:
            raise DockerError(f"compose {' '.join(args)}: {result.stderr.strip()[-2000:]}")
        return result.stdout

    def up(self, workers: int) -> None:
        # the images are built beforehand (scripts/deploy-check.sh), so nothing builds here
        self.run("up", "-d", "--no-build", "--scale", f"worker={workers}", timeout=600)

    def containers(self, service: str | None = None, every: bool = False) -> list[str]:
        """Container ids of the project (one service's), running ones unless ``every``."""
        args = ["ps", "-q", "--no-trunc", "--filter", f"label={LABEL}={self.project}"]
        if every:
            args.append("-a")
        if service:
            args += ["--filter", f"label=com.docker.compose.service={service}"]
        return docker(*args).split()

    def inspect(self, container: str) -> dict:  # type: ignore[type-arg]
        return json.loads(docker("inspect", container))[0]

    def health(self, container: str) -> str:
        state = self.inspect(container)["State"]
        return state.get("Health", {}).get("Status", state["Status"])

    def wait_healthy(self, services: dict[str, int], timeout: float) -> float:
        """Waits until each service has its number of healthy containers; returns the seconds
        waited, or raises with each container's health."""
        started = time.monotonic()
        while True:
            states = {s: [self.health(c) for c in self.containers(s)] for s in services}
            if all(states[s].count("healthy") >= n for s, n in services.items()):
                return time.monotonic() - started
            if time.monotonic() - started > timeout:
                raise DockerError(f"not healthy after {timeout:.0f} s: {states}")
            time.sleep(1)

    def logs(self, container: str) -> str:
        result = subprocess.run(
            ["docker", "logs", container], capture_output=True, text=True, timeout=60, check=False
        )
        return result.stdout + result.stderr

    def save_logs(self, directory: Path) -> Path:
        """Every container's log (stopped ones too) as ``<service>-<id>.log`` in directory."""
        directory.mkdir(parents=True, exist_ok=True)
        for container in self.containers(every=True):
            service = self.inspect(container)["Config"]["Labels"].get(
                "com.docker.compose.service", "container"
            )
            write_text(directory / f"{service}-{container[:12]}.log", self.logs(container))
        return directory

    def leftovers(self) -> dict[str, list[str]]:
        """The project's containers, networks and volumes that still exist."""
        label = f"label={LABEL}={self.project}"
        return {
            "containers": docker("ps", "-aq", "--filter", label).split(),
            "networks": docker("network", "ls", "-q", "--filter", label).split(),
            "volumes": docker("volume", "ls", "-q", "--filter", label).split(),
        }

    def destroy(self) -> dict[str, list[str]]:
        """``down`` with the volumes; returns what it left, which is then removed too."""
        with contextlib.suppress(DockerError):  # the leftovers say what failed
            self.run("down", "--volumes", "--remove-orphans", "--timeout", "20", timeout=300)
        left = self.leftovers()
        for kind, command in (("containers", "rm -f -v"), ("networks", "network rm")):
            for name in left[kind]:
                docker(*command.split(), name, check=False)
        for name in left["volumes"]:
            docker("volume", "rm", "-f", name, check=False)
        return left


def image_size_mb(image: str) -> float:
    return int(docker("image", "inspect", "--format", "{{.Size}}", image)) / 1e6


def in_image(image: str, *args: str, entrypoint: str | None = None) -> str:
    """``docker run --rm IMAGE ARGS`` (no network needed); its stdout."""
    extra = ["--entrypoint", entrypoint] if entrypoint else []
    return docker("run", "--rm", "--network", "none", *extra, image, *args, timeout=180)


def write_text(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path
