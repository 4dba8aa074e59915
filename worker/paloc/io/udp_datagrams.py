"""UDP datagrams out of pcap records: link layer, IPv4 (fragments reassembled) or IPv6, UDP.

An Ouster lidar packet (3-25 kB) is larger than a 1500-byte MTU, so unless the network runs
jumbo frames, a capture holds it as IPv4 fragments; only the first one carries the UDP header,
so fragments are kept (by source, destination, protocol and IP id) until the datagram is
whole, whatever its port. Ethernet (with 802.1Q / QinQ tags), Linux cooked captures (SLL,
SLL2, as ``tcpdump -i any`` writes them), BSD loopback and raw IP link types are read.

Structural corruption (a fragment past 64 KiB, fragments that overlap with different bytes, a
UDP length that disagrees with its IP datagram) is an ``InputFileError`` naming the byte
offset of the record; so is a datagram to one of the ``ports`` of interest that the capture
cut short (snaplen). Datagrams never completed (a capture that starts or ends mid-datagram)
are counted in ``UdpStats.incomplete``. At most ``MAX_PENDING`` datagrams are reassembled at a
time, so memory stays bounded whatever the file holds.
"""

from __future__ import annotations

import struct
from collections import Counter
from collections.abc import Collection, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from paloc.errors import InputFileError
from paloc.io.pcap_file import (
    LINKTYPE_ETHERNET,
    LINKTYPE_IPV4,
    LINKTYPE_LINUX_SLL,
    LINKTYPE_LINUX_SLL2,
    LINKTYPE_NULL,
    LINKTYPE_RAW,
    PcapRecord,
    pcap_records,
)

ETH_IPV4 = 0x0800
ETH_IPV6 = 0x86DD
ETH_VLAN = (0x8100, 0x88A8, 0x9100)
IP_UDP = 17
UDP_HEADER = 8
MAX_DATAGRAM = 65_535
MAX_PENDING = 256  # datagrams being reassembled at once (a sensor sends a few at a time)


@dataclass(frozen=True)
class UdpDatagram:
    capture_ns: int  # capture time of the record that completed it
    src_port: int
    dst_port: int
    payload: bytes
    offset: int  # byte offset in the file of that record


@dataclass
class UdpStats:
    """What a pass over the file met besides the datagrams it yielded."""

    records: int = 0
    datagrams: int = 0
    fragmented: int = 0  # datagrams reassembled from more than one fragment
    incomplete: int = 0  # fragments of datagrams never completed (or evicted)
    not_udp: int = 0  # records that are not UDP over IPv4/IPv6 (ARP, TCP, ...)
    cut: int = 0  # datagrams the capture cut short (snaplen), to ports not of interest
    corrupt: int = 0  # datagrams to ports not of interest whose UDP length is wrong
    # (dst port, payload length) -> datagrams, for "no packets on port X" messages
    sizes: Counter = field(default_factory=Counter)


def _network_layer(linktype: int, data: bytes) -> tuple[int, int] | None:
    """(ethertype, offset of the IP header) of a frame, None if it carries no IP."""
    if linktype == LINKTYPE_ETHERNET:
        if len(data) < 14:
            return None
        at, ethertype = 14, int.from_bytes(data[12:14], "big")
        while ethertype in ETH_VLAN and len(data) >= at + 4:
            ethertype, at = int.from_bytes(data[at + 2 : at + 4], "big"), at + 4
        return ethertype, at
    if linktype == LINKTYPE_LINUX_SLL:
        return (int.from_bytes(data[14:16], "big"), 16) if len(data) >= 16 else None
    if linktype == LINKTYPE_LINUX_SLL2:
        return (int.from_bytes(data[0:2], "big"), 20) if len(data) >= 20 else None
    if linktype == LINKTYPE_NULL:  # address family in the capturing host's byte order
        if len(data) < 4:
            return None
        family = min(int.from_bytes(data[:4], "little"), int.from_bytes(data[:4], "big"))
        return (ETH_IPV4 if family == 2 else ETH_IPV6 if family in (24, 28, 30) else 0), 4
    if linktype in (LINKTYPE_RAW, LINKTYPE_IPV4, 12, 14):
        version = data[0] >> 4 if data else 0
        return (ETH_IPV4 if version == 4 else ETH_IPV6 if version == 6 else 0), 0
    raise ValueError(linktype)


