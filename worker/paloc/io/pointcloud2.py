"""sensor_msgs/PointCloud2 <-> numpy structured arrays, and decoding into a ``Scan``.

The message's ``data`` is viewed (not copied) through a structured dtype built from its
``fields``/``point_step``/``row_step``; only xyz, time, intensity and ring are extracted.
Per-point time is normalised to float64 seconds relative to the header stamp, whatever
the driver's convention (see ``time_convention`` and docs/readers.md).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.lib.recfunctions import structured_to_unstructured

from paloc.errors import InputFileError
from paloc.io.types import Scan

log = logging.getLogger(__name__)

# sensor_msgs/PointField datatype -> numpy type (little endian; byte order applied later)
_NP_OF_DATATYPE = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
_DATATYPE_OF_NP = {(np.dtype(t).kind, np.dtype(t).itemsize): d for d, t in _NP_OF_DATATYPE.items()}
DATATYPE_NAMES = {d: np.dtype(t).name for d, t in _NP_OF_DATATYPE.items()}  # 7 -> "float32"

#: time field names, in the order they are looked for
TIME_FIELD_NAMES = ("t", "time", "timestamp", "offset_time", "time_offset", "ts")
RING_FIELD_NAMES = ("ring", "line", "channel", "laser_id")
DEFAULT_SWEEP_PERIOD = 0.1
_AZ_TOL = 1e-3  # rad
_NEAR = 10.0  # s: per-point times lie within this of the header stamp (sweeps are < 1 s)


class PointFieldSpec(NamedTuple):
    """One sensor_msgs/PointField: name, byte offset, datatype 1..8, element count."""

    name: str
    offset: int
    datatype: int
    count: int


@dataclass(frozen=True)
class TimeConvention:
    """How a cloud stores per-point time: field, unit ('s'/'ns'), reference."""

    field: str | None
    unit: str | None = None  # "s" or "ns"
    reference: str = "uniform"  # "relative" (to the header stamp), "absolute", or "uniform"

    @property
    def label(self) -> str:
        if self.field is None:
            return "none (uniform over the sweep)"
        return f"{self.field}: {self.reference} {self.unit}"


def dtype_to_fields(dtype: np.dtype) -> tuple[list[PointFieldSpec], int, bool]:
    """PointFields, point_step and is_bigendian of a flat structured dtype."""
    dtype = np.dtype(dtype)
    if dtype.names is None:
        raise ValueError(f"not a structured dtype: {dtype}")
    fields: list[PointFieldSpec] = []
    orders = set()
    for name in dtype.names:
        sub, offset = dtype.fields[name][:2]
        base, count = (sub.subdtype[0], int(np.prod(sub.subdtype[1]))) if sub.subdtype else (sub, 1)
        if base.names is not None:
            raise ValueError(f"nested structured field {name!r} cannot be a PointField")
        key = (base.kind, base.itemsize)
        if key not in _DATATYPE_OF_NP:
            raise ValueError(f"field {name!r} has type {base} which PointField cannot carry")
        if base.itemsize > 1:
            orders.add(base.str[0])  # "<" or ">"
        fields.append(PointFieldSpec(name, int(offset), _DATATYPE_OF_NP[key], count))
    if len(orders) > 1:
        raise ValueError("mixed byte orders in one point dtype")
    fields.sort(key=lambda f: f.offset)
    return fields, int(dtype.itemsize), orders == {">"}


def pointcloud2_message(types: Any, cloud: np.ndarray, header: Any) -> Any:
    """sensor_msgs/PointCloud2 of a structured array, (H, W) organized or (N,), built with a
    rosbags typestore's ``types``; dense when every x, y, z is finite (as drivers set it)."""
    cloud = np.asarray(cloud)
    if cloud.ndim == 1:
        height, width = 1, cloud.shape[0]
    elif cloud.ndim == 2:
        height, width = cloud.shape
    else:
        raise ValueError(f"cloud must be (N,) or (H, W), got shape {cloud.shape}")
    fields, point_step, bigendian = dtype_to_fields(cloud.dtype)
    names = cloud.dtype.names
    dense = all(k in names for k in ("x", "y", "z")) and bool(
        np.isfinite(cloud["x"]).all()
        and np.isfinite(cloud["y"]).all()
        and np.isfinite(cloud["z"]).all()
    )
    point_field = types["sensor_msgs/msg/PointField"]
    return types["sensor_msgs/msg/PointCloud2"](
        header=header,
        height=height,
        width=width,
        fields=[
            point_field(name=f.name, offset=f.offset, datatype=f.datatype, count=f.count)
            for f in fields
        ],
        is_bigendian=bigendian,
        point_step=point_step,
        row_step=point_step * width,
        data=np.ascontiguousarray(cloud).reshape(-1).view(np.uint8),
        is_dense=dense,
    )


