"""Resumable uploads (tus 1.0.0 core with the creation, termination and checksum extensions).

The part file on the storage root is the state: its size is the offset, so an upload survives
a dropped connection and a restarted API alike. Bytes are streamed to disk in bounded
buffers. On the last byte the whole file is hashed, checked against the client's sha256,
matched against earlier uploads (duplicates reuse the stored sequence or map), validated with
the shared readers in a child process under a memory and a time limit (``validate_child``),
and only then moved into content-addressed storage.
"""

from __future__ import annotations

import base64
import binascii
import hashlib
from pathlib import Path

from sqlalchemy.orm import Session, sessionmaker

from paloc_server import crud
from paloc_server.core.storage import Storage, sha256_file
from paloc_server.models import Upload
from paloc_server.services.inspect_upload import RejectedError, check_suffix
from paloc_server.services.validate_child import Limits, validate

TUS_VERSION = "1.0.0"
TUS_EXTENSIONS = "creation,termination,checksum"
CHECKSUM_ALGORITHMS = "sha256,sha1,md5"
BUFFER = 4 * 1024 * 1024


class TusError(Exception):
    def __init__(self, status: int, message: str):
        self.status = status
        super().__init__(message)


def parse_metadata(header: str | None) -> dict[str, str]:
    """``key base64value,key2 base64value2`` as in tus ``Upload-Metadata``."""
    out: dict[str, str] = {}
    for pair in (header or "").split(","):
        pair = pair.strip()
        if not pair:
            continue
        key, _, value = pair.partition(" ")
        try:
            out[key] = base64.b64decode(value, validate=True).decode() if value else ""
        except (binascii.Error, UnicodeDecodeError) as error:
            raise TusError(400, f"Upload-Metadata: {key} is not valid base64 text") from error
    return out


def parse_checksum(header: str | None) -> tuple[str, bytes] | None:
    if not header:
        return None
    algorithm, _, value = header.strip().partition(" ")
    if algorithm not in CHECKSUM_ALGORITHMS.split(","):
        raise TusError(400, f"Upload-Checksum: unsupported algorithm {algorithm!r}")
    try:
        return algorithm, base64.b64decode(value, validate=True)
    except binascii.Error as error:
        raise TusError(400, "Upload-Checksum: value is not base64") from error


def offset_of(storage: Storage, upload: Upload) -> int:
    if upload.state != "uploading":
        return upload.length
    part = storage.upload_part(upload.id)
    return part.stat().st_size if part.exists() else 0


def validate_creation(
    kind: str | None, filename: str | None, length: int, max_bytes: int, sha256: str | None
) -> str:
    """Refuse an upload that can never complete; returns the extension (``filename`` is
    already cleaned by ``paloc_server.filenames``)."""
    if kind not in ("sequence", "map", "trajectory"):
        raise TusError(400, "Upload-Metadata: kind must be 'sequence', 'map' or 'trajectory'")
    if not filename:
        raise TusError(400, "Upload-Metadata: filename is required (and must be printable)")
    if length == 0:
        raise TusError(400, "Upload-Length: 0: an empty file is neither a sequence nor a map")
    if length > max_bytes:
        raise TusError(413, f"Upload-Length {length} exceeds the limit of {max_bytes} bytes")
    if sha256 is not None and (
        len(sha256) != 64 or any(c not in "0123456789abcdef" for c in sha256.lower())
    ):
        raise TusError(400, "Upload-Metadata: sha256 must be 64 hex digits")
    try:
        return check_suffix(kind, filename)
    except RejectedError as error:
        raise TusError(415, error.reason) from error


