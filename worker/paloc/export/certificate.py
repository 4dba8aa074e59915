"""A run's certificate: one self-contained HTML page to publish with a dataset release.

It states how good the ground truth is and how it was made: the verdict and certified coverage,
the certification along time, the top view coloured by certification, the position sigma along
the path, the degenerate segments and their weak axes, the inputs (names, sizes, sha256), the
engine version, the config hash and every threshold the verdict used. Inline SVG (drawn by
``certificate_figures``) and CSS, no script and no external resource, print styles for A4
(the browser's print gives the PDF). The page is a function of the run directory and its
inputs only (no time of its own), so the same run gives the same bytes.
"""

from __future__ import annotations

import csv
import hashlib
import html
import json
from pathlib import Path

import numpy as np

from paloc.export.certificate_figures import COLOURS, sigma_svg, timeline_svg, top_view_svg
from paloc.export.run_result import RunResult, read_run

VERDICT_COLOURS = {"pass": "#2e9e4f", "degraded": "#e39b16", "fail": "#c8322d"}


def sha256_of(path: Path) -> str:
    """sha256 of a file, or of a bag directory's files in name order."""
    digest = hashlib.sha256()
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    for file in files:
        with open(file, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                digest.update(block)
    return digest.hexdigest()


def input_rows(run: RunResult) -> list[tuple[str, str, str, str]]:
    """(role, name, size, sha256) of the run's bag and map, read where run.json says they are."""
    rows = []
    for role in ("bag", "map"):
        recorded = run.info.get(role)
        if not recorded:
            continue
        path = Path(recorded)
        if not path.exists():
            rows.append((role, path.name, "", "not at hand"))
            continue
        files = [p for p in path.rglob("*") if p.is_file()] if path.is_dir() else [path]
        size = sum(f.stat().st_size for f in files)
        rows.append((role, path.name, f"{size / 1e6:.1f} MB", sha256_of(path)))
    return rows


def _degenerate_segments(run_dir: Path, t: np.ndarray) -> list[tuple[float, float, str, int]]:
    """(start s, end s, weak axes, frames) of each run of frames whose map factor flagged axes."""
    path = run_dir / "diagnostics.csv"
    flagged = np.full(len(t), "", dtype=object)
    if path.is_file():
        with path.open(newline="") as fh:
            for row in csv.DictReader(fh):
                k = int(row.get("frame") or -1)
                if 0 <= k < len(t):
                    flagged[k] = row.get("flagged_axes") or ""
    segments = []
    k = 0
    while k < len(t):
        if not flagged[k]:
            k += 1
            continue
        j = k
        while j + 1 < len(t) and flagged[j + 1]:
            j += 1
        axes = "".join(sorted(set("".join(flagged[k : j + 1]))))
        segments.append((float(t[k] - t[0]), float(t[j] - t[0]), axes, j - k + 1))
        k = j + 1
    return segments


def _table(head: tuple[str, ...], rows: list[tuple]) -> str:
    th = "".join(f"<th>{html.escape(h)}</th>" for h in head)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(str(v))}</td>" for v in row) + "</tr>" for row in rows
    )
    return f"<table><thead><tr>{th}</tr></thead><tbody>{body}</tbody></table>"


STYLE = """
body { font: 14px/1.45 system-ui, sans-serif; color: #1d1d1f; max-width: 960px; margin: 24px auto;
  padding: 0 16px; }
h1 { font-size: 22px; margin: 0 0 4px; } h2 { font-size: 16px; margin: 22px 0 6px; }
.muted { color: #666; } .verdict { display: inline-block; padding: 4px 12px; border-radius: 4px;
  color: #fff; font-weight: 700; letter-spacing: .05em; }
table { border-collapse: collapse; width: 100%; font-size: 12.5px; }
th, td { border-bottom: 1px solid #e3e3e3; padding: 3px 6px; text-align: left;
  vertical-align: top; }
td code, .hash { font-family: ui-monospace, monospace; font-size: 11.5px; word-break: break-all; }
svg { width: 100%; height: auto; } svg.top { max-width: 460px; }
.legend span { display: inline-block; margin-right: 14px; } .legend i { display: inline-block;
  width: 12px; height: 12px; margin-right: 4px; vertical-align: -1px; }
.figures { display: flex; gap: 24px; flex-wrap: wrap; } .figures > div { flex: 1 1 300px; }
pre { font-size: 10.5px; white-space: pre-wrap; background: #f6f6f6; padding: 8px; }
@page { size: A4; margin: 14mm; }
@media print { body { margin: 0; max-width: none; } h2 { break-after: avoid; }
  table, svg { break-inside: avoid; } }
"""


def certificate_html(
    run_dir: str | Path,
    inputs: list[tuple[str, str, str, str]] | None = None,
    title: str | None = None,
) -> str:
    """The page; ``inputs`` (role, file, size, sha256) where the caller knows them (the service
    stores uploads under content keys), else read from the files run.json names."""
    run = read_run(run_dir)
    quality, config = _mapping(run.info, "quality"), _mapping(run.info, "config")
    verdict = str(quality.get("verdict", "none"))
    sigma_mm = _sigma_mm(run.covariance)
    thresholds = {**(config.get("quality") or {}), **(quality.get("thresholds") or {})}
    parts = [
        *_heading(title or run.directory.name, verdict),
        _table(("", ""), _summary_rows(run, quality, verdict, sigma_mm)),
        *_figures(run, sigma_mm),
        *_degenerate_section(run),
        "<h2>Inputs</h2>",
        _table(
            ("input", "file", "size", "sha256"), inputs if inputs is not None else input_rows(run)
        ),
        "<h2>How it was made</h2>",
        _table(("", ""), _made_rows(run, config)),
        "<h2>Thresholds</h2>",
        _table(("threshold", "value"), sorted(thresholds.items())),
        "<h2>Configuration</h2>",
        _configuration(config),
        "</body></html>",
    ]
    return "\n".join(parts) + "\n"


