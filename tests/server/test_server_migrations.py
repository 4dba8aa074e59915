"""The Alembic migrations shipped in the package build exactly the models' schema, on SQLite
and PostgreSQL, and applying them again (a second process starting) changes nothing."""

from __future__ import annotations

from pathlib import Path

import pytest
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext

from helpers.service import drop_pg_schema, pg_schema_url
from paloc_server.core.config import Settings
from paloc_server.core.db import make_engine, migrate
from paloc_server.models import Base


@pytest.mark.parametrize(
    "backend", ["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)]
)
def test_migrations_match_models(backend: str, tmp_path: Path) -> None:
    schema = None
    if backend == "postgres":
        url, schema = pg_schema_url()
        settings = Settings(data_dir=tmp_path, database_url=url)
    else:
        settings = Settings(data_dir=tmp_path)
    engine = make_engine(settings)
    try:
        migrate(engine, settings)
        migrate(engine, settings)
        with engine.connect() as connection:
            context = MigrationContext.configure(connection)
            assert compare_metadata(context, Base.metadata) == []
            assert context.get_current_revision() == "0005"
        if backend == "sqlite":
            with engine.connect() as connection:
                mode = connection.exec_driver_sql("PRAGMA journal_mode").scalar()
            assert mode == "wal"
    finally:
        engine.dispose()
        if schema:
            drop_pg_schema(schema)
