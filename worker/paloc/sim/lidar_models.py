"""Spinning LiDAR models: beam elevations, columns, firing timing, range limits, topic, layout.

Values follow the manufacturers' data sheets / the drivers' calibration tables:

- Ouster OS1 (Rev 6/7 firmware 2.x-3.x): 45 deg vertical FOV (+22.5..-22.5 deg), uniformly
  spaced beams, 512/1024/2048 columns at 10 Hz, 0.3(min)..120 m. All beams of a column share
  the column's timestamp (the ``t`` field); the cloud is organized (rows = beams, row 0 is the
  top beam) and missing returns are NaN points. Beam azimuth offsets (staggering) and the
  lidar-origin-to-beam-origin offset are not modelled: every ray starts at the LiDAR origin.
- Velodyne VLP-16: 16 beams -15..+15 deg every 2 deg, fired in the interleaved laser-id order
  (-15, 1, -13, 3, ...) 2.304 us apart within a 55.296 us firing cycle -> 1808 firings per
  rotation at 10 Hz (0.2 deg). ``ring`` counts from the lowest beam, like velodyne_pointcloud.
  Range 0.4..100 m (driver default min_range 0.9 m; we keep the sensor's 0.4 m).
- Velodyne HDL-32E: 32 beams -30.67..+10.67 deg (1.333 deg spacing), laser-id order
  (-30.67, -9.33, -29.33, -8.00, ...), 1.152 us apart in a 46.08 us cycle -> 2170 firings at
  10 Hz. Range 1..100 m.
- Hesai PandarXT-32: 32 channels +15..-16 deg every 1 deg, 2000 columns at 10 Hz (0.18 deg),
  channel firing offsets 1.512 us apart (approximation of the data sheet's table), 0.05..120 m.
  ``ring`` 0 is the top channel, as in the Hesai ROS driver.

Every model spins clockwise seen from above (azimuth decreasing), starting the sweep behind the
sensor (azimuth +pi, the -x direction), so that the middle column looks along +x.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SWEEP_RATE_HZ = 10.0


@dataclass(frozen=True)
class LidarModel:
    name: str
    elevations_deg: tuple[float, ...]  # in firing (laser id) order
    columns: int  # firings per sweep
    fire_offsets_s: tuple[float, ...]  # per laser id, time after the column start
    min_range: float
    max_range: float
    layout: str  # key of point_layouts.LAYOUTS
    topic: str
    frame_id: str
    organized: bool
    ring_top_first: bool  # ring 0 is the highest beam (Ouster, Hesai) or the lowest (Velodyne)
    allowed_columns: tuple[int, ...] = ()
    rate_hz: float = SWEEP_RATE_HZ

    @property
    def beams(self) -> int:
        return len(self.elevations_deg)

    def ring_of_laser(self) -> np.ndarray:
        """Ring index of each laser id (sorted by elevation)."""
        el = np.asarray(self.elevations_deg)
        order = np.argsort(-el if self.ring_top_first else el, kind="stable")
        ring = np.empty(len(el), dtype=np.int64)
        ring[order] = np.arange(len(el))
        return ring

    def with_columns(self, columns: int | None) -> LidarModel:
        if columns is None or columns == self.columns:
            return self
        if self.allowed_columns and columns not in self.allowed_columns:
            raise ValueError(
                f"{self.name} supports {list(self.allowed_columns)} columns, not {columns}"
            )
        if columns < 16:
            raise ValueError(f"columns must be >= 16, got {columns}")
        return LidarModel(**{**self.__dict__, "columns": int(columns)})

    def summary(self) -> dict:
        el = np.asarray(self.elevations_deg)
        return {
            "name": self.name,
            "beams": self.beams,
            "columns": self.columns,
            "rate_hz": self.rate_hz,
            "vertical_fov_deg": [float(el.min()), float(el.max())],
            "min_range": self.min_range,
            "max_range": self.max_range,
            "layout": self.layout,
            "topic": self.topic,
            "frame_id": self.frame_id,
            "organized": self.organized,
        }


def _ouster(beams: int) -> LidarModel:
    el = np.linspace(22.5, -22.5, beams)
    return LidarModel(
        name=f"os1-{beams}",
        elevations_deg=tuple(float(e) for e in el),
        columns=1024,
        fire_offsets_s=(0.0,) * beams,
        min_range=0.3,
        max_range=120.0,
        layout="ouster",
        topic="/os_cloud_node/points",
        frame_id="os_sensor",
        organized=True,
        ring_top_first=True,
        allowed_columns=(512, 1024, 2048),
    )


_VLP16_EL = (-15, 1, -13, 3, -11, 5, -9, 7, -7, 9, -5, 11, -3, 13, -1, 15)
_HDL32_EL = (
    -30.67, -9.33, -29.33, -8.00, -28.00, -6.67, -26.67, -5.33,
    -25.33, -4.00, -24.00, -2.67, -22.67, -1.33, -21.33, 0.00,
    -20.00, 1.33, -18.67, 2.67, -17.33, 4.00, -16.00, 5.33,
    -14.67, 6.67, -13.33, 8.00, -12.00, 9.33, -10.67, 10.67,
)  # fmt: skip

MODELS: dict[str, LidarModel] = {
    "os1-128": _ouster(128),
    "os1-64": _ouster(64),
    "os1-32": _ouster(32),
    "vlp16": LidarModel(
        name="vlp16",
        elevations_deg=tuple(float(e) for e in _VLP16_EL),
        columns=1808,
        fire_offsets_s=tuple(i * 2.304e-6 for i in range(16)),
        min_range=0.4,
        max_range=100.0,
        layout="velodyne",
        topic="/velodyne_points",
        frame_id="velodyne",
        organized=False,
        ring_top_first=False,
    ),
    "hdl32": LidarModel(
        name="hdl32",
        elevations_deg=_HDL32_EL,
        columns=2170,
        fire_offsets_s=tuple(i * 1.152e-6 for i in range(32)),
        min_range=1.0,
        max_range=100.0,
        layout="velodyne",
        topic="/velodyne_points",
        frame_id="velodyne",
        organized=False,
        ring_top_first=False,
    ),
    "hesai": LidarModel(
        name="hesai",
        elevations_deg=tuple(float(15 - i) for i in range(32)),
        columns=2000,
        fire_offsets_s=tuple(i * 1.512e-6 for i in range(32)),
        min_range=0.05,
        max_range=120.0,
        layout="hesai",
        topic="/hesai/pandar",
        frame_id="PandarXT-32",
        organized=False,
        ring_top_first=True,
    ),
}


def get_model(name: str, columns: int | None = None) -> LidarModel:
    if name not in MODELS:
        raise KeyError(f"unknown LiDAR model {name!r}; known: {sorted(MODELS)}")
    return MODELS[name].with_columns(columns)
