"""Engine and sessions: SQLite in WAL mode by default, PostgreSQL (psycopg 3) when configured.

``migrate`` applies the Alembic migrations shipped in this package; the API and every worker
call it at start, serialised by a file lock (SQLite) or an advisory lock (PostgreSQL).
"""

from __future__ import annotations

import fcntl
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from alembic import command
from alembic.config import Config
from sqlalchemy import Engine, create_engine, event, make_url, text
from sqlalchemy.exc import ArgumentError, DBAPIError, NoSuchModuleError
from sqlalchemy.orm import Session, sessionmaker

from paloc.errors import PalocError
from paloc_server.core.config import Settings

_MIGRATIONS = Path(__file__).parents[1] / "migrations"
_PG_LOCK_KEY = 731_905_117


class DatabaseError(PalocError):
    """The configured database cannot be used (bad URL, not reachable, refused us)."""


def make_engine(settings: Settings) -> Engine:
    try:
        return _make_engine(settings)
    except (ArgumentError, NoSuchModuleError) as error:
        raise DatabaseError(
            f"PALOC_DATABASE_URL: not a database URL we can use ({error})"
        ) from None


def _private_sqlite_file(url: str) -> None:
    """Create the SQLite file readable by its owner only (0600), or make an existing one so:
    it holds password and token hashes. SQLite creates ``-wal`` and ``-shm`` with the mode of
    the database file; any that exist already are narrowed too."""
    database = make_url(url).database
    if not database or database == ":memory:" or database.startswith("file:"):
        return
    private_sqlite_path(Path(database))


def private_sqlite_path(path: Path) -> None:
    """``path`` (and its ``-wal``/``-shm``) created or narrowed to 0600."""
    try:
        os.close(os.open(path, os.O_RDWR | os.O_CREAT, 0o600))
        for each in (path, Path(f"{path}-wal"), Path(f"{path}-shm")):
            if each.exists() and each.stat().st_mode & 0o077:
                os.chmod(each, 0o600)
    except OSError:  # not ours to create or change: SQLite says why when it connects
        return


def _make_engine(settings: Settings) -> Engine:
    url = settings.sqlalchemy_url
    if url.startswith("sqlite"):
        settings.data_dir.mkdir(parents=True, exist_ok=True)
        _private_sqlite_file(url)
        # writers queue on SQLite's one write lock while holding their connection, and a
        # submission holds two (its request's and its quota claim's): the pool covers two per
        # thread of the API's threadpool (40), so a burst waits for the lock, never for the pool
        engine = create_engine(
            url,
            connect_args={"check_same_thread": False, "timeout": 30},
            pool_size=10,
            max_overflow=70,
        )

        @event.listens_for(engine, "connect")
        def _pragmas(dbapi_connection, _record) -> None:  # type: ignore[no-untyped-def]
            cursor = dbapi_connection.cursor()
            cursor.execute("PRAGMA journal_mode=WAL")
            cursor.execute("PRAGMA synchronous=NORMAL")
            cursor.execute("PRAGMA foreign_keys=ON")
            cursor.execute("PRAGMA busy_timeout=30000")
            cursor.close()

        return engine
    return create_engine(url, pool_pre_ping=True, pool_size=10, max_overflow=20)


def make_sessionmaker(engine: Engine) -> sessionmaker[Session]:
    return sessionmaker(engine, expire_on_commit=False)


def _alembic_config(engine: Engine) -> Config:
    config = Config()
    config.set_main_option("script_location", str(_MIGRATIONS))
    config.attributes["engine"] = engine
    return config


@contextmanager
def _migration_lock(engine: Engine, settings: Settings) -> Iterator[None]:
    if engine.dialect.name == "postgresql":
        with engine.connect() as connection:
            connection.execute(text("SELECT pg_advisory_lock(:k)"), {"k": _PG_LOCK_KEY})
            try:
                yield
            finally:
                connection.execute(text("SELECT pg_advisory_unlock(:k)"), {"k": _PG_LOCK_KEY})
                connection.commit()
        return
    with open(settings.data_dir / "migrate.lock", "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        yield


def migrate(engine: Engine, settings: Settings) -> None:
    """Bring the schema to the newest revision (idempotent, safe to run concurrently). The
    first statement the service sends: a database it cannot reach is one line here, naming
    the setting, not a driver's traceback."""
    try:
        with _migration_lock(engine, settings):
            command.upgrade(_alembic_config(engine), "head")
    except DBAPIError as error:
        where = engine.url.render_as_string(hide_password=True)
        reason = str(error.orig).strip().splitlines()[0] if error.orig else str(error)
        raise DatabaseError(
            f"PALOC_DATABASE_URL: cannot use the database {where}: {reason}"
        ) from None
