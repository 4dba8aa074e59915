"""Records of a classic libpcap file, streamed one at a time.

Sensor recorders (Ouster Studio, ``ouster-cli``, tcpdump, Wireshark's "pcap" output) write the
classic container: a 24-byte global header whose magic gives the byte order and whether the
record times are in micro- or nanoseconds, then records of a 16-byte header and the captured
bytes. Every length is checked against the bytes that are actually there before anything is
read or allocated, so a cut or corrupt file is one ``InputFileError`` naming the file and the
byte offset. pcapng (Wireshark's default) is told apart by its magic and refused with the
``editcap`` command that converts it.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

from paloc.errors import InputFileError

GLOBAL_HEADER = 24
RECORD_HEADER = 16
MAX_RECORD = 262_144  # tcpdump's largest snaplen; longer records are corruption
PCAPNG_MAGIC = b"\x0a\x0d\x0d\x0a"
# magic as it reads little-endian -> (byte order, ticks per second of the fraction field)
_MAGICS = {
    0xA1B2C3D4: ("<", 1_000_000),
    0xD4C3B2A1: (">", 1_000_000),
    0xA1B23C4D: ("<", 1_000_000_000),
    0x4D3CB2A1: (">", 1_000_000_000),
}
LINKTYPE_NULL = 0
LINKTYPE_ETHERNET = 1
LINKTYPE_RAW = 101
LINKTYPE_LINUX_SLL = 113
LINKTYPE_IPV4 = 228
LINKTYPE_LINUX_SLL2 = 276


@dataclass(frozen=True)
class PcapHeader:
    byte_order: str  # "<" or ">"
    ticks_per_s: int  # 1e6 (microsecond magic) or 1e9 (nanosecond magic)
    snaplen: int
    linktype: int


@dataclass(frozen=True)
class PcapRecord:
    """One captured frame: capture time in ns, its bytes (link layer included), where it is."""

    capture_ns: int
    data: bytes
    offset: int  # byte offset of the record header in the file
    original_length: int  # length on the wire; > len(data) when the capture cut it


def read_header(f: BinaryIO, path: Path) -> PcapHeader:
    """The global header; InputFileError if the file is not a classic pcap."""
    head = f.read(GLOBAL_HEADER)
    if head[:4] == PCAPNG_MAGIC:
        raise InputFileError(
            path,
            "pcapng files are not supported; convert to classic pcap with "
            "`editcap -F pcap IN.pcapng OUT.pcap`",
        )
    if len(head) < GLOBAL_HEADER:
        raise InputFileError(path, f"not a pcap file: {len(head)} bytes, the header needs 24")
    magic = struct.unpack_from("<I", head)[0]
    if magic not in _MAGICS:
        raise InputFileError(path, f"not a pcap file (magic 0x{magic:08x})")
    order, ticks = _MAGICS[magic]
    major, _minor, _zone, _sigfigs, snaplen, linktype = struct.unpack_from(
        order + "HHiIII", head, 4
    )
    if major != 2:
        raise InputFileError(path, f"unsupported pcap version {major} (expected 2)")
    return PcapHeader(order, ticks, snaplen, linktype & 0x0FFFFFFF)  # upper bits: FCS info


def check_pcap(path: str | Path) -> PcapHeader:
    """The global header of a pcap, so that a file that is not one (or is pcapng) is told
    before anything else is looked up; InputFileError otherwise."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            return read_header(f, path)
    except OSError as err:
        raise InputFileError(path, f"cannot open: {err.strerror or err}") from None


def pcap_records(path: str | Path) -> Iterator[tuple[PcapHeader, PcapRecord]]:
    """(global header, record) for each record, in file order, one record in memory at a time."""
    path = Path(path)
    try:
        f = path.open("rb")
    except OSError as err:
        raise InputFileError(path, f"cannot open: {err.strerror or err}") from None
    with f:
        header = read_header(f, path)
        record = struct.Struct(header.byte_order + "IIII")
        offset = GLOBAL_HEADER
        while True:
            head = f.read(RECORD_HEADER)
            if not head:
                return
            if len(head) < RECORD_HEADER:
                raise InputFileError(
                    path, f"truncated: record header at byte {offset} has {len(head)} of 16 bytes"
                )
            sec, frac, incl, orig = record.unpack(head)
            if frac >= header.ticks_per_s or incl > MAX_RECORD or incl > orig:
                raise InputFileError(
                    path,
                    f"corrupt record header at byte {offset} "
                    f"(captured {incl} B of {orig} B, time fraction {frac})",
                )
            data = f.read(incl)
            if len(data) < incl:
                raise InputFileError(
                    path,
                    f"truncated: record at byte {offset} promises {incl} bytes, "
                    f"{len(data)} are there",
                )
            capture_ns = sec * 1_000_000_000 + frac * (1_000_000_000 // header.ticks_per_s)
            yield header, PcapRecord(capture_ns, data, offset, orig)
            offset += RECORD_HEADER + incl
