"""Accuracy of the PALoc engine on the simulated suite, against two baselines (Table I style).

For each scene x platform x LiDAR: simulate (cached), run PALoc, then on the same data
  - odometry alone: the front end (KISS-ICP with our deskew), SE(3)-aligned to the GT;
  - map-only ICP: per-frame point-to-plane ICP of the deskewed scan against the prior map, each
    frame started from the previous ICP pose times the odometry increment, no graph;
and print ATE (no alignment for PALoc and ICP, which live in the map frame) and RPE (1 frame).
``--ablations`` adds, on the corridor and a stationary-heavy sequence, DM without degeneracy
handling, without the weakly measured degenerate directions, without ZV/NM/NG, and without the
IMU factor.

    .venv/bin/python benchmarks/bench_engine.py --seconds 30 --out /tmp/bench_engine
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from paloc.core.trajectory import Trajectory
from paloc.engine.config import EngineConfig
from paloc.engine.config_loader import deep_merge, load_config, parse_overrides
from paloc.engine.initialization import DegenerateStartError
from paloc.errors import PalocError
from paloc.eval.alignment import compute_alignment
from paloc.eval.ape import ape
from paloc.eval.rpe import rpe
from paloc.eval.sync import associate
from paloc.io.trajectory_io import read_tum

SCENES = ("mcr", "corridor", "multilevel", "campus")
PLATFORMS = ("handheld", "quadruped")
LIDARS = ("vlp16", "os1-32")
PRESET = {"vlp16": "vlp16", "os1-64": "os1-64", "os1-128": "os1-128", "os1-32": "hesai",
          "hdl32": "hesai", "hesai": "hesai"}  # fmt: skip


def simulate(
    scene: str, platform: str, lidar: str, seconds: float, seed: int, root: Path, still: float = 3.0
) -> Path:
    """Simulated sequence directory (cached by name); ``still``: length of each stop."""
    from paloc.sim.simulate import SimConfig, simulate_sequence

    tag = "" if still == 3.0 else f"-still{int(still)}"
    out = root / "sim" / f"{scene}-{platform}-{lidar}-{int(seconds)}s-{seed}{tag}"
    if not (out / "metadata.json").exists():
        cfg = SimConfig(
            scene=scene,
            platform=platform,
            lidar=lidar,
            seconds=seconds,
            seed=seed,
            stationary_seconds=still,
        )
        simulate_sequence(cfg, out)
    return out


def bag_of(seq: Path) -> Path:
    if (seq / "sequence.bag").exists():
        return seq / "sequence.bag"
    bags = sorted(p for p in seq.iterdir() if p.suffix in (".bag", ".mcap"))
    if not bags:
        raise FileNotFoundError(f"no bag in {seq}")
    return bags[0]


def imu_overrides(seq: Path) -> dict:
    """IMU noise from the simulator's metadata (the calibration a real user would enter)."""
    meta = json.loads((seq / "metadata.json").read_text())
    imu = meta.get("noise", {}).get("imu", {})
    names = {
        "acc_noise": "acc_noise_density",
        "gyr_noise": "gyro_noise_density",
        "acc_bias_walk": "acc_bias_random_walk",
        "gyr_bias_walk": "gyro_bias_random_walk",
    }
    out = {ours: max(float(imu[theirs]), 1e-6) for ours, theirs in names.items() if theirs in imu}
    return {"imu": out} if out else {}


def errors(gt: Trajectory, est: Trajectory, align: str) -> dict:
    assoc = associate(gt, est, max_diff=0.01)
    al = compute_alignment(assoc.ref, assoc.est, align)
    e = al.apply(assoc.est)
    a = ape(assoc.ref, e)
    r = rpe(assoc.ref, e, delta=1, delta_unit="f")
    return {"ate": a.stats["rmse"], "ate_max": a.stats["max"], "rpe": r.stats["rmse"],
            "matched": assoc.n_matched}  # fmt: skip


