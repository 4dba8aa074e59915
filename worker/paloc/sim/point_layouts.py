"""PointCloud2 point layouts of the real LiDAR drivers, as numpy structured dtypes.

Each dtype has the driver's field names, types, byte offsets and padding, and its ``itemsize``
is the driver's ``point_step``, so ``array.tobytes()`` is exactly the ``data`` of the message the
driver publishes (little endian). ``pointfields(dtype)`` lists the matching
``sensor_msgs/PointField`` entries (name, offset, datatype, count).

Versions followed (field lists checked against the drivers' sources):

``ouster``
    ouster-ros 0.10+/0.11+ (ROS1 ``master`` and ROS2 branches), ``ouster_ros::Point`` in
    ``os_point.h`` (the default/"legacy" point type): ``PCL_ADD_POINT4D`` (x, y, z + 4 pad bytes),
    ``float intensity``, ``uint32_t t`` (ns since the start of the scan), ``uint16_t
    reflectivity``, ``uint16_t ring``, ``uint16_t ambient``, 2 pad bytes, ``uint32_t range``
    (mm), then ``EIGEN_ALIGN16`` padding: offsets 0/4/8/16/20/24/26/28/32, point_step 48.
    The cloud is organized (height = beams, width = columns); returns that are missing are NaN
    points with range 0 and ``is_dense = false``.
``velodyne``
    velodyne_pointcloud 1.5+ (ROS1 melodic/noetic, ROS2 ``ros2`` branch), ``PointcloudXYZIRT``
    built with ``PointCloud2Modifier::setPointCloud2Fields`` which packs fields without
    alignment: x 0, y 4, z 8, intensity 12 (float32), ring 16 (uint16), time 18 (float32,
    seconds relative to the header stamp), point_step 22. (The older PCL-based
    ``velodyne_pointcloud::PointXYZIR`` of kinetic had point_step 32 and no time.)
``hesai``
    HesaiLidar_General_ROS (Pandar40/64/XT-32/QT), ``PPoint`` = ``PointXYZIT`` in
    ``pandarGeneral/point_types.h``: ``PCL_ADD_POINT4D``, ``float intensity``, ``double
    timestamp`` (absolute seconds), ``uint16_t ring``, ``EIGEN_ALIGN16``, published with
    ``pcl::toROSMsg``: x 0, y 4, z 8, intensity 16, timestamp 24, ring 32, point_step 48.
    (The newer HesaiLidar_ROS_2.0 packs x, y, z, intensity, ring, timestamp into 26 bytes.)
``livox``
    The per-point fields of livox_ros_driver (v1) ``CustomMsg``/``CustomPoint`` carried in a
    PointCloud2, packed: x 0, y 4, z 8, intensity 12 (float32, the reflectivity), tag 16
    (uint8), line 17 (uint8), offset_time 18 (uint32, ns relative to the header stamp),
    point_step 22 - the form CustomMsg-to-PointCloud2 converters write. Note that
    livox_ros_driver2's own PointCloud2 (``xfer_format 0``, ``LivoxPointXyzrtlt``) instead
    ends with ``timestamp`` float64 at offset 18 (point_step 26).

``pack_points`` fills such an array from xyz, per-point times relative to the header stamp and
optional per-point attributes; the time field is written in the unit and reference each driver
uses (see ``TIME_FIELDS``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

# sensor_msgs/PointField datatype constants
INT8, UINT8, INT16, UINT16, INT32, UINT32, FLOAT32, FLOAT64 = range(1, 9)

_POINTFIELD_TYPE = {
    np.dtype("i1"): INT8,
    np.dtype("u1"): UINT8,
    np.dtype("<i2"): INT16,
    np.dtype("<u2"): UINT16,
    np.dtype("<i4"): INT32,
    np.dtype("<u4"): UINT32,
    np.dtype("<f4"): FLOAT32,
    np.dtype("<f8"): FLOAT64,
}


def _layout(fields: list[tuple[str, str, int]], itemsize: int) -> np.dtype:
    return np.dtype(
        {
            "names": [f[0] for f in fields],
            "formats": [f[1] for f in fields],
            "offsets": [f[2] for f in fields],
            "itemsize": itemsize,
        }
    )


OUSTER = _layout(
    [
        ("x", "<f4", 0),
        ("y", "<f4", 4),
        ("z", "<f4", 8),
        ("intensity", "<f4", 16),
        ("t", "<u4", 20),
        ("reflectivity", "<u2", 24),
        ("ring", "<u2", 26),
        ("ambient", "<u2", 28),
        ("range", "<u4", 32),
    ],
    48,
)

VELODYNE = _layout(
    [
        ("x", "<f4", 0),
        ("y", "<f4", 4),
        ("z", "<f4", 8),
        ("intensity", "<f4", 12),
        ("ring", "<u2", 16),
        ("time", "<f4", 18),
    ],
    22,
)

HESAI = _layout(
    [
        ("x", "<f4", 0),
        ("y", "<f4", 4),
        ("z", "<f4", 8),
        ("intensity", "<f4", 16),
        ("timestamp", "<f8", 24),
        ("ring", "<u2", 32),
    ],
    48,
)

LIVOX = _layout(
    [
        ("x", "<f4", 0),
        ("y", "<f4", 4),
        ("z", "<f4", 8),
        ("intensity", "<f4", 12),
        ("tag", "u1", 16),
        ("line", "u1", 17),
        ("offset_time", "<u4", 18),
    ],
    22,
)

LAYOUTS: dict[str, np.dtype] = {
    "ouster": OUSTER,
    "velodyne": VELODYNE,
    "hesai": HESAI,
    "livox": LIVOX,
}

#: per layout: (time field, unit, reference). unit "ns" or "s"; reference "relative" (to the
#: header stamp = sweep start) or "absolute" (seconds since the epoch, like the header stamp).
TIME_FIELDS: dict[str, tuple[str, str, str]] = {
    "ouster": ("t", "ns", "relative"),
    "velodyne": ("time", "s", "relative"),
    "hesai": ("timestamp", "s", "absolute"),
    "livox": ("offset_time", "ns", "relative"),
}

#: the field that carries the beam / laser line index
RING_FIELDS: dict[str, str] = {
    "ouster": "ring",
    "velodyne": "ring",
    "hesai": "ring",
    "livox": "line",
}


def pointfields(dtype: np.dtype) -> list[tuple[str, int, int, int]]:
    """``(name, offset, datatype, count)`` for each field, in offset order, as PointField wants."""
    out = []
    for name in dtype.names:
        sub, offset = dtype.fields[name][:2]
        if sub.subdtype is not None:
            base, shape = sub.subdtype
            count = int(np.prod(shape))
        else:
            base, count = sub, 1
        base = base.newbyteorder("<") if base.byteorder == ">" else base
        out.append((name, int(offset), _POINTFIELD_TYPE[np.dtype(base.str)], count))
    return sorted(out, key=lambda f: f[1])


def _as_layout(layout: str | np.dtype) -> tuple[str | None, np.dtype]:
    if isinstance(layout, str):
        if layout not in LAYOUTS:
            raise KeyError(f"unknown point layout {layout!r}; known: {sorted(LAYOUTS)}")
        return layout, LAYOUTS[layout]
    dtype = np.dtype(layout)
    for name, known in LAYOUTS.items():
        if known == dtype:
            return name, dtype
    return None, dtype


def pack_points(
    layout: str | np.dtype,
    xyz: np.ndarray,
    t_rel: np.ndarray | float,
    stamp: float,
    intensity: np.ndarray | float | None = None,
    ring: np.ndarray | int | None = None,
    **extra: Any,
) -> np.ndarray:
    """Structured array of ``layout`` points.

    ``xyz``: (N, 3) or organized (H, W, 3), LiDAR frame, metres; NaN rows are non-returns.
    ``t_rel``: seconds since the header stamp ``stamp`` (the sweep start), broadcastable to the
    point shape - e.g. (W,) per column for an organized cloud. It is written as the layout's time
    field (ns or s, relative or absolute: ``TIME_FIELDS``). ``intensity`` defaults to 0; ``ring``
    defaults to the row index of an organized cloud, else 0. ``extra`` fills further fields of the
    layout by name (``reflectivity``, ``ambient``, ``tag``, ``range`` ...). For ``ouster`` the
    ``range`` field (mm) is computed from xyz unless given; non-returns get range 0.

    Returns shape (H, W) for organized input, else (N,).
    """
    name, dtype = _as_layout(layout)
    xyz = np.asarray(xyz, dtype=np.float64)
    if xyz.ndim not in (2, 3) or xyz.shape[-1] != 3:
        raise ValueError(f"xyz must be (N, 3) or (H, W, 3), got {xyz.shape}")
    shape = xyz.shape[:-1]
    out = np.zeros(shape, dtype=dtype)
    out["x"] = xyz[..., 0]
    out["y"] = xyz[..., 1]
    out["z"] = xyz[..., 2]
    valid = np.all(np.isfinite(xyz), axis=-1)

    t = np.broadcast_to(np.asarray(t_rel, dtype=np.float64), shape)
    names = dtype.names
    if name is not None:
        tfield, unit, ref = TIME_FIELDS[name]
    else:  # an unknown dtype: guess by field name
        tfield = next((f for f in ("t", "time", "timestamp", "offset_time") if f in names), None)
        unit = "ns" if tfield in ("t", "offset_time") else "s"
        ref = "absolute" if tfield == "timestamp" else "relative"
    if tfield is not None:
        if unit == "ns":
            out[tfield] = np.rint(np.clip(t, 0.0, None) * 1e9).astype(np.uint64)
        elif ref == "absolute":
            out[tfield] = float(stamp) + t
        else:
            out[tfield] = t

    if "intensity" in names and intensity is not None:
        out["intensity"] = intensity
    ring_field = RING_FIELDS.get(name or "", "ring" if "ring" in names else None)
    if ring_field is not None and ring_field in names:
        if ring is not None:
            out[ring_field] = ring
        elif xyz.ndim == 3:
            out[ring_field] = np.arange(shape[0], dtype=np.int64)[:, None]

    if "range" in names and "range" not in extra:
        rng = np.linalg.norm(np.where(valid[..., None], xyz, 0.0), axis=-1)
        out["range"] = np.rint(rng * 1000.0).astype(np.uint64)
    for key, value in extra.items():
        if key not in names:
            raise KeyError(f"layout has no field {key!r}; fields: {list(names)}")
        out[key] = value
    if "range" in names:
        out["range"][~valid] = 0
    return out