class _Fragments:
    """The fragments of one IPv4 datagram so far. Fragments arriving in order (as a sensor
    sends them) are appended; any other order takes the general path, which checks overlaps."""

    def __init__(self) -> None:
        self.pieces: dict[int, bytes] = {}
        self.end: int | None = None  # payload length, known from the last fragment
        self.filled = 0  # end of the bytes received from 0 on, while they come in order
        self.in_order = True
        self.size = 0  # bytes received

    def add(self, start: int, data: bytes, more: bool) -> bytes | None:
        """Add one fragment; the whole payload once every byte is there. ValueError if the
        fragment contradicts the others."""
        stop = start + len(data)
        if stop > MAX_DATAGRAM:
            raise ValueError(f"fragment ends at byte {stop}, past the 65535 of an IP datagram")
        if more and len(data) % 8:
            raise ValueError(f"a non-last fragment of {len(data)} bytes (not a multiple of 8)")
        if not more:
            if self.end is not None and self.end != stop:
                raise ValueError(f"two last fragments, ending at {self.end} and {stop}")
            self.end = stop
        if self.end is not None and stop > self.end:
            raise ValueError(f"fragment ends at byte {stop}, past the datagram end {self.end}")
        if self.in_order and start == self.filled:
            self.pieces[start] = data
            self.filled = stop
            self.size += len(data)
            if self.filled == self.end:
                return b"".join(self.pieces.values())
            return None
        self.in_order = False
        for other_start, other in self.pieces.items():
            lo, hi = max(start, other_start), min(stop, other_start + len(other))
            if (
                lo < hi
                and data[lo - start : hi - start] != other[lo - other_start : hi - other_start]
            ):
                raise ValueError(f"overlapping fragments differ at bytes {lo}-{hi}")
        if start in self.pieces:
            self.size -= len(self.pieces[start])
        self.pieces[start] = data
        self.size += len(data)
        if self.end is None or self.size < self.end:
            return None
        covered = 0
        for piece_start in sorted(self.pieces):
            if piece_start > covered:
                return None
            covered = max(covered, piece_start + len(self.pieces[piece_start]))
        if covered < self.end:
            return None
        out = bytearray(self.end)
        for piece_start, piece in self.pieces.items():
            out[piece_start : piece_start + len(piece)] = piece
        return bytes(out)