def _field_attr(field: Any, name: str) -> Any:
    return field[name] if isinstance(field, dict) else getattr(field, name)


def fields_to_dtype(
    fields: list[Any], point_step: int, is_bigendian: bool = False, source: str = "PointCloud2"
) -> np.dtype:
    """Structured dtype (itemsize = point_step) of PointField-like objects or tuples."""
    order = ">" if is_bigendian else "<"
    names, formats, offsets = [], [], []
    for f in fields:
        if isinstance(f, tuple):
            f = PointFieldSpec(*f)
        name, offset = str(_field_attr(f, "name")), int(_field_attr(f, "offset"))
        datatype, count = int(_field_attr(f, "datatype")), int(_field_attr(f, "count"))
        if datatype not in _NP_OF_DATATYPE:
            raise InputFileError(source, f"point field {name!r} has invalid datatype {datatype}")
        if name in names:  # some drivers repeat a field; the first one wins
            log.warning("%s: duplicate point field %r ignored", source, name)
            continue
        fmt = np.dtype(order + _NP_OF_DATATYPE[datatype])
        if count < 1 or offset < 0 or offset + count * fmt.itemsize > point_step:
            raise InputFileError(
                source,
                f"point field {name!r} (offset {offset}, count {count}) lies outside "
                f"point_step {point_step}",
            )
        if count > 1:
            fmt = np.dtype((fmt, (count,)))
        names.append(name)
        formats.append(fmt)
        offsets.append(offset)
    return np.dtype(
        {"names": names, "formats": formats, "offsets": offsets, "itemsize": int(point_step)}
    )


def cloud_view(msg: Any, source: str = "PointCloud2") -> np.ndarray:
    """Zero-copy (height, width) structured view of ``msg.data``; honours row_step padding."""
    height, width = int(msg.height), int(msg.width)
    point_step, row_step = int(msg.point_step), int(msg.row_step)
    buf = np.asarray(msg.data, dtype=np.uint8) if not isinstance(msg.data, bytes) else msg.data
    nbytes = len(buf)
    if row_step < width * point_step:
        row_step = width * point_step  # some writers leave row_step 0
    need = (height - 1) * row_step + width * point_step if height and width else 0
    if nbytes < need:  # checked first: the header's sizes are the message's own claims
        raise InputFileError(
            source,
            f"PointCloud2 data has {nbytes} bytes, its header needs {need} (height {height}, "
            f"width {width}, point_step {point_step}, row_step {row_step})",
        )
    if point_step > max(nbytes, 1 << 16):
        raise InputFileError(
            source, f"PointCloud2 point_step {point_step} exceeds its {nbytes} bytes of data"
        )
    dtype = fields_to_dtype(list(msg.fields), point_step, bool(msg.is_bigendian), source)
    return np.ndarray((height, width), dtype=dtype, buffer=buf, strides=(row_step, point_step))


def _xyz(cloud: np.ndarray) -> np.ndarray:
    """(H, W, 3) x, y, z; a view into the message when they are adjacent same-typed fields."""
    return structured_to_unstructured(cloud[["x", "y", "z"]])


