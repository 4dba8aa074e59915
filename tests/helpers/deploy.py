"""The deployment topology as processes on this machine, for the scale-out tests and
``benchmarks/bench_scaleout.py``: ``paloc serve --workers 0`` (the image's API command),
N ``paloc worker`` processes that share only the database URL, the Redis URL and one storage
root (each with its own data directory, as on separate machines), a fresh PostgreSQL database
and a fresh Redis queue name. Builds on ``helpers.service``.
"""

from __future__ import annotations

import subprocess
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from helpers.service import (
    PALOC,
    REDIS_URL,
    REPO,
    Proc,
    Service,
    pg_user,
    service_env,
    stop_service,
)

PG_ADMIN = "host=127.0.0.1 dbname=test user={user}"


@contextmanager
def fresh_database(prefix: str = "paloc_deploy") -> Iterator[str]:
    """A new PostgreSQL database ``<prefix>_<random>``, dropped afterwards; yields its URL."""
    import psycopg

    user, name = pg_user(), f"{prefix}_{uuid.uuid4().hex[:10]}"
    with psycopg.connect(PG_ADMIN.format(user=user), autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"')
    try:
        yield f"postgresql://{user}@127.0.0.1:5432/{name}"
    finally:
        with psycopg.connect(PG_ADMIN.format(user=user), autocommit=True) as conn:
            conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


def start_serve_api(service: Service) -> Proc:
    """The API as the image runs it: ``paloc serve --workers 0`` (on loopback here)."""
    return service.start_api(
        command=[
            *PALOC,
            "serve",
            "--workers",
            "0",
            "--host",
            "127.0.0.1",
            "--port",
            str(service.port),
        ]
    )


class Topology:
    """API + workers against one database, one Redis queue and one shared storage root."""

    def __init__(self, root: Path, database_url: str, **extra: str):
        self.root = root
        self.storage = root / "shared-storage"
        self.storage.mkdir(parents=True, exist_ok=True)
        env = service_env(
            root / "api-data",
            database_url,
            REDIS_URL,
            PALOC_STORAGE_ROOT=str(self.storage),
            **extra,
        )
        self.service = Service(root, env)
        self.url = self.service.url

    @property
    def workers(self) -> list[Proc]:
        return self.service.workers

    def start_api(self) -> Proc:
        return start_serve_api(self.service)

    def start_worker(self, **extra: str) -> Proc:
        """A worker with its own data directory: it shares nothing else with the API."""
        index = len(self.workers)
        env = {
            **self.service.env,
            "PALOC_DATA_DIR": str(self.root / f"worker{index}-data"),
            **extra,
        }
        worker = Proc([*PALOC, "worker"], env, self.root / f"worker{index}.log")
        self.workers.append(worker)
        return worker

    def admin_token(self) -> str:
        return self.service.create_user("admin", "admin")

    def stop(self) -> None:
        stop_service(self.service)  # stops every process, clears the Redis queue keys


@contextmanager
def topology(root: Path, workers: int, **extra: str) -> Iterator[tuple[Topology, str]]:
    """A running topology with ``workers`` workers and an admin token; torn down after."""
    with fresh_database() as database_url:
        topo = Topology(root, database_url, **extra)
        try:
            topo.start_api()
            token = topo.admin_token()
            for _ in range(workers):
                topo.start_worker()
            yield topo, token
        finally:
            topo.stop()


def simulate_mcr(out: Path, seconds: float, *extra: str, timeout: float | None = None) -> Path:
    """``paloc simulate`` of the mcr hall, handheld VLP-16, into ``out`` (a short real job)."""
    subprocess.run(
        [*PALOC, "simulate", "--scene", "mcr", "--platform", "handheld", "--lidar", "vlp16",
         "--seconds", str(seconds), *extra, "--out", str(out)],
        check=True, capture_output=True, timeout=timeout, cwd=REPO,
    )  # fmt: skip
    return out
