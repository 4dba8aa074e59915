"""How high the sensor is carried, and which way is up: the ground plane of the first scan.

The start search places its hypotheses at the carrier's height above every floor of the map.
A fixed height fits one carrier: a handheld rig at 1.35 m, a quadruped at 0.5, a backpack
mast at 1.9, a car roof at 2 m; hypotheses 0.85 m off leave the probe above or below the map
and the search never comes near the true pose. A spinning LiDAR's lower beams hit the ground
all round the sensor, so the first scan holds the ground as its largest near-horizontal
plane below the sensor: a plane, not a height band, so that a sloped street gives the height
under the sensor rather than at the rings' range. Its normal is a second "up": the
accelerometer's is tilted by the carrier's acceleration when a run starts in motion (a car
pulling away at 3.6 m/s^2 tilts it by 20 degrees).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from paloc.core.arrays import FloatArray, IntArray

MIN_RADIUS, MAX_RADIUS = 0.5, 20.0  # m, horizontal: ground candidates used
MIN_BELOW = 0.15  # m: points less far below the sensor are not its ground
MAX_TILT = np.radians(25.0)  # a ground plane's normal this far from the guessed up at most
INLIER = 0.05  # m from the plane
TRIPLES = 20_000  # random point triples drawn ...
TRIALS = 1024  # ... of which this many near-horizontal planes are scored
SAMPLE = 6000  # candidate points the planes are scored on
MIN_INLIERS = 60
REFITS = 3


@dataclass(frozen=True)
class GroundPlane:
    normal: FloatArray  # (3,) unit, body frame, pointing up (towards the sensor)
    height: float  # m: the sensor's distance above the plane
    inliers: int


def ground_plane(
    points_body: FloatArray, up_guess: FloatArray, max_height: float
) -> GroundPlane | None:
    """The ground below the sensor, or None when the scan shows none: the near-horizontal
    plane (normal within 25 degrees of ``up_guess``) with the most points within 5 cm.

    Walls are not candidates (their normals are horizontal). The planes are drawn from many
    random triples and only the near-horizontal ones scored: a 16-beam sensor in a hall
    sees the floor in a few rings, a fifth of the points below it. Where the floor holds
    fewer points than the table tops (16 beams 2.4 m up in a small hall) the plane is a
    table's, and the search at its height fits nothing: ``initialise`` then searches every
    fallback height. Fixed-seed sampling: the same scan gives the same plane.
    """
    up = np.asarray(up_guess, dtype=np.float64)
    up = up / np.linalg.norm(up)
    p = np.asarray(points_body, dtype=np.float64)[:, :3]
    z = p @ up
    horiz = np.sqrt(np.maximum(np.einsum("ij,ij->i", p, p) - z**2, 0.0))
    cand = p[(horiz > MIN_RADIUS) & (horiz < MAX_RADIUS) & (z < -MIN_BELOW) & (z > -max_height)]
    if len(cand) < MIN_INLIERS:
        return None
    rng = np.random.default_rng(0)
    if len(cand) > SAMPLE:
        cand = cand[rng.choice(len(cand), SAMPLE, replace=False)]
    n, d = _level_planes(cand, up, rng)
    if len(n) == 0:
        return None
    counts = _inlier_counts(cand, n, d)
    best = int(counts.argmax())
    if counts[best] < MIN_INLIERS:
        return None
    normal, height = n[best], d[best]
    for _ in range(REFITS):
        inliers = cand[np.abs(cand @ normal + height) < INLIER]
        normal, height = _refit(inliers)
    return GroundPlane(normal, height, len(inliers))


def _inlier_counts(cand: FloatArray, n: FloatArray, d: FloatArray) -> IntArray:
    """Points of ``cand`` within ``INLIER`` of each plane (n.x + d = 0). In float32 and
    compared with the bounds on n.x, without forming |n.x + d|: the (6000, 1024) table is
    what a relocalisation search spent most of its time on (a quarter of a second on two
    busy cores); the bounds are centimetres, float32 resolves micrometres at 20 m."""
    dots = cand.astype(np.float32) @ n.T.astype(np.float32)
    low, high = (-INLIER - d).astype(np.float32), (INLIER - d).astype(np.float32)
    counts: IntArray = np.count_nonzero((dots > low) & (dots < high), axis=0)
    return counts


def _level_planes(
    cand: FloatArray, up: FloatArray, rng: np.random.Generator
) -> tuple[FloatArray, FloatArray]:
    """(normals (P, 3), offsets (P,)) of up to ``TRIALS`` planes through random triples of
    ``cand`` whose normals are within ``MAX_TILT`` of ``up``, below the sensor."""
    tri = cand[rng.integers(0, len(cand), size=(TRIPLES, 3))]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(n, axis=1)
    ok = norm > 1e-9
    n, tri = n[ok] / norm[ok, None], tri[ok]
    n *= np.sign(n @ up)[:, None]  # towards the sensor's side
    d = -np.einsum("ij,ij->i", n, tri[:, 0])  # plane n.x + d = 0; d > 0 below the sensor
    level = np.flatnonzero((n @ up >= np.cos(MAX_TILT)) & (d > MIN_BELOW))[:TRIALS]
    return n[level], d[level]


def _refit(inliers: FloatArray) -> tuple[FloatArray, float]:
    """Least-squares plane of the inliers (the smallest principal axis), up towards the
    sensor at the origin: (normal, the sensor's distance above it)."""
    c = inliers.mean(axis=0)
    normal = np.linalg.eigh(np.cov((inliers - c).T))[1][:, 0]
    if normal @ -c < 0:
        normal = -normal
    return normal, float(normal @ -c)
