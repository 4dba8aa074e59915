"""The JSON metadata an Ouster pcap needs: beam intrinsics, packet layout, UDP ports.

A pcap holds only packets; how to turn them into points (beam angles, beam origin offset,
lidar-to-sensor transform, profile and packet geometry) is in the metadata JSON the sensor
gives (``GET /api/v1/sensor/metadata``) and recorders save beside the pcap. Two layouts exist
and both are read: the flat one of firmware before 2.4 (``beam_altitude_angles``,
``data_format``, ... at the top level) and the nested one of later firmware and ouster-sdk
(``sensor_info``, ``lidar_data_format``, ``beam_intrinsics``, ``lidar_intrinsics``,
``imu_intrinsics``, ``config_params``). Every field is checked (present, right type, finite,
consistent lengths), so a bad file is one ``InputFileError`` naming the field.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from paloc.errors import InputFileError
from paloc.io.ouster_profiles import KNOWN_UNSUPPORTED, PROFILES, LidarProfile

MAX_METADATA_BYTES = 16 * 1024 * 1024
MAX_PIXELS = 512
MAX_COLUMNS = 8192
_MODE = re.compile(r"^(\d+)x(\d+)$")


@dataclass(frozen=True, eq=False)
class OusterMetadata:
    """What decoding needs from a sensor's metadata JSON (lengths in mm, angles in degrees)."""

    path: Path
    prod_line: str  # e.g. "OS-1-128"
    serial: str
    firmware: str
    lidar_mode: str  # "1024x10"
    frame_rate_hz: float
    profile: LidarProfile
    imu_profile: str
    pixels_per_column: int
    columns_per_frame: int
    columns_per_packet: int
    column_window: tuple[int, int]
    pixel_shift_by_row: tuple[int, ...]
    beam_altitude_angles: np.ndarray  # (H,) degrees
    beam_azimuth_angles: np.ndarray  # (H,) degrees
    beam_to_lidar: np.ndarray  # (4, 4), translation in mm
    lidar_to_sensor: np.ndarray  # (4, 4), translation in mm
    imu_to_sensor: np.ndarray  # (4, 4), translation in mm
    udp_port_lidar: int | None
    udp_port_imu: int | None
    init_id: int | None

    @property
    def sweep_period(self) -> float:
        return 1.0 / self.frame_rate_hz

    @property
    def packet_size(self) -> int:
        return self.profile.packet_size(self.pixels_per_column, self.columns_per_packet)

    @property
    def packets_per_frame(self) -> int:
        return -(-self.columns_per_frame // self.columns_per_packet)

    @property
    def serial_number(self) -> int | None:
        return int(self.serial) if self.serial.isdigit() else None

    @classmethod
    def load(cls, path: str | Path) -> OusterMetadata:
        """Read and check a metadata JSON; InputFileError naming the field that is wrong."""
        path = Path(path)
        try:
            size = path.stat().st_size
            if size > MAX_METADATA_BYTES:
                raise InputFileError(path, f"{size} bytes is too large for Ouster metadata")
            text = path.read_text(encoding="utf-8")
        except OSError as err:
            raise InputFileError(path, f"cannot read: {err.strerror or err}") from None
        except UnicodeDecodeError:
            raise InputFileError(path, "not Ouster metadata: not UTF-8 text") from None
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as err:
            raise InputFileError(
                path, f"not valid JSON: {err.msg} at line {err.lineno} column {err.colno}"
            ) from None
        return cls.from_dict(doc, path)

    @classmethod
    def from_dict(cls, doc: Any, path: str | Path = "metadata") -> OusterMetadata:
        return _parse(doc, Path(path))


class _Fields:
    """Typed, checked access to the fields of one JSON object (``where`` prefixes names)."""

    def __init__(self, path: Path, doc: Any, where: str = ""):
        self.path, self.where = path, where
        if not isinstance(doc, dict):
            raise InputFileError(path, f"{where or 'metadata'} is not a JSON object")
        self.doc = doc

    def _fail(self, name: str, problem: str) -> InputFileError:
        return InputFileError(self.path, f"Ouster metadata field {self.where}{name} {problem}")

    def has(self, name: str) -> bool:
        return self.doc.get(name) is not None

    def get(self, name: str) -> Any:
        if self.doc.get(name) is None:
            raise self._fail(name, "is missing")
        return self.doc[name]

    def sub(self, name: str) -> _Fields:
        return _Fields(self.path, self.get(name), f"{self.where}{name}.")

    def integer(self, name: str, lo: int, hi: int) -> int:
        value = self.get(name)
        if isinstance(value, str) and value.strip().isdigit():
            value = int(value)
        if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
            raise self._fail(name, f"must be an integer in [{lo}, {hi}], got {value!r}")
        return value

    def text(self, name: str, default: str | None = None) -> str:
        if default is not None and not self.has(name):
            return default
        value = self.get(name)
        if not isinstance(value, str | int) or isinstance(value, bool):
            raise self._fail(name, f"must be a string, got {value!r}")
        return str(value)

    def numbers(self, name: str, count: int) -> np.ndarray:
        value = self.get(name)
        ok = isinstance(value, list) and len(value) == count
        ok = ok and all(
            isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
            for v in value
        )
        if not ok:
            got = f"{len(value)} values" if isinstance(value, list) else repr(value)[:40]
            raise self._fail(name, f"must be a list of {count} finite numbers, got {got}")
        return np.asarray(value, dtype=np.float64)

    def number(self, name: str) -> float:
        value = self.get(name)
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
        ):
            raise self._fail(name, f"must be a finite number, got {value!r}")
        return float(value)

    def port(self, name: str) -> int | None:
        if not self.has(name) or self.doc[name] in (0, ""):
            return None  # not configured: the reader finds the port by packet size
        return self.integer(name, 1, 65535)


