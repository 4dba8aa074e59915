"""A finished-looking run directory for the viewer tests (no engine run needed)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from paloc.core.trajectory import Trajectory
from paloc.engine.outputs import DIAG_COLUMNS
from paloc.io.trajectory_io import write_tum

PARTIAL = range(120, 170)  # a corridor along x: x unconstrained, the factor partial
SKIPPED = range(200, 215)  # map factor dropped
BRIDGED = SKIPPED  # the verdict: odometry and IMU carried the pose there
LOST = range(290, 295)


def _write_pcd(path: Path, points: np.ndarray) -> None:
    import open3d as o3d

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    assert o3d.io.write_point_cloud(str(path), cloud)


def synthetic_map(spacing: float) -> np.ndarray:
    """Ground 40 x 30 m and two long walls along x (the corridor at y = +-2)."""
    g = np.arange(-20, 20, spacing)
    gx, gy = np.meshgrid(g, np.arange(-15, 15, spacing))
    ground = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    wx, wz = np.meshgrid(g, np.arange(0, 4, spacing))
    walls = [np.column_stack([wx.ravel(), np.full(wx.size, y), wz.ravel()]) for y in (-2.5, 2.5)]
    return np.vstack([ground, *walls])


SCAN_EVERY = 10  # frames with a scan in the synthetic run's scans.npz


def _write_scans(path: Path, prior: np.ndarray, pos, quat, every: int) -> None:
    """Every ``every``-th frame's scan: the prior map within 6 m, in that frame's body frame,
    so a scan placed at its pose lies exactly on the map."""
    from scipy.spatial.transform import Rotation

    frames, parts = list(range(0, len(pos), every)), []
    for k in frames:
        near = prior[np.linalg.norm(prior - pos[k], axis=1) < 6.0][:300]
        parts.append(Rotation.from_quat(quat[k]).inv().apply(near - pos[k]).astype(np.float32))
    offsets = np.cumsum([0, *(len(c) for c in parts)])
    np.savez(path, frames=np.array(frames), offsets=offsets, points=np.vstack(parts))


def write_run(
    root: Path,
    n: int = 300,
    spacing: float = 0.5,
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0),
    verdict: bool = True,
) -> Path:
    """A finished-looking run directory: a 10 Hz loop, drifting odometry, partial and skipped
    map-factor frames, covariances, an assembled map with a growing error, and run.json.
    With ``verdict`` (an engine that certifies), each frame has a status: the skipped frames
    bridged, a few at the end lost, the rest certified, and run.json a degraded verdict.
    ``offset`` moves everything (e.g. to UTM coordinates)."""
    run = root / "run"
    run.mkdir(parents=True)
    offset = np.asarray(offset, dtype=float)
    prior = synthetic_map(spacing) + offset
    _write_pcd(root / "prior.pcd", prior)
    t = 100.0 + 0.1 * np.arange(n)
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    pos = np.column_stack([12 * np.cos(a), 8 * np.sin(a), np.full(n, 1.0)]) + offset
    yaw = a + np.pi / 2
    quat = np.column_stack([np.zeros(n), np.zeros(n), np.sin(yaw / 2), np.cos(yaw / 2)])
    write_tum(run / "trajectory.tum", Trajectory(t, pos, quat))
    drift = np.column_stack([0.004 * np.arange(n), np.zeros(n), 0.002 * np.arange(n)])
    write_tum(run / "odometry.tum", Trajectory(t, pos + drift, quat))
    np.save(run / "covariance.npy", np.tile(np.eye(6) * 1e-4, (n, 1, 1)))
    rows = [{"frame": -1, "t": 99.95, "points": 3, "map_mode": "scan_skipped"}]
    for k in range(n):
        row = {
            "frame": k,
            "t": f"{t[k]:.9f}",
            "points": 14000,
            "map_mode": "full",
            "s_x": 0.8,
            "s_y": 1.0,
            "s_z": 0.6,
            "flagged_axes": "",
            "kept_rank": 6,
            "fitness": round(0.9 - 0.001 * k, 4),
            "d_e": 40.0 + (k % 50),
        }
        if k in PARTIAL:
            row.update(map_mode="partial", s_x=0.05, flagged_axes="x", kept_rank=5)
        if k in SKIPPED:
            row = {
                "frame": k,
                "t": f"{t[k]:.9f}",
                "points": 14000,
                "map_mode": "skipped",
                "map_reason": "few inliers",
            }
        if verdict:
            status = "bridged" if k in BRIDGED else "lost" if k in LOST else "certified"
            row.update(status=status, status_reason="" if status == "certified" else "no map")
        rows.append(row)
    with open(run / "diagnostics.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, DIAG_COLUMNS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    _write_scans(run / "scans.npz", prior, pos, quat, every=SCAN_EVERY)
    near = prior[np.linalg.norm(prior[:, :2] - offset[:2], axis=1) < 14][::2]
    offset = 0.3 * (near[:, 0] - near[:, 0].min()) / np.ptp(near[:, 0])  # 0 .. 0.3 m along x
    _write_pcd(run / "map.pcd", near + np.column_stack([np.zeros((len(near), 2)), offset]))
    info: dict = {"status": "finished", "map": str(root / "prior.pcd"), "frames": n}
    if verdict:
        lost = [k for k in LOST if k < n]
        bridged = [k for k in BRIDGED if k < n]
        info["quality"] = {
            "verdict": "degraded",
            "certified_coverage": round(1 - (len(lost) + len(bridged)) / n, 5),
            "frames": {
                "certified": n - len(lost) - len(bridged),
                "bridged": len(bridged),
                "lost": len(lost),
            },
            "longest_gap_s": 1.5,
            "longest_bridged_s": 1.5,
            "longest_lost_s": 0.5,
            "segments": [
                {
                    "status": kind,
                    "frames": [f[0], f[-1]],
                    "t": [t[f[0]], t[f[-1]]],
                    "seconds": 0.1 * len(f),
                    "reason": "no map",
                }
                for kind, f in (("bridged", bridged), ("lost", lost))
                if f
            ],
            "reasons": ["certified coverage below 99.0 %"],
            "thresholds": {"pass_coverage": 0.99, "pass_max_gap_s": 5.0, "degraded_coverage": 0.9},
        }
    (run / "run.json").write_text(json.dumps(info))
    return run


def trajectory_rgb(rec, positions: np.ndarray) -> np.ndarray:
    """The colour of every trajectory segment (pose j to j + 1) in a recording, in pose order:
    from the blocks of steps drawn at its end, which tile the whole trajectory. A drawn segment
    may stand for several pose pairs of one colour (``scene_geometry.merged_lines``); its ends
    are poses, found along ``positions`` (the run's, in order)."""
    visible: dict[str, bool] = {}
    props: dict[str, dict] = {}
    for _, m in rec.messages:
        name = m.get("name", "")
        if not name.startswith("/trajectory/steps_"):
            continue
        if m["type"] == "LineSegmentsMessage":
            props[name], visible[name] = m["props"], m["props"].get("visible", True)
        elif m["type"] == "SetSceneNodeVisibilityMessage":
            visible[name] = m["visible"]
    shown = [name for name in sorted(props) if visible[name]]
    ends = np.vstack(
        [np.frombuffer(rec.buffer(props[n]["points"]), np.float32).reshape(-1, 2, 3) for n in shown]
    )
    rgb = np.vstack(
        [np.frombuffer(rec.buffer(props[n]["colors"]), np.uint8).reshape(-1, 2, 3) for n in shown]
    )[:, 0]
    drawn = np.asarray(positions, np.float64) - np.asarray(positions[0]) + ends[0, 0]
    out = np.zeros((len(drawn) - 1, 3), np.uint8)
    at = 0
    for (start, end), colour in zip(ends, rgb, strict=True):
        assert np.allclose(drawn[at], start, atol=1e-3), f"segment does not start at pose {at}"
        close = np.flatnonzero(np.abs(drawn[at + 1 :] - end).max(axis=1) < 1e-3)
        assert len(close), f"no pose after {at} ends the segment"
        out[at : at + 1 + close[0]] = colour
        at += 1 + close[0]
    assert at == len(drawn) - 1, "the blocks do not reach the last pose"
    return out
