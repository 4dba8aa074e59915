"""A submission's files: one trajectory per sequence, named by the sequence (``exp01.tum``),
sent as separate files or in one zip. Every naming problem is found before anything is
scored, and reported in one message that lists them all."""

from __future__ import annotations

import zipfile
from pathlib import Path, PurePosixPath

from paloc.errors import PalocError

TRAJECTORY_SUFFIXES = (".tum", ".txt", ".csv", ".kitti")
ZIP_SUFFIX = ".zip"


class SubmissionError(PalocError):
    """The submission cannot be scored; the message names every file or sequence at fault."""


def _sequence_name(filename: str) -> str:
    return PurePosixPath(filename).stem


def expand_zip(archive: Path, filename: str, target: Path, limit: int) -> list[tuple[str, Path]]:
    """The trajectory files inside a zip (directories ignored, at most ``limit`` bytes
    unpacked, so a zip bomb is refused before it is unpacked)."""
    try:
        with zipfile.ZipFile(archive) as zipped:
            members = [
                m
                for m in zipped.infolist()
                if not m.is_dir()
                and not PurePosixPath(m.filename).name.startswith(".")
                and "__MACOSX" not in m.filename
            ]
            if sum(m.file_size for m in members) > limit:
                raise SubmissionError(f"{filename}: unpacks to more than {limit} bytes")
            out = []
            for index, member in enumerate(members):
                name = PurePosixPath(member.filename).name
                path = target / f"zip{index}{PurePosixPath(name).suffix.lower()}"
                path.write_bytes(zipped.read(member))
                out.append((name, path))
            return out
    except (zipfile.BadZipFile, zipfile.LargeZipFile) as error:
        raise SubmissionError(f"{filename}: not a readable zip ({error})") from error


def collect(
    files: list[tuple[str, Path]], expected: list[str], target: Path, limit: int
) -> dict[str, tuple[str, Path]]:
    """Sequence name -> (file name as sent, path). Zips are unpacked into ``target``. Missing
    sequences, unknown names, duplicates and unsupported extensions are one error."""
    flat: list[tuple[str, Path]] = []
    for filename, path in files:
        if filename.lower().endswith(ZIP_SUFFIX):
            flat += expand_zip(path, filename, target, limit)
        else:
            flat.append((filename, path))
    found: dict[str, tuple[str, Path]] = {}
    problems = []
    for filename, path in flat:
        suffix = PurePosixPath(filename).suffix.lower()
        name = _sequence_name(filename)
        if suffix not in TRAJECTORY_SUFFIXES:
            problems.append(f"{filename}: not a trajectory ({', '.join(TRAJECTORY_SUFFIXES)})")
        elif name in found:
            problems.append(f"{filename}: a second trajectory for sequence {name}")
        else:
            found[name] = (filename, path)
    unknown = sorted(set(found) - set(expected))
    missing = [name for name in expected if name not in found]
    if missing:
        problems.insert(0, f"missing sequences: {', '.join(missing)}")
    if unknown:
        problems.append(f"not sequences of this suite: {', '.join(unknown)}")
    if problems:
        raise SubmissionError(
            "submission: " + "; ".join(problems) + f" (expected one file per sequence: "
            f"{', '.join(f'{name}.tum' for name in expected)}, or a zip of them)"
        )
    return found
