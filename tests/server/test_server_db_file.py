"""The SQLite database holds password and token hashes: its file, and the ``-wal`` and
``-shm`` files SQLite makes next to it, are readable by their owner only (0600), also when
an older version left them world-readable."""

from __future__ import annotations

import os
import stat
from pathlib import Path

from sqlalchemy import text

from paloc_server.core.config import Settings
from paloc_server.core.db import make_engine, migrate


def mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_a_new_database_is_private(tmp_path: Path) -> None:
    old = os.umask(0o022)  # the usual umask, which made it 0644
    try:
        settings = Settings(data_dir=tmp_path / "data")
        engine = make_engine(settings)
        migrate(engine, settings)
        with engine.connect() as connection:  # WAL: -wal and -shm exist while connected
            connection.execute(text("SELECT 1"))
            files = sorted((tmp_path / "data").glob("paloc.db*"))
            assert {f.name for f in files} >= {"paloc.db", "paloc.db-wal", "paloc.db-shm"}
            for each in files:
                assert mode(each) == 0o600, (each.name, oct(mode(each)))
        engine.dispose()
    finally:
        os.umask(old)


def test_an_existing_world_readable_database_is_narrowed(tmp_path: Path) -> None:
    settings = Settings(data_dir=tmp_path / "data")
    make_engine(settings).dispose()
    database = tmp_path / "data" / "paloc.db"
    os.chmod(database, 0o644)
    for name in ("paloc.db-wal", "paloc.db-shm"):
        (tmp_path / "data" / name).touch(mode=0o644)
        os.chmod(tmp_path / "data" / name, 0o644)
    make_engine(settings).dispose()
    for each in sorted((tmp_path / "data").glob("paloc.db*")):
        assert mode(each) == 0o600, (each.name, oct(mode(each)))


def test_a_sqlite_url_elsewhere_is_private_too(tmp_path: Path) -> None:
    elsewhere = tmp_path / "db" / "other.db"
    elsewhere.parent.mkdir()
    settings = Settings(data_dir=tmp_path / "data", database_url=f"sqlite:///{elsewhere}")
    engine = make_engine(settings)
    migrate(engine, settings)
    engine.dispose()
    assert mode(elsewhere) == 0o600


def test_the_queue_database_is_private_too(tmp_path: Path) -> None:
    from paloc_server.jobs.queue import make_huey

    old = os.umask(0o022)
    try:
        huey = make_huey(Settings(data_dir=tmp_path / "data"))
        huey.storage.conn.execute("SELECT 1")
        for each in sorted((tmp_path / "data").glob("queue.db*")):
            assert mode(each) == 0o600, (each.name, oct(mode(each)))
    finally:
        os.umask(old)
