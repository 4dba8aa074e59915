"""Open the inputs (the first stage of Fig. 3): the bag's scans and IMU, the LiDAR->IMU
extrinsic, the prior map with its normals and KD-tree, and the run's time window.

Opened once per run and shared by every pass over the bag (the start, a deferred start's
tracking passes, the tracking pass): the map is the expensive part and never changes.

A map far from zero (UTM) is moved to its local origin here (``paloc.io.local_origin``): the
engine works in that local frame, in float64, and ``pipeline.write`` moves what it writes
back into the map's frame (``to_map``); a given initial pose comes in through ``to_local``.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from paloc.core.arrays import FloatArray
from paloc.core.pose import ROTATION_TOLERANCE
from paloc.core.rigid import rigid_problem
from paloc.engine import map_cache
from paloc.engine.config import EngineConfig
from paloc.engine.imu_outliers import ImuOutliers, clean
from paloc.engine.prior_map import PriorMap
from paloc.errors import ConfigError, InputFileError
from paloc.io.bag_reader import SequenceReader
from paloc.io.local_origin import shift_pose
from paloc.io.types import ImuData

if TYPE_CHECKING:
    from paloc.engine.front_end_process import FrontEndProcess
    from paloc.engine.odometry import Odometry

log = logging.getLogger(__name__)


def _metadata_extrinsic(bag: Path) -> tuple[FloatArray, str] | None:
    meta = bag.parent / "metadata.json"
    if not meta.is_file():
        return None
    try:
        data = json.loads(meta.read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise InputFileError(meta, f"not valid JSON ({error})") from error
    if "T_imu_lidar" not in data:
        return None
    # a file written by another program may print its rotation to a few decimals
    problem = rigid_problem(data["T_imu_lidar"], ROTATION_TOLERANCE)
    if problem is not None:
        raise InputFileError(meta, f"T_imu_lidar {problem}")
    return np.asarray(data["T_imu_lidar"], dtype=float).reshape(4, 4), str(meta)


def extrinsic(
    cfg: EngineConfig, bag: Path, reader: SequenceReader | None = None
) -> tuple[FloatArray, str]:
    """LiDAR->IMU transform and where it came from: config, else the bag's /tf_static (IMU
    frame <- LiDAR frame through the tree), else metadata.json next to the bag, else identity.
    A config that disagrees with /tf_static wins, with a warning."""
    found = reader.extrinsic_from_tf() if reader is not None and reader.imu_topic else None
    from_tf = None if found is None else (found.T, f"/tf_static ({found.label})")
    if cfg.input.T_imu_lidar is not None:
        T = np.asarray(cfg.input.T_imu_lidar, dtype=float)
        if T.shape != (4, 4):
            raise ConfigError("input.T_imu_lidar", f"must be 4x4, got shape {T.shape}")
        if from_tf is not None and not np.allclose(T, from_tf[0], atol=1e-4):
            log.warning("%s: input.T_imu_lidar differs from %s; using the config", bag, from_tf[1])
        return T, "config"
    return from_tf or _metadata_extrinsic(bag) or (np.eye(4), "identity (none given)")


@dataclass
class Inputs:
    """Everything a pass over the bag reads; ``frames()`` gives a fresh front end per pass."""

    bag: Path
    map_path: Path
    cfg: EngineConfig
    reader: SequenceReader
    imu: ImuData | None  # None when the bag has none (or fewer than 2 samples)
    T_imu_lidar: FloatArray
    extrinsic_source: str
    prior: PriorMap  # in the local frame: map frame minus ``origin``
    origin: FloatArray  # (3,) map-frame position of the local frame's zero (often zero)
    map_points_raw: int
    scans: int  # PointCloud2 messages on the LiDAR topic
    start: float | None  # bag time window of the run (absolute s)
    stop: float | None
    total: int  # frames the progress callback counts to
    timing: dict[str, float] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)  # the map's (float32 far from zero)
    # run.json["map_cache"]: key, hit, seconds
    map_cache: dict[str, object] = field(default_factory=dict)
    front_end: FrontEndProcess | None = None  # shared by the passes
    # the IMU's saturated and spiking samples (``imu`` holds them replaced); None: not looked for
    imu_outliers: ImuOutliers | None = None

    @property
    def use_imu(self) -> bool:
        return self.imu is not None and self.cfg.imu.enabled

    def summary(self) -> dict[str, object]:
        """``run.json["input"]``."""
        unit = self.reader.acc_unit if self.imu is not None else None
        health = self.reader.imu_health if self.imu is not None else None
        return {
            "lidar_topic": self.reader.lidar_topic,
            "imu_topic": self.reader.imu_topic if self.imu is not None else None,
            "scans": self.scans,
            "imu_samples": 0 if self.imu is None else len(self.imu),
            "T_imu_lidar": self.T_imu_lidar.tolist(),
            "T_imu_lidar_source": self.extrinsic_source,
            "map_origin": self.origin.tolist(),
            "imu_acc_unit": None if unit is None else unit.label,
            "imu_time_offset_s": self.cfg.input.imu_time_offset,
            "imu_health": None if health is None else health.label,
        }

    def to_local(self, T: FloatArray | None) -> FloatArray | None:
        """Map-frame pose(s) (4, 4) or (N, 4, 4) into the frame the engine works in."""
        return None if T is None else shift_pose(T, -self.origin)

    def to_map(self, T: FloatArray) -> FloatArray:
        """Engine pose(s) back into the map's frame (float64 adds: exact to ~1 nm at 10⁷ m)."""
        return shift_pose(T, self.origin)

    def odometry(self) -> Odometry:
        """A fresh front end (every pass starts from an empty local map)."""
        from paloc.engine.odometry import ExternalOdometry, KissOdometry

        cfg = self.cfg
        if cfg.odometry.source == "external":
            return ExternalOdometry(
                self.reader, cfg.odometry, cfg.input.min_range, cfg.input.max_range
            )
        runner, release, proc = None, None, self.front_end
        if proc is not None and not proc.wait_started():
            log.warning("the front-end process did not start; the front end runs in line")
            proc.close()
            proc = self.front_end = None
        if proc is not None and not proc.in_use:  # one pass at a time; another runs in line
            proc.in_use, runner = True, proc
            release = lambda: setattr(proc, "in_use", False)  # noqa: E731
        return KissOdometry(
            cfg.odometry,
            self.T_imu_lidar,
            cfg.input.min_range,
            cfg.input.max_range,
            self.imu,
            cfg.input.max_points,
            cfg.input.min_points,
            runner,
            release,
            None if self.imu_outliers is None else self.imu_outliers.acc_clipped,
        )

    def imu_window(self, t0: float, t1: float) -> ImuData | None:
        """The samples with t0 <= t < t1 that are not flagged (``imu_outliers``): what the
        stillness test and the start's gravity average; None without an IMU."""
        if self.imu is None:
            return None
        w = self.imu.window(t0, t1)
        if self.imu_outliers is None or not len(w):
            return w
        i0 = int(np.searchsorted(self.imu.t, t0, side="left"))
        keep = ~self.imu_outliers.flagged[i0 : i0 + len(w)]
        return w if keep.all() else ImuData(w.t[keep], w.acc[keep], w.gyr[keep])

    def imu_flagged(self, t0: float, t1: float) -> tuple[int, bool]:
        """Flagged samples with t0 <= t < t1, and whether any of those is saturated (the
        IMU's motion over the interval is not to be trusted for a prediction)."""
        if self.imu is None or self.imu_outliers is None:
            return 0, False
        i0, i1 = np.searchsorted(self.imu.t, [t0, t1], side="left")
        # the sample before t0 is held into the interval
        i0 = max(int(i0) - 1, 0)
        found = self.imu_outliers
        return int(found.flagged[i0:i1].sum()), bool(found.saturated[i0:i1].any())

    def accel_mean(self, stamp: float) -> FloatArray | None:
        """Mean specific force around ``stamp`` (``init.accel_window``): gravity for the start
        (flagged samples left out: one impact of 300 m/s^2 among 200 samples tilts it by 0.15
        rad)."""
        half = self.cfg.init.accel_window / 2
        w = self.imu_window(stamp - half, stamp + half)
        return w.acc.mean(axis=0) if w is not None and len(w) else None

    def close(self) -> None:
        if self.front_end is not None:
            self.front_end.close()
        self.reader.close()

    def __enter__(self) -> Inputs:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def prior_map(
    map_path: Path, cfg: EngineConfig
) -> tuple[PriorMap, tuple[FloatArray, int, list[str]], dict[str, object]]:
    """The prior map's structure from the cache (``map_cache``) or built, and stored, here;
    also (local origin, raw point count, the map's warnings) and what the cache did."""
    from paloc.io.map_loader import load_map

    mc, root = cfg.map_factor, map_cache.cache_dir()
    t0 = time.perf_counter()
    key = map_cache.cache_key(map_path, mc, root) if root is not None else None
    hit = map_cache.load(root, key) if root is not None and key is not None else None
    if hit is not None:
        prior = PriorMap.from_arrays(
            hit.cloud_points,
            hit.cloud_normals,
            hit.has_normal,
            hit.plane_spread,
            hit.noise,
            cfg.num_threads,
        )
        info: dict[str, object] = {"key": key, "hit": True, "seconds": time.perf_counter() - t0}
        return prior, (hit.origin, hit.raw_points, hit.warnings), info
    raw = load_map(map_path)
    origin = np.asarray(raw.info.local_origin, dtype=np.float64)
    prior = PriorMap(
        raw.points - origin if origin.any() else raw.points,
        mc.map_voxel,
        mc.normal_neighbors,
        cfg.num_threads,
        mc.max_thickness_ratio,
        mc.noise_multiple,
    )
    built = (origin, len(raw), list(raw.info.warnings))
    del raw
    if root is not None and key is not None:
        map_cache.store(root, key, map_cache.MapStructure(*prior.arrays(), *built))
    return prior, built, {"key": key, "hit": False, "seconds": time.perf_counter() - t0}


