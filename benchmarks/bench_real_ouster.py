"""Real sweeps in their real map, with the defaults: Ouster's OS1-128 sample (shared/real).

Each of the three sweeps is placed by the automatic start search on its own (no IMU, no
pose given), then registered by the map factor there; then the recording runs end to end
(converted to a bag) as a user would. Prints the fitness, the pose, the map factor's mode
and sigma, the time, and the run's verdict; ``--docs FILE`` writes the table between the
file's ``<!-- real-ouster:start -->`` and ``<!-- real-ouster:end -->`` markers.

    .venv/bin/python benchmarks/bench_real_ouster.py [--docs docs/engine.md]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from paloc.engine.config_loader import load_config
from paloc.engine.initialization import initialise
from paloc.engine.map_factor import MapMatcher
from paloc.engine.pipeline import run
from paloc.engine.prior_map import PriorMap
from paloc.io.map_loader import load_map
from paloc.io.ouster_bag import convert_ouster
from paloc.io.ouster_metadata import OusterMetadata
from paloc.io.ouster_pcap import read_sweeps

REAL = Path(__file__).resolve().parents[1].parent / "shared" / "real" / "ouster-sdk-samples"
PCAP = REAL / "OS-1-128_v2.3.0_1024x10_lb_n3.pcap"
JSON = REAL / "OS-1-128_v2.3.0_1024x10.json"
MAP = REAL / "OS-1-128_v2.3.0_1024x10_lb_n3_map-000.ply"
DOCS_START, DOCS_END = "<!-- real-ouster:start -->", "<!-- real-ouster:end -->"


def measure() -> tuple[list[dict], dict]:
    cfg = load_config(None, "os1-128")
    t0 = time.perf_counter()
    prior = PriorMap(
        load_map(MAP).points, cfg.map_factor.map_voxel, cfg.map_factor.normal_neighbors
    )
    build_s = time.perf_counter() - t0
    matcher = MapMatcher(prior, cfg.map_factor)
    rows = []
    for k, scan in enumerate(read_sweeps(PCAP, OusterMetadata.load(JSON))):
        pts = np.asarray(scan.points, float)
        pts = pts[np.linalg.norm(pts, axis=1) > cfg.input.min_range]
        t0 = time.perf_counter()
        res = initialise(prior, pts, cfg.init)
        search_s = time.perf_counter() - t0
        m = matcher.match(pts, res.T)
        sigma = (
            np.sqrt(np.diag(np.linalg.pinv(m.information)))[3:]
            if m.information is not None
            else None
        )
        rows.append({
            "sweep": k, "points": len(pts), "start_fitness": res.fitness, "start_rmse_m": res.rmse,
            "height_m": res.heights[0], "height_source": res.height_source,
            "xyz_m": m.T[:3, 3].round(3).tolist(), "map_mode": m.mode, "map_fitness": m.fitness,
            "residual_cm": 100 * m.residual,
            "sigma_mm": None if sigma is None else (1000 * sigma).round(1).tolist(),
            "search_s": search_s,
        })  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "real.bag"
        convert_ouster(PCAP, OusterMetadata.load(JSON), bag)
        t0 = time.perf_counter()
        result = run(bag, MAP, Path(tmp) / "run", cfg)
        q = result.run_info["quality"]
        frames = [r for r in result.diagnostics if r.get("frame", -1) >= 0]
        whole = {
            "map": {"points": len(prior), "with_normal": float(prior.has_normal.mean()),
                    "noise_mm": 1000 * prior.noise, "build_s": build_s},
            "run": {"status": result.run_info["status"], "verdict": q["verdict"],
                    "certified": q["frames"]["certified"], "frames": result.frames,
                    "statuses": [r["status"] for r in frames],
                    "reasons": [r["status_reason"] for r in frames if r["status_reason"]],
                    "start_fitness": result.run_info["initialisation"]["fitness"],
                    "seconds": time.perf_counter() - t0},
        }  # fmt: skip
    return rows, whole


def report(rows: list[dict], whole: dict) -> str:
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True, cwd=Path(__file__).parent).stdout.strip()  # fmt: skip
    m, r = whole["map"], whole["run"]
    lines = [
        f"Measured {time.strftime('%Y-%m-%d')} at {commit}, load {os.getloadavg()[0]:.1f}, with "
        "the defaults (`os1-128` preset), no IMU for the searches, no pose given. The map: "
        f"{m['points']} points at 0.1 m, {100 * m['with_normal']:.0f} % with a normal, noise "
        f"{m['noise_mm']:.1f} mm (built in {m['build_s']:.1f} s).",
        "",
        "| sweep | points | start fitness | rmse cm | height m (from) | pose x y z m | "
        "map factor | map fitness | residual cm | sigma x y z mm | search s |",
        "|" + "---|" * 11,
    ]
    for row in rows:
        lines.append(
            f"| {row['sweep']} | {row['points']} | {row['start_fitness']:.3f} | "
            f"{100 * row['start_rmse_m']:.1f} | {row['height_m']:.2f} ({row['height_source']}) | "
            f"{' '.join(f'{v:.3f}' for v in row['xyz_m'])} | {row['map_mode']} | "
            f"{row['map_fitness']:.3f} | {row['residual_cm']:.1f} | "
            f"{' '.join(f'{v:.1f}' for v in row['sigma_mm'] or [])} | {row['search_s']:.1f} |"
        )
    lines += [
        "",
        f"End to end (`paloc convert-ouster`, then `paloc run` with the defaults): {r['status']}, "
        f"start fitness {r['start_fitness']:.3f}, {r['certified']} of {r['frames']} frames "
        f"certified ({', '.join(r['statuses'])}; {'; '.join(r['reasons']) or 'no reasons'}), "
        f"verdict {r['verdict']}, {r['seconds']:.1f} s. Three sweeps are too few for a verdict "
        "of pass; no ground truth exists for them, so this measures fit, not error.",
    ]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--docs", type=Path, default=None)
    args = ap.parse_args()
    if not PCAP.is_file():
        raise SystemExit(f"{REAL}: the real Ouster sample is not there")
    rows, whole = measure()
    print(json.dumps({"sweeps": rows, **whole}, indent=1, default=str))
    text = report(rows, whole)
    print(text)
    if args.docs:
        doc = args.docs.read_text()
        if DOCS_START not in doc:
            raise SystemExit(f"{args.docs}: no {DOCS_START} section")
        pattern = re.compile(re.escape(DOCS_START) + ".*?" + re.escape(DOCS_END), re.S)
        args.docs.write_text(pattern.sub(lambda _: f"{DOCS_START}\n{text}\n{DOCS_END}", doc))


if __name__ == "__main__":
    main()
