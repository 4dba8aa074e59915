"""Robustness of the ground truth on procedural worlds the engine was not tuned on.

For each seed: ``paloc simulate --world procedural --seed N`` (a new world, route, sensor and
noise per seed), then the engine end to end with the automatic start and the IMU calibration
a user would enter (the simulator's noise densities), then the trajectory against the exact
ground truth with no alignment. One row per sequence: finished / partial / crashed, ATE on
certified frames and on all frames, max error, certified coverage, the verdict, flagged
segments, the start's error, frames/s. The summary checks what ground truth must hold:
no crash, no wrong start (a start more than 10 cm off never accepted), no silent failure (no
certified frame with an error above 10 cm), ATE <= 3 cm on certified frames, coverage >= 99 %.

Seeds: the held-out seeds (``--seeds``, default 0-39) are only measured, never looked at
while tuning; the engine's defaults were tuned on ``--tuning`` seeds (1000-1009). Bags are
deleted after each run unless ``--keep`` (a 120 s Ouster bag is several GB). A sequence
takes 5-15 min on 2 cores, so the rows file is resumed: seeds already in it are skipped (each row
names the commit it was measured at).

    .venv/bin/python benchmarks/bench_robustness.py --out /tmp/robustness [--seeds 0 1 2]

``--docs docs/engine.md`` writes the table and the summary between the file's
``<!-- robustness:start -->`` and ``<!-- robustness:end -->`` markers.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import time
import traceback
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

HELD_OUT = list(range(40))
TUNING = list(range(1000, 1010))
# The second held-out set, drawn before the defaults for real surfaces were tuned and never
# looked at while tuning: 30 procedural worlds carried at a height drawn per seed, and 10
# scanned worlds whose surfaces are real (the Ouster sample's map, shared/real), each with a
# sensor, platform, carrier height and length drawn per seed. Tuned on instead: the fixed
# scenes at seeds 11-12, scanned seeds 1-3 and the three real sweeps.
HELD_OUT_2 = [f"p{s}" for s in range(3000, 3030)] + [f"s{s}" for s in range(100, 110)]
# The third held-out set, drawn after the real-surface defaults landed and before anything was
# tuned against it: wider draws than the second (cruise speed, range noise, dropout, IMU rate,
# a car moved since the survey, carriers up to 2.4 m on the scanned street).
HELD_OUT_3 = [f"q{s}" for s in range(4000, 4020)] + [f"t{s}" for s in range(200, 220)]
REAL_MAP = (Path(__file__).resolve().parents[1].parent / "shared" / "real" / "ouster-sdk-samples"
            / "OS-1-128_v2.3.0_1024x10_lb_n3_map-000.ply")  # fmt: skip
SCANNED_LIDARS = ("vlp16", "hdl32", "hesai", "os1-32", "os1-64", "os1-128")
PRESET = {"vlp16": "vlp16", "os1-64": "os1-64", "os1-128": "os1-128", "os1-32": "hesai",
          "hdl32": "hesai", "hesai": "hesai"}  # fmt: skip
WRONG_START = 0.10  # m
SILENT = 0.10  # m


def world_args(seed: int | str) -> list[str]:
    """``paloc simulate`` arguments of a case: an int is a procedural seed as it draws
    itself; "pN" procedural seed N carried at a height drawn from N (0.3-1.8 m: a
    quadruped to a backpack mast under the worlds' 2.0 m doors); "sN" a scanned world on the
    real map with a sensor, platform, carrier height and length drawn from N."""
    if isinstance(seed, int):
        return ["--world", "procedural", "--seed", str(seed)]
    n = int(seed[1:])
    if seed[0] in "qt":
        return widened_args(seed[0], n)
    rng = np.random.default_rng([n, 30])
    if seed[0] == "p":
        height = round(float(rng.uniform(0.3, 1.8)), 2)
        return ["--world", "procedural", "--seed", str(n), "--carrier-height", str(height)]
    platform = str(rng.choice(["handheld", "quadruped"]))
    height = rng.uniform(1.0, 2.5) if platform == "handheld" else rng.uniform(0.3, 0.7)
    return ["--world", "scanned", "--scan-map", str(REAL_MAP), "--seed", str(n),
            "--lidar", str(rng.choice(SCANNED_LIDARS)), "--platform", platform,
            "--carrier-height", f"{height:.2f}",
            "--seconds", str(int(rng.integers(40, 91)))]  # fmt: skip


def widened_args(kind: str, n: int) -> list[str]:
    """Held-out-3: "qN" the procedural world of seed N, "tN" a scanned street, each with the
    carrier height, cruise speed, range noise, dropout and IMU rate drawn from N (and for the
    street a car moved since the survey in half of the seeds)."""
    rng = np.random.default_rng([n, 31])
    sensor = ["--speed", f"{rng.uniform(0.4, 2.5):.2f}",
              "--range-noise", f"{rng.uniform(0.005, 0.04):.3f}",
              "--dropout", f"{rng.uniform(0.0, 0.25):.2f}",
              "--imu-rate", str(rng.choice([200, 250, 320, 400]))]  # fmt: skip
    if kind == "q":
        height = rng.uniform(0.3, 1.8)
        return ["--world", "procedural", "--seed", str(n), "--carrier-height", f"{height:.2f}",
                *sensor]  # fmt: skip
    platform = str(rng.choice(["handheld", "quadruped"]))
    height = rng.uniform(0.9, 2.4) if platform == "handheld" else rng.uniform(0.25, 0.8)
    moved = ["--moved-object"] if rng.random() < 0.5 else []
    return ["--world", "scanned", "--scan-map", str(REAL_MAP), "--seed", str(n),
            "--lidar", str(rng.choice(SCANNED_LIDARS)), "--platform", platform,
            "--carrier-height", f"{height:.2f}", "--seconds", str(int(rng.integers(40, 121))),
            *sensor, *moved]  # fmt: skip


def simulate(seed: int | str, root: Path) -> Path:
    """The sequence of ``seed`` (cached while its bag exists)."""
    out = root / f"seed-{seed}"
    if (out / "metadata.json").exists() and any(out.glob("sequence*")):
        return out
    shutil.rmtree(out, ignore_errors=True)
    cmd = [sys.executable, "-m", "paloc.cli", "simulate", *world_args(seed), "--out", str(out)]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return out


def imu_calibration(meta: dict) -> dict:
    imu = meta["noise"]["imu"]
    return {
        "acc_noise": max(imu["acc_noise_density"], 1e-6),
        "gyr_noise": max(imu["gyro_noise_density"], 1e-6),
        "acc_bias_walk": max(imu["acc_bias_random_walk"], 1e-6),
        "gyr_bias_walk": max(imu["gyro_bias_random_walk"], 1e-6),
    }


def world_summary(meta: dict) -> dict:
    w = meta.get("world", {})
    motion = w.get("motion", {})
    people = w.get("people") or {}
    return {
        "lidar": meta["lidar"]["name"],
        "platform": meta["platform"],
        "seconds": round(meta["end_stamp"] - meta["start_stamp"]),
        "map_points": meta["map"]["points"],
        "pillar_hall": w.get("pillar_grid_hall") is not None,
        "featureless_corridor": w.get("long_featureless_corridor") is not None,
        "platforms": len(w.get("platforms") or []),
        "people": people.get("count", 0) if isinstance(people, dict) else len(people),
        "changed_share": (w.get("changes") or {}).get("changed_surface_share"),
        "starts_moving": bool(motion.get("starts_in_motion", False)),
        "max_yaw_rate_deg_s": motion.get("max_yaw_rate_deg_s"),
        "imu_grade": (w.get("drawn") or {}).get("imu_grade"),
    }


def evaluate(seq: Path, out: Path) -> dict:
    """Run the engine on one sequence and score it against the exact ground truth."""
    from paloc.engine.config_loader import load_config
    from paloc.engine.pipeline import run
    from paloc.errors import PalocError
    from paloc.io.trajectory_io import read_tum

    meta = json.loads((seq / "metadata.json").read_text())
    row = {"seed": seq.name.removeprefix("seed-"), **world_summary(meta)}
    if isinstance(row["seed"], str) and row["seed"].isdigit():
        row["seed"] = int(row["seed"])
    cfg = load_config(None, PRESET.get(meta["lidar"]["name"]), {"imu": imu_calibration(meta)})
    bag = seq / meta["files"].get("bag_ros1", "sequence.bag")
    t0 = time.perf_counter()
    try:
        result = run(bag, seq / "map.pcd", out, cfg)
    except PalocError as error:  # refused with a reason: no trajectory, no silent failure
        row.update(outcome="refused", error=str(error), seconds_run=time.perf_counter() - t0)
        return row
    except Exception as error:  # noqa: BLE001 - a crash is a result of this benchmark
        row.update(
            outcome="crashed",
            error=f"{type(error).__name__}: {error}",
            traceback=traceback.format_exc(),
            seconds_run=time.perf_counter() - t0,
        )
        return row
    wall = time.perf_counter() - t0
    info = result.run_info
    gt = read_tum(seq / "gt_scans.tum")
    index = {round(float(t), 4): i for i, t in enumerate(gt.timestamps)}
    rows = [r for r in result.diagnostics if r.get("frame", -1) >= 0]
    gi = np.array([index[round(float(r["t"]), 4)] for r in rows])
    e_world = result.poses[:, :3, 3] - gt.positions[gi]
    err = np.linalg.norm(e_world, axis=1)
    status = np.array([r["status"] for r in rows])
    cert = status == "certified"
    nees = translation_nees(out, result.poses, e_world)[cert]
    q = info["quality"]
    init = info["initialisation"]
    row.update(
        outcome=info["status"],
        frames=len(rows),
        ate_cm=100 * float(np.sqrt(np.mean(err**2))),
        max_cm=100 * float(err.max()),
        cert_ate_cm=100 * float(np.sqrt(np.mean(err[cert] ** 2))) if cert.any() else None,
        cert_max_cm=100 * float(err[cert].max()) if cert.any() else None,
        silent=int(np.sum(cert & (err > SILENT))),
        cert_z_bias_mm=1000 * float(e_world[cert, 2].mean()) if cert.any() else None,
        nees_mean=float(np.nanmean(nees)) if np.isfinite(nees).any() else None,
        nees_in95=float(np.mean(nees[np.isfinite(nees)] < CHI2_95_3))
        if np.isfinite(nees).any()
        else None,
        nees_sum=float(np.nansum(nees)),
        nees_frames=int(np.isfinite(nees).sum()),
        nees_inside=int(np.sum(nees[np.isfinite(nees)] < CHI2_95_3)),
        coverage=q["certified_coverage"],
        verdict=q["verdict"],
        segments=len(q["segments"]),
        longest_gap_s=q["longest_gap_s"],
        start_method=init["method"],
        start_err_cm=100 * float(err[0]),
        wrong_start=bool(err[0] > WRONG_START),
        events=len(info.get("events", [])),
        fps=len(rows) / wall,
        seconds_run=wall,
        load=round(os.getloadavg()[0], 1),  # frames/s means little without the machine's load
        reasons=q["reasons"],
    )
    return row


CHI2_95_3 = 7.815  # the 95 % bound of a chi-square with 3 degrees of freedom


def translation_nees(out: Path, poses: np.ndarray, e_world: np.ndarray) -> np.ndarray:
    """(N,) e^T S^-1 e per frame: the position error in the body frame against the
    reported translation covariance (NaN where there is none)."""
    cov = np.load(out / "covariance.npy")[: len(poses), 3:, 3:]
    e_body = np.einsum("nji,nj->ni", poses[:, :3, :3], e_world)
    nees = np.full(len(poses), np.nan)
    ok = np.all(np.isfinite(cov), axis=(1, 2))
    if ok.any():
        nees[ok] = np.einsum(
            "ni,ni->n", e_body[ok], np.linalg.solve(cov[ok], e_body[ok, :, None])[..., 0]
        )
    return nees


def one(seed: int | str, root: Path, keep: bool) -> dict:
    try:
        seq = simulate(seed, root)
    except subprocess.CalledProcessError as error:
        return {"seed": seed, "outcome": "simulation failed", "error": str(error)}
    try:
        return evaluate(seq, root / f"run-{seed}")
    finally:
        if not keep:
            for bag in seq.glob("sequence*"):
                shutil.rmtree(bag) if bag.is_dir() else bag.unlink()


def summary(rows: list[dict]) -> dict:
    done = [r for r in rows if r.get("outcome") in ("finished", "partial")]
    certified_ok = [r for r in done if r.get("cert_ate_cm") is not None and r["cert_ate_cm"] <= 3]
    ates = [r["cert_ate_cm"] for r in done if r.get("cert_ate_cm") is not None]
    biases = [r["cert_z_bias_mm"] for r in done if r.get("cert_z_bias_mm") is not None]
    frames = sum(r.get("nees_frames", 0) for r in done)
    nees = (
        {"mean": sum(r["nees_sum"] for r in done if "nees_sum" in r) / frames,
         "inside_95": sum(r.get("nees_inside", 0) for r in done) / frames, "frames": frames}
        if frames else None
    )  # fmt: skip
    return {
        "sequences": len(rows),
        "crashed": sum(r.get("outcome") == "crashed" for r in rows),
        "refused": sum(r.get("outcome") == "refused" for r in rows),
        "partial": sum(r.get("outcome") == "partial" for r in rows),
        "wrong_starts": sum(bool(r.get("wrong_start")) for r in done),
        "silent_failures": sum(r.get("silent", 0) for r in done),
        "certified_ate_le_3cm": f"{len(certified_ok)} / {len(done)}",
        "coverage_ge_99": f"{sum(r['coverage'] >= 0.99 for r in done)} / {len(done)}",
        "certified_ate_cm": {"median": float(np.median(ates)), "max": max(ates)} if ates else None,
        "max_abs_mean_z_mm": max(abs(b) for b in biases) if biases else None,
        "translation_nees": nees,
        "verdicts": {
            v: sum(r.get("verdict") == v for r in done) for v in ("pass", "degraded", "fail")
        },
    }


def _commit() -> str:
    """The engine's commit (the rows of a resumed file may come from several)."""
    here = Path(__file__).resolve().parent
    out = subprocess.run(["git", "-C", str(here), "rev-parse", "--short", "HEAD"],
                         capture_output=True, text=True)  # fmt: skip
    return out.stdout.strip() or "unknown"


def _fmt(v, digits=2) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def _pct(share: float | None) -> float | None:
    return None if share is None else 100 * share


def table(rows: list[dict]) -> str:
    head = ("| seed | lidar | platform | s | outcome | verdict | coverage % | ATE cert cm | "
            "max cert cm | ATE all cm | max all cm | z bias mm | NEES / in 95 % | segments | "
            "start | frames/s |")  # fmt: skip
    lines = [head, "|" + "---|" * 16]
    for r in sorted(rows, key=lambda r: str(r["seed"])):
        cov = r.get("coverage")
        lines.append(
            "| "
            + " | ".join(
                [
                    str(r["seed"]),
                    r.get("lidar", "-"),
                    r.get("platform", "-"),
                    _fmt(r.get("seconds")),
                    r.get("outcome", "-"),
                    r.get("verdict", "-"),
                    _fmt(None if cov is None else 100 * cov, 1),
                    _fmt(r.get("cert_ate_cm")),
                    _fmt(r.get("cert_max_cm")),
                    _fmt(r.get("ate_cm")),
                    _fmt(r.get("max_cm")),
                    _fmt(r.get("cert_z_bias_mm"), 1),
                    f"{_fmt(r.get('nees_mean'), 1)} / {_fmt(_pct(r.get('nees_in95')), 0)}",
                    _fmt(r.get("segments")),
                    f"{r.get('start_method', '-')} {_fmt(r.get('start_err_cm'), 1)} cm",
                    _fmt(r.get("fps"), 1),
                ]
            )  # fmt: skip
            + " |"
        )
    return "\n".join(lines)


SECTION = {"held-out": "robustness", "held-out-2": "robustness-2", "held-out-3": "robustness-3",
           "tuning": "robustness-tuning"}  # fmt: skip
WORLDS = {
    "held-out": (
        "Each seed draws a new world (rooms, corridors 5-40 m with featureless stretches, "
        "ramps and platforms, a pillar hall, objects moved between the map scan and the "
        "sequence, people, glass), a sensor (VLP-16, HDL-32, Hesai-like 32, OS1-32/64/128), "
        "a platform (handheld with yaw rates up to 250 deg/s, or quadruped gait), IMU grade "
        "and noise, and a 60-180 s route with pauses"
    ),
    "held-out-2": (
        "pN: the procedural world of seed N (as above) carried at a height drawn from N "
        "(0.3-1.8 m); sN: a scanned world, the real Ouster map's points meshed (real ground in "
        "scan rings, facades, fences, trees; the prior map is the real points at 3 cm, 1.3 cm "
        "thick), with a sensor, platform, carrier height (handheld 1.0-2.5 m, quadruped "
        "0.3-0.7 m) and a 40-90 s loop drawn from N"
    ),
}
WORLDS["held-out-3"] = (
    "qN: the procedural world of seed N; tN: the scanned street (as above, 40-120 s, a car "
    "moved since the survey in about half); each with a carrier height (procedural 0.3-1.8 m, "
    "handheld 0.9-2.4 m, quadruped 0.25-0.8 m), cruise speed 0.4-2.5 m/s, range noise "
    "0.5-4 cm, dropout 0-25 % and IMU rate 200-400 Hz drawn from N"
)
WORLDS["tuning"] = WORLDS["held-out"]


def report(rows: list[dict], seeds: list, which: str, results: Path) -> str:
    """The docs section: what was measured, at which commits, the table and the summary."""
    commits = sorted({r.get("commit", "unknown") for r in rows})
    loads = [r["load"] for r in rows if "load" in r]
    load = (
        f"load average {min(loads):g}-{max(loads):g} where recorded"
        if loads
        else "load not recorded"
    )
    dates = sorted({r["date"] for r in rows if "date" in r}) or ["2026-12-17"]
    seen = "tuned on" if which == "tuning" else "never looked at while tuning"
    return "\n".join(
        [
            f"Seeds {seeds[0]} to {seeds[-1]} ({which}), {seen}: {len(rows)} of "
            f"{len(seeds)} measured ({', '.join(dates)}; commits {', '.join(commits)}; 2 cores, "
            f"two sequences at a time, {load}, so frames/s is below what the machine does alone).",
            f"{WORLDS[which]}; the engine runs end to end with the automatic start and the IMU "
            'noise a user would enter; no alignment. "ATE cert" is over the certified frames '
            "only; z bias is the mean height error over them; NEES is the translation NEES of "
            "the certified frames against the reported covariance (3 is honest; 95 % should "
            "lie inside 7.81).",
            "",
            table(rows),
            "",
            "Summary:",
            "",
            "```json",
            json.dumps(summary(rows), indent=1),
            "```",
            "",
            "The benchmark resumes from its rows file (`--results`), one row per seed with the "
            "commit it was measured at: `python benchmarks/bench_robustness.py --out /tmp/rob "
            f"--set {which} --jobs 2 --results {results} --docs docs/engine.md`.",
        ]
    )


def write_docs(path: Path, text: str, section: str) -> None:
    """Replace the marked section of a markdown file (the rest of the file is left as it is)."""
    start, end = f"<!-- {section}:start -->", f"<!-- {section}:end -->"
    doc = path.read_text()
    if start not in doc or end not in doc:
        raise SystemExit(f"{path}: no {start} ... {end} section to fill")
    pattern = re.compile(re.escape(start) + ".*?" + re.escape(end), re.S)
    path.write_text(pattern.sub(lambda _: f"{start}\n{text}\n{end}", doc))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("/tmp/bench_robustness"))
    ap.add_argument(
        "--seeds",
        nargs="*",
        default=None,
        help="cases: N (procedural), pN, sN (see world_args); default: --set",
    )
    ap.add_argument("--set", choices=("held-out", "held-out-2", "held-out-3", "tuning"),
                    default="held-out",
                    help="held-out: procedural 0-39; held-out-2: p3000-p3029 and s100-s109 "
                    "(scanned, real surfaces); held-out-3: q4000-q4019 and t200-t219 (wider "
                    "draws); tuning: 1000-1009")  # fmt: skip
    ap.add_argument("--jobs", type=int, default=1, help="sequences at once (2 cores: 1 or 2)")
    ap.add_argument("--keep", action="store_true", help="keep the bags")
    ap.add_argument("--report-only", action="store_true",
                    help="no new runs: the table and summary of the rows file")  # fmt: skip
    ap.add_argument("--results", type=Path, default=None,
                    help="rows, resumed if it exists (default: OUT/results.json)")  # fmt: skip
    ap.add_argument("--docs", type=Path, default=None,
                    help="markdown file whose robustness section gets the table")  # fmt: skip
    args = ap.parse_args()
    sets = {"held-out": HELD_OUT, "held-out-2": HELD_OUT_2, "held-out-3": HELD_OUT_3,
            "tuning": TUNING}  # fmt: skip
    seeds = [int(s) if s.isdigit() else s for s in args.seeds] if args.seeds else sets[args.set]
    args.out.mkdir(parents=True, exist_ok=True)
    results_path = args.results or args.out / "results.json"
    rows = json.loads(results_path.read_text()) if results_path.exists() else []
    have = {r["seed"] for r in rows}
    todo = [] if args.report_only else [s for s in seeds if s not in have]
    commit = _commit()
    with ProcessPoolExecutor(max_workers=max(args.jobs, 1)) as pool:
        for row in pool.map(one, todo, [args.out] * len(todo), [args.keep] * len(todo)):
            rows.append({**row, "commit": commit, "date": time.strftime("%Y-%m-%d")})
            results_path.write_text(json.dumps(rows, indent=1, default=str))
            print(json.dumps({k: v for k, v in row.items() if k != "traceback"}, default=str),
                  file=sys.stderr, flush=True)  # fmt: skip
    rows = [r for r in rows if r["seed"] in seeds]
    print(table(rows))
    print()
    print(json.dumps(summary(rows), indent=1))
    if args.docs:
        write_docs(args.docs, report(rows, seeds, args.set, results_path), SECTION[args.set])


if __name__ == "__main__":
    main()
