"""Byte layouts of Ouster lidar packets, per UDP lidar profile, as numpy structured dtypes.

From Ouster's "Lidar data format" documentation and ouster-sdk ``ouster_client/src/
parsing.cpp`` (its ``packet_format``): a LEGACY packet is ``columns_per_packet`` columns of
a 16-byte header (timestamp u64 ns, measurement id u16, frame id u16, encoder count u32), 12
bytes per pixel and a 4-byte status (0xffffffff when valid); every other profile wraps its
columns in a 32-byte packet header (packet type u16 = 1, frame id u16, init id u24, serial
number u40, ...) and a 32-byte footer, with a 12-byte column header (timestamp u64,
measurement id u16, status u16, bit 0 = valid). A column is used when its status bit 0 is set
(true of the legacy all-ones word too) and its measurement id is within the frame.

Pixels (little endian, offsets within the pixel):

| profile | bytes | range | reflectivity | signal | near IR |
|---|---|---|---|---|---|
| LEGACY | 12 | u32 @0 & 0xfffff, mm | u16 @4 | u16 @6 | u16 @8 |
| RNG19_RFL8_SIG16_NIR16 | 12 | u32 @0 & 0x7ffff, mm | u8 @4 | u16 @6 | u16 @8 |
| RNG15_RFL8_NIR8 (low data rate) | 4 | u16 @0 & 0x7fff, 8 mm units | u8 @2 | - | u8 @3 |

The whole batch of a sweep's packets is viewed through one dtype and decoded at once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

IMU_PACKET_SIZE = 48  # LEGACY IMU profile


@dataclass(frozen=True)
class LidarProfile:
    name: str
    legacy: bool
    pixel_size: int
    range_mask: int
    range_shift: int  # range in mm = (word & mask) << shift
    pixel_fields: tuple[tuple[str, str, int], ...]  # (name, dtype, offset) besides range

    @property
    def packet_header(self) -> int:
        return 0 if self.legacy else 32

    @property
    def packet_footer(self) -> int:
        return 0 if self.legacy else 32

    @property
    def column_header(self) -> int:
        return 16 if self.legacy else 12

    @property
    def column_footer(self) -> int:
        return 4 if self.legacy else 0

    def column_size(self, pixels: int) -> int:
        return self.column_header + pixels * self.pixel_size + self.column_footer

    def packet_size(self, pixels: int, columns: int) -> int:
        return self.packet_header + columns * self.column_size(pixels) + self.packet_footer

    def pixel_dtype(self) -> np.dtype:
        range_type = "<u2" if self.pixel_size == 4 else "<u4"
        names = ["range", *(f[0] for f in self.pixel_fields)]
        formats = [range_type, *(f[1] for f in self.pixel_fields)]
        offsets = [0, *(f[2] for f in self.pixel_fields)]
        return np.dtype(
            {"names": names, "formats": formats, "offsets": offsets, "itemsize": self.pixel_size}
        )

    def packet_dtype(self, pixels: int, columns: int) -> np.dtype:
        """One lidar packet: ``frame_id`` (eUDP: packet header; legacy: in each column),
        ``columns`` with ``timestamp``, ``measurement_id``, ``status`` and ``pixels``."""
        pixel = np.dtype((self.pixel_dtype(), (pixels,)))
        status_at = self.column_header + pixels * self.pixel_size if self.legacy else 10
        col_names = ["timestamp", "measurement_id", "status", "pixels"]
        col_formats = ["<u8", "<u2", "<u4" if self.legacy else "<u2", pixel]
        col_offsets = [0, 8, status_at, self.column_header]
        if self.legacy:
            col_names.append("frame_id")
            col_formats.append("<u2")
            col_offsets.append(10)
        column = np.dtype(
            {
                "names": col_names,
                "formats": col_formats,
                "offsets": col_offsets,
                "itemsize": self.column_size(pixels),
            }
        )
        names, formats, offsets = (
            ["columns"],
            [np.dtype((column, (columns,)))],
            [self.packet_header],
        )
        if not self.legacy:
            names += ["packet_type", "frame_id", "ids"]
            formats += ["<u2", "<u2", "<u8"]  # ids: init id (24 bits) then serial (40 bits)
            offsets += [0, 2, 4]
        return np.dtype(
            {
                "names": names,
                "formats": formats,
                "offsets": offsets,
                "itemsize": self.packet_size(pixels, columns),
            }
        )

    def ranges_mm(self, pixels: np.ndarray) -> np.ndarray:
        """Range in mm (uint32) of a structured array of pixels."""
        words = pixels["range"].astype(np.uint32)
        words &= self.range_mask
        return words << self.range_shift if self.range_shift else words


PROFILES = {
    p.name: p
    for p in (
        LidarProfile(
            "LEGACY",
            True,
            12,
            0xFFFFF,
            0,
            (("reflectivity", "<u2", 4), ("signal", "<u2", 6), ("near_ir", "<u2", 8)),
        ),
        LidarProfile(
            "RNG19_RFL8_SIG16_NIR16",
            False,
            12,
            0x7FFFF,
            0,
            (("reflectivity", "u1", 4), ("signal", "<u2", 6), ("near_ir", "<u2", 8)),
        ),
        LidarProfile(
            "RNG15_RFL8_NIR8",
            False,
            4,
            0x7FFF,
            3,
            (("reflectivity", "u1", 2), ("near_ir", "u1", 3)),
        ),
    )
}
# profiles Ouster firmware can send that this reader does not decode (dual returns, zones, ...)
KNOWN_UNSUPPORTED = (
    "RNG19_RFL8_SIG16_NIR16_DUAL",
    "RNG15_RFL8_NIR8_DUAL",
    "RNG15_RFL8_WIN8",
    "RNG15_RFL8_NIR8_ZONE16",
    "RNG19_RFL8_SIG16_NIR16_ZONE16",
    "FIVE_WORD_PIXEL",
    "FUSA_RNG15_RFL8_NIR8_DUAL",
)