class ChunkWriter:
    """Appends one PATCH body to the part file with a bounded buffer."""

    def __init__(self, part: Path, offset: int, length: int, checksum: tuple[str, bytes] | None):
        self.part = part
        self.start = offset
        self.limit = length
        self.handle = open(part, "ab")  # noqa: SIM115 - closed by close()
        if self.handle.tell() != offset:
            self.handle.close()
            raise TusError(409, f"Upload-Offset {offset} does not match the stored offset")
        self.buffer = bytearray()
        self.written = offset
        self.checksum = checksum
        self.digest = hashlib.new(checksum[0]) if checksum else None

    def add(self, data: bytes) -> bool:
        """Buffer ``data``; True when the buffer should be flushed."""
        if self.written + len(self.buffer) + len(data) > self.limit:
            raise TusError(413, "the PATCH body goes past Upload-Length")
        self.buffer += data
        return len(self.buffer) >= BUFFER

    def flush(self) -> None:
        if self.buffer:
            self.handle.write(self.buffer)
            if self.digest:
                self.digest.update(self.buffer)
            self.written += len(self.buffer)
            self.buffer = bytearray()

    def close(self, complete: bool) -> int:
        """Flush (if the body arrived whole) and close; returns the new offset."""
        try:
            self.flush()
            self.handle.flush()
            if complete and self.digest and self.digest.digest() != self.checksum[1]:
                self.handle.truncate(self.start)
                self.written = self.start
                raise TusError(460, "Upload-Checksum does not match the PATCH body")
        finally:
            self.handle.close()
        return self.written


def _reject(db: Session, upload: Upload, reason: str) -> Upload:
    upload.state, upload.reason = "rejected", reason
    db.commit()
    return upload


def finalize(
    sessions: sessionmaker[Session],
    storage: Storage,
    upload_id: str,
    limits: Limits,
    validator: str,
) -> Upload:
    """Verify, deduplicate, validate and register a fully received upload.

    No database transaction is open while the file is hashed or validated: validation runs in
    a child process under ``limits`` (``validate_child``) and may take minutes, and an open
    write transaction would hold SQLite's write lock for all of it. Short transactions before
    and after it read the upload and record the outcome."""
    part = storage.upload_part(upload_id)
    digest = sha256_file(part)
    with sessions() as db:
        upload = db.get(Upload, upload_id)
        assert upload is not None
        upload.sha256 = digest
        if upload.expected_sha256 and upload.expected_sha256.lower() != digest:
            part.unlink(missing_ok=True)
            return _reject(
                db,
                upload,
                f"sha256 mismatch: client said {upload.expected_sha256}, received {digest}",
            )
        if upload.kind == "trajectory":  # read when submitted to a benchmark, not registered
            suffix = check_suffix(upload.kind, upload.filename)
            upload.storage_key, _ = storage.put_file(part, digest, move=True, suffix=suffix)
            upload.state = "complete"
            db.commit()
            return upload
        existing = crud.find_duplicate(
            db, kind=upload.kind, owner_id=upload.owner_id, sha256=digest
        )
        if existing is not None:
            upload.state, upload.resource_id, upload.duplicate = "complete", existing.id, True
            part.unlink(missing_ok=True)
            db.commit()
            return upload
        db.commit()  # the digest; validation below runs without a transaction
    suffix = check_suffix(upload.kind, upload.filename)  # one of the readers' extensions
    checked = part.with_name(f"{upload.id}{suffix}")
    part.rename(checked)  # readers pick the format from the extension
    try:
        info = validate(upload.kind, checked, upload.filename, limits, validator)
    except RejectedError as error:
        checked.unlink(missing_ok=True)
        with sessions() as db:
            return _reject(db, db.merge(upload, load=True), error.reason)
    key, _ = storage.put_file(checked, digest, move=True, suffix=suffix)
    with sessions() as db:
        upload = db.merge(upload, load=True)
        existing = crud.find_duplicate(
            db, kind=upload.kind, owner_id=upload.owner_id, sha256=digest
        )
        if existing is not None:  # the same file finished validating meanwhile
            upload.state, upload.resource_id, upload.duplicate = "complete", existing.id, True
            db.commit()
            return upload
        resource = crud.add_resource(
            db,
            kind=upload.kind,
            owner_id=upload.owner_id,
            name=upload.name,
            filename=upload.filename,
            sha256=digest,
            size=upload.length,
            storage_key=key,
            info=info,
        )
        upload.state, upload.resource_id = "complete", resource.id
        db.commit()
        return upload