def time_convention(
    dtype: np.dtype, sample: np.ndarray | None = None, stamp: float | None = None
) -> TimeConvention:
    """Which field holds per-point time and in what unit/reference.

    Integer fields are nanoseconds relative to the header stamp (Ouster ``t``, Livox
    ``offset_time``; PointField has no 64-bit integers). Float fields are told apart by
    comparing ``sample`` (some values of the field) with the header ``stamp`` (s): within
    ``_NEAR`` s of it -> absolute s; times 1e-9 within it -> absolute ns; magnitudes below
    ``_NEAR`` -> relative s; else relative ns. When the stamp is so small that absolute and
    relative seconds look alike (sim time), and without a sample, the field name decides:
    ``timestamp`` absolute seconds, others relative seconds.
    """
    names = dtype.names or ()
    field = next((n for n in TIME_FIELD_NAMES if n in names), None)
    if field is None:
        return TimeConvention(None)
    if dtype.fields[field][0].kind in "iu":
        return TimeConvention(field, "ns", "relative")
    by_name = TimeConvention(field, "s", "absolute" if field == "timestamp" else "relative")
    finite = np.zeros(0) if sample is None else sample[np.isfinite(sample)].astype(np.float64)
    if finite.size == 0 or stamp is None:
        return by_name
    mid, mag = float(np.median(finite)), float(np.max(np.abs(finite)))
    absolute_s = abs(mid - stamp) < _NEAR
    relative_s = mag < _NEAR
    if absolute_s and relative_s:
        return by_name
    if absolute_s:
        return TimeConvention(field, "s", "absolute")
    if relative_s:
        return TimeConvention(field, "s", "relative")
    if abs(mid * 1e-9 - stamp) < _NEAR:
        return TimeConvention(field, "ns", "absolute")
    return TimeConvention(field, "ns", "relative")


def cloud_time_convention(cloud: np.ndarray, stamp: float | None) -> TimeConvention:
    """``time_convention`` of a cloud view, looking at its first time values."""
    conv = time_convention(cloud.dtype)
    if conv.field is not None and cloud.dtype.fields[conv.field][0].kind == "f":
        conv = time_convention(cloud.dtype, cloud[conv.field].ravel()[:64], stamp)
    return conv


def is_constant(times: np.ndarray) -> bool:
    """True if a cloud's per-point times carry no information (one value for > 1 point)."""
    finite = times[np.isfinite(times)]
    return finite.size > 1 and bool(finite.min() == finite.max())


def relative_times(
    values: np.ndarray, conv: TimeConvention, stamp_sec: int, stamp_nanosec: int
) -> np.ndarray:
    """float64 seconds relative to the header stamp; absolute inputs are differenced exactly."""
    v = values.astype(np.float64)
    if conv.reference == "relative":
        return v * 1e-9 if conv.unit == "ns" else v
    if conv.unit == "ns":  # float64 absolute ns: subtract the stamp before scaling
        return (v - float(stamp_sec) * 1e9 - float(stamp_nanosec)) * 1e-9
    return (v - float(stamp_sec)) - stamp_nanosec * 1e-9


def uniform_times(xyz: np.ndarray, period: float) -> np.ndarray:
    """Synthesised per-point times for a cloud without a time field, shape ``xyz.shape[:-1]``.

    Organized (H, W): by column, t = col / W * period. Unorganized: by azimuth, clockwise
    seen from above (the spin of Velodyne/Ouster/Hesai heads) from the first point with a
    horizontal range; points without one (non-returns at the origin) get t = 0.
    """
    if xyz.shape[0] > 1:  # organized
        width = xyz.shape[1]
        return np.broadcast_to(np.arange(width) * (period / max(width, 1)), xyz.shape[:2]).copy()
    flat = xyz.reshape(-1, 3)
    x, y = flat[:, 0].astype(np.float64), flat[:, 1].astype(np.float64)
    az = np.arctan2(y, x)
    with np.errstate(invalid="ignore"):
        usable = np.isfinite(az) & (x * x + y * y > 0)  # (0, 0, z) non-returns have no azimuth
    if not usable.any():
        return np.zeros(xyz.shape[:-1])
    az0 = az[np.argmax(usable)]
    # points a hair before the start azimuth (same firing column) are at t=0, not a turn later
    frac = np.clip(np.mod(az0 - az + _AZ_TOL, 2 * np.pi) - _AZ_TOL, 0.0, None) / (2 * np.pi)
    return (np.where(usable, frac, 0.0) * period).reshape(xyz.shape[:-1])


