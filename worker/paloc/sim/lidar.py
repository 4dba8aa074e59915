"""Spinning-LiDAR sweeps with real motion distortion, cast against a scene in one call per sweep.

Every point is measured from the LiDAR pose at its own time: the body pose of the exact
trajectory at ``stamp + t`` composed with ``T_imu_lidar``. The point is stored in the LiDAR
frame of that instant, exactly as a real driver (which does no deskewing) publishes it, with the
per-point time in the layout's own field. All rays of a sweep are cast with one
``RaycastingScene.cast_rays`` call.

Effects modelled: Gaussian range noise (sigma ``range_noise``), random dropouts (probability
``dropout``), no return beyond the model's max range scaled by the surface's reflectance
(``r_max * sqrt(albedo * |cos(incidence)| / 0.8)``, capped at r_max), none at grazing incidence
(|cos| < 0.02) or below the min range. Non-returns are NaN points in an organized (Ouster) cloud
and are left out of unorganized (Velodyne, Hesai) clouds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from paloc.sim.lidar_models import LidarModel
from paloc.sim.point_layouts import LAYOUTS, TIME_FIELDS, pack_points
from paloc.sim.raycaster import Raycaster
from paloc.sim.trajectory import SplineTrajectory

GRAZING_COS = 0.02
REFERENCE_REFLECTANCE = 0.8


@dataclass
class Sweep:
    stamp: float  # relative seconds (sweep start)
    cloud: np.ndarray  # structured array in the model's layout, (H, W) or (N,)
    xyz: np.ndarray  # (N, 3) returned points in the LiDAR frame (float64, before float32)
    t: np.ndarray  # (N,) seconds after ``stamp`` (the value the cloud stores)
    ring: np.ndarray  # (N,)
    valid: np.ndarray  # (B, W) bool, in laser-id x column order
    geometry: np.ndarray | None = None  # (B, W) raycaster geometry id of each ray's hit


def _matvec(R: np.ndarray, v: np.ndarray) -> np.ndarray:
    """R[..., i, j] v[..., j] for stacks of 3x3 matrices (faster than einsum here)."""
    return np.stack(
        [
            R[..., i, 0] * v[..., 0] + R[..., i, 1] * v[..., 1] + R[..., i, 2] * v[..., 2]
            for i in range(3)
        ],
        axis=-1,
    )


class LidarSimulator:
    def __init__(
        self,
        model: LidarModel,
        raycaster: Raycaster,
        trajectory: SplineTrajectory,
        T_imu_lidar: np.ndarray,
        range_noise: float = 0.03,
        dropout: float = 0.01,
        seed: int = 0,
    ):
        self.model = model
        self.raycaster = raycaster
        self.traj = trajectory
        self.T_bl = np.asarray(T_imu_lidar, dtype=np.float64)
        self.range_noise = float(range_noise)
        self.dropout = float(dropout)
        self.seed = int(seed)
        B, W = model.beams, model.columns
        el = np.deg2rad(np.asarray(model.elevations_deg))
        az = np.pi - 2 * np.pi * np.arange(W) / W  # clockwise, starting behind the sensor
        ce = np.cos(el)[:, None]
        se = np.broadcast_to(np.sin(el)[:, None], (B, W))
        # (B, W, 3) unit directions in the LiDAR frame, laser-id order
        self.dirs = np.stack([ce * np.cos(az)[None, :], ce * np.sin(az)[None, :], se], axis=-1)
        self.dirs_body = self.dirs @ self.T_bl[:3, :3].T  # the same rays in the body frame
        period = 1.0 / model.rate_hz
        t = np.arange(W)[None, :] * (period / W) + np.asarray(model.fire_offsets_s)[:, None]
        self.t_rel = self._as_stored(t)  # (B, W)
        self.column_times = bool(np.all(np.asarray(model.fire_offsets_s) == 0.0))
        self.ring = model.ring_of_laser()  # (B,)
        self.row_of_ring = np.argsort(self.ring)  # laser id for each output row

    def _as_stored(self, t: np.ndarray) -> np.ndarray:
        """Per-point times as the layout stores them (ns integers, float32 seconds ...)."""
        _, unit, ref = TIME_FIELDS[self.model.layout]
        if unit == "ns":
            return np.rint(t * 1e9) * 1e-9
        if LAYOUTS[self.model.layout].fields[TIME_FIELDS[self.model.layout][0]][0] == np.float32:
            return t.astype(np.float32).astype(np.float64)
        return t

    def sweep(self, stamp: float, index: int = 0, stamp_abs: float | None = None) -> Sweep:
        """Sweep starting at relative time ``stamp``; ``stamp_abs`` (epoch seconds) is the header
        stamp that absolute time fields are written against (default: ``stamp``)."""
        m = self.model
        header = stamp if stamp_abs is None else float(stamp_abs)
        B, W = m.beams, m.columns
        if self.column_times:
            times = stamp + self.t_rel[0]  # (W,)
            R_wb, p_wb = self.traj.pose(times)
            R_wb = np.broadcast_to(R_wb[None], (B, W, 3, 3))
            p_wb = np.broadcast_to(p_wb[None], (B, W, 3))
        else:
            R_wb, p_wb = self.traj.pose(stamp + self.t_rel)  # (B, W, 3, 3), (B, W, 3)
        t_bl = self.T_bl[:3, 3]
        origin = p_wb + _matvec(R_wb, np.broadcast_to(t_bl, p_wb.shape))
        d_w = _matvec(R_wb, self.dirs_body)
        if getattr(self.raycaster, "timed", False):  # moving objects need each ray's time
            ray_t = np.broadcast_to(stamp + self.t_rel, (B, W)).reshape(-1)
            hit = self.raycaster.cast(
                origin.reshape(-1, 3), d_w.reshape(-1, 3), times=ray_t, key=(index,)
            )
        else:
            hit = self.raycaster.cast(origin.reshape(-1, 3), d_w.reshape(-1, 3))
        r = hit["t_hit"].reshape(B, W)
        n = hit["normal"].reshape(B, W, 3)
        albedo = hit["albedo"].reshape(B, W)
        cos_inc = np.abs(np.einsum("...i,...i->...", n, d_w))
        rng = np.random.default_rng([self.seed, 1, index])
        reach = m.max_range * np.sqrt(np.clip(albedo * cos_inc / REFERENCE_REFLECTANCE, 0.0, 1.0))
        valid = np.isfinite(r) & (r >= m.min_range) & (r <= reach) & (cos_inc >= GRAZING_COS)
        if self.dropout > 0:
            valid &= rng.random((B, W)) >= self.dropout
        if self.range_noise > 0:
            r = r + rng.normal(0.0, self.range_noise, size=(B, W))
            valid &= r >= m.min_range
        r = np.where(valid, r, np.nan)
        xyz = self.dirs * r[..., None]  # LiDAR frame at each point's own time
        intensity = (255.0 * albedo * (0.3 + 0.7 * cos_inc)).astype(np.float32)
        intensity = np.where(valid, intensity, 0.0)
        ring = np.broadcast_to(self.ring[:, None], (B, W))
        t_rel = self.t_rel

        if m.organized:  # rows by ring (row 0 = top beam), NaN for missing returns
            rows = self.row_of_ring
            extra = {}
            if m.layout == "ouster":
                extra["reflectivity"] = np.where(valid, 255 * albedo, 0)[rows].astype(np.uint16)
                extra["ambient"] = rng.integers(20, 60, size=(B, W)).astype(np.uint16)
            cloud = pack_points(
                m.layout,
                xyz[rows],
                t_rel[rows],
                header,
                intensity=intensity[rows],
                ring=ring[rows],
                **extra,
            )
        else:  # firing order: column-major, lasers in id order within a firing
            vt = valid.T
            pts = xyz.transpose(1, 0, 2)[vt]
            extra = {}
            cloud = pack_points(
                m.layout,
                pts,
                t_rel.T[vt],
                header,
                intensity=intensity.T[vt],
                ring=ring.T[vt],
                **extra,
            )
        sel = valid.T
        return Sweep(
            stamp=stamp,
            cloud=cloud,
            xyz=xyz.transpose(1, 0, 2)[sel],
            t=t_rel.T[sel],
            ring=ring.T[sel],
            valid=valid,
            geometry=hit["geometry"].reshape(B, W),
        )
