"""Real servers for the service tests: uvicorn and ``paloc worker`` processes on loopback,
SQLite or PostgreSQL (a fresh schema per server), SqliteHuey or Redis (a fresh queue name).

Also a stand-in engine for job-runner fault tests (``PALOC_ENGINE=helpers.service:
paced_engine``): a real child process that loads the map, writes a trajectory frame by frame
at a fixed pace, reports progress and honours cancel, so kills can land mid-run.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path

import httpx
import numpy as np

REPO = Path(__file__).resolve().parents[2]
PALOC = [sys.executable, "-m", "paloc_server.cli"]  # the full CLI, service commands included
PG_BASE = "postgresql+psycopg://{user}@127.0.0.1:5432/test"
REDIS_URL = "redis://127.0.0.1:6379/0"


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def pg_user() -> str:
    import psycopg

    for user in ("root", "postgres"):
        try:
            psycopg.connect(f"host=127.0.0.1 dbname=test user={user}", connect_timeout=3).close()
            return user
        except psycopg.OperationalError:
            continue
    raise RuntimeError("PostgreSQL on 127.0.0.1:5432 (database test) is not reachable")


def pg_schema_url() -> tuple[str, str]:
    """A new empty schema; returns (SQLAlchemy URL with search_path, schema name)."""
    import psycopg

    user, schema = pg_user(), f"t_{uuid.uuid4().hex[:12]}"
    with psycopg.connect(f"host=127.0.0.1 dbname=test user={user}", autocommit=True) as conn:
        conn.execute(f'CREATE SCHEMA "{schema}"')
    url = PG_BASE.format(user=user) + f"?options=-csearch_path%3D{schema}"
    return url, schema


def drop_pg_schema(schema: str) -> None:
    import psycopg

    with psycopg.connect(f"host=127.0.0.1 dbname=test user={pg_user()}", autocommit=True) as conn:
        conn.execute(f'DROP SCHEMA IF EXISTS "{schema}" CASCADE')


def service_env(
    data_dir: Path, database_url: str | None = None, redis_url: str | None = None, **extra: str
) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PALOC_")}
    env.update(
        {
            "PALOC_DATA_DIR": str(data_dir),
            "PALOC_QUEUE_NAME": f"q{uuid.uuid4().hex[:10]}",
            "PALOC_HEARTBEAT_SECONDS": "0.5",
            "PALOC_STALE_AFTER_SECONDS": "3",
            "PALOC_REAPER_SECONDS": "0.5",
            "PYTHONPATH": os.pathsep.join([str(REPO / "tests"), env.get("PYTHONPATH", "")]),
        }
    )
    if database_url:
        env["PALOC_DATABASE_URL"] = database_url
    if redis_url:
        env["PALOC_REDIS_URL"] = redis_url
    env.update(extra)
    return env


class Proc:
    """A child process with its output in a log file, stopped by pid only."""

    def __init__(self, args: list[str], env: dict[str, str], log: Path):
        self.log = log
        self._handle = open(log, "ab")  # noqa: SIM115 - lives as long as the process
        self.popen = subprocess.Popen(
            args, env=env, stdout=self._handle, stderr=subprocess.STDOUT, cwd=REPO
        )

    @property
    def pid(self) -> int:
        return self.popen.pid

    def kill9(self) -> None:
        if self.popen.poll() is None:
            os.kill(self.popen.pid, signal.SIGKILL)
        self.popen.wait(10)

    def stop(self) -> None:
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGINT)
            try:
                self.popen.wait(15)
            except subprocess.TimeoutExpired:
                self.kill9()
        self._handle.close()

    def tail(self) -> str:
        return self.log.read_text(errors="replace")[-4000:]


class Service:
    """An API server and any number of workers sharing one environment."""

    def __init__(self, root: Path, env: dict[str, str]):
        self.root = root
        self.env = env
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.api: Proc | None = None
        self.workers: list[Proc] = []

    def start_api(self, timeout: float = 90.0, command: list[str] | None = None) -> Proc:
        """uvicorn on the app factory, or ``command`` (e.g. ``paloc serve --workers 0``)."""
        # the timeout is generous: with the suite on every core beside other jobs, importing the
        # app and migrating a fresh schema has taken more than 30 s; a healthy start returns early
        self.api = Proc(
            command
            or [
                sys.executable,
                "-m",
                "uvicorn",
                "--factory",
                "paloc_server.app:create_app",
                "--host",
                "127.0.0.1",
                "--port",
                str(self.port),
                "--log-level",
                "warning",
            ],
            self.env,
            self.root / "api.log",
        )
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.api.popen.poll() is not None:
                raise RuntimeError(f"API exited:\n{self.api.tail()}")
            try:
                if httpx.get(f"{self.url}/healthz", timeout=1).status_code == 200:
                    return self.api
            except httpx.TransportError:
                time.sleep(0.1)
        log = self.api.tail()
        self.api.kill9()  # not left running behind the failed test
        raise RuntimeError(f"API did not start:\n{log}")

    def start_worker(self) -> Proc:
        worker = Proc([*PALOC, "worker"], self.env, self.root / f"worker{len(self.workers)}.log")
        self.workers.append(worker)
        return worker

    def cli(self, *args: str) -> str:
        result = subprocess.run(
            [*PALOC, *args], env=self.env, capture_output=True, text=True, timeout=120, cwd=REPO
        )
        if result.returncode != 0:
            raise RuntimeError(f"paloc {' '.join(args)} failed: {result.stderr}")
        return result.stdout.strip()

    def create_user(self, name: str, role: str = "member") -> str:
        return self.cli("admin", "create-user", name, "--role", role)

    def stop(self) -> None:
        for proc in [*self.workers, *([self.api] if self.api else [])]:
            proc.stop()


def start_service(root: Path, backend: str = "sqlite", **extra: str) -> tuple[Service, str]:
    """A running API for ``backend`` ("sqlite" or "postgres" = PostgreSQL + Redis) and an
    admin token; call ``stop_service`` afterwards."""
    root.mkdir(parents=True, exist_ok=True)
    database_url = redis_url = None
    if backend == "postgres":
        database_url, schema = pg_schema_url()
        redis_url = REDIS_URL
        extra.setdefault("PALOC_TEST_PG_SCHEMA", schema)
    service = Service(root, service_env(root / "data", database_url, redis_url, **extra))
    service.start_api()
    return service, service.create_user("admin", "admin")


def stop_service(service: Service) -> None:
    service.stop()
    schema = service.env.get("PALOC_TEST_PG_SCHEMA")
    if schema:
        drop_pg_schema(schema)
    if service.env.get("PALOC_REDIS_URL"):
        import redis

        client = redis.Redis.from_url(service.env["PALOC_REDIS_URL"])
        for key in client.scan_iter(f"*{service.env['PALOC_QUEUE_NAME']}*"):
            client.delete(key)


def wait_for(predicate, timeout: float, interval: float = 0.1, what: str = "condition"):  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(interval)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


# -- test data ---------------------------------------------------------------------------------
def write_small_bag(path: Path, scans: int = 5, points: int = 512) -> Path:
    """A ROS1 bag with a few PointCloud2 scans and IMU messages (valid for the reader)."""
    from paloc.io.bag_writer import BagWriter

    dtype = np.dtype(
        [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4"), ("time", "<f4")]
    )
    rng = np.random.default_rng(0)
    with BagWriter(path, "ros1") as writer:
        for i in range(scans):
            cloud = np.zeros(points, dtype)
            for axis in ("x", "y", "z"):
                cloud[axis] = rng.uniform(-5, 5, points)
            cloud["time"] = np.linspace(0, 0.09, points)
            writer.write_pointcloud2("/points", int((1 + 0.1 * i) * 1e9), "lidar", cloud)
            for k in range(10):
                writer.write_imu(
                    "/imu",
                    int((1 + 0.1 * i + 0.01 * k) * 1e9),
                    "imu",
                    np.array([0, 0, 9.81]),
                    np.zeros(3),
                )
    return path


def write_small_map(path: Path, points: int = 2000) -> Path:
    rng = np.random.default_rng(1)
    xyz = rng.uniform(-10, 10, (points, 3)).astype(np.float32)
    header = (
        f"# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
        f"WIDTH {points}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {points}\n"
        f"DATA binary\n"
    )
    path.write_bytes(header.encode() + xyz.tobytes())
    return path


# -- a paced stand-in engine for job-runner tests -----------------------------------------------
def paced_engine(
    bag,
    map_path,
    out_dir,
    config=None,
    initial_pose=None,
    progress=None,  # type: ignore[no-untyped-def]
    cancel=None,
):
    """Loads the map, then emits one pose per ``PALOC_TEST_FRAME_S`` seconds; records each
    start/finish in ``PALOC_TEST_JOURNAL`` so tests can count completed computations."""
    from paloc.io.map_loader import load_map

    frames = int(os.environ.get("PALOC_TEST_FRAMES", "20"))
    pace = float(os.environ.get("PALOC_TEST_FRAME_S", "0.1"))
    journal = Path(os.environ["PALOC_TEST_JOURNAL"])
    with open(journal, "a") as handle:
        handle.write(f"start {os.getpid()}\n")
    starts = journal.read_text().count("start")
    if starts <= int(os.environ.get("PALOC_TEST_CRASHES", "0")):
        os._exit(3)  # a hard crash, as a segfault or OOM kill would look
    if os.environ.get("PALOC_TEST_INPUT_ERROR"):
        from paloc.errors import InputFileError

        raise InputFileError(bag, "stand-in input error")
    if os.environ.get("PALOC_TEST_ENGINE_BUG"):  # what a map of random points once caused
        raise IndexError("boolean index did not match indexed array along axis 0")
    print(f"paced engine: {frames} frames", flush=True)  # the attempt's log
    center = load_map(map_path).points.mean(axis=0)
    out = Path(out_dir)
    lines = []
    for i in range(frames):
        if cancel is not None and cancel():
            raise RuntimeError("cancelled")
        time.sleep(pace)
        x, y, z = center + np.array([0.1 * i, 0.0, 0.0])
        lines.append(f"{1.0 + 0.1 * i:.6f} {x:.6f} {y:.6f} {z:.6f} 0 0 0 1")
        if progress is not None:
            progress(i + 1, frames)
    (out / "trajectory.tum").write_text("\n".join(lines) + "\n")
    (out / "diagnostics.csv").write_text(
        "frame,fitness\n" + "".join(f"{i},1.0\n" for i in range(frames))
    )
    (out / "run.json").write_text(json.dumps({"status": "finished", "frames": frames}))
    with open(journal, "a") as handle:
        handle.write(f"finish {os.getpid()}\n")


# -- the real engine with a solver that keeps failing ------------------------------------------
def solver_failing_engine(bag, map_path, out_dir, config, **kwargs):  # type: ignore[no-untyped-def]
    """``paloc.engine.pipeline.run`` whose solver fails on every update from the 30th on (as
    gtsam fails on an indeterminate system): the run finishes, nothing from there on is
    certified."""
    import gtsam

    from helpers.engine import FlakySmoother
    from paloc.engine.pipeline import run

    FlakySmoother.calls, FlakySmoother.fail_from, FlakySmoother.times = 0, 30, 10**9
    gtsam.IncrementalFixedLagSmoother = FlakySmoother
    return run(bag, map_path, out_dir, config, **kwargs)


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie still answers kill(0); it has finished computing
    try:
        with open(f"/proc/{pid}/stat") as handle:
            return handle.read().split(") ")[1][0] != "Z"
    except FileNotFoundError:
        return False


def journal(service) -> list[str]:  # type: ignore[no-untyped-def]
    path = Path(service.env["PALOC_TEST_JOURNAL"])
    return path.read_text().split("\n")[:-1] if path.exists() else []


def noisy_copy(gt: Path, target: Path, sigma: float) -> Path:
    """A stand-in SLAM estimate: ground truth plus Gaussian position noise."""
    rows = np.loadtxt(gt)
    rows[:, 1:4] += np.random.default_rng(7).normal(0, sigma, (len(rows), 3))
    np.savetxt(target, rows, fmt="%.9f")
    return target


def initial_pose(sequence: Path) -> list[float]:
    meta = json.loads((sequence / "metadata.json").read_text())
    return [v for row in meta["initial_pose"]["T_world_body"] for v in row]


def synthetic_engine(
    bag, map_path, out_dir, config=None, initial_pose=None, progress=None, cancel=None
):  # type: ignore[no-untyped-def]  # noqa: ANN001
    """Copies the run directory ``PALOC_TEST_SYNTHETIC_RUN`` into ``out_dir``."""
    source = Path(os.environ["PALOC_TEST_SYNTHETIC_RUN"])
    for path in source.iterdir():
        shutil.copy(path, Path(out_dir) / path.name)
    if progress is not None:
        frames = json.loads((source / "run.json").read_text())["frames"]
        progress(frames, frames)


def live_synthetic_engine(
    bag, map_path, out_dir, config=None, initial_pose=None, progress=None, cancel=None
):  # type: ignore[no-untyped-def]  # noqa: ANN001
    """``synthetic_engine`` that first tracks the run's frames one by one as the engine does
    (``live.json`` through ``LiveTrajectory``, states from the run's diagnostics), pausing
    after each frame listed in ``PALOC_TEST_HOLD_AT`` until the file ``<PALOC_TEST_GATE>.<k>``
    exists, and before finishing until ``<PALOC_TEST_GATE>.end`` exists."""
    import csv
    from types import SimpleNamespace

    from paloc.engine.live import LiveTrajectory
    from paloc.io.trajectory_io import read_tum

    source = Path(os.environ["PALOC_TEST_SYNTHETIC_RUN"])
    gate = os.environ["PALOC_TEST_GATE"]
    holds = {int(k) for k in os.environ.get("PALOC_TEST_HOLD_AT", "").split(",") if k}
    pace = float(os.environ.get("PALOC_TEST_FRAME_S", "0.01"))
    traj = read_tum(source / "trajectory.tum")
    with open(source / "diagnostics.csv") as handle:
        status = {int(r["frame"]): r["status"] for r in csv.DictReader(handle)}
    live = LiveTrajectory(out_dir, every_s=0.2)
    live.begin(len(traj))
    trust: list = []
    poses = traj.matrices()

    def hold(name: str) -> None:
        while not Path(f"{gate}.{name}").exists():
            if cancel is not None and cancel():
                raise RuntimeError("cancelled")
            time.sleep(0.05)

    for k in range(len(traj)):
        time.sleep(pace)
        state = {"certified": "tracking", "bridged": "bridging"}.get(status.get(k, ""), "lost")
        trust.append(SimpleNamespace(trusted=state == "tracking", state=state))
        live.add(traj.timestamps[k], poses[k], trust)
        if progress is not None:
            progress(k + 1, len(traj))
        if k + 1 in holds:
            live.write(trust)
            hold(str(k + 1))
    live.write(trust, stage="smoothing")
    hold("end")
    live.remove()  # as committing the outputs does
    synthetic_engine(bag, map_path, out_dir, config, initial_pose, None, cancel)
