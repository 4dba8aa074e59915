"""A run's certificate: one self-contained HTML page to publish with a dataset release.

It states how good the ground truth is and how it was made: the verdict and certified coverage,
the certification along time, the top view coloured by certification, the position sigma along
the path, the degenerate segments and their weak axes, the inputs (names, sizes, sha256), the
engine version, the config hash and every threshold the verdict used. Inline SVG and CSS, no
script and no external resource, print styles for A4 (the browser's print gives the PDF). The
page is a function of the run directory and its inputs only (no time of its own), so
the same run gives the same bytes.
"""

from __future__ import annotations

import csv
import hashlib
import html
import json
from pathlib import Path

import numpy as np

from paloc.export.run_result import RunResult, read_run

COLOURS = {"certified": "#2e9e4f", "bridged": "#e39b16", "lost": "#c8322d", "unknown": "#8a8a8a"}
RANK = {"certified": 0, "unknown": 1, "bridged": 2, "lost": 3}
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


def _timeline_svg(t: np.ndarray, status: np.ndarray, width: int = 900, height: int = 28) -> str:
    rel = t - t[0]
    span = max(rel[-1], 1e-9)
    x = rel / span * width
    edges = np.concatenate([x, [width]])
    rects = []
    start = 0
    for k in range(1, len(t) + 1):
        if k == len(t) or status[k] != status[start]:
            colour = COLOURS.get(status[start], COLOURS["unknown"])
            w = max(edges[k] - edges[start], 0.5)
            rects.append(
                f'<rect x="{edges[start]:.1f}" y="0" width="{w:.1f}" height="{height}" '
                f'fill="{colour}"><title>{html.escape(str(status[start]))} '
                f"{rel[start]:.1f}-{rel[k - 1]:.1f} s</title></rect>"
            )
            start = k
    ticks = "".join(
        f'<text x="{s / span * width:.1f}" y="{height + 14}" font-size="10">{s:.0f} s</text>'
        for s in np.linspace(0, span, 6)
    )
    return (
        f'<svg class="timeline" viewBox="0 0 {width + 30} {height + 18}" role="img" '
        f'aria-label="certification along time">{"".join(rects)}{ticks}</svg>'
    )


def _top_view_svg(p: np.ndarray, status: np.ndarray, size: int = 460) -> str:
    lo, hi = p[:, :2].min(axis=0), p[:, :2].max(axis=0)
    scale = (size - 20) / max(float((hi - lo).max()), 1e-6)
    height = int(np.ceil((hi - lo)[1] * scale)) + 40  # room for the scale bar
    xy = (p[:, :2] - lo) * scale + 10
    xy[:, 1] = 10 + (hi[1] - p[:, 1]) * scale  # north up
    lines = []
    for k in range(len(p) - 1):
        worse = max(status[k], status[k + 1], key=lambda s: RANK.get(s, 1))
        colour = COLOURS.get(worse, COLOURS["unknown"])
        lines.append(
            f'<line x1="{xy[k, 0]:.1f}" y1="{xy[k, 1]:.1f}" x2="{xy[k + 1, 0]:.1f}" '
            f'y2="{xy[k + 1, 1]:.1f}" stroke="{colour}"/>'
        )
    bar_m = float(10 ** np.floor(np.log10(max((hi - lo).max() / 3, 1e-3))))
    bar = (
        f'<line x1="10" y1="{height - 8}" x2="{10 + bar_m * scale:.1f}" y2="{height - 8}" '
        f'stroke="#222" stroke-width="2"/><text x="12" y="{height - 12}" font-size="10">'
        f"{bar_m:g} m</text>"
    )
    return (
        f'<svg class="top" viewBox="0 0 {size} {height}" role="img" aria-label="top view">'
        f'<g stroke-width="2" stroke-linecap="round">{"".join(lines)}</g>{bar}</svg>'
    )