def decode_pointcloud2(
    msg: Any,
    sweep_period: float | None = None,
    source: str = "PointCloud2",
    warn_no_time: bool = True,
) -> Scan:
    """Decode a PointCloud2 (rosbags message) into a ``Scan`` with real returns only: points
    with a NaN/inf coordinate or time and points at exactly (0, 0, 0) are dropped and counted.

    ``sweep_period`` (default 0.1 s) only matters when the cloud has no per-point time, or
    one that is constant (then ``Scan.time_field`` is None too); that case is logged as a
    warning if ``warn_no_time`` (a stream warns on its first scan).
    ``source`` names the topic/file in errors and warnings.
    """
    cloud = cloud_view(msg, source)
    names = cloud.dtype.names
    if not all(k in names for k in ("x", "y", "z")):
        raise InputFileError(source, f"PointCloud2 has no x/y/z fields (fields: {list(names)})")
    stamp_sec, stamp_ns = int(msg.header.stamp.sec), int(msg.header.stamp.nanosec)
    xyz = _xyz(cloud)
    conv = cloud_time_convention(cloud, stamp_sec + stamp_ns * 1e-9)
    period = sweep_period or DEFAULT_SWEEP_PERIOD
    times, time_field = None, conv.field
    why = f"has no per-point time field (fields: {list(names)})"
    if conv.field is not None:
        times = relative_times(cloud[conv.field], conv, stamp_sec, stamp_ns)
        if is_constant(times):  # e.g. FusionPortable's Ouster bags: `time` all 0
            why = f"per-point time field {conv.field!r} is constant in this cloud"
            times, time_field = None, None
    if times is None:
        if warn_no_time:
            log.warning(
                "%s: PointCloud2 %s; assuming times uniform over a %.3f s sweep",
                source,
                why,
                period,
            )
        times = uniform_times(xyz, period)
    # one contiguous copy first: masks and boolean indexing are much faster than on strided views
    xyz = np.ascontiguousarray(xyz.reshape(-1, 3), dtype=xyz.dtype.newbyteorder("="))
    times = times.reshape(-1)
    with np.errstate(invalid="ignore", over="ignore"):  # NaN/inf propagate through the sum
        total = xyz[:, 0] + xyz[:, 1] + xyz[:, 2]
    keep = np.isfinite(total) & np.isfinite(times)
    # (0, 0, 0) is how Ouster and Livox drivers mark a missing return in organised clouds; only
    # points whose sum is 0 can be one (one comparison over the cloud, not three)
    maybe = np.flatnonzero(total == 0)
    zero = maybe[~xyz[maybe].any(axis=1)]
    keep[zero] = False
    n_keep = int(np.count_nonzero(keep))
    all_kept = n_keep == keep.size
    flat = cloud.reshape(-1)

    def pick(a: np.ndarray) -> np.ndarray:
        return a if all_kept else a[keep]

    points = pick(xyz)
    intensity = ring = None
    if "intensity" in names:
        intensity = pick(flat["intensity"].astype(np.float32))
    ring_name = next((n for n in RING_FIELD_NAMES if n in names), None)
    if ring_name is not None:
        ring = pick(flat[ring_name].astype(np.uint16))
    return Scan(
        stamp=stamp_sec + stamp_ns * 1e-9,
        points=points,
        times=pick(times),
        intensity=intensity,
        ring=ring,
        dropped=int(keep.size - n_keep),
        dropped_zero=int(zero.size),
        time_field=time_field,
    )
