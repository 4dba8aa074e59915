"""Service settings, read from ``PALOC_*`` environment variables (pydantic-settings).

One object describes the API and the workers alike, so ``paloc serve`` can hand the same
environment to its embedded worker and ``paloc worker`` on another machine only needs the
database URL, the Redis URL and the shared storage root.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="PALOC_", extra="ignore")

    data_dir: Path = Field(default=Path("data/server"), description="SQLite DB, queue, storage")
    database_url: str | None = Field(default=None, description="PostgreSQL URL; SQLite if unset")
    redis_url: str | None = Field(default=None, description="Redis URL; SqliteHuey if unset")
    storage_root: Path | None = Field(default=None, description="artifact root; data_dir/storage")
    queue_name: str = "paloc"
    max_upload_bytes: int = 64 * 1024**3
    max_small_upload_bytes: int = 256 * 1024**2
    heartbeat_seconds: float = 2.0
    stale_after_seconds: float = 30.0
    reaper_seconds: float = 5.0
    max_attempts: int = 3
    engine: str = "paloc.engine.pipeline:run"
    web_dir: Path | None = None
    cors_origins: list[str] = []

    @property
    def storage_path(self) -> Path:
        return self.storage_root or self.data_dir / "storage"

    @property
    def sqlalchemy_url(self) -> str:
        if self.database_url:
            url = self.database_url
            if url.startswith("postgresql://"):
                url = "postgresql+psycopg://" + url[len("postgresql://"):]
            return url
        return f"sqlite:///{(self.data_dir / 'paloc.db').resolve()}"


@lru_cache
def get_settings() -> Settings:
    return Settings()