def _sigma_svg(t: np.ndarray, sigma_mm: np.ndarray, width: int = 900, height: int = 160) -> str:
    rel = t - t[0]
    span = max(rel[-1], 1e-9)
    top = max(float(np.nanmax(sigma_mm)) * 1.1, 1e-3)
    x = 40 + rel / span * (width - 50)
    y = height - 20 - sigma_mm / top * (height - 30)
    points = " ".join(f"{a:.1f},{b:.1f}" for a, b in zip(x, y, strict=True))
    grid = "".join(
        f'<line x1="40" x2="{width - 10}" y1="{height - 20 - v / top * (height - 30):.1f}" '
        f'y2="{height - 20 - v / top * (height - 30):.1f}" stroke="#ddd"/>'
        f'<text x="2" y="{height - 17 - v / top * (height - 30):.1f}" font-size="10">'
        f"{v:.1f}</text>"
        for v in np.linspace(0, top / 1.1, 4)
    )
    return (
        f'<svg class="sigma" viewBox="0 0 {width} {height}" role="img" aria-label="sigma">'
        f'{grid}<polyline fill="none" stroke="#2b5fb3" stroke-width="1.5" points="{points}"/>'
        f'<text x="{width - 60}" y="{height - 4}" font-size="10">{span:.0f} s</text></svg>'
    )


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
    info, traj, status = run.info, run.trajectory, run.status
    quality = info.get("quality") if isinstance(info.get("quality"), dict) else {}
    config = info.get("config") if isinstance(info.get("config"), dict) else {}
    verdict = str(quality.get("verdict", "none"))
    coverage = quality.get("certified_coverage")
    t = traj.timestamps
    counts = {s: int((status == s).sum()) for s in ("certified", "bridged", "lost", "unknown")}
    if run.covariance is not None:
        trans = run.covariance[:, 3:, 3:]
        sigma_mm = 1000 * np.sqrt(np.clip(np.trace(trans, axis1=1, axis2=2), 0, None))
    else:
        sigma_mm = None
    degenerate = _degenerate_segments(run.directory, t)
    name = title or run.directory.name
    summary = [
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
        summary.append(
            (
                "position sigma (certified)",
                f"median {np.median(pick):.1f} mm, max {pick.max():.1f} mm",
            )
        )
    made = [
        ("engine", " ".join(f"{k} {v}" for k, v in (info.get("versions") or {}).items())),
        ("config hash", str(info.get("config_hash", "–"))),
        ("preset", str(config.get("preset") or "none")),
        ("start", str((info.get("initialisation") or {}).get("method", "–"))),
        ("written", str(info.get("written_at", "–"))),
    ]
    read = run.input
    made += [
        ("LiDAR topic", str(read.get("lidar_topic", "–"))),
        ("IMU topic", str(read.get("imu_topic", "–"))),
        ("T_imu_lidar", json.dumps(read.get("T_imu_lidar"))),
        ("T_imu_lidar from", str(read.get("T_imu_lidar_source", "–"))),
    ]
    thresholds = {**(config.get("quality") or {}), **(quality.get("thresholds") or {})}
    legend = "".join(
        f'<span><i style="background:{COLOURS[s]}"></i>{s}</span>'
        for s in ("certified", "bridged", "lost")
    )
    colour = VERDICT_COLOURS.get(verdict, "#8a8a8a")
    parts = [
        "<!doctype html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>Ground-truth certificate: {html.escape(name)}</title>",
        f"<style>{STYLE}</style></head><body>",
        f"<h1>Ground-truth certificate: {html.escape(name)}</h1>",
        '<p class="muted">A 6-DoF trajectory from LiDAR, IMU and a prior map (PALoc factor graph). '
        "Certified frames are those whose pose the map confirms within the thresholds below.</p>",
        f'<p><span class="verdict" id="verdict" style="background:{colour}">'
        f"{html.escape(verdict.upper())}</span></p>",
        _table(("", ""), summary),
        "<h2>Certification along time</h2>",
        f'<div class="legend">{legend}</div>',
        _timeline_svg(t, status),
        '<div class="figures"><div><h2>Top view</h2>',
        _top_view_svg(traj.positions, status),
        "</div></div>",
    ]
    if sigma_mm is not None:
        parts += [
            "<h2>Position sigma along the path (mm, 1σ, the three axes combined)</h2>",
            _sigma_svg(t, sigma_mm),
        ]
    parts += [
        "<h2>Degenerate segments (weak axes of the map constraint)</h2>",
        _table(
            ("from (s)", "to (s)", "weak axes", "frames"),
            [(f"{a:.1f}", f"{b:.1f}", axes, n) for a, b, axes, n in degenerate],
        )
        if degenerate
        else "<p>None: the map constrained every axis of every frame.</p>",
        "<h2>Inputs</h2>",
        _table(
            ("input", "file", "size", "sha256"), inputs if inputs is not None else input_rows(run)
        ),
        "<h2>How it was made</h2>",
        _table(("", ""), made),
        "<h2>Thresholds</h2>",
        _table(("threshold", "value"), [(k, v) for k, v in sorted(thresholds.items())]),
        "<h2>Configuration</h2>",
        "<pre>"
        + "\n".join(
            html.escape(f"{key}: {json.dumps(value, sort_keys=True)}")
            for key, value in sorted(config.items())
        )
        + "</pre>",
        "</body></html>",
    ]
    return "\n".join(parts) + "\n"


def write_certificate(run_dir: str | Path, out: str | Path, title: str | None = None) -> Path:
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(certificate_html(run_dir, title=title))
    return out
