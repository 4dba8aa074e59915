"""Fixtures of the service tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from helpers.service import drop_pg_schema, pg_schema_url
from paloc_server.core.config import Settings
from paloc_server.core.db import make_engine, make_sessionmaker, migrate


@pytest.fixture(params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)])
def sessions(request: pytest.FixtureRequest, tmp_path: Path):  # type: ignore[no-untyped-def]
    """A migrated service database, SQLite and PostgreSQL: its session factory."""
    schema = None
    if request.param == "postgres":
        url, schema = pg_schema_url()
        settings = Settings(data_dir=tmp_path, database_url=url)
    else:
        settings = Settings(data_dir=tmp_path)
    engine = make_engine(settings)
    migrate(engine, settings)
    yield make_sessionmaker(engine)
    engine.dispose()
    if schema:
        drop_pg_schema(schema)
