"""The engine's ``run.json`` as a user may see it: the inputs by the names they were uploaded
as, no path of the server's storage, work or cache directories. Served as the ``report``
artifact and handed to the trajectory export and the certificate."""

from __future__ import annotations

import json
from pathlib import Path

from sqlalchemy.orm import Session

from paloc_server.core.config import Settings
from paloc_server.core.storage import Storage
from paloc_server.models import PriorMap, Run, Sequence
from paloc_server.redact import redact_document


class ReportUnreadableError(Exception):
    pass


def visible_report(
    db: Session, storage: Storage, settings: Settings, run: Run, stored: Path
) -> dict:
    try:
        document = json.loads(stored.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        raise ReportUnreadableError(f"run {run.id}'s report cannot be read") from None
    names: dict[str | Path, str] = {}
    for model, ident in ((Sequence, run.sequence_id), (PriorMap, run.map_id)):
        row = db.get(model, ident)
        if row is not None:
            names[storage.path(row.storage_key)] = row.filename
            names[storage.root / row.storage_key] = row.filename
    from paloc.engine.map_cache import cache_dir

    roots = [storage.root, storage.root.resolve(), settings.data_dir, settings.data_dir.resolve()]
    cache = cache_dir()
    roots += [cache, cache.resolve()] if cache is not None else []
    return redact_document(document, names, roots)
