"""Service settings, read from ``PALOC_*`` environment variables (pydantic-settings).

One object describes the API and the workers alike, so ``paloc serve`` can hand the same
environment to its embedded worker and ``paloc worker`` on another machine only needs the
database URL, the Redis URL and the shared storage root. Every field carries a description:
docs/deployment.md lists them all and a test keeps that table equal to this model.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Literal

from pydantic import Field, SecretStr, ValidationError, ValidationInfo, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from paloc.errors import ConfigError

ENV_PREFIX = "PALOC_"


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix=ENV_PREFIX, extra="ignore")

    data_dir: Path = Field(
        default=Path("data/server"),
        description="SQLite database `paloc.db`, the SqliteHuey queue "
        "`queue.db`, and storage when no storage root is set",
    )
    database_url: str | None = Field(
        default=None,
        description="PostgreSQL URL, e.g. "
        "`postgresql://user:pw@host:5432/db` "
        "(psycopg 3); SQLite in the data dir if unset",
    )
    redis_url: str | None = Field(
        default=None,
        description="Redis URL, e.g. `redis://host:6379/0`: "
        "RedisHuey; SqliteHuey in the data dir if unset",
    )
    storage_root: Path | None = Field(
        default=None,
        description="artifact root shared by the API and every "
        "worker (same path on every machine); "
        "`$PALOC_DATA_DIR/storage` if unset",
    )
    map_cache: str | None = Field(
        default=None,
        description="where workers keep each prior map's structure, built once per map "
        "(docs/engine.md); `$PALOC_STORAGE_ROOT/map-cache` if unset, `off` to disable",
    )
    queue_name: str = Field(
        default="paloc",
        min_length=1,
        description="huey queue name (separates deployments on one Redis)",
    )
    max_upload_bytes: int = Field(
        default=64 * 1024**3, gt=0, description="largest bag or map upload"
    )
    max_small_upload_bytes: int = Field(
        default=256 * 1024**2, gt=0, description="largest trajectory file for an evaluation"
    )
    upload_validation_memory_bytes: int | None = Field(
        default=None,
        gt=0,
        description="address-space limit (`RLIMIT_AS`) of the child process that validates a "
        "completed upload, the readers' libraries (about 1 GB) included; unset: min(4 GiB, "
        "half of the machine's RAM), at least 2 GiB",
    )
    upload_validation_seconds: float = Field(
        default=120.0,
        gt=0,
        description="wall-time limit of that child; an upload whose validation runs "
        "longer is rejected naming the limit",
    )
    upload_validator: str = Field(
        default="paloc_server.services.inspect_upload:inspect_file",
        pattern=r"^[\w.]+:\w+$",
        description="the upload validation entry point, `module:function`, run in that child",
    )
    heartbeat_seconds: float = Field(default=2.0, gt=0, description="worker heartbeat period")
    stale_after_seconds: float = Field(
        default=30.0,
        gt=0,
        description="a running run without heartbeat for this long is re-queued by the reaper",
    )
    reaper_seconds: float = Field(
        default=5.0, gt=0, description="reaper period (every worker runs one)"
    )
    max_attempts: int = Field(
        default=3,
        ge=1,
        description="attempts per run (crashes and lost workers count; input errors fail at once)",
    )
    run_time_limit_seconds: float | None = Field(
        default=None,
        gt=0,
        description="wall-time limit of one run attempt; unset: max(the minimum below, "
        "the factor below × the sequence's duration). A run over it fails (no retry) with "
        "the limit in its reason",
    )
    run_time_limit_factor: float = Field(
        default=20.0, gt=0, description="the time limit per second of the recording"
    )
    run_time_limit_min_seconds: float = Field(
        default=600.0, gt=0, description="the smallest time limit derived from the sequence"
    )
    engine: str = Field(
        default="paloc.engine.pipeline:run",
        pattern=r"^[\w.]+:\w+$",
        description="the compute entry point, `module:function`",
    )
    web_dir: Path | None = Field(
        default=None,
        description="web UI directory served at `/`; the package's `paloc_server/web/` if unset",
    )
    cors_origins: list[str] = Field(
        default=[], description='allowed CORS origins, a JSON list such as `["https://gt.lab"]`'
    )
    admin_username: str | None = Field(
        default=None,
        max_length=64,
        pattern=r"^[A-Za-z0-9_.@-]*$",  # the rules of POST /users (empty: no admin)
        description="an admin user the API creates at start if no user of that name exists "
        "(a fresh deployment's first sign-in); never changes an existing user",
    )
    admin_password: SecretStr | None = Field(
        default=None,
        description="that admin's password for the sign-in page (else only tokens, "
        "from `paloc admin create-token`)",
    )
    sign_in_token_hours: float = Field(
        default=7 * 24,
        gt=0,
        description="a token from password sign-in (the web UI) expires "
        "this long after it was issued",
    )
    api_token_days: float = Field(
        default=365,
        gt=0,
        description="a token from `POST /tokens` or `paloc admin` expires "
        "this long after it was issued (a shorter `expires_days` may be asked for)",
    )
    max_sign_in_tokens: int = Field(
        default=10,
        ge=1,
        description="sign-in tokens kept per user; a new sign-in revokes the oldest beyond this",
    )
    sign_in_failures_per_user: int = Field(
        default=5,
        ge=1,
        description="failed sign-ins per user name within the window; then "
        "429 until the window frees a slot",
    )
    sign_in_failures_per_address: int = Field(
        default=20, ge=1, description="failed sign-ins per client address within the window"
    )
    sign_in_window_seconds: int = Field(
        default=300, ge=1, description="the moving window of the sign-in limits"
    )
    worker_restart_max_seconds: float = Field(
        default=30.0,
        gt=0,
        description="longest back-off before `paloc serve` restarts its "
        "embedded worker after it died (doubling from 0.5 s)",
    )
    host: str = Field(
        default="127.0.0.1", description="address `paloc serve` binds (`0.0.0.0` in the image)"
    )
    port: int = Field(default=8000, ge=1, le=65535, description="port `paloc serve` binds")
    forwarded_allow_ips: str = Field(
        default="",
        description="comma-separated proxy addresses or networks "
        "whose `X-Forwarded-Proto`/`-For`/`-Host` "
        "headers are trusted (default none: the peer's address is the client's); "
        "`*` trusts every peer",
    )
    log_format: Literal["plain", "json"] = Field(
        default="plain",
        description="`plain` text lines or one JSON object per line (API and worker)",
    )
    log_level: Literal["debug", "info", "warning", "error"] = Field(
        default="info", description="lowest level logged"
    )
    worker_concurrency: int = Field(
        default=1,
        ge=1,
        description="runs one `paloc worker` computes at once (`--concurrency` overrides)",
    )
    worker_health_file: Path | None = Field(
        default=None,
        description="file a worker touches after every "
        "successful database and queue check; "
        "`paloc worker --healthcheck` reads it",
    )

    @property
    def storage_path(self) -> Path:
        return self.storage_root or self.data_dir / "storage"

    @field_validator("admin_password")
    @classmethod
    def _admin_password_rules(
        cls, value: SecretStr | None, info: ValidationInfo
    ) -> SecretStr | None:
        """The rules of ``POST /users`` for the admin it creates: 8 to 256 characters."""
        creates = bool(info.data.get("admin_username"))
        if creates and value is not None and not 8 <= len(value.get_secret_value()) <= 256:
            raise ValueError("must be 8 to 256 characters, as every password")
        return value

    @property
    def sqlalchemy_url(self) -> str:
        if self.database_url:
            url = self.database_url
            if url.startswith("postgresql://"):
                url = "postgresql+psycopg://" + url[len("postgresql://") :]
            return url
        return f"sqlite:///{(self.data_dir / 'paloc.db').resolve()}"


def load_settings() -> Settings:
    """Settings from the environment; a bad value is a one-line ``ConfigError`` naming the
    variable, so a misconfigured container says what to fix instead of a pydantic dump."""
    try:
        return Settings()
    except ValidationError as error:
        first = error.errors()[0]
        name = ENV_PREFIX + str(first["loc"][0]).upper() if first["loc"] else ENV_PREFIX
        raise ConfigError(name, first["msg"]) from None


@lru_cache
def get_settings() -> Settings:
    return load_settings()
