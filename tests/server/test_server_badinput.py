"""Bad requests get a 4xx with a JSON ``detail``, never a 500: malformed JSON, wrong
types, unknown or out-of-range ids, unknown presets and overrides, unknown endpoints, and a
bounded schemathesis run over the whole OpenAPI document."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import httpx
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sqlalchemy.orm import Session

from helpers.service import (
    Service,
    start_service,
    stop_service,
    write_small_bag,
    write_small_map,
)
from helpers.suites import estimate, ground_truth, publish_into_service, tum_text
from paloc_server.client import Client
from paloc_server.core.config import Settings


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    root = tmp_path_factory.mktemp("badinput")
    svc, token = start_service(root, "sqlite")
    svc.token = token  # type: ignore[attr-defined]
    client = Client(svc.url, token)
    svc.seq = client.upload(write_small_bag(root / "s.bag"), "sequence")["resource_id"]  # type: ignore[attr-defined]
    svc.map = client.upload(write_small_map(root / "m.pcd"), "map")["resource_id"]  # type: ignore[attr-defined]
    yield svc
    stop_service(svc)


@pytest.fixture
def http(service: Service):  # type: ignore[no-untyped-def]
    with httpx.Client(
        base_url=service.url, headers={"Authorization": f"Bearer {service.token}"}
    ) as client:  # type: ignore[attr-defined]
        yield client


def assert_json_4xx(response: httpx.Response, status: int | None = None) -> dict:
    assert 400 <= response.status_code < 500, (response.status_code, response.text)
    if status is not None:
        assert response.status_code == status, response.text
    body = response.json()
    assert body["detail"]
    return body


def test_malformed_json(http: httpx.Client) -> None:
    response = http.post(
        "/api/v1/runs", content=b'{"sequence_id": 1,', headers={"Content-Type": "application/json"}
    )
    assert_json_4xx(response, 422)
    assert_json_4xx(http.post("/api/v1/runs", json=["not", "an", "object"]), 422)
    assert_json_4xx(http.post("/api/v1/runs", json={"sequence_id": "x", "map_id": 1}), 422)
    assert_json_4xx(http.post("/api/v1/auth/login", content=b"\xff\xfe"), 422)


def test_unknown_and_out_of_range_ids(http: httpx.Client) -> None:
    for path in (
        "/runs/999999",
        "/sequences/999999",
        "/maps/999999",
        "/evaluations/999999",
        "/uploads/doesnotexist",
        "/runs/999999/logs",
        "/runs/999999/evaluations",
        "/sequences/999999/leaderboard",
        "/runs/999999/artifacts/trajectory_tum",
    ):
        assert_json_4xx(http.get(f"/api/v1{path}"), 404)
    for path in ("/runs/0", "/runs/-1", f"/runs/{2**40}", "/runs/abc", "/sequences/1e3"):
        assert_json_4xx(http.get(f"/api/v1{path}"), 422)
    assert_json_4xx(http.post("/api/v1/runs/999999/cancel"), 404)
    assert_json_4xx(http.delete("/api/v1/tokens/999999"), 404)
    assert_json_4xx(http.get("/api/v1/no/such/endpoint"), 404)


def test_run_requests_are_validated_before_queueing(service: Service, http: httpx.Client) -> None:
    seq, pmap = service.seq, service.map  # type: ignore[attr-defined]
    body = assert_json_4xx(
        http.post(
            "/api/v1/runs", json={"sequence_id": seq, "map_id": pmap, "preset": "no-such-lidar"}
        ),
        422,
    )
    assert "preset" in body["detail"]
    body = assert_json_4xx(
        http.post(
            "/api/v1/runs",
            json={"sequence_id": seq, "map_id": pmap, "overrides": {"odometry": {"bogus": 1}}},
        ),
        422,
    )
    assert "odometry" in body["detail"]
    assert_json_4xx(
        http.post(
            "/api/v1/runs",
            json={"sequence_id": seq, "map_id": pmap, "initial_pose": [0, 0, 0, 0, 0, 0, 1, 0]},
        ),
        422,
    )
    assert_json_4xx(http.post("/api/v1/runs", json={"sequence_id": seq, "map_id": 999999}), 404)
    assert http.get("/api/v1/runs").json() == []  # nothing was queued


SCALED = [[1000.0, 0, 0, 0.1], [0, 1000.0, 0, 0], [0, 0, 1000.0, 0], [0, 0, 0, 1]]


@pytest.mark.parametrize(
    ("overrides", "field", "why"),
    [
        ({"input": {"T_imu_lidar": SCALED}}, "input.T_imu_lidar", "orthonormal"),
        ({"input": {"T_imu_lidar": [[0.0] * 4] * 4}}, "input.T_imu_lidar", "all zero"),
        ({"input": {"start": 30.0, "stop": 10.0}}, "input.stop", "input.start"),
        ({"init": {"yaw_steps": 10**6}}, "init.yaw_steps", "360"),
        ({"init": {"grid_step": 0.001}}, "init.grid_step", "0.25"),
        ({"odometry": {"icp_max_iterations": 10**9}}, "odometry.icp_max_iterations", "1000"),
    ],
)
def test_run_config_is_validated_completely_at_creation(
    service: Service, http: httpx.Client, overrides: dict, field: str, why: str
) -> None:
    body = assert_json_4xx(
        http.post(
            "/api/v1/runs",
            json={"sequence_id": service.seq, "map_id": service.map, "overrides": overrides},
        ),
        422,
    )  # type: ignore[attr-defined]
    assert body["detail"].startswith(field) and why in body["detail"], body
    assert http.get("/api/v1/runs").json() == []


@pytest.mark.parametrize(
    ("method", "path", "body", "field"),
    [
        ("post", "/runs", {"initial_pos": [0, 0, 0, 0, 0, 0, 1]}, "initial_pos"),
        ("post", "/runs", {"overides": {"odometry": {"voxel_size": 0.3}}}, "overides"),
        ("post", "/auth/login", {"username": "a", "password": "b", "otp": "1"}, "otp"),
        ("post", "/tokens", {"name": "x", "expires": 3}, "expires"),
        ("post", "/users", {"username": "someone", "password": "p" * 12, "admin": True}, "admin"),
        ("post", "/runs/1/shares", {"username": "x", "write": True}, "write"),
        ("post", "/suites", {"name": "s", "sequences": [], "quota": 1}, "quota"),
        ("post", "/suites/1/submissions/uploads", {"uploads": ["x"], "lable": "a"}, "lable"),
    ],
)
def test_unknown_fields_are_refused_everywhere(
    service: Service, http: httpx.Client, method: str, path: str, body: dict, field: str
) -> None:
    if path == "/runs":
        body = {"sequence_id": service.seq, "map_id": service.map, **body}  # type: ignore[attr-defined]
    response = http.request(method.upper(), f"/api/v1{path}", json=body)
    detail = assert_json_4xx(response, 422)["detail"]
    assert field in str(detail), detail
    assert http.get("/api/v1/runs").json() == []


def post_raw(http: httpx.Client, path: str, text: str) -> httpx.Response:
    """JSON text as sent, e.g. with ``Infinity``, which Python's json module accepts."""
    return http.post(path, content=text.encode(), headers={"Content-Type": "application/json"})


