"""The certificate's figures, inline SVG: the certification along time, the top view coloured
by certification, the position sigma along the path.

Plain text, no plotting library: the page must be the same bytes for the same run, and must
need no script or resource to show (``certificate``).
"""

from __future__ import annotations

import html

import numpy as np

COLOURS = {"certified": "#2e9e4f", "bridged": "#e39b16", "lost": "#c8322d", "unknown": "#8a8a8a"}
RANK = {"certified": 0, "unknown": 1, "bridged": 2, "lost": 3}  # a step shows its worse end


def timeline_svg(t: np.ndarray, status: np.ndarray, width: int = 900, height: int = 28) -> str:
    """One bar along time, a rectangle per run of frames of one status."""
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


def top_view_svg(p: np.ndarray, status: np.ndarray, size: int = 460) -> str:
    """The path from above, north up, each step in the worse status of its two ends."""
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


def sigma_svg(t: np.ndarray, sigma_mm: np.ndarray, width: int = 900, height: int = 160) -> str:
    """The position sigma (mm) along time, with a few grid lines."""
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
