"""Per-process handles (settings, DB engine, sessions, storage) shared by tasks and reaper."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

from sqlalchemy import Engine
from sqlalchemy.orm import Session, sessionmaker

from paloc_server.core.config import Settings, get_settings
from paloc_server.core.db import make_engine, make_sessionmaker
from paloc_server.core.storage import Storage


@dataclass
class JobContext:
    settings: Settings
    engine: Engine
    sessions: sessionmaker[Session]
    storage: Storage


@lru_cache
def job_context() -> JobContext:
    settings = get_settings()
    engine = make_engine(settings)
    return JobContext(settings, engine, make_sessionmaker(engine), Storage(settings.storage_path))