def test_non_finite_numbers_are_refused_naming_the_field(
    service: Service, http: httpx.Client
) -> None:
    ids = f'"sequence_id": {service.seq}, "map_id": {service.map}'  # type: ignore[attr-defined]
    for overrides, field in (
        ('{"odometry": {"voxel_size": Infinity}}', "odometry.voxel_size"),
        ('{"map_factor": {"map_voxel": NaN}}', "map_factor.map_voxel"),
        ('{"num_threads": -1}', "num_threads"),
    ):
        body = assert_json_4xx(
            post_raw(http, "/api/v1/runs", f'{{{ids}, "overrides": {overrides}}}'), 422
        )
        assert body["detail"].startswith(field), body
    body = assert_json_4xx(
        post_raw(http, "/api/v1/runs", f'{{{ids}, "initial_pose": [0, 0, NaN, 0, 0, 0, 1]}}'), 422
    )
    assert "initial_pose" in body["detail"]
    assert http.get("/api/v1/runs").json() == []


def test_presets_are_catalogue_names_not_paths(service: Service, http: httpx.Client) -> None:
    presets = http.get("/api/v1/presets").json()
    assert "vlp16" in presets
    for preset in ("../../../docker/compose", "/etc/hostname", "..", "vlp16.yaml"):
        body = assert_json_4xx(
            http.post(
                "/api/v1/runs",
                json={"sequence_id": service.seq, "map_id": service.map, "preset": preset},
            ),
            422,
        )  # type: ignore[attr-defined]
        assert "preset" in body["detail"] and "services" not in body["detail"]
    assert http.get("/api/v1/runs").json() == []


