"""Ouster range images -> XYZ in metres in the sensor frame, by a per-pixel lookup table.

Ouster's documented formula (sensor manual, "Lidar Range to XYZ"; ouster-sdk ``make_xyz_lut``):
for the pixel of beam ``i`` in the column of measurement id ``m`` of a ``W``-column frame,

    theta_e = 2 pi (1 - m / W)                  encoder angle
    theta_a = -2 pi beam_azimuth_angles[i] / 360
    phi     =  2 pi beam_altitude_angles[i] / 360
    n       = |(beam_to_lidar[0, 3], beam_to_lidar[2, 3])|   beam origin offset, mm
    r       = range_mm - n
    x = r cos(theta_e + theta_a) cos(phi) + beam_to_lidar[0, 3] cos(theta_e)
    y = r sin(theta_e + theta_a) cos(phi) + beam_to_lidar[0, 3] sin(theta_e)
    z = r sin(phi) + beam_to_lidar[2, 3]

in the lidar frame, then moved by ``lidar_to_sensor_transform`` (mm) into the sensor frame.
That is ``xyz = range * direction + offset`` per pixel, so the table holds ``direction`` and
``offset`` (in m per mm and m), and a sweep is one multiply-add over its range image. The
columns are not destaggered: column ``m`` is the measurement block of measurement id ``m``.
The table is stored column by column, (W, H, 3), as frames are (``ouster_frames``), in
float64 for images (``__call__``, as ouster-sdk's ``XYZLut``) and float32 for the points of a
``Scan`` (``points``: a third of the time; float32 is exact for the integer mm ranges and the
products are off by < 0.1 mm at 250 m, below the float32 step of the result itself).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from paloc.io.ouster_metadata import OusterMetadata

MM = 1e-3


@dataclass(frozen=True, eq=False)
class XyzLut:
    direction_wh: np.ndarray  # (W, H, 3) m per mm of range
    offset_wh: np.ndarray  # (W, H, 3) m

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "_direction32", self.direction_wh.reshape(-1, 3).astype(np.float32)
        )
        object.__setattr__(self, "_offset32", self.offset_wh.reshape(-1, 3).astype(np.float32))

    def __call__(self, range_mm: np.ndarray) -> np.ndarray:
        """(H, W, 3) float64 metres of an (H, W) range image; (0, 0, 0) where range is 0."""
        r = np.asarray(range_mm, dtype=np.float64)[..., None]
        xyz = r * self.direction_wh.transpose(1, 0, 2) + self.offset_wh.transpose(1, 0, 2)
        return np.where(r > 0, xyz, 0.0)

    def points(self, range_wh: np.ndarray, take: np.ndarray) -> np.ndarray:
        """(N, 3) float32 metres of the pixels ``take`` (a (W, H) mask) of a (W, H) image,
        in column-then-beam order."""
        xyz = range_wh.reshape(-1, 1).astype(np.float32) * self._direction32
        xyz += self._offset32
        return xyz[take.reshape(-1)]


def xyz_lut(meta: OusterMetadata) -> XyzLut:
    """The table of one sensor's metadata."""
    w = meta.columns_per_frame
    encoder = 2.0 * np.pi * (1.0 - np.arange(w) / w)[:, None]  # (W, 1)
    azimuth = -np.deg2rad(meta.beam_azimuth_angles)[None, :]  # (1, H)
    altitude = np.deg2rad(meta.beam_altitude_angles)[None, :]
    along_x, along_z = meta.beam_to_lidar[0, 3], meta.beam_to_lidar[2, 3]
    n = np.hypot(along_x, along_z) if along_z != 0 else along_x
    cos_alt = np.cos(altitude)
    direction = np.stack(
        np.broadcast_arrays(
            np.cos(encoder + azimuth) * cos_alt,
            np.sin(encoder + azimuth) * cos_alt,
            np.sin(altitude) + 0 * encoder,
        ),
        axis=-1,
    )
    offset = np.stack(
        np.broadcast_arrays(
            np.cos(encoder) * along_x - direction[..., 0] * n,
            np.sin(encoder) * along_x - direction[..., 1] * n,
            -direction[..., 2] * n + along_z,
        ),
        axis=-1,
    )
    rotation, translation = meta.lidar_to_sensor[:3, :3], meta.lidar_to_sensor[:3, 3]
    direction = direction @ rotation.T
    offset = offset @ rotation.T + translation
    return XyzLut(np.ascontiguousarray(direction * MM), np.ascontiguousarray(offset * MM))
