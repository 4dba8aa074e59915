"""Content-addressed artifact storage on a local (or shared network) filesystem.

Every blob lands at ``blobs/ab/abcdef...`` named by its sha256, moved into place with an
atomic rename from a temporary file on the same filesystem, and is never rewritten: storing
the same bytes twice is a no-op. Readers therefore never see a half-written file.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import tempfile
from pathlib import Path

CHUNK = 1024 * 1024


def sha256_file(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        while block := handle.read(CHUNK):
            digest.update(block)
    return digest.hexdigest()


class Storage:
    def __init__(self, root: Path):
        self.root = Path(root)
        for sub in ("blobs", "uploads", "work", "tmp"):
            (self.root / sub).mkdir(parents=True, exist_ok=True)

    def path(self, key: str) -> Path:
        resolved = (self.root / key).resolve()
        if not resolved.is_relative_to(self.root.resolve()):
            raise ValueError(f"storage key escapes the root: {key}")
        return resolved

    def upload_part(self, upload_id: str) -> Path:
        return self.root / "uploads" / f"{upload_id}.part"

    def work_dir(self, run_id: int, attempt: int) -> Path:
        return self.root / "work" / f"run-{run_id}" / f"attempt-{attempt}"

    def remove_work_dir(self, work: Path) -> None:
        """Delete an attempt's work directory, and its run's once no attempt is left."""
        shutil.rmtree(work, ignore_errors=True)
        with contextlib.suppress(OSError):
            work.parent.rmdir()

    def put_file(
        self, source: Path, sha256: str | None = None, move: bool = False, suffix: str = ""
    ) -> tuple[str, str]:
        """Store ``source`` by content; returns (key, sha256). ``move`` consumes the source.

        ``suffix`` keeps the file extension, which bag and map readers use to pick a format.
        """
        digest = sha256 or sha256_file(source)
        key = f"blobs/{digest[:2]}/{digest}{suffix.lower()}"
        target = self.root / key
        if target.exists():
            if move:
                source.unlink(missing_ok=True)
            return key, digest
        target.parent.mkdir(parents=True, exist_ok=True)
        if move and os.stat(source).st_dev == os.stat(target.parent).st_dev:
            os.replace(source, target)
        else:
            fd, tmp = tempfile.mkstemp(dir=self.root / "tmp")
            with os.fdopen(fd, "wb") as out, open(source, "rb") as src:
                shutil.copyfileobj(src, out, CHUNK)
                out.flush()
                os.fsync(out.fileno())
            os.replace(tmp, target)
            if move:
                source.unlink(missing_ok=True)
        return key, digest

    def put_bytes(self, data: bytes, suffix: str = "") -> tuple[str, str]:
        fd, tmp = tempfile.mkstemp(dir=self.root / "tmp")
        with os.fdopen(fd, "wb") as out:
            out.write(data)
        return self.put_file(Path(tmp), hashlib.sha256(data).hexdigest(), move=True, suffix=suffix)
