"""Request and response bodies (pydantic), the shapes the OpenAPI document shows."""

from __future__ import annotations

from datetime import datetime
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field


class ORM(BaseModel):
    model_config = ConfigDict(from_attributes=True)


class UserOut(ORM):
    id: int
    username: str
    role: str
    created_at: datetime


class UserCreate(BaseModel):
    username: str = Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.@-]+$")
    role: Literal["admin", "member"] = "member"
    password: str | None = Field(default=None, min_length=8, max_length=256)


class Login(BaseModel):
    username: str = Field(max_length=64)
    password: str = Field(max_length=256)


class TokenCreate(BaseModel):
    name: str = Field(default="", max_length=128)


class TokenOut(ORM):
    id: int
    name: str
    created_at: datetime
    last_used_at: datetime | None
    revoked: bool


class NewToken(BaseModel):
    token: str = Field(description="shown once; only its hash is stored")
    id: int
    user: UserOut


class UploadOut(ORM):
    id: str
    kind: str
    filename: str
    name: str
    length: int
    offset: int = 0
    state: str
    reason: str | None
    sha256: str | None
    expected_sha256: str | None
    resource_id: int | None
    duplicate: bool
    created_at: datetime


class ResourceOut(ORM):
    id: int
    owner_id: int
    name: str
    filename: str
    sha256: str
    size: int
    info: dict[str, Any]
    created_at: datetime


class ShareCreate(BaseModel):
    username: str = Field(max_length=64)


class ShareOut(ORM):
    id: int
    kind: str
    resource_id: int
    user_id: int


class RunCreate(BaseModel):
    sequence_id: int = Field(ge=1, le=2**31 - 1)
    map_id: int = Field(ge=1, le=2**31 - 1)
    preset: str = Field(default="", max_length=64)
    overrides: dict[str, Any] = Field(default_factory=dict)
    initial_pose: list[float] | None = Field(
        default=None, min_length=7, max_length=16,
        description="x y z qx qy qz qw, or a row-major 4x4 matrix (16 numbers)")


class AttemptOut(ORM):
    attempt: int
    worker: str
    started_at: datetime
    finished_at: datetime | None
    outcome: str | None
    error: str | None


class ArtifactOut(ORM):
    kind: str
    filename: str
    media_type: str
    sha256: str
    size: int
    attempt: int


class RunOut(ORM):
    id: int
    owner_id: int
    sequence_id: int
    map_id: int
    preset: str
    overrides: dict[str, Any]
    initial_pose: list[float] | None
    state: str
    attempt: int
    max_attempts: int
    cancel_requested: bool
    worker: str | None
    worker_pid: int | None
    heartbeat_at: datetime | None
    progress: dict[str, Any]
    error: str | None
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None


class RunDetail(RunOut):
    attempts: list[AttemptOut] = []
    artifacts: list[ArtifactOut] = []


class EvaluationOut(ORM):
    id: int
    owner_id: int
    run_id: int
    label: str
    trajectory_sha256: str
    params: dict[str, Any]
    report: dict[str, Any]
    ate_rmse: float | None
    created_at: datetime


class LeaderboardEntry(BaseModel):
    rank: int
    evaluation_id: int
    run_id: int
    label: str
    ate_rmse: float | None
    rpe_translation_rmse: float | None
    created_at: datetime


class Comparison(BaseModel):
    runs: list[RunDetail]
    reference_run_id: int
    differences: list[dict[str, Any]]
