"""HTTP client for the service (used by ``paloc submit``/``paloc score``, tests, benchmark).

Uploads use tus: the file's sha256 is sent as metadata; an interrupted upload (dropped
connection, restarted API, or a restarted client finding its unfinished upload by sha256)
resumes from the server's offset.
"""

from __future__ import annotations

import base64
import contextlib
import json
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx

from paloc_server.core.storage import sha256_file

TUS = {"Tus-Resumable": "1.0.0"}
RETRYABLE = {423, 500, 502, 503, 504}


class ServiceError(Exception):
    """The service answered with an error; the message carries its ``detail``."""

    def __init__(self, status: int, detail: str):
        self.status = status
        super().__init__(f"HTTP {status}: {detail}")


def _b64(text: str) -> str:
    return base64.b64encode(text.encode()).decode()


def _check(response: httpx.Response) -> httpx.Response:
    if response.status_code >= 400:
        try:
            detail = response.json().get("detail")
        except (json.JSONDecodeError, AttributeError):
            detail = response.text[:200]
        raise ServiceError(response.status_code, str(detail))
    return response


def _file_chunk(path: Path, start: int, end: int, block: int = 1024 * 1024) -> Iterator[bytes]:
    with open(path, "rb") as handle:
        handle.seek(start)
        remaining = end - start
        while remaining > 0:
            data = handle.read(min(block, remaining))
            if not data:
                return
            remaining -= len(data)
            yield data


def sidecar_overrides(bag: Path) -> dict[str, Any]:
    """Engine overrides from a ``metadata.json`` next to the bag (the simulator and some
    dataset tools write the LiDAR-IMU extrinsic there). The server stores the bag alone,
    so the client forwards what the engine would otherwise have read beside it."""
    meta = Path(bag).parent / "metadata.json"
    try:
        data = json.loads(meta.read_text())
    except (OSError, json.JSONDecodeError):
        return {}
    if isinstance(data, dict) and "T_imu_lidar" in data:
        return {"input": {"T_imu_lidar": _snapped(data["T_imu_lidar"])}}
    return {}


def _snapped(matrix: Any) -> Any:
    """A file's extrinsic printed to a few decimals, its rotation made exactly orthonormal
    (the config takes rigid transforms only, to 1e-6); anything further from a rotation (a
    scale, a reflection) is passed on as it is, for the config check to refuse."""
    import numpy as np

    from paloc.core.pose import ROTATION_TOLERANCE
    from paloc.core.rigid import rigid_problem

    if rigid_problem(matrix) is None or rigid_problem(matrix, ROTATION_TOLERANCE) is not None:
        return matrix
    T = np.asarray(matrix, dtype=float)
    u, _, vt = np.linalg.svd(T[:3, :3])
    T[:3, :3], T[3] = u @ vt, [0.0, 0.0, 0.0, 1.0]
    return T.tolist()


