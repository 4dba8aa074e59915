"""Bias of the map factor's registration alone, from the exact pose, on a simulated sequence.

Every ``--step``-th sweep is deskewed three ways: with the exact ground-truth motion (the pose
of each point's own instant), with a constant velocity taken at the sweep start, and with one
taken at the previous sweep start (the old engine's choice). Each is registered against the
prior map starting from the exact pose, and the error of the result is printed: rotation as a
world-frame rotation vector (roll, pitch, yaw about x, y, z) in mrad, position in cm. A
systematic rotation error here leaks gravity into the IMU chain wherever the map cannot observe
the position (docs/engine.md, "What is still weak").

    .venv/bin/python benchmarks/bench_map_factor_bias.py SEQ_DIR --preset vlp16 --step 15
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from paloc.engine.config_loader import load_config
from paloc.engine.deskew import deskew
from paloc.engine.map_factor import MapMatcher
from paloc.engine.prior_map import PriorMap
from paloc.io.bag_reader import SequenceReader
from paloc.io.map_loader import load_map
from paloc.io.trajectory_io import read_tum


def exact_deskew(points_body, stamp, times, t_gt, T_gt, slerp, T_start):
    """Body points at each point's own GT pose, expressed in the GT body frame at ``stamp``."""
    tt = np.clip(stamp + times, t_gt[0], t_gt[-1])
    R = slerp(tt).as_matrix()
    p = np.stack([np.interp(tt, t_gt, T_gt[:, a, 3]) for a in range(3)], axis=1)
    world = np.einsum("nij,nj->ni", R, points_body) + p
    return (world - T_start[:3, 3]) @ T_start[:3, :3]


def _fmt(values: np.ndarray) -> str:
    return " / ".join(f"{x:.2f}" for x in values)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sequence", type=Path, help="a paloc simulate output directory")
    ap.add_argument("--preset", default="vlp16")
    ap.add_argument("--step", type=int, default=15)
    ap.add_argument("--scan-voxel", type=float, default=None)
    ap.add_argument("--map-voxel", type=float, default=None)
    args = ap.parse_args()

    seq = args.sequence
    cfg = load_config(None, args.preset)
    mcfg = cfg.map_factor.model_copy(
        update={k: v for k, v in (("scan_voxel", args.scan_voxel),) if v is not None}
    )
    meta = json.loads((seq / "metadata.json").read_text())
    T_il = np.asarray(meta["T_imu_lidar"], float).reshape(4, 4)
    gt_imu = read_tum(seq / "gt_imu.tum")
    t_gt, T_gt = gt_imu.timestamps, gt_imu.matrices()
    slerp = Slerp(t_gt, Rotation.from_matrix(T_gt[:, :3, :3]))
    prior = PriorMap(load_map(seq / "map.pcd").points, args.map_voxel or mcfg.map_voxel)
    matcher = MapMatcher(prior, mcfg)
    bag = next(p for p in sorted(seq.iterdir()) if p.suffix in (".bag", ".mcap"))
    reader = SequenceReader(bag)
    imu = reader.imu()

    def pose_at(t: float) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = slerp([np.clip(t, t_gt[0], t_gt[-1])]).as_matrix()[0]
        T[:3, 3] = [np.interp(t, t_gt, T_gt[:, a, 3]) for a in range(3)]
        return T

    def body_velocity(t: float, R: np.ndarray) -> np.ndarray:
        return R.T @ (pose_at(t + 0.005)[:3, 3] - pose_at(t - 0.005)[:3, 3]) / 0.01

    errors: dict[str, list[np.ndarray]] = {"exact": [], "cv_start": [], "cv_previous": []}
    for k, scan in enumerate(reader.scans()):
        if k % args.step:
            continue
        pts, times = np.asarray(scan.points, float), np.asarray(scan.times, float)
        rng = np.linalg.norm(pts, axis=1)
        ok = (rng > cfg.input.min_range) & (rng < cfg.input.max_range)
        pts, times = pts[ok], times[ok]
        T0 = pose_at(scan.stamp)
        body = pts @ T_il[:3, :3].T + T_il[:3, 3]
        variants = {
            "exact": exact_deskew(body, scan.stamp, times, t_gt, T_gt, slerp, T0),
            "cv_start": deskew(
                pts,
                times,
                scan.stamp,
                T_il,
                body_velocity(scan.stamp, T0[:3, :3]),
                np.zeros(3),
                imu,
            ),
            "cv_previous": deskew(
                pts,
                times,
                scan.stamp,
                T_il,
                body_velocity(scan.stamp - 0.1, T0[:3, :3]),
                np.zeros(3),
                imu,
            ),
        }
        for name, points in variants.items():
            m = matcher.match(points, T0)
            rot = Rotation.from_matrix(m.T[:3, :3] @ T0[:3, :3].T).as_rotvec() * 1e3
            errors[name].append(np.r_[rot, (m.T[:3, 3] - T0[:3, 3]) * 100])
    reader.close()
    print(f"{seq.name}: {len(errors['exact'])} sweeps, preset {args.preset}")
    print("| deskew | mean roll/pitch/yaw mrad | rms roll/pitch/yaw mrad | mean x/y/z cm |", end="")
    print(" rms x/y/z cm |")
    print("|---|---|---|---|---|")
    for name, rows in errors.items():
        e = np.asarray(rows)
        mean, rms = e.mean(axis=0), np.sqrt((e**2).mean(axis=0))
        print(
            f"| {name} | {_fmt(mean[:3])} | {_fmt(rms[:3])} | {_fmt(mean[3:])} | {_fmt(rms[3:])} |"
        )


if __name__ == "__main__":
    main()