def _mapping(info: dict, key: str) -> dict:
    """``info[key]`` if it is an object, else empty: a run.json from any version reads."""
    value = info.get(key)
    return value if isinstance(value, dict) else {}


def _sigma_mm(covariance: np.ndarray | None) -> np.ndarray | None:
    """The 1-sigma position uncertainty per frame (mm, the three axes combined)."""
    if covariance is None:
        return None
    trans = covariance[:, 3:, 3:]
    return 1000 * np.sqrt(np.clip(np.trace(trans, axis1=1, axis2=2), 0, None))


def _heading(name: str, verdict: str) -> list[str]:
    """The document's head and the page's title, what it is, and the verdict."""
    colour = VERDICT_COLOURS.get(verdict, "#8a8a8a")
    return [
        "<!doctype html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>Ground-truth certificate: {html.escape(name)}</title>",
        f"<style>{STYLE}</style></head><body>",
        f"<h1>Ground-truth certificate: {html.escape(name)}</h1>",
        '<p class="muted">A 6-DoF trajectory from LiDAR, IMU and a prior map (PALoc factor graph). '
        "Certified frames are those whose pose the map confirms within the thresholds below.</p>",
        f'<p><span class="verdict" id="verdict" style="background:{colour}">'
        f"{html.escape(verdict.upper())}</span></p>",
    ]


def _summary_rows(
    run: RunResult, quality: dict, verdict: str, sigma_mm: np.ndarray | None
) -> list[tuple[str, str]]:
    """How good the ground truth is, in a few rows under the verdict."""
    traj, status = run.trajectory, run.status
    t = traj.timestamps
    coverage = quality.get("certified_coverage")
    counts = {s: int((status == s).sum()) for s in ("certified", "bridged", "lost", "unknown")}
    rows = [
        ("verdict", verdict.upper()),
        ("certified coverage", "–" if coverage is None else f"{100 * float(coverage):.1f} %"),
        ("frames", f"{len(t)} ({', '.join(f'{v} {k}' for k, v in counts.items() if v)})"),
        ("duration", f"{t[-1] - t[0]:.1f} s, {traj.path_length:.1f} m"),
        ("longest uncertified gap", f"{float(quality.get('longest_gap_s', 0.0)):.1f} s"),
        ("reasons", "; ".join(map(str, quality.get("reasons", []))) or "none"),
    ]
    if sigma_mm is not None:
        certified = status == "certified"
        pick = sigma_mm[certified] if certified.any() else sigma_mm
        rows.append(
            (
                "position sigma (certified)",
                f"median {np.median(pick):.1f} mm, max {pick.max():.1f} mm",
            )
        )
    return rows


def _figures(run: RunResult, sigma_mm: np.ndarray | None) -> list[str]:
    """The certification along time and from above, and the sigma along the path."""
    t, status = run.trajectory.timestamps, run.status
    legend = "".join(
        f'<span><i style="background:{COLOURS[s]}"></i>{s}</span>'
        for s in ("certified", "bridged", "lost")
    )
    parts = [
        "<h2>Certification along time</h2>",
        f'<div class="legend">{legend}</div>',
        timeline_svg(t, status),
        '<div class="figures"><div><h2>Top view</h2>',
        top_view_svg(run.trajectory.positions, status),
        "</div></div>",
    ]
    if sigma_mm is not None:
        parts += [
            "<h2>Position sigma along the path (mm, 1σ, the three axes combined)</h2>",
            sigma_svg(t, sigma_mm),
        ]
    return parts


def _degenerate_section(run: RunResult) -> list[str]:
    """The spans whose map constraint had weak axes, or a line saying there were none."""
    degenerate = _degenerate_segments(run.directory, run.trajectory.timestamps)
    return [
        "<h2>Degenerate segments (weak axes of the map constraint)</h2>",
        _table(
            ("from (s)", "to (s)", "weak axes", "frames"),
            [(f"{a:.1f}", f"{b:.1f}", axes, n) for a, b, axes, n in degenerate],
        )
        if degenerate
        else "<p>None: the map constrained every axis of every frame.</p>",
    ]


def _made_rows(run: RunResult, config: dict) -> list[tuple[str, str]]:
    """How the trajectory was made: engine, configuration, start, and the inputs' topics."""
    info, read = run.info, run.input
    return [
        ("engine", " ".join(f"{k} {v}" for k, v in (info.get("versions") or {}).items())),
        ("config hash", str(info.get("config_hash", "–"))),
        ("preset", str(config.get("preset") or "none")),
        ("start", str((info.get("initialisation") or {}).get("method", "–"))),
        ("written", str(info.get("written_at", "–"))),
        ("LiDAR topic", str(read.get("lidar_topic", "–"))),
        ("IMU topic", str(read.get("imu_topic", "–"))),
        ("T_imu_lidar", json.dumps(read.get("T_imu_lidar"))),
        ("T_imu_lidar from", str(read.get("T_imu_lidar_source", "–"))),
    ]


def _configuration(config: dict) -> str:
    """Every configuration value, one ``key: JSON`` line each."""
    lines = (
        html.escape(f"{key}: {json.dumps(value, sort_keys=True)}")
        for key, value in sorted(config.items())
    )
    return "<pre>" + "\n".join(lines) + "</pre>"


def write_certificate(run_dir: str | Path, out: str | Path, title: str | None = None) -> Path:
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(certificate_html(run_dir, title=title))
    return out