@pytest.mark.parametrize(
    ("pose", "why"),
    [
        ([0, 0, 0, 0, 0, 0, 0], "unit quaternion"),
        ([0, 0, 0, 0, 0, 0, 2], "unit quaternion"),
        ([0.0] * 16, "last row"),
        ([1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1], "not a rotation"),  # singular
        ([-1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1], "not a rotation"),  # a reflection
        ([1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 5], "16"),
    ],
)
def test_initial_poses_that_cannot_work_are_refused(
    service: Service, http: httpx.Client, pose: list[float], why: str
) -> None:
    body = assert_json_4xx(
        http.post(
            "/api/v1/runs",
            json={"sequence_id": service.seq, "map_id": service.map, "initial_pose": pose},
        ),
        422,
    )  # type: ignore[attr-defined]
    assert "initial_pose" in body["detail"] and why in body["detail"], body


def test_ids_are_strictly_integers(service: Service, http: httpx.Client) -> None:
    for bad in (True, "1", 1.0, 1.5):
        response = http.post("/api/v1/runs", json={"sequence_id": bad, "map_id": service.map})  # type: ignore[attr-defined]
        body = assert_json_4xx(response, 422)
        assert "sequence_id" in body["detail"]
    assert http.get("/api/v1/runs").json() == []


def test_evaluation_params_are_in_range(
    service: Service, http: httpx.Client, tmp_path: Path
) -> None:
    run = http.post(
        "/api/v1/runs",
        json={
            "sequence_id": service.seq,  # type: ignore[attr-defined]
            "map_id": service.map,
        },
    ).json()  # type: ignore[attr-defined]
    try:
        for params, field in (
            ('{"map_voxel": 1e-9}', "params.map_voxel"),
            ('{"align": "posyaw"}', "params.align"),
            ('{"rpe_delta": Infinity}', "params.rpe_delta"),
            ('{"n_align": true}', "params.n_align"),
            ('{"bogus": 1}', "params.bogus"),
        ):
            response = http.post(
                f"/api/v1/runs/{run['id']}/evaluations",
                files={"trajectory": ("est.tum", b"1.0 0 0 0 0 0 0 1\n")},
                data={"params": params},
            )
            assert assert_json_4xx(response, 422)["detail"].startswith(field), response.text
    finally:
        http.post(f"/api/v1/runs/{run['id']}/cancel")