@dataclass(frozen=True, eq=False)
class _Layout:
    """Where each group of fields is: in its own object (firmware 2.4 on, ``nested``) or at
    the top level (``data_format`` apart); the IMU transform, flattened, or identity."""

    nested: bool
    info: _Fields
    fmt: _Fields
    beams: _Fields
    lidar: _Fields
    config: _Fields
    imu_to_sensor: np.ndarray  # (16,)


def _layout(root: _Fields, path: Path) -> _Layout:
    if any(root.has(k) for k in ("sensor_info", "lidar_data_format", "beam_intrinsics")):
        info = root.sub("sensor_info")
        fmt = root.sub("lidar_data_format")
        beams = root.sub("beam_intrinsics")
        lidar = root.sub("lidar_intrinsics")
        config = root.sub("config_params") if root.has("config_params") else _Fields(path, {})
        imu_to_sensor = (
            root.sub("imu_intrinsics").numbers("imu_to_sensor_transform", 16)
            if root.has("imu_intrinsics")
            else np.eye(4).reshape(16)
        )
        return _Layout(True, info, fmt, beams, lidar, config, imu_to_sensor)
    fmt = root.sub("data_format")
    imu_to_sensor = (
        root.numbers("imu_to_sensor_transform", 16)
        if root.has("imu_to_sensor_transform")
        else np.eye(4).reshape(16)
    )
    return _Layout(False, root, fmt, root, root, root, imu_to_sensor)


def _parse(doc: Any, path: Path) -> OusterMetadata:
    """The metadata of ``doc``, every field checked in a fixed order (packet kind and
    geometry, frame rate, beams, sensor): the first wrong field is the error."""
    layout = _layout(_Fields(path, doc), path)
    fmt, beams, info, config = layout.fmt, layout.beams, layout.info, layout.config
    _check_header_type(fmt)
    profile = _profile(fmt)
    pixels, columns, per_packet = _packet_geometry(fmt, profile)
    window = _column_window(fmt, columns)
    shift = fmt.numbers("pixel_shift_by_row", pixels) if fmt.has("pixel_shift_by_row") else None
    mode, rate = _frame_rate(layout, path)
    beam_to_lidar = _beam_to_lidar(beams)
    init_id = None
    if info.has("initialization_id"):
        init_id = info.integer("initialization_id", 0, 2**24 - 1) or None
    return OusterMetadata(
        path=path,
        prod_line=info.text("prod_line", ""),
        serial=info.text("prod_sn", ""),
        firmware=info.text("build_rev", info.text("image_rev", "")),
        lidar_mode=mode or f"{columns}x{rate:g}",
        frame_rate_hz=rate,
        profile=profile,
        imu_profile=fmt.text("udp_profile_imu", "LEGACY"),
        pixels_per_column=pixels,
        columns_per_frame=columns,
        columns_per_packet=per_packet,
        column_window=window,
        pixel_shift_by_row=tuple(int(v) for v in shift) if shift is not None else (),
        beam_altitude_angles=beams.numbers("beam_altitude_angles", pixels),
        beam_azimuth_angles=beams.numbers("beam_azimuth_angles", pixels),
        beam_to_lidar=beam_to_lidar,
        lidar_to_sensor=layout.lidar.numbers("lidar_to_sensor_transform", 16).reshape(4, 4),
        imu_to_sensor=layout.imu_to_sensor.reshape(4, 4),
        udp_port_lidar=config.port("udp_port_lidar"),
        udp_port_imu=config.port("udp_port_imu"),
        init_id=init_id,
    )


