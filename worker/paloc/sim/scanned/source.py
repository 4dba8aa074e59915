"""The real points a scanned world is made of: read from any map file, cropped around the scanner.

A real scan is dense near where it was taken and thins out with range (a single sweep has a
few stray returns hundreds of metres away); the world keeps the points within ``scan_radius``
(horizontally) of the scanner, so the Poisson octree is sized to the part that is worth
meshing. Ray casting is float32, so coordinates far from zero (UTM) are refused rather than
silently rounded.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from paloc.errors import ConfigError
from paloc.io.map_loader import load_map

MAX_ABS_COORDINATE = 10_000.0  # float32 keeps ~1 mm up to here
MIN_POINTS = 500


@dataclass(frozen=True)
class ScanSource:
    """The cropped real points (float64, the file's frame) and where they came from."""

    path: Path
    sha256: str
    points: np.ndarray  # (N, 3) within the radius
    file_points: int  # points in the file
    origin: np.ndarray  # (3,) the scanner
    radius: float

    def summary(self) -> dict:
        lo, hi = self.points.min(axis=0), self.points.max(axis=0)
        return {
            "file": self.path.name,
            "sha256": self.sha256,
            "file_points": self.file_points,
            "points": len(self.points),
            "scan_origin": [float(v) for v in self.origin],
            "scan_radius": self.radius,
            "bounds": [[float(v) for v in lo], [float(v) for v in hi]],
        }


def file_sha256(path: Path) -> str:
    with path.open("rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def load_source(path: str | Path, origin: tuple[float, float, float], radius: float) -> ScanSource:
    """The file's points within ``radius`` (horizontal) of ``origin``; ConfigError if too few."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError("scan_map", f"{path} is not a file")
    pts = load_map(path).points
    o = np.asarray(origin, dtype=np.float64)
    keep = np.hypot(pts[:, 0] - o[0], pts[:, 1] - o[1]) <= radius
    inside = pts[keep]
    if len(inside) < MIN_POINTS:
        raise ConfigError(
            "scan_map",
            f"{path.name}: {len(inside)} points within {radius:g} m of scan_origin "
            f"{tuple(float(v) for v in o)} (need {MIN_POINTS}); set scan_origin to the scanner",
        )
    if np.abs(inside).max() > MAX_ABS_COORDINATE:
        raise ConfigError(
            "scan_map",
            f"{path.name}: coordinates beyond {MAX_ABS_COORDINATE:g} m (ray casting is float32); "
            "shift the cloud to a local frame first",
        )
    return ScanSource(path, file_sha256(path), inside, len(pts), o, float(radius))