def test_evaluation_needs_ground_truth(
    service: Service, http: httpx.Client, tmp_path: Path
) -> None:
    run = http.post(
        "/api/v1/runs",
        json={
            "sequence_id": service.seq,  # type: ignore[attr-defined]
            "map_id": service.map,
        },
    ).json()  # type: ignore[attr-defined]
    tum = tmp_path / "est.tum"
    tum.write_text("1.0 0 0 0 0 0 0 1\n")
    response = http.post(
        f"/api/v1/runs/{run['id']}/evaluations", files={"trajectory": ("est.tum", tum.read_bytes())}
    )
    assert_json_4xx(response, 409)
    response = http.post(
        f"/api/v1/runs/{run['id']}/evaluations",
        files={"trajectory": ("est.tum", tum.read_bytes())},
        data={"params": "{not json"},
    )
    assert_json_4xx(response, 422)
    assert_json_4xx(http.post(f"/api/v1/runs/{run['id']}/evaluations"), 422)
    http.post(f"/api/v1/runs/{run['id']}/cancel")


def _pcd(xyz: np.ndarray, points: int | None = None) -> bytes:
    n = len(xyz) if points is None else points
    header = (
        "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
        f"WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA binary\n"
    )
    return header.encode() + np.asarray(xyz, np.float32).tobytes()


GOOD_XYZ = np.random.default_rng(1).uniform(-10, 10, (2000, 3))
TRUTH = ground_truth()


@pytest.fixture(scope="module")
def truth_run(service: Service) -> int:
    """A succeeded run with a ground truth, of the uploaded sequence and map (the stand-ins
    ``publish_run`` made, without files, are removed)."""
    from paloc_server.core.db import make_engine
    from paloc_server.models import PriorMap, Run
    from paloc_server.models import Sequence as SequenceRow

    run_id = publish_into_service(service, "admin", {"gt": TRUTH})["gt"]
    settings = Settings(data_dir=Path(service.env["PALOC_DATA_DIR"]))
    engine = make_engine(settings)
    try:
        with Session(engine) as db:
            run = db.get(Run, run_id)
            assert run is not None
            stand_ins = db.get(SequenceRow, run.sequence_id), db.get(PriorMap, run.map_id)
            run.sequence_id, run.map_id = service.seq, service.map  # type: ignore[attr-defined]
            db.flush()
            for row in stand_ins:
                db.delete(row)
            db.commit()
    finally:
        engine.dispose()
    return run_id


def post_map(http: httpx.Client, run_id: int, body: bytes, name: str = "est.pcd"):  # type: ignore[no-untyped-def]
    return http.post(
        f"/api/v1/runs/{run_id}/evaluations",
        files={
            "trajectory": ("est.tum", tum_text(estimate(TRUTH, 0.01)).encode()),
            "map": (name, body),
        },
        timeout=120,
    )


def test_unknown_form_fields_are_refused(http: httpx.Client, truth_run: int) -> None:
    trajectory = ("est.tum", tum_text(estimate(TRUTH, 0.01)).encode())
    response = http.post(
        f"/api/v1/runs/{truth_run}/evaluations",
        files={"trajectory": trajectory},
        data={"parms": '{"align": "none"}'},
    )
    assert "parms" in assert_json_4xx(response, 422)["detail"]
    response = http.post(
        "/api/v1/suites/1/submissions", files={"files": trajectory}, data={"lable": "x"}
    )
    assert "lable" in assert_json_4xx(response, 422)["detail"]
    fine = http.post(
        f"/api/v1/runs/{truth_run}/evaluations",
        files={"trajectory": trajectory},
        data={"params": '{"align": "se3"}', "label": "ok"},
    )
    assert fine.status_code == 201, fine.text


def test_a_map_evaluation_scores_a_good_map(http: httpx.Client, truth_run: int) -> None:
    response = post_map(http, truth_run, _pcd(GOOD_XYZ))
    assert response.status_code == 201, response.text
    assert response.json()["report"]["map_evaluation"]