def start_front_end(
    cfg: EngineConfig, T_imu_lidar: FloatArray, imu: ImuData | None
) -> FrontEndProcess | None:
    """The KISS-ICP front end in a child process (``odometry.parallel``), or None: in line."""
    from paloc.engine.front_end_process import FrontEndProcess, can_start_process

    oc = cfg.odometry
    if oc.source != "kiss_icp" or not oc.parallel or cfg.num_threads < 2:
        return None
    if not can_start_process():
        return None
    try:
        return FrontEndProcess(oc, T_imu_lidar, cfg.input.min_range, cfg.input.max_range, imu)
    except OSError as error:  # no process to be had (limits): the same front end in line
        log.warning("front end runs in line: %s", error)
        return None


def open_inputs(bag: Path, map_path: Path, cfg: EngineConfig) -> Inputs:
    """Read the bag's topics and IMU, the extrinsic and the map; one-line errors naming the
    file or field for anything missing."""
    t0 = time.perf_counter()
    reader = SequenceReader(
        bag,
        lidar_topic=cfg.input.lidar_topic,
        imu_topic=cfg.input.imu_topic,
        acc_unit=cfg.input.imu_acc_unit,
    )
    front_end = None
    try:
        info = reader.info()
        imu = reader.imu() if reader.imu_topic else None
        if imu is not None and len(imu) < 2:
            imu = None
        if imu is not None and cfg.input.imu_time_offset:  # into the LiDAR clock
            imu = ImuData(imu.t - cfg.input.imu_time_offset, imu.acc, imu.gyr)
        outliers = None
        if imu is not None and cfg.imu.outlier_detection:  # before anything integrates it
            imu, outliers = clean(imu, cfg.imu)
            if outliers.flagged.any():
                found = outliers.summary()
                log.info(
                    "%s: %d saturated IMU samples (down-weighted) and %d spiking ones "
                    "(replaced by their local level)",
                    bag,
                    found["saturated"],
                    found["spikes"],
                )
        if imu is None and cfg.input.require_imu:
            raise ConfigError(
                "input.require_imu", f"{bag} has no IMU samples but the config requires an IMU"
            )
        T_imu_lidar, source = extrinsic(cfg, bag, reader)
        # started before the map loads, so that its imports overlap the map's
        front_end = start_front_end(cfg, T_imu_lidar, imu)
        read_s = time.perf_counter() - t0

        t0 = time.perf_counter()
        prior, structure, cache_use = prior_map(map_path, cfg)
        origin, raw_count, map_warnings = structure
        if len(prior) < 100:
            raise InputFileError(map_path, f"only {len(prior)} map points after downsampling")
        map_s = time.perf_counter() - t0

        total = info.scan_count
        if cfg.odometry.source == "external":
            total = sum(t.count for t in reader.topics if t.name == cfg.odometry.cloud_topic)
        return Inputs(
            bag=bag,
            map_path=map_path,
            cfg=cfg,
            reader=reader,
            imu=imu,
            T_imu_lidar=T_imu_lidar,
            extrinsic_source=source,
            prior=prior,
            origin=origin,
            map_points_raw=raw_count,
            scans=info.scan_count,
            start=info.start + cfg.input.start if cfg.input.start is not None else None,
            stop=info.start + cfg.input.stop if cfg.input.stop is not None else None,
            total=total,
            timing={"read_setup_s": read_s, "map_setup_s": map_s},
            warnings=list(map_warnings),
            map_cache=cache_use,
            front_end=front_end,
            imu_outliers=outliers,
        )
    except BaseException:
        if front_end is not None:
            front_end.close()
        reader.close()
        raise
