"""Decode speed of the Ouster pcap reader on a long recording made of the real sample.

The real OS1-128 sample (shared/real/ouster-sdk-samples: 3 sweeps, 1024 x 10,
RNG15_RFL8_NIR8, ~107 k returns each) is repeated ``--sweeps`` times into one pcap, each copy
with its frame ids and column timestamps moved on, as a recording of that length would be;
``--mtu 1500`` writes every lidar packet as IPv4 fragments, as captures on a standard MTU hold
them. Then, best of ``--repeat``: ``read_frames`` (pcap + UDP + packet decoding), ``read_sweeps``
(+ XYZ, the ``Scan`` the engine gets), ``convert_ouster`` to a ROS1 bag, and the peak traced
memory of ``read_sweeps``.

    .venv/bin/python benchmarks/bench_ouster_pcap.py --sweeps 300 --mtu 1500
"""

from __future__ import annotations

import argparse
import os
import struct
import tempfile
import time
import tracemalloc
from pathlib import Path

from paloc.io.ouster_bag import convert_ouster
from paloc.io.ouster_metadata import OusterMetadata
from paloc.io.ouster_pcap import read_frames, read_sweeps
from paloc.io.udp_datagrams import UdpReader

SAMPLE = Path(__file__).resolve().parents[2] / "shared" / "real" / "ouster-sdk-samples"
PCAP = SAMPLE / "OS-1-128_v2.3.0_1024x10_lb_n3.pcap"
JSON = SAMPLE / "OS-1-128_v2.3.0_1024x10.json"


def _frames(port: int, payload: bytes, ident: int, mtu: int | None) -> list[bytes]:
    udp = struct.pack(">HHHH", port, port, 8 + len(payload), 0) + payload
    step = len(udp) if mtu is None else (mtu - 20) // 8 * 8
    out = []
    for start in range(0, len(udp), step):
        piece = udp[start : start + step]
        flags = (0x2000 if start + step < len(udp) else 0) | start // 8
        ip = struct.pack(">BBHHHBBH4s4s", 0x45, 0, 20 + len(piece), ident, flags, 64, 17, 0,
                         b"\x0a\x05\x05\x01", b"\x0a\x05\x05\x02")  # fmt: skip
        out.append(b"\x02" * 6 + b"\x04" * 6 + b"\x08\x00" + ip + piece)
    return out


def write_long_pcap(path: Path, meta: OusterMetadata, sweeps: int, mtu: int | None) -> int:
    """The sample repeated until ``sweeps`` sweeps; returns the lidar packets written."""
    lidar = [d for d in UdpReader(PCAP, {meta.udp_port_lidar}) if len(d.payload) == 8448]
    imu = list(UdpReader(PCAP, {meta.udp_port_imu}))
    per_packet = meta.columns_per_packet
    col_size = 12 + meta.pixels_per_column * meta.profile.pixel_size
    span_ns = 300_000_000  # the sample's 3 sweeps
    copies = -(-sweeps // 3)
    count = ident = 0
    with path.open("wb") as f:
        f.write(struct.pack("<IHHiIII", 0xA1B2C3D4, 2, 4, 0, 0, 65535, 1))
        for k in range(copies):
            for d in sorted(lidar + imu, key=lambda d: d.capture_ns):
                payload = bytearray(d.payload)
                if len(payload) == 8448:
                    frame_id = (struct.unpack_from("<H", payload, 2)[0] + 3 * k) & 0xFFFF
                    struct.pack_into("<H", payload, 2, frame_id)
                    for j in range(per_packet):
                        at = 32 + j * col_size
                        t = struct.unpack_from("<Q", payload, at)[0]
                        struct.pack_into("<Q", payload, at, t + k * span_ns)
                    count += 1
                else:
                    for at in (0, 8, 16):
                        t = struct.unpack_from("<Q", payload, at)[0]
                        struct.pack_into("<Q", payload, at, t + k * span_ns)
                capture = d.capture_ns + k * span_ns
                for frame in _frames(d.dst_port, bytes(payload), ident & 0xFFFF, mtu):
                    sec, ns = divmod(capture, 1_000_000_000)
                    f.write(struct.pack("<IIII", sec, ns // 1000, len(frame), len(frame)))
                    f.write(frame)
                ident += 1
    return count


def best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sweeps", type=int, default=300)
    parser.add_argument("--mtu", type=int, default=None, help="fragment lidar packets at this MTU")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    meta = OusterMetadata.load(JSON)
    print(f"load before: {os.getloadavg()[0]:.2f}")
    with tempfile.TemporaryDirectory() as tmp:
        pcap = Path(tmp) / "long.pcap"
        packets = write_long_pcap(pcap, meta, args.sweeps, args.mtu)
        size_mb = pcap.stat().st_size / 1e6
        n = sum(1 for _ in read_frames(pcap, meta))
        points = sum(len(s) for s in read_sweeps(pcap, meta))
        t_frames = best(lambda: sum(1 for _ in read_frames(pcap, meta)), args.repeat)
        t_sweeps = best(lambda: sum(1 for _ in read_sweeps(pcap, meta)), args.repeat)
        tracemalloc.start()
        sum(1 for _ in read_sweeps(pcap, meta))
        peak = tracemalloc.get_traced_memory()[1] / 1e6
        tracemalloc.stop()
        bag = Path(tmp) / "long.bag"

        def convert() -> None:
            convert_ouster(pcap, meta, bag, overwrite=True)

        t_bag = best(convert, max(1, args.repeat - 1))
    frag = f"fragmented at MTU {args.mtu}" if args.mtu else "unfragmented"
    print(
        f"{n} sweeps ({packets} lidar packets, {frag}), {size_mb:.0f} MB pcap, "
        f"{points / n:.0f} points/sweep"
    )
    print("| stage | s | sweeps/s | Mpoints/s | pcap MB/s |")
    print("|---|---|---|---|---|")
    for name, t in (("read_frames", t_frames), ("read_sweeps", t_sweeps), ("to ROS1 bag", t_bag)):
        print(f"| {name} | {t:.2f} | {n / t:.0f} | {points / t / 1e6:.1f} | {size_mb / t:.0f} |")
    print(f"peak traced memory of read_sweeps: {peak:.0f} MB")
    print(f"load after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