def map_only_icp(bag: Path, map_path: Path, cfg: EngineConfig, T0: np.ndarray) -> Trajectory:
    """Baseline: per-frame full-prior ICP against the map, chained by odometry, no graph."""
    from paloc.engine.inputs import extrinsic
    from paloc.engine.map_factor import MapMatcher
    from paloc.engine.odometry import KissOdometry
    from paloc.engine.prior_map import PriorMap
    from paloc.io.bag_reader import SequenceReader
    from paloc.io.map_loader import load_map

    reader = SequenceReader(bag, cfg.input.lidar_topic, cfg.input.imu_topic)
    imu = reader.imu() if reader.imu_topic else None
    T_il, _ = extrinsic(cfg, bag)
    prior = PriorMap(load_map(map_path).points, cfg.map_factor.map_voxel)
    mcfg = cfg.map_factor.model_copy(update={"degeneracy": False})
    matcher = MapMatcher(prior, mcfg)
    odo = KissOdometry(cfg.odometry, T_il, cfg.input.min_range, cfg.input.max_range, imu)
    stamps, poses, T, last = [], [], T0, None
    for scan in reader.scans():
        step = odo.step(scan)
        if last is not None:
            T = T @ (np.linalg.inv(last) @ step.T)
        m = matcher.match(step.points, T)
        T = m.T if m.mode != "skipped" else T
        last = step.T
        stamps.append(scan.stamp)
        poses.append(T)
    reader.close()
    return Trajectory.from_matrices(np.asarray(stamps), np.asarray(poses))


def run_paloc(
    seq: Path, cfg: EngineConfig, name: str, initial_pose: np.ndarray | None = None
) -> tuple[Path, dict]:
    from paloc.engine.pipeline import run

    out = seq / "out" / name
    t0 = time.perf_counter()
    result = run(bag_of(seq), seq / "map.pcd", out, cfg, initial_pose=initial_pose)
    return out, {"seconds": time.perf_counter() - t0, **result.run_info}


def ablation_configs(base: dict) -> dict[str, dict]:
    return {
        "PALoc": base,
        "no-degeneracy": {**base, "map_factor": {"degeneracy": False}},
        "no-weak-directions": {**base, "map_factor": {"weak_sigma": 0.0}},
        "no-ZV/NM/NG": {**base, "zupt": {"enabled": False}},
        "no-NG": {**base, "zupt": {"gravity": False}},
        "no-IMU-factor": {**base, "imu": {**base.get("imu", {}), "enabled": False}},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("/tmp/bench_engine"))
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument(
        "--corridor-seconds", type=float, default=40.0, help="long enough to cross the passage"
    )
    ap.add_argument("--seeds", type=int, nargs="*", default=[1], help="one sequence per seed")
    ap.add_argument("--scenes", nargs="*", default=list(SCENES))
    ap.add_argument("--platforms", nargs="*", default=list(PLATFORMS))
    ap.add_argument("--lidars", nargs="*", default=list(LIDARS))
    ap.add_argument(
        "--ablations",
        action="store_true",
        help="only the ablation study: corridor (degenerate) and mcr with 8 s stops (stationary)",
    )
    ap.add_argument("--no-baselines", action="store_true")
    ap.add_argument(
        "--set",
        nargs="*",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="config overrides for every run (JSON values), e.g. odometry.icp_convergence=1e-3",
    )
    args = ap.parse_args()

    if args.ablations:
        ablations(args)
        return
    rows = []
    combos = [(sc, pl, li, sd) for sc in args.scenes for pl in args.platforms
              for li in args.lidars for sd in args.seeds]  # fmt: skip
    for scene, platform, lidar, seed in combos:
        secs = args.corridor_seconds if scene == "corridor" else args.seconds
        seq = simulate(scene, platform, lidar, secs, seed, args.out)
        gt = read_tum(seq / "gt_scans.tum")
        base = deep_merge(imu_overrides(seq), parse_overrides(args.set))
        configs = {"PALoc": base}
        tag = f" seed {seed}" if len(args.seeds) > 1 else ""
        res: dict = {"sequence": f"{scene}/{platform}/{lidar}{tag}"}
        for name, ov in configs.items():
            cfg = load_config(None, PRESET.get(lidar), ov)
            try:
                out, info = run_paloc(seq, cfg, name)
            except DegenerateStartError as error:
                # the whole sequence stays where no scan can place it (inside the passage):
                # refused, as it should be; its tracking is measured from the exact start
                print(f"{seq.name}: {error}; running from the GT start", file=sys.stderr)
                name = f"{name} (GT start)"
                out, info = run_paloc(seq, cfg, name, gt.matrices()[0])
            except PalocError as error:  # a refused initialisation is a result too
                res[name] = {"error": str(error)}
                continue
            est = read_tum(out / "trajectory.tum")
            res[name] = errors(gt, est, "none")
            res[name]["fps"] = info["frames"] / info["timing"]["total_s"]
            res[name]["map_factor"] = info["map_factor"]
            res[name]["init"] = info["initialisation"]["method"]
            res[name]["verdict"] = info["quality"]["verdict"]
            res[name]["coverage"] = info["quality"]["certified_coverage"]
            if name.startswith("PALoc"):
                res["odometry"] = errors(gt, read_tum(out / "odometry.tum"), "se3")
                if not args.no_baselines:
                    T0 = np.asarray(info["initialisation"]["T"])
                    icp = map_only_icp(bag_of(seq), seq / "map.pcd", cfg, T0)
                    res["map-ICP"] = errors(gt, icp, "none")
        rows.append(res)
        print_row(res, flush=True)
    print_table(rows)
    (args.out / "results.json").write_text(json.dumps(rows, indent=2, default=str))


