"""Where the first scan may be in the prior map: the hypotheses of the automatic start search.

Roll and pitch come from gravity, so the search is over position and yaw only: positions at
the carrier's height (``carrier_height``) above every floor cell of the map (ramps and several
storeys included), optionally within the ``Region`` a lost run can be in, each at
``yaw_steps`` yaws. A probe of near,
non-ground scan points is pre-scored on every hypothesis against the map's occupancy, coarse
then fine, and the best are handed to the refinement (``initialization``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from paloc.core.arrays import FloatArray, IntArray
from paloc.core.geometry import pose_matrix
from paloc.engine.carrier_height import ground_plane
from paloc.engine.config import InitConfig
from paloc.engine.map_occupancy import Occupancy
from paloc.engine.prior_map import PriorMap


@dataclass
class Region:
    """Where a lost run can be, from its prediction: within ``radius`` of ``position`` (and
    1.5 m in height) and ``yaw_tolerance`` of ``yaw`` (rad). The IMU cannot be fooled by what
    the scans show, so a place outside its drift envelope is not the run's, however well the
    scan fits there."""

    position: FloatArray
    radius: float
    yaw: float
    yaw_tolerance: float
    height_tolerance: float = 1.5

    def contains(self, T: FloatArray) -> bool:
        d = np.asarray(T[:3, 3]) - self.position
        dyaw = abs(np.angle(np.exp(1j * (np.arctan2(T[1, 0], T[0, 0]) - self.yaw))))
        return bool(
            np.linalg.norm(d[:2]) <= self.radius
            and abs(d[2]) <= self.height_tolerance
            and dyaw <= self.yaw_tolerance
        )


@dataclass
class SearchSetup:
    """Which ways up and at which carrier heights the search places its hypotheses."""

    rotations: list[FloatArray]  # levelling rotations (body -> level, zero yaw)
    heights: list[float]  # m above the floors
    height_source: str  # "config" | "scan ground" | "fallback"
    up_sources: list[str]  # per rotation: "accelerometer" | "level" | "scan ground"


UP_DISAGREEMENT = np.radians(2.0)  # the ground's up this far from the accelerometer's: both


def search_setup(
    scan_body: FloatArray,
    acc_body: FloatArray | None,
    cfg: InitConfig,
    every_height: bool = False,
) -> SearchSetup:
    """The accelerometer's up (level without an IMU) and the carrier height from the first
    scan's ground plane (``carrier_height``); where the ground's up differs from the
    accelerometer's by more than 2 degrees (a start in motion, or a sloped ground), both
    are searched and the fit decides. Without a ground, every fallback height; with
    ``every_height`` (the first scan's search), every fallback height beside the plane's
    too: the largest level plane below a 16-beam sensor 1.1-1.3 m up in a large building
    can be the ring its lowest near-horizontal beam draws on the walls 10-15 m away, 0.2 m
    below the sensor, and a search at that height alone accepted a wrong place (fitness
    0.63-0.71) that later scans then confirmed; at the true height the true place fits
    better than any wrong one. A lost run's repeated search keeps to the plane's height."""
    has_acc = acc_body is not None and np.linalg.norm(acc_body) >= 1.0
    up = (
        np.asarray(acc_body, float) / np.linalg.norm(acc_body)
        if has_acc and acc_body is not None
        else np.eye(3)[2]
    )
    rotations, sources = [level_rotation(up)], ["accelerometer" if has_acc else "level"]
    plane = ground_plane(scan_body, up, cfg.max_height)
    if plane is not None and np.arccos(np.clip(plane.normal @ up, -1, 1)) > UP_DISAGREEMENT:
        rotations.append(level_rotation(plane.normal))
        sources.append("scan ground")
    if cfg.height is not None:
        return SearchSetup(rotations, [float(cfg.height)], "config", sources)
    fallback = [float(h) for h in cfg.fallback_heights]
    if plane is None:
        return SearchSetup(rotations, fallback, "fallback", sources)
    heights = [plane.height]
    if every_height:
        heights += [h for h in fallback if abs(h - plane.height) > 0.1]
    return SearchSetup(rotations, heights, "scan ground", sources)


def level_rotation(acc_body: FloatArray | None) -> FloatArray:
    """Rotation that maps the measured 'up' (specific force at rest) onto world +z, zero yaw."""
    if acc_body is None or np.linalg.norm(acc_body) < 1.0:
        return np.eye(3)
    up = acc_body / np.linalg.norm(acc_body)
    rot, _ = Rotation.align_vectors([[0, 0, 1.0]], [up])
    yaw = rot.as_euler("ZYX")[0]
    return (Rotation.from_euler("Z", -yaw) * rot).as_matrix()


def floor_cells(
    prior: PriorMap, grid_step: float, floor_bin: float = 1.0, min_points: int = 10
) -> FloatArray:
    """(M, 3): for each grid cell and each floor in it, the mean floor point of the cell.

    Floors are found per cell rather than as global heights so that ramps, terrain and
    several storeys all get hypotheses; points with vertical normals closer than
    ``floor_bin`` in z are one floor (split bins of one floor are merged afterwards). The mean
    rather than the cell centre keeps a hypothesis inside a passage narrower than the grid
    (a centre 0.2 m from its wall would be dropped as inside the map).
    """
    up = np.abs(prior.normals[:, 2]) > 0.9
    pts = prior.points[up]
    if len(pts) == 0:
        return np.zeros((0, 3))
    key = np.column_stack(
        [np.floor(pts[:, :2] / grid_step), np.floor(pts[:, 2] / floor_bin)]
    ).astype(np.int64)
    lo = key.min(axis=0)
    span = key.max(axis=0) - lo + 1
    code = ((key[:, 0] - lo[0]) * span[1] + (key[:, 1] - lo[1])) * span[2] + (key[:, 2] - lo[2])
    ucode, inv, count = np.unique(code, return_inverse=True, return_counts=True)
    # numpy's stub types bincount as integer even with weights: divided out of place
    sums = np.stack([np.bincount(inv.ravel(), weights=pts[:, i]) for i in range(3)], 1)
    mean = sums / count[:, None]
    keep = count >= min_points
    if not keep.any():  # no cell holds a floor (a map of scattered points)
        return np.zeros((0, 3))
    cell, mean = ucode[keep] // span[2], mean[keep]
    order = np.lexsort((mean[:, 2], cell))
    cell, mean = cell[order], mean[order]
    dup = np.concatenate([[False], (cell[1:] == cell[:-1]) & (np.diff(mean[:, 2]) < 0.5)])
    floors = mean[~dup]
    return np.vstack([floors, enclosed_holes(floors, grid_step)])


HOLE_REACH = 4  # cells: a hole this wide in every direction is filled


def enclosed_holes(floors: FloatArray, grid_step: float) -> FloatArray:
    """(H, 3) a floor point for each empty cell enclosed by floor: a floor cell within
    ``HOLE_REACH`` cells along at least three of +x, -x, +y, -y, at the mean height of the
    nearest of them.

    A map made by a mobile or a single terrestrial scanner has no floor under the scanner
    (a blind disc of 3-5 m on a vehicle roof) nor under parked cars, and a run that starts
    where the map was taken starts in that hole: its nearest hypothesis 4 m away is too far
    for the refinement. Cells outside the floor's outline have floor on two sides at most.
    """
    if len(floors) == 0:
        return np.zeros((0, 3))
    ij = np.floor(floors[:, :2] / grid_step).astype(np.int64)
    lo = ij.min(axis=0) - HOLE_REACH  # margins wider than the reach: np.roll never wraps
    ij -= lo
    shape = tuple(ij.max(axis=0) + HOLE_REACH + 1)
    z = np.full(shape, np.inf)
    np.minimum.at(z, (ij[:, 0], ij[:, 1]), floors[:, 2])  # the lowest floor of a cell
    has = np.isfinite(z)
    found = np.zeros((4, *shape), bool)
    nearest = np.full((4, *shape), np.nan)
    for d, (axis, sign) in enumerate(((0, 1), (0, -1), (1, 1), (1, -1))):
        for k in range(HOLE_REACH, 0, -1):  # the nearest last, so it wins
            shifted_has = np.roll(has, -sign * k, axis=axis)
            shifted_z = np.roll(z, -sign * k, axis=axis)
            found[d] |= shifted_has
            nearest[d] = np.where(shifted_has, shifted_z, nearest[d])
    hole = ~has & (found.sum(axis=0) >= 3)
    if not hole.any():
        return np.zeros((0, 3))
    hz = np.nanmean(np.where(found, nearest, np.nan)[:, hole], axis=0)
    hi, hj = np.nonzero(hole)
    xy = (np.column_stack([hi, hj]) + lo + 0.5) * grid_step
    return np.column_stack([xy, hz])


def candidate_positions(
    prior: PriorMap, cfg: InitConfig, heights: list[float], region: Region | None = None
) -> FloatArray:
    """(M, 3) sensor positions at each of ``heights`` above every floor cell, not inside
    the map; with a ``region``, only those in it."""
    floors = floor_cells(prior, cfg.grid_step, cfg.floor_bin, cfg.floor_min_points)
    centers = np.vstack([floors + [0.0, 0.0, h] for h in heights]) if len(floors) else floors
    if region is not None and len(centers):
        c = np.asarray(region.position, float)
        # the grid holds one hypothesis per cell: keep the cells the radius touches
        near = np.linalg.norm(centers[:, :2] - c[:2], axis=1) <= region.radius + cfg.grid_step
        level = np.abs(centers[:, 2] - c[2]) <= region.height_tolerance
        centers = centers[near & level]
    if len(centers):  # the sensor cannot be inside a wall or an object
        _, sq = prior.nearest(centers)
        centers = centers[sq > 0.3**2]
    return centers


def probe_points(coarse: FloatArray, R0: FloatArray, cfg: InitConfig, height: float) -> FloatArray:
    """Probe points: near ones first (a yaw or position off by half a grid step moves them
    least), and not the floor below the sensor (it fits every hypothesis on a floor alike):
    points further below than ``ground_below``, or half the carrier ``height`` when that is
    less (a quadruped's floor is 0.3-0.5 m below its sensor)."""
    levelled_z = coarse @ R0[2]
    rng_ = np.linalg.norm(coarse, axis=1)
    ground = min(cfg.ground_below, 0.5 * height)
    for mask in (
        (rng_ < cfg.probe_range) & (levelled_z > -ground),
        levelled_z > -ground,
        rng_ < cfg.probe_range,
    ):
        if mask.sum() >= 32:
            pool = coarse[mask]
            break
    else:
        pool = coarse
    rng = np.random.default_rng(0)
    probe: FloatArray = pool[
        rng.choice(len(pool), size=min(len(pool), cfg.probe_points), replace=False)
    ]
    return probe


def _prescore(
    occ: Occupancy,
    centers: FloatArray,
    Rs: FloatArray,
    probe: FloatArray,
    cand: IntArray,
) -> FloatArray:
    """Share of probe points near the map for each (centre, yaw) pair in ``cand``."""
    rotated = np.einsum("yij,pj->ypi", Rs, probe)  # (yaw, point, 3)
    out = np.zeros(len(cand))
    chunk = max(1, 1_000_000 // len(probe))
    for c0 in range(0, len(cand), chunk):
        c = cand[c0 : c0 + chunk]
        world = rotated[c[:, 1]] + centers[c[:, 0]][:, None, :]
        out[c0 : c0 + chunk] = occ.hits(world.reshape(-1, 3)).reshape(len(c), -1).mean(1)
    return out


def _yaw_rotations(yaws: np.ndarray, R0: FloatArray) -> FloatArray:
    c, s_ = np.cos(yaws), np.sin(yaws)
    Rz = np.zeros((len(yaws), 3, 3))
    Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = c, -s_, s_, c, 1.0
    rotations: FloatArray = Rz @ R0
    return rotations


def search_starts(
    occ: Occupancy,
    centers: FloatArray,
    R0: FloatArray,
    probe: FloatArray,
    cfg: InitConfig,
    region: Region | None = None,
) -> tuple[list[FloatArray], int]:
    """Start poses for refinement, best pre-score first, and the number of hypotheses.

    Stage A: a quarter of the probe on every (centre, yaw). Stage B: the whole probe on the
    best 10 %, each also shifted by a quarter grid step along x and y and turned by a third of
    a yaw step (15 variants): a start between grid nodes and yaws scores low on all of them
    at a 0.5-1 m tolerance (a campus miss), and the best variant is the one refined.
    """
    step = 2 * np.pi / cfg.yaw_steps
    yaws = np.arange(cfg.yaw_steps) * step
    if region is not None and region.yaw_tolerance < np.pi:
        off = np.abs(np.angle(np.exp(1j * (yaws - region.yaw))))
        near = off <= region.yaw_tolerance + step / 2
        yaws = yaws[near] if near.any() else yaws[[int(np.argmin(off))]]
    cand = np.stack(np.meshgrid(np.arange(len(centers)), np.arange(len(yaws)), indexing="ij"), -1)
    cand = cand.reshape(-1, 2)
    score_a = _prescore(
        occ, centers, _yaw_rotations(yaws, R0), probe[: max(16, len(probe) // 4)], cand
    )
    keep = cand[np.argsort(score_a)[::-1][: max(400, len(cand) // 10)]]
    d = cfg.grid_step / 4  # the variants cover the cell: a start can lie at its corner
    shifts = np.array(
        [[0, 0, 0], [d, 0, 0], [-d, 0, 0], [0, d, 0], [0, -d, 0],
         [d, d, 0], [d, -d, 0], [-d, d, 0], [-d, -d, 0]],
        dtype=float,
    )  # fmt: skip
    turns = np.array([0.0, step / 3, -step / 3])
    v_centers = (centers[keep[:, 0]][:, None, :] + shifts[None]).reshape(-1, 3)
    v_yaws = (yaws[keep[:, 1]][:, None] + turns[None]).reshape(-1)
    pairs = np.stack(
        np.meshgrid(np.arange(len(shifts)), np.arange(len(turns)), indexing="ij"), -1
    ).reshape(-1, 2)  # (variant, [shift, turn])
    k = np.arange(len(keep))[:, None]
    v_cand = np.stack(
        [k * len(shifts) + pairs[None, :, 0], k * len(turns) + pairs[None, :, 1]], -1
    ).reshape(-1, 2)
    Rs = _yaw_rotations(v_yaws, R0)
    score_b = _prescore(occ, v_centers, Rs, probe, v_cand).reshape(len(keep), -1)
    best_variant = score_b.argmax(axis=1)
    order = np.argsort(score_b.max(axis=1))[::-1][: max(cfg.aligned_hypotheses, 1)]
    starts = []
    for i in order:
        ci, yi = v_cand[i * len(pairs) + best_variant[i]]
        starts.append(pose_matrix(Rs[yi], v_centers[ci]))
    return starts, len(cand)
