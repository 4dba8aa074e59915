"""Ouster lidar packets -> organised frames (range image, reflectivity, column timestamps).

A frame (one rotation) is the run of packets with one frame id. Its packets are copied into a
preallocated batch buffer of one frame's worth and decoded together, through the profile's
structured dtype (``ouster_profiles``), into (H, W) images indexed by beam and measurement id,
as ouster-sdk's ``ScanBatcher`` fills a ``LidarScan``: columns without the valid status bit
have range 0, columns past the frame width are dropped, and a packet late from the frame
just finished is dropped rather than starting a frame of its own. So memory is one frame,
whatever the length of the recording.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from paloc.errors import InputFileError
from paloc.io.ouster_metadata import OusterMetadata
from paloc.io.udp_datagrams import UdpDatagram

log = logging.getLogger(__name__)

LIDAR_PACKET_TYPE = 1
_SERIAL_BITS = (1 << 40) - 1


@dataclass
class OusterFrame:
    """One frame as the sensor measured it (staggered: column = measurement id).

    The images are stored column by column, (W, H), the order in which packets fill them and
    points are taken in time order; ``range_mm`` and ``reflectivity`` are their (H, W) views,
    the layout of ouster-sdk's ``LidarScan`` fields.
    """

    frame_id: int
    range_wh: np.ndarray  # (W, H) uint32 mm, 0 = no return or column not valid
    reflectivity_wh: np.ndarray  # (W, H) uint16
    timestamp_ns: np.ndarray  # (W,) uint64, 0 for columns not received
    valid: np.ndarray  # (W,) bool: received with the valid status bit
    packets: int = 0

    @property
    def range_mm(self) -> np.ndarray:
        """(H, W) range image in mm."""
        return self.range_wh.T

    @property
    def reflectivity(self) -> np.ndarray:
        """(H, W) reflectivity image."""
        return self.reflectivity_wh.T

    @property
    def columns(self) -> int:
        return int(self.valid.sum())

    @property
    def first_ns(self) -> int:
        """Timestamp of the first valid column (of the lowest measurement id)."""
        return int(self.timestamp_ns[np.argmax(self.valid)])


class FrameAssembler:
    """Feed lidar datagrams in file order (``add``); complete frames come out of ``add`` and
    ``finish``. ``path`` names the pcap in errors."""

    def __init__(self, meta: OusterMetadata, path: str):
        self.meta, self.path = meta, path
        self.dtype = meta.profile.packet_dtype(meta.pixels_per_column, meta.columns_per_packet)
        self.size = meta.packet_size
        self.legacy = meta.profile.legacy
        self._batch = np.empty((meta.packets_per_frame, self.size), dtype=np.uint8)
        self._count = 0  # packets in the batch
        self._frame: OusterFrame | None = None
        self._last_id: int | None = None  # frame id of the frame last finished
        self.late = 0  # packets of the previous frame arriving after the next began
        self.foreign = 0  # packets with another init id than the metadata
        self._serial = meta.serial_number

    def add(self, datagram: UdpDatagram) -> OusterFrame | None:
        payload = datagram.payload
        if len(payload) != self.size:
            m = self.meta
            raise InputFileError(
                self.path,
                f"lidar packet of {len(payload)} B on UDP port {datagram.dst_port} (record at "
                f"byte {datagram.offset}); the metadata {m.path.name} describes "
                f"{m.profile.name} packets of {m.columns_per_packet} columns x "
                f"{m.pixels_per_column} pixels = {self.size} B",
            )
        at = 10 + self.meta.profile.packet_header if self.legacy else 2
        frame_id = int.from_bytes(payload[at : at + 2], "little")
        done = None
        if self._frame is not None and frame_id != self._frame.frame_id:
            if frame_id == self._last_id:
                self.late += 1
                return None
            done = self.finish()
        if self._frame is None:
            self._frame = self._new_frame(frame_id)
        if self._count == len(self._batch):
            self._decode()
        self._batch[self._count] = np.frombuffer(payload, dtype=np.uint8)
        self._count += 1
        self._frame.packets += 1
        return done

    def finish(self) -> OusterFrame | None:
        """The frame being assembled, if it has any valid column, and start afresh."""
        self._decode()
        frame, self._frame = self._frame, None
        if frame is None:
            return None
        self._last_id = frame.frame_id
        return frame if frame.valid.any() else None

    def _new_frame(self, frame_id: int) -> OusterFrame:
        h, w = self.meta.pixels_per_column, self.meta.columns_per_frame
        return OusterFrame(
            frame_id,
            np.zeros((w, h), np.uint32),
            np.zeros((w, h), np.uint16),
            np.zeros(w, np.uint64),
            np.zeros(w, bool),
        )

    def _decode(self) -> None:
        """Decode the batched packets into the frame's images, all columns at once."""
        if not self._count or self._frame is None:
            return
        packets = self._batch[: self._count].reshape(-1).view(self.dtype)
        self._count = 0
        if not self.legacy:
            self._check_headers(packets)
        columns = packets["columns"]  # (packets, columns per packet): fields are views
        h = self.meta.pixels_per_column
        mid = columns["measurement_id"].reshape(-1).astype(np.intp)
        inside = mid < self.meta.columns_per_frame
        valid = (columns["status"].reshape(-1) & 1).astype(bool)
        ranges = self.meta.profile.ranges_mm(columns["pixels"]).reshape(-1, h)
        ranges[~valid] = 0
        reflectivity = columns["pixels"]["reflectivity"].reshape(-1, h)
        timestamps = columns["timestamp"].reshape(-1)
        if not inside.all():  # drop the columns of a misconfigured sensor
            mid, valid, ranges = mid[inside], valid[inside], ranges[inside]
            reflectivity, timestamps = reflectivity[inside], timestamps[inside]
        frame = self._frame
        frame.timestamp_ns[mid] = timestamps
        frame.valid[mid] = valid
        frame.range_wh[mid] = ranges
        frame.reflectivity_wh[mid] = reflectivity

    def _check_headers(self, packets: np.ndarray) -> None:
        kinds = packets["packet_type"]
        if (kinds != LIDAR_PACKET_TYPE).any():
            bad = int(kinds[kinds != LIDAR_PACKET_TYPE][0])
            raise InputFileError(
                self.path,
                f"packet type {bad} on the lidar port is not a lidar packet (type 1); is the "
                f"profile {self.meta.profile.name} of {self.meta.path.name} right?",
            )
        ids = packets["ids"]
        serials = (ids >> np.uint64(24)) & np.uint64(_SERIAL_BITS)
        if self._serial is not None and (serials != self._serial).any():
            other = int(serials[serials != self._serial][0])
            raise InputFileError(
                self.path,
                f"lidar packets come from the sensor with serial number {other}, the metadata "
                f"{self.meta.path.name} is of {self._serial}: give that sensor's JSON",
            )
        inits = ids & np.uint64(0xFFFFFF)
        if self.meta.init_id is not None and (inits != self.meta.init_id).any():
            if not self.foreign:
                log.warning(
                    "%s: lidar packets have initialization id %d, the metadata %d (the sensor "
                    "was restarted or reconfigured since the JSON was saved)",
                    self.path,
                    int(inits[inits != self.meta.init_id][0]),
                    self.meta.init_id,
                )
            self.foreign += int((inits != self.meta.init_id).sum())
