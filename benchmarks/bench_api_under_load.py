"""API latency while a large map is uploaded and validated and a worker computes a run.

    .venv/bin/python benchmarks/bench_api_under_load.py [--gigabytes 1] [--baseline-s 10]

Starts its own API process and one worker (SQLite, local storage in a temporary directory,
the default heartbeat, lease and reaper periods), writes a valid binary PLY map of about
``--gigabytes`` GB (float64 x y z), and uploads it through the real tus path
(``Client.upload``, 256 MiB PATCHes) while the worker computes a run with the paced stand-in
engine (``helpers.service:paced_engine``: a real compute process that heartbeats and reports
progress, without the engine's CPU load). Meanwhile two clients call ``GET /users/me`` and
``POST /tokens`` / ``POST /auth/login`` back to back. Prints p50/p99/max per phase (idle
baseline, transfer, the last PATCH with the server's sha256 pass and validation in its child
process, then the tests' hostile corpus uploaded file by file) and the peak RSS of the API
process and of the validation child, as a Markdown table for docs/deployment.md.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from helpers.service import (  # noqa: E402
    start_service,
    stop_service,
    wait_for,
    write_small_bag,
    write_small_map,
)
from paloc_server.client import Client, ServiceError  # noqa: E402
from paloc_server.core.storage import sha256_file  # noqa: E402

PASSWORD = "load test password"
CHUNK_POINTS = 4_000_000


def write_ply(path: Path, size_bytes: int) -> int:
    """A binary little-endian PLY of float64 x y z with about ``size_bytes`` of points."""
    count = size_bytes // 24
    rng = np.random.default_rng(0)
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        f"element vertex {count}\n"
        "property double x\nproperty double y\nproperty double z\nend_header\n"
    )
    with open(path, "wb") as out:
        out.write(header.encode())
        left = count
        while left:
            n = min(CHUNK_POINTS, left)
            out.write(rng.uniform(-200.0, 200.0, (n, 3)).astype("<f8").tobytes())
            left -= n
    return count


def rss_mib(pid: int, field: str = "VmRSS:") -> float:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith(field):
                return int(line.split()[1]) / 1024
    except (FileNotFoundError, ProcessLookupError):
        pass
    return 0.0


def children(pid: int) -> list[int]:
    found: list[int] = []
    try:
        for task in Path(f"/proc/{pid}/task").iterdir():
            found += [int(p) for p in (task / "children").read_text().split()]
    except FileNotFoundError:
        pass
    return found


class Sampler(threading.Thread):
    """Peak RSS of the API process and of its children (the validation child)."""

    def __init__(self, api_pid: int):
        super().__init__(daemon=True)
        self.api_pid = api_pid
        self.api_peak = 0.0
        self.child_peak = 0.0
        self.stop = threading.Event()

    def run(self) -> None:
        while not self.stop.wait(0.1):
            self.api_peak = max(self.api_peak, rss_mib(self.api_pid))
            for child in children(self.api_pid):
                self.child_peak = max(self.child_peak, rss_mib(child))


class Load(threading.Thread):
    """Calls ``requests`` (name -> callable returning a response) in turn, back to back."""

    def __init__(self, requests: dict, pause_s: float = 0.02):
        super().__init__(daemon=True)
        self.requests = requests
        self.pause_s = pause_s
        self.samples: list[tuple[float, str, float, int]] = []  # (t, name, latency, status)
        self.stop = threading.Event()

    def run(self) -> None:
        while not self.stop.is_set():
            for name, call in self.requests.items():
                t0 = time.perf_counter()
                try:
                    status = call().status_code
                except httpx.HTTPError:
                    status = 0
                self.samples.append((t0, name, time.perf_counter() - t0, status))
                time.sleep(self.pause_s)


def summary(samples: list, name: str, start: float, end: float) -> str:
    values = sorted(lat for t, n, lat, _ in samples if n == name and start <= t < end)
    bad = sum(
        1 for t, n, _, s in samples if n == name and start <= t < end and (s >= 400 or s == 0)
    )
    if not values:
        return "-"
    p99 = values[min(len(values) - 1, int(0.99 * len(values)))]
    text = (
        f"{1e3 * statistics.median(values):.1f} / {1e3 * p99:.1f} / {1e3 * values[-1]:.0f} ms"
        f" (n={len(values)})"
    )
    return text + (f", {bad} errors" if bad else "")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--gigabytes", type=float, default=1.0)
    parser.add_argument("--baseline-s", type=float, default=10.0)
    args = parser.parse_args()
    load_before = Path("/proc/loadavg").read_text().split()[:3]
    with tempfile.TemporaryDirectory(prefix="bench_load_", dir=os.environ.get("TMPDIR")) as tmp:
        root = Path(tmp)
        t0 = time.perf_counter()
        big = root / "survey.ply"
        points = write_ply(big, int(args.gigabytes * 1e9))
        size = big.stat().st_size
        sha = sha256_file(big)
        print(
            f"wrote {big.name}: {size / 1e9:.2f} GB, {points} points in "
            f"{time.perf_counter() - t0:.0f} s",
            file=sys.stderr,
        )
        service, token = start_service(
            root / "svc",
            "sqlite",
            PALOC_ENGINE="helpers.service:paced_engine",
            PALOC_TEST_JOURNAL=str(root / "journal"),
            PALOC_TEST_FRAMES="100000",
            PALOC_TEST_FRAME_S="0.05",
            PALOC_HEARTBEAT_SECONDS="2",
            PALOC_STALE_AFTER_SECONDS="30",
            PALOC_REAPER_SECONDS="5",
        )
        try:
            service.cli("admin", "create-user", "loadtest", "--password", PASSWORD)
            client = Client(service.url, token, timeout=1800)
            seq = client.upload(write_small_bag(root / "s.bag"), "sequence")["resource_id"]
            pmap = client.upload(write_small_map(root / "m.pcd"), "map")["resource_id"]
            service.start_worker()
            run_id = client.create_run(seq, pmap)["id"]
            wait_for(
                lambda: (client.run(run_id)["progress"].get("frames_done") or 0) > 5,
                120,
                what="the run to be computing",
            )
            auth = {"Authorization": f"Bearer {token}"}
            reader = httpx.Client(base_url=service.url, headers=auth, timeout=60)
            writer = httpx.Client(base_url=service.url, headers=auth, timeout=60)
            loads = [
                Load({"GET /users/me": lambda: reader.get("/api/v1/users/me")}),
                Load(
                    {
                        "POST /tokens": lambda: writer.post(
                            "/api/v1/tokens", json={"name": "load", "expires_days": 1}
                        ),
                        "POST /auth/login": lambda: writer.post(
                            "/api/v1/auth/login",
                            json={"username": "loadtest", "password": PASSWORD},
                        ),
                    }
                ),
            ]
            sampler = Sampler(service.api.pid)
            sampler.start()
            for load in loads:
                load.start()
            t_start = time.perf_counter()
            time.sleep(args.baseline_s)
            t_upload = time.perf_counter()
            marks: list[float] = []

            def progress(offset: int, length: int) -> None:
                if offset + 256 * 1024**2 >= length and not marks:
                    marks.append(time.perf_counter())  # the last PATCH starts now

            try:
                status = client.upload(
                    big, "map", sha=sha, chunk_bytes=256 * 1024**2, progress=progress
                )
                outcome = f"complete ({status['state']}), {points} points"
            except ServiceError as error:
                outcome = f"rejected: {error}"
            t_done = time.perf_counter()
            hostile = upload_hostile(client, root / "hostile")
            t_hostile = time.perf_counter()
            time.sleep(2)
            for load in loads:
                load.stop.set()
            for load in loads:
                load.join(30)
            sampler.stop.set()
            sampler.join(5)
            api_hwm = rss_mib(service.api.pid, "VmHWM:")
            run = client.run(run_id)
            client.http.post(f"/api/v1/runs/{run_id}/cancel")
        finally:
            stop_service(service)
    load_after = Path("/proc/loadavg").read_text().split()[:3]
    samples = [s for load in loads for s in load.samples]
    t_last = marks[0] if marks else t_upload
    phases = [
        (f"idle baseline ({t_upload - t_start:.0f} s)", t_start, t_upload),
        (f"upload transfer ({t_last - t_upload:.0f} s)", t_upload, t_last),
        (f"last PATCH: hash + validation ({t_done - t_last:.0f} s)", t_last, t_done),
        (
            f"{hostile['files']} hostile files uploaded ({t_hostile - t_done:.0f} s)",
            t_done,
            t_hostile,
        ),
    ]
    names = ["GET /users/me", "POST /tokens", "POST /auth/login"]
    print(f"map: {size / 1e9:.2f} GB binary PLY (float64 x y z), upload {outcome}")
    print(f"upload create to validated: {t_done - t_upload:.1f} s")
    print(
        f"run during the upload: {run['state']}, attempt {run['attempt']}, "
        f"{run['progress'].get('frames_done')} frames done"
    )
    print(
        f"hostile corpus through the upload path: {hostile['files']} files, "
        f"{hostile['refused']} refused with a one-line reason, {hostile['accepted']} accepted "
        f"({hostile['accepted_kinds']}), "
        f"slowest {hostile['max_s']:.2f} s ({hostile['slowest']}); multi-line or server "
        f"errors: {hostile['bad']}"
    )
    print(f"load average before / after: {' '.join(load_before)} / {' '.join(load_after)}")
    print()
    print("| phase | " + " | ".join(f"`{n}` p50 / p99 / max" for n in names) + " |")
    print("| --- |" + " --- |" * len(names))
    for label, start, end in phases:
        print(f"| {label} | " + " | ".join(summary(samples, n, start, end) for n in names) + " |")
    print()
    print("| process | peak RSS |\n| --- | --- |")
    print(f"| API (uvicorn), VmHWM | {api_hwm:.0f} MiB |")
    print(f"| API, sampled every 0.1 s | {sampler.api_peak:.0f} MiB |")
    print(f"| validation child, sampled every 0.1 s | {sampler.child_peak:.0f} MiB |")


UPLOAD_KIND = {".bag": "sequence", ".mcap": "sequence", ".db3": "sequence", ".pcd": "map",
               ".ply": "map", ".las": "map", ".laz": "map", ".e57": "map", ".tum": "trajectory",
               ".txt": "trajectory", ".csv": "trajectory", ".kitti": "trajectory"}  # fmt: skip


def upload_hostile(client: Client, root: Path) -> dict:
    """Every file of the tests' hostile corpus through the real upload path (tus, then the
    validation child): each must be refused in one line, never a 5xx. Directories (split ROS2
    bags) and pcap files are not single uploads and are left out."""
    from helpers.hostile_files import hostile_files

    out = {"files": 0, "refused": 0, "accepted": 0, "bad": 0, "max_s": 0.0, "slowest": ""}
    accepted: dict[str, int] = {}
    for case in hostile_files(root):
        kind = UPLOAD_KIND.get(case.path.suffix.lower())
        if case.path.is_dir() or kind is None:
            continue
        out["files"] += 1
        t0 = time.perf_counter()
        try:
            client.upload(case.path, kind)
            out["accepted"] += 1
            accepted[kind] = accepted.get(kind, 0) + 1
        except ServiceError as error:
            one_line = "\n" not in str(error).strip() and error.status < 500
            out["refused" if one_line else "bad"] += 1
        seconds = time.perf_counter() - t0
        if seconds > out["max_s"]:
            out["max_s"], out["slowest"] = seconds, case.path.name
    out["accepted_kinds"] = ", ".join(f"{n} {k}" for k, n in sorted(accepted.items())) or "none"
    return out


if __name__ == "__main__":
    main()
