"""Validation of a completed upload with the shared readers, which also yields its metadata.

Anything a reader cannot make sense of is a rejection with the reader's one-line reason,
never a server error: uploads are untrusted input.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from paloc.errors import PalocError
from paloc_server.redact import user_message

SEQUENCE_SUFFIXES = (".bag", ".mcap", ".db3")
MAP_SUFFIXES = (".pcd", ".ply", ".las", ".laz", ".e57")
# a benchmark submission's trajectory (or a zip of them), checked when it is submitted
TRAJECTORY_SUFFIXES = (".tum", ".txt", ".csv", ".kitti", ".zip")
SUFFIXES = {"sequence": SEQUENCE_SUFFIXES, "map": MAP_SUFFIXES, "trajectory": TRAJECTORY_SUFFIXES}


class RejectedError(Exception):
    """The upload is not a usable sequence or map; ``reason`` says why."""

    def __init__(self, reason: str):
        self.reason = reason
        super().__init__(reason)


def check_suffix(kind: str, filename: str) -> str:
    suffix = Path(filename).suffix.lower()
    if suffix not in SUFFIXES[kind]:
        raise RejectedError(f"{filename}: a {kind} must be one of {', '.join(SUFFIXES[kind])}")
    return suffix


def _sequence_info(path: Path) -> dict[str, Any]:
    from paloc.io.bag_reader import SequenceReader

    with SequenceReader(path) as reader:
        info = reader.info().to_dict()
    if not info.get("scan_count"):
        raise RejectedError("the bag holds no PointCloud2 scans")
    info.pop("path", None)
    return info


def _map_info(path: Path) -> dict[str, Any]:
    from paloc.io.map_loader import map_info

    info = map_info(path)
    out = info.to_dict() if hasattr(info, "to_dict") else dict(info)
    out.pop("path", None)
    if not out.get("count"):
        raise RejectedError("the map holds no points")
    return out


def inspect_file(kind: str, path: Path, filename: str) -> dict[str, Any]:
    """Metadata of a valid ``kind`` file, or ``RejectedError`` with the reason."""
    names = {path.resolve(): filename, path: filename}
    try:
        return _sequence_info(path) if kind == "sequence" else _map_info(path)
    except (RejectedError, MemoryError):  # running out of memory is the limit's, not the file's
        raise
    except PalocError as error:
        problem = getattr(error, "problem", None) or str(error)
        raise RejectedError(f"{filename}: {user_message(problem, names)}") from error
    except Exception as error:  # a reader crash on garbage input is still a bad file
        problem = user_message(
            f"unreadable {kind} ({type(error).__name__}: {error})", names, [path.resolve().parent]
        )
        raise RejectedError(f"{filename}: {problem}") from error
