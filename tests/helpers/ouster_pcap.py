"""Synthetic Ouster recordings for the pcap reader's tests, written from the documented layouts.

The packets are packed byte by byte at the offsets of Ouster's "Lidar data format" (not with
the reader's dtypes), then wrapped in UDP / IPv4 (optionally fragmented at an MTU, with a VLAN
tag) / Ethernet or Linux SLL, in a classic pcap of either byte order and time resolution.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

# (pixel bytes, range word bytes, range units in mm, reflectivity offset, reflectivity bytes)
PIXEL = {
    "LEGACY": (12, 4, 1, 4, 2),
    "RNG19_RFL8_SIG16_NIR16": (12, 4, 1, 4, 1),
    "RNG15_RFL8_NIR8": (4, 2, 8, 2, 1),
}
LIDAR_PORT, IMU_PORT = 7502, 7503
INIT_ID, SERIAL = 4242, 992100000123


def metadata(
    profile: str = "RNG15_RFL8_NIR8",
    pixels: int = 16,
    columns: int = 64,
    per_packet: int = 16,
    simple: bool = False,
    lidar_port: int | None = LIDAR_PORT,
) -> dict:
    """A flat (firmware 2.x) metadata JSON; ``simple``: beams straight out of the origin (no
    azimuth offsets, no beam origin offset, identity lidar-to-sensor), so xyz is plain polar."""
    alt = np.linspace(15.0, -15.0, pixels)
    az = np.zeros(pixels) if simple else np.tile([3.0, 1.0, -1.0, -3.0], pixels // 4 + 1)[:pixels]
    l2s = (
        np.eye(4)
        if simple
        else np.array([[-1, 0, 0, 0], [0, -1, 0, 0], [0, 0, 1, 36.18], [0] * 3 + [1]])
    )
    return {
        "prod_line": f"OS-1-{pixels}",
        "prod_sn": str(SERIAL),
        "build_rev": "v2.3.0",
        "initialization_id": INIT_ID,
        "lidar_mode": f"{columns}x10",
        "udp_port_lidar": lidar_port,
        "udp_port_imu": IMU_PORT,
        "beam_altitude_angles": alt.tolist(),
        "beam_azimuth_angles": az.tolist(),
        "lidar_origin_to_beam_origin_mm": 0.0 if simple else 15.806,
        "lidar_to_sensor_transform": l2s.reshape(-1).tolist(),
        "imu_to_sensor_transform": [1, 0, 0, 6.253, 0, 1, 0, -11.775, 0, 0, 1, 7.645, 0, 0, 0, 1],
        "data_format": {
            "pixels_per_column": pixels,
            "columns_per_packet": per_packet,
            "columns_per_frame": columns,
            "column_window": [0, columns - 1],
            "pixel_shift_by_row": [0] * pixels,
            "udp_profile_lidar": profile,
            "udp_profile_imu": "LEGACY",
        },
    }


def lidar_packets(
    meta: dict,
    range_mm: np.ndarray,
    reflectivity: np.ndarray,
    timestamps_ns: np.ndarray,
    frame_id: int,
    valid: np.ndarray | None = None,
) -> list[bytes]:
    """The packets of one frame: ``range_mm``/``reflectivity`` (H, W), ``timestamps_ns`` (W,)."""
    fmt = meta["data_format"]
    profile, per_packet = fmt["udp_profile_lidar"], fmt["columns_per_packet"]
    h, w = range_mm.shape
    pixel, word, unit, refl_at, refl_size = PIXEL[profile]
    legacy = profile == "LEGACY"
    col_header = 16 if legacy else 12
    col_size = col_header + h * pixel + (4 if legacy else 0)
    valid = np.ones(w, bool) if valid is None else valid
    packets = []
    for first in range(0, w, per_packet):
        buf = bytearray((0 if legacy else 64) + per_packet * col_size)
        if not legacy:  # packet header: type, frame id, init id (24 bits), serial (40 bits)
            struct.pack_into("<HH", buf, 0, 1, frame_id)
            buf[4:7] = INIT_ID.to_bytes(3, "little")
            buf[7:12] = SERIAL.to_bytes(5, "little")
        for j in range(per_packet):
            m = first + j
            at = (0 if legacy else 32) + j * col_size
            struct.pack_into("<QH", buf, at, int(timestamps_ns[m]), m)
            if legacy:
                struct.pack_into("<HI", buf, at + 10, frame_id, m * 90112 // w)
                struct.pack_into("<I", buf, at + col_size - 4, 0xFFFFFFFF if valid[m] else 0)
            else:
                struct.pack_into("<H", buf, at + 10, 1 if valid[m] else 0)
            for i in range(h):
                px = at + col_header + i * pixel
                raw = int(range_mm[i, m]) // unit
                buf[px : px + word] = raw.to_bytes(word, "little")
                if profile == "RNG15_RFL8_NIR8":
                    buf[px + 1] |= 0x80 if i % 2 else 0  # a flag bit above the 15 range bits
                else:
                    buf[px + 2] |= 0xA0  # flag bits above the range bits (19/20)
                refl = int(reflectivity[i, m]).to_bytes(refl_size, "little")
                buf[px + refl_at : px + refl_at + refl_size] = refl
        packets.append(bytes(buf))
    return packets


def imu_packet(t_ns: int, acc_g: tuple, gyr_dps: tuple) -> bytes:
    return struct.pack("<QQQ6f", t_ns - 400_000, t_ns - 200_000, t_ns, *acc_g, *gyr_dps)


@dataclass
class Datagram:
    port: int
    payload: bytes
    capture_ns: int = 1_700_000_000_000_000_000


def _ip_checksum(header: bytes) -> int:
    total = sum(struct.unpack(f">{len(header) // 2}H", header))
    while total >> 16:
        total = (total & 0xFFFF) + (total >> 16)
    return ~total & 0xFFFF


def frames_of(
    d: Datagram, ident: int, mtu: int | None, vlan: bool, sll: bool, reverse: bool = False
) -> list[bytes]:
    """Link-layer frames carrying one UDP datagram (IPv4 fragments when longer than ``mtu``,
    last fragment first when ``reverse``)."""
    udp = struct.pack(">HHHH", d.port, d.port, 8 + len(d.payload), 0) + d.payload
    step = len(udp) if mtu is None else (mtu - 20) // 8 * 8
    out = []
    for start in range(0, len(udp), step):
        piece = udp[start : start + step]
        more = start + step < len(udp)
        flags = (0x2000 if more else 0) | (start // 8)
        ip = struct.pack(
            ">BBHHHBBH4s4s", 0x45, 0, 20 + len(piece), ident, flags, 64, 17, 0,
            bytes([10, 5, 5, 1]), bytes([10, 5, 5, 2]),
        )  # fmt: skip
        ip = ip[:10] + struct.pack(">H", _ip_checksum(ip)) + ip[12:]
        if sll:
            link = struct.pack(">HHH8sH", 0, 1, 6, b"\x00" * 8, 0x0800)
        else:
            tag = struct.pack(">HH", 0x8100, 7) if vlan else b""
            link = b"\x02" * 6 + b"\x04" * 6 + tag + struct.pack(">H", 0x0800)
        out.append(link + ip + piece)
    return out[::-1] if reverse else out


def write_pcap(
    path: Path,
    datagrams: list[Datagram],
    order: str = "<",
    nano: bool = False,
    mtu: int | None = None,
    vlan: bool = False,
    sll: bool = False,
    reverse: bool = False,
    snaplen: int = 65535,
) -> Path:
    """A classic pcap of ``datagrams`` in ``order`` byte order, micro- or nanosecond stamps;
    frames longer than ``snaplen`` are cut to it, as a capture with that snaplen does."""
    magic = 0xA1B23C4D if nano else 0xA1B2C3D4
    ticks = 1_000_000_000 if nano else 1_000_000
    with Path(path).open("wb") as f:
        f.write(struct.pack(order + "IHHiIII", magic, 2, 4, 0, 0, snaplen, 113 if sll else 1))
        for ident, d in enumerate(datagrams):
            sec, frac = divmod(d.capture_ns, 1_000_000_000)
            for frame in frames_of(d, ident & 0xFFFF, mtu, vlan, sll, reverse):
                frac_ticks = frac * ticks // 1_000_000_000
                kept = frame[:snaplen]
                f.write(struct.pack(order + "IIII", sec, frac_ticks, len(kept), len(frame)))
                f.write(kept)
    return Path(path)


def polar_xyz(meta: dict, range_mm: np.ndarray) -> np.ndarray:
    """(H, W, 3) metres by Ouster's formula, pixel by pixel in plain Python math."""
    import math

    h, w = range_mm.shape
    out = np.zeros((h, w, 3))
    n = meta["lidar_origin_to_beam_origin_mm"]
    T = np.asarray(meta["lidar_to_sensor_transform"], float).reshape(4, 4)
    for i in range(h):
        az = -math.radians(meta["beam_azimuth_angles"][i])
        alt = math.radians(meta["beam_altitude_angles"][i])
        for m in range(w):
            r = float(range_mm[i, m])
            if r == 0:
                continue
            enc = 2 * math.pi * (1 - m / w)
            x = (r - n) * math.cos(enc + az) * math.cos(alt) + n * math.cos(enc)
            y = (r - n) * math.sin(enc + az) * math.cos(alt) + n * math.sin(enc)
            z = (r - n) * math.sin(alt)
            out[i, m] = (T[:3, :3] @ [x, y, z] + T[:3, 3]) * 1e-3
    return out
