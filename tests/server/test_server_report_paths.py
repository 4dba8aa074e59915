"""A run's ``report`` output (the engine's ``run.json``) as the API serves it: the inputs by
the names they were uploaded as, and no path of the server's storage, data or cache
directories anywhere in it; ROS topics, which look like paths, stay as they are."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from helpers.suites import add_user, ground_truth, publish_run
from paloc_server.app import create_app
from paloc_server.core.config import Settings
from paloc_server.models import Artifact, PriorMap, Run, Sequence


@pytest.fixture
def served(tmp_path: Path) -> Iterator[tuple[TestClient, str, int, Path]]:
    app = create_app(Settings(data_dir=tmp_path / "data"))
    with TestClient(app) as client:
        sessions, storage = app.state.sessionmaker, app.state.storage
        token = add_user(sessions, "maintainer")
        run_id = publish_run(sessions, storage, "maintainer", ground_truth())
        with sessions() as db:
            run = db.get(Run, run_id)
            sequence, prior = db.get(Sequence, run.sequence_id), db.get(PriorMap, run.map_id)
            sequence.storage_key, prior.storage_key = "blobs/ab/abcdef.bag", "blobs/cd/cdef01.pcd"
            sequence.filename, prior.filename = "campus walk.bag", "campus.pcd"
            work = storage.work_dir(run_id, 1)
            document = {
                "status": "failed",
                "bag": str(storage.path(sequence.storage_key)),
                "map": str(storage.root.resolve() / prior.storage_key),
                "input": {
                    "lidar_topic": "/os1_cloud_node/points",
                    "T_imu_lidar_source": f"{storage.root}/blobs/ab/metadata.json",
                },
                "error": f"{work}/out/trajectory.tum.partial: disk full",
                "notes": [f"cache at {tmp_path / 'data'}/map-cache/3f/entry.npz"],
            }
            report = db.query(Artifact).filter_by(run_id=run_id, kind="report").one()
            storage.path(report.storage_key).write_text(json.dumps(document))
            db.commit()
        yield client, token, run_id, tmp_path
    app.state.engine.dispose()


def test_the_report_names_inputs_as_uploaded_and_no_server_path(
    served: tuple[TestClient, str, int, Path],
) -> None:
    client, token, run_id, root = served
    response = client.get(
        f"/api/v1/runs/{run_id}/artifacts/report", headers={"Authorization": f"Bearer {token}"}
    )
    assert response.status_code == 200, response.text
    assert str(root) not in response.text and str(root.resolve()) not in response.text
    report = response.json()
    assert report["bag"] == "campus walk.bag" and report["map"] == "campus.pcd"
    assert report["input"]["T_imu_lidar_source"] == "metadata.json"
    assert report["input"]["lidar_topic"] == "/os1_cloud_node/points"
    assert report["error"] == "trajectory.tum.partial: disk full"
    assert report["notes"] == ["cache at entry.npz"]
    assert "attachment" in response.headers["content-disposition"]