class UdpReader:
    """Iterate the UDP datagrams of a pcap: ``for d in UdpReader(path, ports={7502}): ...``.

    ``ports``: the destination ports whose datagrams matter; only those are yielded (all if
    None) and only a cut datagram to one of them is an error. ``stats`` is filled as it goes.
    """

    def __init__(self, path: str | Path, ports: Collection[int] | None = None):
        self.path = Path(path)
        self.ports = None if ports is None else frozenset(ports)
        self.stats = UdpStats()
        self._pending: dict[tuple, _Fragments] = {}

    def __iter__(self) -> Iterator[UdpDatagram]:
        for header, record in pcap_records(self.path):
            self.stats.records += 1
            try:
                found = _network_layer(header.linktype, record.data)
            except ValueError:
                raise InputFileError(
                    self.path, f"unsupported pcap link type {header.linktype} (Ethernet expected)"
                ) from None
            datagram = None
            if found is not None and found[0] == ETH_IPV4:
                datagram = self._ipv4(record, found[1])
            elif found is not None and found[0] == ETH_IPV6:
                datagram = self._ipv6(record, found[1])
            else:
                self.stats.not_udp += 1
            if datagram is not None:
                yield datagram
        self.stats.incomplete += sum(len(f.pieces) for f in self._pending.values())
        self._pending.clear()

    def _error(self, record: PcapRecord, problem: str) -> InputFileError:
        return InputFileError(self.path, f"{problem} (record at byte {record.offset})")

    def _ipv4(self, record: PcapRecord, at: int) -> UdpDatagram | None:
        data = record.data
        if len(data) < at + 20:
            return self._short(record, "IPv4 header")
        ihl = (data[at] & 0x0F) * 4
        total, ident, flags_frag = struct.unpack_from(">HHH", data, at + 2)
        proto = data[at + 9]
        if data[at] >> 4 != 4 or ihl < 20 or total < ihl:
            raise self._error(record, f"corrupt IPv4 header (header {ihl} B, total {total} B)")
        if proto != IP_UDP:
            self.stats.not_udp += 1
            return None
        cut = at + total > len(data)
        body = data[at + ihl : at + total]
        more, start = bool(flags_frag & 0x2000), (flags_frag & 0x1FFF) * 8
        if not more and start == 0:
            return self._udp(record, body, cut)
        if cut:  # a cut fragment cannot be reassembled; the first one names its port
            if start == 0 and len(body) >= 4:
                self._cut(record, int.from_bytes(body[2:4], "big"), len(body), None)
            self.stats.cut += 1
            return None
        key = (data[at + 12 : at + 20], ident)
        fragments = self._pending.pop(key, None) or _Fragments()
        try:
            whole = fragments.add(start, body, more)
        except ValueError as err:
            raise self._error(record, f"corrupt IPv4 fragment: {err}") from None
        if whole is None:
            self._pending[key] = fragments  # re-inserted last: the oldest is evicted first
            if len(self._pending) > MAX_PENDING:
                oldest = next(iter(self._pending))
                self.stats.incomplete += len(self._pending.pop(oldest).pieces)
            return None
        self.stats.fragmented += 1
        return self._udp(record, whole, False)

    def _ipv6(self, record: PcapRecord, at: int) -> UdpDatagram | None:
        data = record.data
        if len(data) < at + 40:
            return self._short(record, "IPv6 header")
        length, next_header = struct.unpack_from(">HB", data, at + 4)
        if next_header != IP_UDP:  # extension headers (IPv6 fragments) are not read
            self.stats.not_udp += 1
            return None
        body = data[at + 40 : at + 40 + length]
        return self._udp(record, body, at + 40 + length > len(data))

    def _short(self, record: PcapRecord, what: str) -> None:
        if record.original_length > len(record.data):
            self.stats.cut += 1
            return None
        raise self._error(record, f"frame of {len(record.data)} B too short for its {what}")

    def _cut(self, record: PcapRecord, port: int, got: int, length: int | None) -> None:
        """InputFileError if the capture cut a datagram to a port of interest."""
        if self.ports is None or port in self.ports:
            of = "" if length is None else f" of {length}"
            raise self._error(
                record,
                f"UDP datagram to port {port} cut to {got}{of} B by the capture (snaplen "
                f"{len(record.data)} B; record with `tcpdump -s 0`)",
            )

    def _udp(self, record: PcapRecord, body: bytes, cut: bool) -> UdpDatagram | None:
        if len(body) < UDP_HEADER:
            if cut:
                self.stats.cut += 1
                return None
            raise self._error(record, f"UDP datagram of {len(body)} B has no room for its header")
        src, dst, length = struct.unpack_from(">HHH", body)
        wanted = self.ports is None or dst in self.ports
        if length < UDP_HEADER or length > len(body):
            if cut or (length > len(body) and record.original_length > len(record.data)):
                self._cut(record, dst, len(body), length)
                self.stats.cut += 1
                return None
            if not wanted:  # a bad datagram to another port does not change what is read
                self.stats.corrupt += 1
                return None
            raise self._error(
                record, f"UDP length {length} disagrees with its {len(body)}-byte IP payload"
            )
        self.stats.datagrams += 1
        self.stats.sizes[(dst, length - UDP_HEADER)] += 1
        if not wanted:
            return None
        return UdpDatagram(record.capture_ns, src, dst, body[UDP_HEADER:length], record.offset)
