"""Runs: their creation, attempts, outputs, quality verdict and comparison."""

from __future__ import annotations

from datetime import datetime
from typing import Any, Literal

from pydantic import BaseModel, Field

from paloc_server.schemas.base import ORM, Ident, Request


class RunCreate(Request):
    sequence_id: Ident
    map_id: Ident
    preset: str = Field(
        default="",
        max_length=64,
        pattern=r"^[A-Za-z0-9_.-]*$",
        description="an engine preset by name (`GET /presets`), or empty",
    )
    overrides: dict[str, Any] = Field(default_factory=dict)
    initial_pose: list[float] | None = Field(
        default=None,
        min_length=7,
        max_length=16,
        description="x y z qx qy qz qw (a unit quaternion), or a row-major 4x4 rigid "
        "transform (16 numbers)",
    )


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


class QualitySegment(BaseModel):
    """A stretch of frames the engine could not certify."""

    status: Literal["bridged", "lost"]
    frames: list[int] = Field(description="first and last frame index")
    t: list[float] = Field(description="first and last frame time (s, the bag's clock)")
    seconds: float
    reason: str


class QualityOut(BaseModel):
    """The engine's quality verdict of a run (``run.json`` ``quality``)."""

    verdict: Literal["pass", "degraded", "fail"]
    certified_coverage: float = Field(ge=0, le=1, description="share of frames certified")
    frames: dict[str, int] = Field(description="frames per status: certified, bridged, lost")
    longest_gap_s: float = Field(description="longest stretch without a certified frame")
    longest_bridged_s: float = 0.0
    longest_lost_s: float = 0.0
    segments: list[QualitySegment] = []
    reasons: list[str] = Field(default=[], description="why the verdict is not pass")
    thresholds: dict[str, float] = {}
    ended_early: str | None = Field(
        default=None, description="a partial run: why the engine stopped, naming the frame"
    )


class SimulatorAte(BaseModel):
    """A run's ATE against the simulator's exact ground truth (a simulated sequence)."""

    reference: str
    alignment: Literal["none"]
    max_time_diff_s: float
    poses: int = Field(description="poses matched to a ground-truth pose")
    estimate_poses: int
    rmse_m: float
    mean_m: float
    median_m: float
    max_m: float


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
    engine_status: Literal["finished", "partial"] | None = Field(
        description="a succeeded run: finished, or partial (the engine ended early and wrote "
        "the trajectory so far)"
    )
    quality: QualityOut | None = Field(
        description="a succeeded run's quality verdict; null until then, or when the engine "
        "wrote none"
    )


class RunDetail(RunOut):
    attempts: list[AttemptOut] = []
    artifacts: list[ArtifactOut] = []
    ground_truth_hidden: str | None = Field(
        default=None,
        description="the benchmark whose hidden ground truth this run is, when you may not "
        "see its poses, outputs or plots",
    )


class Comparison(BaseModel):
    runs: list[RunDetail]
    reference_run_id: int
    differences: list[dict[str, Any]]
