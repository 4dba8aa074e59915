"""The huey instance: SqliteHuey next to the SQLite DB on one machine, RedisHuey when
``PALOC_REDIS_URL`` is set. Tasks carry only a run id; huey keeps no results.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from paloc_server.core.config import Settings
from paloc_server.core.db import private_sqlite_path

if TYPE_CHECKING:  # huey is imported when a queue is built: the API starts without it
    from huey.api import Huey


def make_huey(settings: Settings) -> Huey:
    from huey import RedisHuey, SqliteHuey

    if settings.redis_url:
        return RedisHuey(settings.queue_name, url=settings.redis_url, results=False)
    settings.data_dir.mkdir(parents=True, exist_ok=True)
    queue_db = settings.data_dir / "queue.db"
    private_sqlite_path(queue_db)  # owner only, as paloc.db
    return SqliteHuey(settings.queue_name, filename=str(queue_db), results=False)