@pytest.mark.parametrize(
    ("body", "why"),
    [
        (_pcd(np.vstack([GOOD_XYZ, [[1e9, 0.0, 0.0]]])), "from the origin"),  # open3d overflow
        (_pcd(np.vstack([GOOD_XYZ, [[0.0, -3e7, 0.0]]])), "from the origin"),
        (_pcd(np.full((50, 3), np.nan)), "finite"),
        (_pcd(np.full((50, 3), np.inf)), "finite"),
        (_pcd(np.array([[np.nan, 0, 0], [np.inf, 1, 1], [-np.inf, 2, 2]])), "finite"),
        (_pcd(np.zeros((0, 3))), ""),
        (b"", ""),
        (_pcd(GOOD_XYZ)[: len(_pcd(GOOD_XYZ)) // 2], ""),  # truncated binary data
        (_pcd(GOOD_XYZ)[:60], ""),  # truncated header
        (b"\x00\xff" * 300, ""),
    ],
)
def test_hostile_evaluation_maps_are_a_4xx_with_a_reason(
    http: httpx.Client, truth_run: int, body: bytes, why: str
) -> None:
    detail = assert_json_4xx(post_map(http, truth_run, body))["detail"]
    assert isinstance(detail, str) and "\n" not in detail and why in detail, detail
    assert "Traceback" not in detail and "/tmp" not in detail


@settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck))
@given(
    coordinates=st.lists(
        st.tuples(*[st.floats(width=32, allow_nan=True, allow_infinity=True)] * 3),
        min_size=0,
        max_size=40,
    ),
    declared=st.one_of(st.none(), st.integers(0, 100)),
    cut=st.one_of(st.none(), st.integers(0, 400)),
)
def test_fuzzed_evaluation_maps_never_give_a_server_error(
    http: httpx.Client,
    truth_run: int,
    coordinates: list[tuple[float, float, float]],
    declared: int | None,
    cut: int | None,
) -> None:
    """Arbitrary float32 coordinates (NaN, inf, huge, subnormal), a point count that lies,
    and truncation at any byte: a 201 or a 4xx, never a 500."""
    body = _pcd(np.array(coordinates, dtype=np.float32).reshape(-1, 3), declared)
    if cut is not None:
        body = body[:cut]
    response = post_map(http, truth_run, body)
    assert response.status_code < 500, (response.status_code, response.text)


def test_compare_needs_two_runs(http: httpx.Client) -> None:
    assert_json_4xx(http.get("/api/v1/runs/compare", params={"ids": [1]}), 422)
    assert_json_4xx(http.get("/api/v1/runs/compare", params={"ids": [999998, 999999]}), 404)


def test_schemathesis_finds_no_server_error(service: Service, tmp_path: Path) -> None:
    """Property-based requests against every operation; fails on any 5xx response.

    Left out: the two routes that would revoke the fuzzer's own token (tested in
    test_server_auth), and ``/readyz``, whose 503 without a worker is its answer (tested in
    test_jobs_supervision).
    """
    # (the fixture uploaded a sequence and a map, so id 1 exists for the id-taking routes)
    # the event stream runs until the client leaves; its `timeout` parameter bounds it here
    (tmp_path / "schemathesis.toml").write_text(
        '[[operations]]\ninclude-path = "/api/v1/runs/events"\n'
        'parameters = { "query.timeout" = 1 }\n'
    )
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "schemathesis.cli",
            "run",
            f"{service.url}/openapi.json",
            "--checks",
            "not_a_server_error",
            "--max-examples",
            "10",
            "--workers",
            "1",
            "--generation-deterministic",
            "--request-timeout",
            "20",
            "--generation-with-security-parameters",
            "false",
            "--exclude-path-regex",
            r"(/tokens/\{token_id\}|/users/\{ident\}/tokens|/readyz)$",
            "-H",
            f"Authorization: Bearer {service.token}",
        ],  # type: ignore[attr-defined]
        capture_output=True,
        text=True,
        timeout=600,
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stdout[-6000:] + result.stderr[-2000:]
    assert "Authentication failed" not in result.stdout  # every operation was really reached
    selected = re.search(r"Operations:\s+(\d+) selected / (\d+) total", result.stdout)
    assert selected and int(selected[2]) - int(selected[1]) == 4, result.stdout[:2000]