def stationary_errors(gt: Trajectory, est: Trajectory, intervals: list) -> dict:
    """ATE restricted to the stationary intervals, and the spread (jitter) inside each."""
    assoc = associate(gt, est, max_diff=0.01)
    t = assoc.ref.timestamps
    err, jitter = [], []
    for a, b in intervals:
        sel = (t >= a + 0.2) & (t <= b - 0.2)
        if sel.sum() < 2:
            continue
        d = assoc.est.positions[sel] - assoc.ref.positions[sel]
        err.append(np.linalg.norm(d, axis=1))
        jitter.append(np.linalg.norm(d - d.mean(axis=0), axis=1))
    if not err:
        return {}
    e, j = np.concatenate(err), np.concatenate(jitter)
    return {
        "still_ate": float(np.sqrt(np.mean(e**2))),
        "still_jitter": float(np.sqrt(np.mean(j**2))),
    }


def ablations(args) -> None:
    seqs = [
        simulate("corridor", "handheld", "vlp16", args.corridor_seconds, args.seeds[0], args.out),
        simulate("mcr", "handheld", "vlp16", 26.0, args.seeds[0], args.out, still=8.0),
    ]
    rows = []
    for seq in seqs:
        gt = read_tum(seq / "gt_scans.tum")
        meta = json.loads((seq / "metadata.json").read_text())
        res: dict = {"sequence": seq.name}
        for name, ov in ablation_configs(imu_overrides(seq)).items():
            cfg = load_config(None, "vlp16", ov)
            out, info = run_paloc(seq, cfg, name)
            est = read_tum(out / "trajectory.tum")
            res[name] = {
                **errors(gt, est, "none"),
                **stationary_errors(gt, est, meta["stationary_intervals"]),
                "map_factor": info["map_factor"],
            }
            print(seq.name, name, json.dumps(res[name]), file=sys.stderr, flush=True)
        rows.append(res)
    print("| sequence | variant | ATE cm | max cm | RPE cm | still ATE cm | still jitter mm |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        for name, v in r.items():
            if name == "sequence":
                continue
            print(
                f"| {r['sequence']} | {name} | {v['ate'] * 100:.2f} | {v['ate_max'] * 100:.2f} | "
                f"{v['rpe'] * 100:.2f} | {v.get('still_ate', float('nan')) * 100:.2f} | "
                f"{v.get('still_jitter', float('nan')) * 1000:.2f} |"
            )
    (args.out / "ablations.json").write_text(json.dumps(rows, indent=2, default=str))


def _methods(rows: list[dict]) -> list[str]:
    names: list[str] = []
    for r in rows:
        for k in r:
            if k != "sequence" and k not in names:
                names.append(k)
    return names


def print_row(res: dict, flush: bool = False) -> None:
    parts = [res["sequence"]]
    for k, v in res.items():
        if k != "sequence" and "error" in v:
            parts.append(f"{k}: failed: {v['error']}")
        elif k != "sequence":
            verdict = f" {v['verdict']} {100 * v['coverage']:.1f} %" if "verdict" in v else ""
            parts.append(f"{k}: ATE {v['ate'] * 100:.2f} cm RPE {v['rpe'] * 100:.2f} cm{verdict}")
    print(" | ".join(parts), file=sys.stderr, flush=flush)


def print_table(rows: list[dict]) -> None:
    methods = _methods(rows)
    head = "| sequence | " + " | ".join(f"{m} ATE | {m} RPE" for m in methods) + " |"
    print(head)
    print("|" + "---|" * (1 + 2 * len(methods)))
    for r in rows:
        cells = []
        for m in methods:
            v = r.get(m)
            if v is None or "error" in v:
                cells += ["failed" if v else "-", "-"]
            else:
                cells += [f"{v['ate'] * 100:.2f}", f"{v['rpe'] * 100:.2f}"]
        print(f"| {r['sequence']} | " + " | ".join(cells) + " |")
    print("\nATE/RPE in cm (RMSE). PALoc and map-ICP: no alignment; odometry: SE(3)-aligned.")


if __name__ == "__main__":
    main()