def _check_header_type(fmt: _Fields) -> None:
    header_type = fmt.text("header_type", "STANDARD")
    if header_type != "STANDARD":
        raise fmt._fail("header_type", f"is {header_type!r}; only STANDARD packets are read")


def _profile(fmt: _Fields) -> LidarProfile:
    name = fmt.text("udp_profile_lidar", "LEGACY")  # absent before firmware 2.2
    if name not in PROFILES:
        known = "a profile this reader does not decode" if name in KNOWN_UNSUPPORTED else ""
        raise fmt._fail(
            "udp_profile_lidar",
            f"is {name!r}, {known or 'unknown'}; supported: {', '.join(PROFILES)}",
        )
    return PROFILES[name]


def _packet_geometry(fmt: _Fields, profile: LidarProfile) -> tuple[int, int, int]:
    """Pixels per column, columns per frame and per packet; a packet must fit in UDP."""
    pixels = fmt.integer("pixels_per_column", 1, MAX_PIXELS)
    columns = fmt.integer("columns_per_frame", 1, MAX_COLUMNS)
    per_packet = fmt.integer("columns_per_packet", 1, columns)
    if profile.packet_size(pixels, per_packet) > 65_507:  # the largest UDP payload over IPv4
        raise fmt._fail(
            "columns_per_packet",
            f"{per_packet} x {pixels} pixels makes a {profile.name} packet larger than UDP allows",
        )
    return pixels, columns, per_packet


def _column_window(fmt: _Fields, columns: int) -> tuple[int, int]:
    """The columns the sensor sends (all without the field)."""
    if not fmt.has("column_window"):
        return (0, columns - 1)
    w = fmt.numbers("column_window", 2)
    if not (w == np.round(w)).all() or not (w >= 0).all() or not (w < columns).all():
        raise fmt._fail("column_window", f"must be two columns in [0, {columns}), got {w}")
    return (int(w[0]), int(w[1]))


def _frame_rate(layout: _Layout, path: Path) -> tuple[str, float]:
    """The lidar mode (``WIDTHxRATE``, may be empty) and the frame rate (Hz) it gives, or
    the data format's ``fps`` without one."""
    mode = layout.config.text("lidar_mode", "")
    match = _MODE.match(mode)
    if match and int(match.group(2)) > 0:
        rate = float(match.group(2))
    elif layout.fmt.has("fps"):
        rate = layout.fmt.number("fps")
    else:
        where = "config_params.lidar_mode" if layout.nested else "lidar_mode"
        raise InputFileError(
            path, f"Ouster metadata field {where} is missing or not WIDTHxRATE, got {mode!r}"
        )
    if not 0 < rate <= 100:
        raise InputFileError(path, f"Ouster metadata gives a frame rate of {rate} Hz")
    return mode, rate


def _beam_to_lidar(beams: _Fields) -> np.ndarray:
    """The beam-to-lidar transform (mm): given from firmware 2.5 / 3.0 on, else a shift
    along x by the beam origin offset."""
    if beams.has("beam_to_lidar_transform"):
        return beams.numbers("beam_to_lidar_transform", 16).reshape(4, 4)
    beam_to_lidar = np.eye(4)
    beam_to_lidar[0, 3] = beams.number("lidar_origin_to_beam_origin_mm")
    return beam_to_lidar
