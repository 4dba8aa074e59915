"""Service benchmark on loopback: a 2 GB resumable upload (throughput and the API's peak
memory) and ``GET /runs/{id}`` latency under 50 concurrent clients.

    .venv/bin/python benchmarks/bench_server.py [--gigabytes 2] [--clients 50] [--requests 40]

Starts its own API process (SQLite, local storage in a temporary directory) and prints a
Markdown table for docs/api.md.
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

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from provenance import Provenance  # noqa: E402

from helpers.service import start_service, stop_service, write_small_bag, write_small_map  # noqa: E402
from paloc_server.client import Client, ServiceError  # noqa: E402


def peak_rss_mib(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def make_file(path: Path, size: int) -> None:
    block = os.urandom(16 * 1024**2)
    with open(path, "wb") as out:
        written = 0
        while written < size:
            chunk = block[: min(len(block), size - written)]
            out.write(chunk)
            written += len(chunk)


def bench_upload(client: Client, api_pid: int, path: Path) -> dict[str, float]:
    size = path.stat().st_size
    from paloc_server.core.storage import sha256_file

    sha = sha256_file(path)
    baseline = peak_rss_mib(api_pid)
    started = time.perf_counter()
    try:  # random bytes are no bag: the upload completes, then validation rejects it
        client.upload(path, "sequence", sha=sha, chunk_bytes=256 * 1024**2)
    except ServiceError as error:
        assert "rejected" in str(error), error
    elapsed = time.perf_counter() - started
    return {
        "bytes": size,
        "seconds": elapsed,
        "mib_s": size / 2**20 / elapsed,
        "rss_before_mib": baseline,
        "rss_peak_mib": peak_rss_mib(api_pid),
    }


def bench_status(
    url: str, token: str, run_id: int, clients: int, requests: int
) -> dict[str, float]:
    latencies: list[float] = []
    lock = threading.Lock()
    barrier = threading.Barrier(clients)

    def one_client() -> None:
        mine = []
        with httpx.Client(
            base_url=url, headers={"Authorization": f"Bearer {token}"}, timeout=60
        ) as http:
            barrier.wait()
            for _ in range(requests):
                t0 = time.perf_counter()
                response = http.get(f"/api/v1/runs/{run_id}")
                mine.append(time.perf_counter() - t0)
                assert response.status_code == 200
        with lock:
            latencies.extend(mine)

    threads = [threading.Thread(target=one_client) for _ in range(clients)]
    started = time.perf_counter()
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    wall = time.perf_counter() - started
    latencies.sort()
    return {
        "requests": len(latencies),
        "p50_ms": 1e3 * statistics.median(latencies),
        "p99_ms": 1e3 * latencies[int(0.99 * (len(latencies) - 1))],
        "throughput_rps": len(latencies) / wall,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--gigabytes", type=float, default=2.0)
    parser.add_argument("--clients", type=int, default=50)
    parser.add_argument("--requests", type=int, default=40)
    args = parser.parse_args()
    measured = Provenance()
    with tempfile.TemporaryDirectory(prefix="bench_server_") as tmp:
        root = Path(tmp)
        service, token = start_service(root / "svc", "sqlite")
        try:
            client = Client(service.url, token, timeout=600)
            big = root / "big.bag"
            make_file(big, int(args.gigabytes * 1e9))
            upload = bench_upload(client, service.api.pid, big)
            big.unlink()
            seq = client.upload(write_small_bag(root / "s.bag"), "sequence")["resource_id"]
            pmap = client.upload(write_small_map(root / "m.pcd"), "map")["resource_id"]
            run_id = client.create_run(seq, pmap)["id"]
            status = bench_status(service.url, token, run_id, args.clients, args.requests)
        finally:
            stop_service(service)
    print(measured.line() + "\n")
    print("| measurement | value |\n| --- | --- |")
    print(f"| upload size | {upload['bytes'] / 1e9:.2f} GB |")
    print(
        f"| upload time (create to validated, incl. server-side sha256) | "
        f"{upload['seconds']:.1f} s |"
    )
    print(f"| upload throughput | {upload['mib_s']:.0f} MiB/s |")
    print(
        f"| API peak RSS before / after the upload | {upload['rss_before_mib']:.0f} / "
        f"{upload['rss_peak_mib']:.0f} MiB |"
    )
    print(
        f"| run status, {args.clients} concurrent clients x {args.requests} requests | "
        f"p50 {status['p50_ms']:.1f} ms, p99 {status['p99_ms']:.1f} ms, "
        f"{status['throughput_rps']:.0f} req/s |"
    )


if __name__ == "__main__":
    main()
