"""What kind of bag a path is, what its libraries raise, and how its data is stored.

Opening a bag goes through several libraries (rosbags, mcap, apsw, zstd), each with its own
exceptions and its own way of listing compression. This module keeps that file-level
knowledge in one place: the format of a path (checked against the file's magic bytes), the
exception types that mean "not a (complete) bag" and the error that says so, and the files
and compression a bag is stored in, as ``paloc inspect`` reports them.
"""

from __future__ import annotations

import sqlite3
import struct
from pathlib import Path
from typing import Any

from paloc.errors import InputFileError
from paloc.io.bag_decompression import DecompressionLimitError

_MAGIC = {"ros1": b"#ROSBAG V2.0\n", "mcap": b"\x89MCAP0\r\n", "sqlite": b"SQLite format 3\x00"}


def corrupt_bag(path: Path, detail: str) -> InputFileError:
    """The one-line error of a bag whose records do not hold together."""
    return InputFileError(path, f"corrupt or truncated bag: {detail}")


def bag_errors() -> tuple[type[BaseException], ...]:
    """Exceptions the bag libraries raise on files that are not (complete) bags."""
    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag1 import ReaderError as Reader1Error
    from rosbags.rosbag2 import ReaderError as Reader2Error
    from rosbags.serde import SerdeError

    errors: list[type[BaseException]] = [
        AnyReaderError,
        Reader1Error,
        Reader2Error,
        SerdeError,
        OSError,
        EOFError,
        struct.error,
        sqlite3.DatabaseError,
        UnicodeDecodeError,
        OverflowError,  # a corrupt record length...
        MemoryError,  # ...or one that asks for terabytes
        AssertionError,  # rosbags' own consistency checks (index vs record)
        KeyError,  # a message record naming a connection the index does not have
        DecompressionLimitError,  # a chunk that expands past its declared size
    ]
    try:
        import apsw  # rosbags' sqlite3 storage

        errors.append(apsw.Error)
    except ImportError:  # pragma: no cover
        pass
    try:
        from mcap.exceptions import McapError

        errors.append(McapError)
    except ImportError:  # pragma: no cover - mcap is a dependency
        pass
    try:
        from backports.zstd import ZstdError

        errors.append(ZstdError)
    except ImportError:  # pragma: no cover
        pass
    return tuple(errors)


def _check_magic(path: Path, fmt: str) -> None:
    if path.stat().st_size == 0:
        raise InputFileError(path, "empty file")
    with path.open("rb") as f:
        head = f.read(16)
    magic = _MAGIC["ros1" if fmt == "ros1-split" else fmt]
    if not head.startswith(magic):
        raise InputFileError(path, f"not a {fmt} bag (the file does not start with {magic!r})")


def bag_format(path: Path) -> str:
    """ros1 / ros1-split / ros2-dir / mcap / sqlite, from the path; error if it cannot be a
    bag. A directory of ``.bag`` files (``rosbag record --split``) is ``ros1-split``."""
    if not path.exists():
        raise InputFileError(path, "no such file or directory")
    if path.is_dir():
        if (path / "metadata.yaml").is_file():
            return "ros2-dir"
        if any(path.glob("*.bag")):
            for part in sorted(path.glob("*.bag")):
                _check_magic(part, "ros1")
            return "ros1-split"
        inner = sorted(p.name for p in path.iterdir() if p.suffix in (".mcap", ".db3"))
        hint = f"; pass the storage file itself, e.g. {inner[0]}" if inner else ""
        raise InputFileError(
            path, f"directory is not a ROS2 bag (no metadata.yaml) nor holds .bag files{hint}"
        )
    fmt = {".bag": "ros1", ".mcap": "mcap", ".db3": "sqlite"}.get(path.suffix.lower())
    if fmt is None:
        raise InputFileError(
            path, "not a bag (expected a .bag, .mcap or .db3 file or a ROS2 bag directory)"
        )
    _check_magic(path, fmt)
    return fmt


def bag_storage(path: Path, fmt: str, reader: Any) -> dict:
    """Compression of the chunks or messages of the bag at ``path`` (format ``fmt``, opened
    as rosbags' ``reader``) and the files it is split into."""
    out: dict[str, Any] = {"files": [], "compression": []}
    kinds: set[str] = set()
    if fmt in ("ros1", "ros1-split"):
        from rosbags.rosbag1.reader import decompressors

        names = {id(fn): name for name, fn in decompressors.items()}
        for sub in reader.readers:
            out["files"].append(sub.path.name)
            kinds |= {
                getattr(c.decompressor, "compression", None) or names.get(id(c.decompressor), "?")
                for c in sub.chunks.values()
            }
    else:
        paths = [path]
        if fmt == "ros2-dir":
            import yaml

            meta = yaml.safe_load((path / "metadata.yaml").read_text())
            meta = meta["rosbag2_bagfile_information"]
            paths = [path / Path(p).name for p in meta["relative_file_paths"]]
            mode = str(meta.get("compression_mode") or "").lower()
            if mode and mode != "none":
                kinds.add(f"{meta.get('compression_format')} per {mode}")
        out["files"] = [p.name for p in paths]
        for p in paths:
            if p.suffix == ".mcap":
                kinds |= _mcap_chunk_compression(p)
    out["compression"] = sorted(k or "none" for k in kinds) or ["none"]
    return out


def _mcap_chunk_compression(path: Path) -> set[str]:
    """Chunk compressions listed in an MCAP file's summary (empty if it has none)."""
    from mcap.reader import make_reader

    try:
        with path.open("rb") as f:
            summary = make_reader(f).get_summary()
    except Exception:  # noqa: BLE001 - a file the bag reader opened; no summary is not an error
        return set()
    return {c.compression or "none" for c in summary.chunk_indexes} if summary else set()
