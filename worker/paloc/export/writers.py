"""Resampled ground truth in the formats labs consume: TUM, KITTI (+ times), EuRoC's
ground-truth CSV, a CSV with sigmas and flags, and a ROS1 bag or MCAP with /tf and
nav_msgs/Odometry carrying the covariance (so it replays in RViz and Foxglove).

Every text format opens with ``#`` comment lines stating the frame, the share certified and
each uncertified span: TUM, KITTI and EuRoC readers (ours, evo's) skip comments, so the flag
travels with the file. The CSV has a status column per pose; the bag a ``/paloc/status``
topic (std_msgs/String) at every pose's stamp.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from paloc.export.resample import Resampled
from paloc.io.trajectory_io import write_kitti

FORMATS = ("tum", "kitti", "euroc", "csv", "bag", "mcap")
CSV_COLUMNS = (
    "t", "x", "y", "z", "qx", "qy", "qz", "qw",
    "sigma_x_m", "sigma_y_m", "sigma_z_m", "sigma_rx_rad", "sigma_ry_rad", "sigma_rz_rad",
    "status", "motion",
)  # fmt: skip


def uncertified_spans(result: Resampled) -> list[tuple[float, float, str]]:
    """(first stamp, last stamp, status) of each run of consecutive uncertified poses."""
    t, status = result.trajectory.timestamps, result.status
    bad = status != "certified"
    if not bad.any():
        return []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], bad.astype(int), [0]])))
    spans = []
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        worst = max(status[a:b], key=("unknown", "bridged", "lost").index)
        spans.append((float(t[a]), float(t[b - 1]), str(worst)))
    return spans


def header_lines(result: Resampled, frame: str, source: str) -> list[str]:
    n = len(result.trajectory)
    lines = [
        f"paloc ground truth from {source}: frame {frame}, {n} poses, "
        f"{100 * result.certified_share:.1f} % certified",
    ]
    spans = uncertified_spans(result)
    lines.append(
        f"uncertified spans: {len(spans)}" + (" (t_first t_last status):" if spans else "")
    )
    lines += [f"  {a:.9f} {b:.9f} {s}" for a, b, s in spans]
    if any(result.dropped.values()):
        lines.append(
            f"stamps without a pose: {result.dropped['outside']} outside the run, "
            f"{result.dropped['gap']} inside gaps"
        )
    return lines


def _comment(lines: list[str]) -> str:
    return "".join(f"# {line}\n" for line in lines)


def write_tum(path: Path, result: Resampled, lines: list[str]) -> list[Path]:
    traj = result.trajectory
    data = np.column_stack([traj.timestamps, traj.positions, traj.quaternions])
    with open(path, "w") as fh:
        fh.write(_comment([*lines, "t x y z qx qy qz qw"]))
        np.savetxt(fh, data, fmt=["%.9f"] + ["%.12g"] * 7)
    return [path]


def write_kitti_files(path: Path, result: Resampled, lines: list[str]) -> list[Path]:
    times = path.with_suffix(".times.txt")
    write_kitti(path, result.trajectory, times)
    body = path.read_text()
    path.write_text(_comment(lines) + body)
    return [path, times]


def write_euroc(path: Path, result: Resampled, lines: list[str]) -> list[Path]:
    traj = result.trajectory
    ns = np.round(traj.timestamps * 1e9).astype(np.int64)
    q = traj.quaternions
    with open(path, "w") as fh:
        fh.write(_comment(lines))
        fh.write(
            "#timestamp [ns],p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m],"
            "q_RS_w [],q_RS_x [],q_RS_y [],q_RS_z []\n"
        )
        for stamp, p, qq in zip(ns.tolist(), traj.positions, q, strict=True):
            fh.write(
                f"{stamp},{p[0]:.12g},{p[1]:.12g},{p[2]:.12g},"
                f"{qq[3]:.12g},{qq[0]:.12g},{qq[1]:.12g},{qq[2]:.12g}\n"
            )
    return [path]


def sigmas(result: Resampled) -> np.ndarray:
    """(M, 6): position sigma along the map's x y z (m), rotation sigma about the sensor's own
    axes (rad); NaN without covariances."""
    n = len(result.trajectory)
    if result.covariance is None:
        return np.full((n, 6), np.nan)
    R = result.trajectory.rotation_matrices()
    trans = np.einsum("nij,njk,nlk->nil", R, result.covariance[:, 3:, 3:], R)
    rot = result.covariance[:, :3, :3]
    diag = np.concatenate(
        [np.diagonal(trans, axis1=1, axis2=2), np.diagonal(rot, axis1=1, axis2=2)], axis=1
    )
    return np.sqrt(np.clip(diag, 0, None))


def write_csv(path: Path, result: Resampled, lines: list[str]) -> list[Path]:
    traj, sig = result.trajectory, sigmas(result)
    with open(path, "w", newline="") as fh:
        fh.write(_comment(lines))
        writer = csv.writer(fh)
        writer.writerow(CSV_COLUMNS)
        for i in range(len(traj)):
            writer.writerow(
                [f"{traj.timestamps[i]:.9f}"]
                + [f"{v:.12g}" for v in (*traj.positions[i], *traj.quaternions[i], *sig[i])]
                + [result.status[i], result.motion[i]]
            )
    return [path]


def ros_covariance(result: Resampled) -> np.ndarray:
    """(M, 36) row-major covariances in ROS order [x y z rx ry rz], both along the map's axes
    (the header frame): the body-frame [rot, trans] blocks reordered and rotated."""
    n = len(result.trajectory)
    if result.covariance is None:
        return np.full((n, 36), -1.0)  # ROS: -1 in the first element marks "unknown"
    swap = np.zeros((6, 6))
    swap[:3, 3:] = np.eye(3)
    swap[3:, :3] = np.eye(3)
    R = result.trajectory.rotation_matrices()
    B = np.zeros((n, 6, 6))
    B[:, :3, :3] = R
    B[:, 3:, 3:] = R
    C = B @ (swap @ result.covariance @ swap.T) @ np.transpose(B, (0, 2, 1))
    return C.reshape(n, 36)


def write_bag(path: Path, result: Resampled, frame: str, fmt: str) -> list[Path]:
    """``/paloc/odometry`` (nav_msgs/Odometry), ``/tf`` map -> ``frame`` and
    ``/paloc/status`` at every pose's stamp."""
    from paloc.io.bag_writer import BagWriter

    traj, cov = result.trajectory, ros_covariance(result)
    ns = np.round(traj.timestamps * 1e9).astype(np.int64)
    child = f"{frame}_ground_truth"
    with BagWriter(path, "ros1" if fmt == "bag" else "mcap", overwrite=True) as bag:
        for i, stamp in enumerate(ns.tolist()):
            p, q = traj.positions[i], traj.quaternions[i]
            pose = {
                "position": {"x": p[0], "y": p[1], "z": p[2]},
                "orientation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]},
            }
            bag.write(
                "/paloc/odometry",
                "nav_msgs/msg/Odometry",
                stamp,
                {"child_frame_id": child, "pose": {"pose": pose, "covariance": cov[i]}},
                frame_id="map",
            )
            transform = {
                "header": bag.header(stamp, "map", "/tf"),
                "child_frame_id": child,
                "transform": {
                    "translation": {"x": p[0], "y": p[1], "z": p[2]},
                    "rotation": pose["orientation"],
                },
            }
            bag.write("/tf", "tf2_msgs/msg/TFMessage", stamp, {"transforms": [transform]})
            bag.write(
                "/paloc/status", "std_msgs/msg/String", stamp, {"data": str(result.status[i])}
            )
    return [path]


def write_result(path: Path, result: Resampled, fmt: str, frame: str, source: str) -> list[Path]:
    """Write ``result`` as ``fmt``; returns the files written."""
    lines = header_lines(result, frame, source)
    if fmt == "tum":
        return write_tum(path, result, lines)
    if fmt == "kitti":
        return write_kitti_files(path, result, lines)
    if fmt == "euroc":
        return write_euroc(path, result, lines)
    if fmt == "csv":
        return write_csv(path, result, lines)
    if fmt in ("bag", "mcap"):
        return write_bag(path, result, frame, fmt)
    raise ValueError(f"unknown format {fmt!r}")