class Client:
    def __init__(self, base_url: str, token: str, timeout: float = 120.0):
        self.http = httpx.Client(
            base_url=base_url.rstrip("/"),
            timeout=timeout,
            headers={"Authorization": f"Bearer {token}"},
        )

    @classmethod
    def sign_in(cls, base_url: str, username: str, password: str, timeout: float = 120.0) -> Client:
        """A client with the token of a password sign-in (``POST /auth/login``, as the web UI)."""
        response = httpx.post(
            f"{base_url.rstrip('/')}/api/v1/auth/login",
            json={"username": username, "password": password},
            timeout=timeout,
        )
        return cls(base_url, _check(response).json()["token"], timeout)

    def close(self) -> None:
        self.http.close()

    def get(self, path: str, **kwargs: Any) -> Any:
        return _check(self.http.get(f"/api/v1{path}", **kwargs)).json()

    def post(self, path: str, **kwargs: Any) -> Any:
        return _check(self.http.post(f"/api/v1{path}", **kwargs)).json()

    # -- uploads ---------------------------------------------------------------------------
    def _find_unfinished(self, kind: str, sha: str, length: int) -> str | None:
        for upload in self.get("/uploads"):
            if (
                upload["state"] == "uploading"
                and upload["kind"] == kind
                and upload["expected_sha256"] == sha
                and upload["length"] == length
            ):
                return f"/api/v1/uploads/{upload['id']}"
        return None

    def create_upload(self, path: Path, kind: str, sha: str, name: str = "") -> str:
        meta = f"kind {_b64(kind)},filename {_b64(path.name)},sha256 {_b64(sha)}"
        if name:
            meta += f",name {_b64(name)}"
        response = _check(
            self.http.post(
                "/api/v1/uploads",
                headers={**TUS, "Upload-Length": str(path.stat().st_size), "Upload-Metadata": meta},
            )
        )
        return httpx.URL(response.headers["Location"]).path

    def upload(
        self,
        path: Path,
        kind: str,
        name: str = "",
        chunk_bytes: int = 64 * 1024**2,
        progress: Callable[[int, int], None] | None = None,
        retries: int = 30,
        sha: str | None = None,
    ) -> dict[str, Any]:
        """Upload ``path`` resumably; returns the final upload status (raises if rejected)."""
        path = Path(path)
        sha = sha or sha256_file(path)
        length = path.stat().st_size
        url = self._find_unfinished(kind, sha, length) or self.create_upload(path, kind, sha, name)
        failures = 0
        while True:
            try:
                head = _check(self.http.head(url, headers=TUS))
                offset = int(head.headers["Upload-Offset"])
                if progress:
                    progress(offset, length)
                if offset >= length:
                    break
                end = min(length, offset + chunk_bytes)
                _check(
                    self.http.patch(
                        url,
                        content=_file_chunk(path, offset, end),
                        headers={
                            **TUS,
                            "Upload-Offset": str(offset),
                            "Content-Length": str(end - offset),
                            "Content-Type": "application/offset+octet-stream",
                        },
                    )
                )
                failures = 0
            except (httpx.TransportError, ServiceError) as error:
                if isinstance(error, ServiceError) and error.status not in RETRYABLE:
                    raise
                failures += 1
                if failures > retries:
                    raise
                time.sleep(min(0.2 * 2**failures, 5.0))
        status = _check(self.http.get(url)).json()
        if status["state"] == "rejected":
            raise ServiceError(422, f"{path.name} rejected: {status['reason']}")
        return status

    # -- runs ------------------------------------------------------------------------------
    def create_run(
        self,
        sequence_id: int,
        map_id: int,
        preset: str = "",
        overrides: dict[str, Any] | None = None,
        initial_pose: list[float] | None = None,
    ) -> dict[str, Any]:
        return self.post(
            "/runs",
            json={
                "sequence_id": sequence_id,
                "map_id": map_id,
                "preset": preset,
                "overrides": overrides or {},
                "initial_pose": initial_pose,
            },
        )

    def run(self, run_id: int) -> dict[str, Any]:
        return self.get(f"/runs/{run_id}")

    def wait(
        self,
        run_id: int,
        on_update: Callable[[dict[str, Any]], None] | None = None,
        poll_s: float = 1.0,
        timeout_s: float | None = None,
    ) -> dict[str, Any]:
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        state = "unknown (the server did not answer)"
        while True:
            try:
                run = self.run(run_id)
            except httpx.TransportError:  # a restarting API: keep polling until the deadline
                run = None
            if run is not None:
                state = run["state"]
                if on_update:
                    on_update(run)
                if state in ("succeeded", "failed", "cancelled"):
                    return run
            if deadline is not None and time.monotonic() > deadline:
                raise TimeoutError(f"run {run_id} still {state} after {timeout_s} s")
            time.sleep(poll_s)

    def cancel(self, run_id: int) -> dict[str, Any]:
        return self.post(f"/runs/{run_id}/cancel")

    def download(self, run_id: int, kind: str, target: Path) -> Path:
        with self.http.stream("GET", f"/api/v1/runs/{run_id}/artifacts/{kind}") as response:
            if response.status_code >= 400:
                response.read()
                _check(response)
            target.parent.mkdir(parents=True, exist_ok=True)
            tmp = target.with_name(f".{target.name}.part")
            with open(tmp, "wb") as out:
                for block in response.iter_bytes():
                    out.write(block)
            tmp.replace(target)
        return target

    def evaluate(
        self,
        run_id: int,
        trajectory: Path,
        label: str = "",
        params: dict[str, Any] | None = None,
        map_path: Path | None = None,
    ) -> dict[str, Any]:
        with contextlib.ExitStack() as stack:
            files = {"trajectory": (trajectory.name, stack.enter_context(open(trajectory, "rb")))}
            if map_path is not None:
                files["map"] = (map_path.name, stack.enter_context(open(map_path, "rb")))
            return self.post(
                f"/runs/{run_id}/evaluations",
                files=files,
                data={"label": label, "params": json.dumps(params or {})},
            )
