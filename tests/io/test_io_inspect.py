"""``paloc inspect`` on bags and maps: rich text, --json, and one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import open3d as o3d
import pytest
from typer.testing import CliRunner

from helpers.bags import T0_NS, sweep, write_sequence
from paloc.cli import app
from paloc.io.bag_writer import BagWriter

RUNNER = CliRunner()
WIDE = {"COLUMNS": "200", "NO_COLOR": "1"}


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    path = tmp_path_factory.mktemp("inspect") / "velo.bag"
    write_sequence(path, "ros1", layout="velodyne", scans=4)
    return path


@pytest.fixture(scope="module")
def map_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("inspect_map") / "map.pcd"
    pts = np.array([[0.0, 0.0, 0.0], [10.0, 20.0, 3.0], [5.0, np.nan, 1.0], [2.0, 4.0, 6.0]])
    o3d.t.io.write_point_cloud(str(path), o3d.t.geometry.PointCloud(o3d.core.Tensor(pts)))
    return path


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "paloc.cli", *args], capture_output=True, text=True, timeout=120
    )


def test_bag_text(bag):
    result = RUNNER.invoke(app, ["inspect", str(bag)], env=WIDE)
    assert result.exit_code == 0, result.output
    out = result.output
    for text in (
        "/points",
        "sensor_msgs/msg/PointCloud2",
        "/imu",
        "nav_msgs/msg/Odometry",
        "10.00",
        "200.00",
        "time: relative s",
        "ring",
        "4 scans",
        "unorganized",
    ):
        assert text in out, text
    assert "lidar" in out and "imu" in out


def test_bag_json(bag):
    result = RUNNER.invoke(app, ["inspect", str(bag), "--json"])
    assert result.exit_code == 0, result.output
    info = json.loads(result.stdout)
    assert info["kind"] == "bag" and info["format"] == "ros1"
    assert info["lidar_topic"] == "/points" and info["imu_topic"] == "/imu"
    assert info["scan_count"] == 4 and info["imu_count"] == 80
    assert info["time_field"] == "time"
    assert info["start"] == pytest.approx(T0_NS * 1e-9)
    assert [f["name"] for f in info["point_fields"]] == ["x", "y", "z", "intensity", "ring", "time"]
    assert {t["name"]: t["rate_hz"] for t in info["topics"]}["/imu"] == pytest.approx(200)


def test_topic_override_in_json(tmp_path):
    path = tmp_path / "two_mcap"
    write_sequence(path, "mcap", scans=2, extra={"/hesai/points": sweep("hesai", 0)[0]})
    result = RUNNER.invoke(app, ["inspect", str(path), "--json", "--lidar-topic", "/hesai/points"])
    info = json.loads(result.stdout)
    assert info["lidar_topic"] == "/hesai/points"
    assert info["time_convention"] == "timestamp: absolute s"


def test_map_text_and_json(map_file):
    result = RUNNER.invoke(app, ["inspect", str(map_file)], env=WIDE)
    assert result.exit_code == 0, result.output
    assert "3 points" in result.output and "extent max" in result.output
    assert "1 NaN/inf points dropped" in result.output
    info = json.loads(RUNNER.invoke(app, ["inspect", str(map_file), "--json"]).stdout)
    assert info["kind"] == "map" and info["count"] == 3 and info["dropped"] == 1
    assert info["extent_max"] == [10.0, 20.0, 6.0] and info["size"] == [10.0, 20.0, 6.0]


def test_bag_without_lidar_is_shown_with_a_note(tmp_path):
    path = tmp_path / "imu.bag"
    with BagWriter(path) as writer:
        writer.write_imu("/imu", T0_NS, "imu", np.zeros(3), np.zeros(3))
    result = RUNNER.invoke(app, ["inspect", str(path)], env=WIDE)
    assert result.exit_code == 0 and "no sensor_msgs/PointCloud2 topic" in result.output


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda p: p / "missing.bag", "no such file"),
        (lambda p: (p / "junk.bag").write_bytes(b"\x00" * 100) and p / "junk.bag", "not a ros1"),
        (lambda p: (p / "junk.ply").write_bytes(b"hello") and p / "junk.ply", "not a PLY"),
    ],
)
def test_bad_input_one_line_error(tmp_path, make, message):
    path = make(tmp_path)
    result = run_cli("inspect", str(path))
    assert result.returncode != 0
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and str(path.name) in lines[0]


def test_wrong_topic_one_line_error(bag):
    result = run_cli("inspect", str(bag), "--imu-topic", "/imu_wrong")
    assert result.returncode != 0 and "Traceback" not in result.stderr
    line = result.stderr.strip()
    assert "\n" not in line and "/imu_wrong" in line and "/points" in line
