"""Automatic initialisation from many start poses in every simulated scene.

For each scene: poses spread along the whole walking loop (both floors on ``multilevel``),
each with a random yaw; a motionless 360-degree VLP-16 / OS1-32 scan is ray-cast from it and
``initialise`` must find it in the scene's prior map (from the suite's cached simulation)
with no hint but gravity. Success = position error < 10 cm and yaw error < 1 deg.

    .venv/bin/python benchmarks/bench_engine_init.py --poses 10 --out /tmp/bench_engine
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np


def static_scan(scene, T: np.ndarray, elevations_deg, columns: int = 1024) -> np.ndarray:
    el = np.deg2rad(np.asarray(elevations_deg))[:, None]
    az = np.linspace(0, 2 * np.pi, columns, endpoint=False)[None, :]
    d = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el) + 0 * az], -1)
    d = d.reshape(-1, 3)
    hit = scene.raycaster("world").cast(np.tile(T[:3, 3], (len(d), 1)), d @ T[:3, :3].T)
    r = hit["t_hit"]
    ok = np.isfinite(r) & (r > 0.5) & (r < 100.0)
    rng = np.random.default_rng(0)
    return d[ok] * (r[ok] + rng.normal(0, 0.03, ok.sum()))[:, None]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("/tmp/bench_engine"))
    ap.add_argument("--poses", type=int, default=10)
    ap.add_argument("--lidar", default="vlp16")
    ap.add_argument("--scenes", nargs="*", default=["mcr", "corridor", "multilevel", "campus"])
    args = ap.parse_args()
    sys.path.insert(0, str(Path(__file__).parent))
    from bench_engine import simulate

    from paloc.engine.config_loader import load_config
    from paloc.engine.initialization import InitialisationError, initialise
    from paloc.engine.prior_map import PriorMap
    from paloc.io.map_loader import load_map
    from paloc.sim.lidar_models import get_model
    from paloc.sim.scenes import build_scene
    from paloc.sim.walk_path import Path as WalkPath

    cfg = load_config(None, "vlp16")
    elev = get_model(args.lidar).elevations_deg
    rng = np.random.default_rng(11)
    print("| scene | poses | found | refused (ambiguous/degenerate) | wrong | max pos err cm | "
          "max yaw err deg | mean time s |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    for name in args.scenes:
        secs = 40.0 if name == "corridor" else 20.0
        seq = simulate(name, "handheld", args.lidar, secs, 1, args.out)
        scene = build_scene(name)
        path = WalkPath(scene.path)
        prior = PriorMap(load_map(seq / "map.pcd").points, cfg.map_factor.map_voxel)
        ok, refused, wrong, pos_err, yaw_err, times = 0, 0, 0, [], [], []
        for s in rng.uniform(0, path.length, args.poses):
            at = path.at(s)
            yaw = rng.uniform(-np.pi, np.pi)
            T = np.eye(4)
            T[:3, :3] = [[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]]
            T[:3, 3] = [float(at["x"]), float(at["y"]), float(at["z"]) + 1.3]
            scan = static_scan(scene, T, elev)
            t0 = time.perf_counter()
            try:
                res = initialise(prior, scan, cfg.init, np.array([0, 0, 9.81]))
            except InitialisationError as error:
                print(f"  {name} s={s:.1f}: {error}", file=sys.stderr)
                refused += 1
                times.append(time.perf_counter() - t0)
                continue
            times.append(time.perf_counter() - t0)
            e = float(np.linalg.norm(res.T[:3, 3] - T[:3, 3]))
            dy = float(
                np.degrees(abs(np.angle(np.exp(1j * (np.arctan2(res.T[1, 0], res.T[0, 0]) - yaw)))))
            )
            pos_err.append(e)
            yaw_err.append(dy)
            ok += int(e < 0.10 and dy < 1.0)
            wrong += int(not (e < 0.10 and dy < 1.0))
            if not (e < 0.10 and dy < 1.0):
                print(
                    f"  {name} s={s:.1f}: wrong pose, err {e:.2f} m, yaw {dy:.1f} deg",
                    file=sys.stderr,
                )
        print(
            f"| {name} | {args.poses} | {ok} | {refused} | {wrong} | "
            f"{max(pos_err, default=float('nan')) * 100:.1f} | "
            f"{max(yaw_err, default=float('nan')):.2f} | {np.mean(times):.1f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
