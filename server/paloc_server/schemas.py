"""Request and response bodies (pydantic), the shapes the OpenAPI document shows."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field

M = TypeVar("M", bound=BaseModel)


class ORM(BaseModel):
    model_config = ConfigDict(from_attributes=True)


class UserOut(ORM):
    id: int
    username: str
    role: str
    created_at: datetime


class Request(BaseModel):
    """A request body: finite numbers only, ids that are integers (not ``true``), and no field
    it does not know (a misspelt one, `overides`, is a 422, not silently ignored)."""

    model_config = ConfigDict(allow_inf_nan=False, extra="forbid")


class UserCreate(Request):
    username: str = Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.@-]+$")
    role: Literal["admin", "member"] = "member"
    password: str | None = Field(default=None, min_length=8, max_length=256)


def check_new_user(
    username: str, role: str, password: str | None, fields: dict[str, str] | None = None
) -> None:
    """The rules of ``POST /users`` (``UserCreate``) for a user made elsewhere (``paloc admin
    create-user``): a ``ConfigError`` naming the field (as ``fields`` calls it) otherwise."""
    from pydantic import ValidationError

    from paloc.errors import ConfigError

    try:
        UserCreate(username=username, role=role, password=password)  # type: ignore[arg-type]
    except ValidationError as error:
        first = error.errors()[0]
        name = str(first["loc"][0]) if first["loc"] else "username"
        raise ConfigError((fields or {}).get(name, name), first["msg"]) from None


class Login(Request):
    username: str = Field(max_length=64)
    password: str = Field(max_length=256)


class TokenCreate(Request):
    name: str = Field(default="", max_length=128)
    expires_days: float | None = Field(
        default=None,
        gt=0,
        le=3650,
        description="lifetime in days; at most (and by default) `PALOC_API_TOKEN_DAYS`",
    )


class TokenOut(ORM):
    id: int
    name: str
    created_at: datetime
    last_used_at: datetime | None
    expires_at: datetime | None
    revoked: bool
    sign_in: bool


class NewToken(BaseModel):
    token: str = Field(description="shown once; only its hash is stored")
    id: int
    expires_at: datetime | None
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


class ShareCreate(Request):
    username: str = Field(max_length=64)


class ShareOut(ORM):
    id: int
    kind: str
    resource_id: int
    user_id: int


Ident = Annotated[int, Field(ge=1, le=2**31 - 1, strict=True)]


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
    ground_truth_verdict: str | None = Field(
        default=None, description="the quality verdict of the run scored against"
    )
    ground_truth_frames: str | None = Field(
        default=None, description="the ground-truth poses used: certified or all"
    )


def parse_options(model: type[M], data: dict[str, Any], where: str) -> M:
    """``data`` as ``model``, or a ``ConfigError`` (422) naming the first bad key."""
    from pydantic import ValidationError

    from paloc.errors import ConfigError

    try:
        return model.model_validate(data)
    except ValidationError as error:
        first = error.errors()[0]
        raise ConfigError(
            ".".join([where, *(str(p) for p in first["loc"][:1])]), first["msg"]
        ) from None


class Comparison(BaseModel):
    runs: list[RunDetail]
    reference_run_id: int
    differences: list[dict[str, Any]]


# -- benchmarks --------------------------------------------------------------------------------
SequenceName = Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_-]+$")]


class SuiteSequenceIn(Request):
    name: SequenceName = Field(description="what submitted files are named (`NAME.tum`)")
    run_id: Ident = Field(description="the run whose trajectory is the ground truth")
    hidden: bool = Field(default=False, description="hide the ground truth from members")


class SuiteCreate(Request):
    name: str = Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.-]+$")
    description: str = Field(default="", max_length=4000)
    formula: dict[str, Any] = Field(
        default_factory=dict, description="the score formula (`ScoreFormula`), e.g. `scale_m`"
    )
    params: dict[str, Any] = Field(
        default_factory=dict, description="evaluation options for every submission (`ScoreParams`)"
    )
    quota_per_day: int | None = Field(
        default=5, ge=1, le=10_000, strict=True, description="per user in any 24 h; null: none"
    )
    sequences: list[SuiteSequenceIn] = Field(min_length=1, max_length=200)


class Designation(Request):
    run_id: Ident
    hidden: bool | None = Field(default=None, description="default: as the sequence was")


class SuiteSequenceOut(BaseModel):
    name: str
    hidden: bool
    run_id: int | None = Field(description="null for a hidden sequence, unless you may see it")


class SuiteVersionOut(ORM):
    version: int
    note: str
    created_at: datetime


class SuiteOut(ORM):
    id: int
    owner_id: int
    name: str
    description: str
    formula: dict[str, Any]
    params: dict[str, Any]
    quota_per_day: int | None
    version: int = Field(description="the current version")
    created_at: datetime


class SuiteDetail(SuiteOut):
    formula_text: str
    shown_version: int
    versions: list[SuiteVersionOut]
    sequences: list[SuiteSequenceOut]
    submissions_today: int = Field(
        description="your submissions in the last 24 h, refused ones too (what the quota counts)"
    )


class SubmissionFromUploads(Request):
    label: str = Field(default="", max_length=255)
    uploads: list[str] = Field(
        min_length=1, max_length=200, description="ids of completed `trajectory` uploads"
    )


class SubmissionOut(BaseModel):
    id: int
    suite_id: int
    label: str
    username: str
    created_at: datetime
    version: int
    evaluator_version: str | None
    score: float | None
    ate_rmse: float | None
    rpe_rmse: float | None
    drift_pct: float | None
    drift_deg_per_m: float | None
    coverage: float | None


class SubmissionDetail(SubmissionOut):
    formula_text: str
    sequences: list[dict[str, Any]] = Field(
        description="per sequence: figures, and the report unless its ground truth is hidden"
    )


class LeaderboardRow(BaseModel):
    rank: int
    label: str
    username: str
    submissions: int = Field(description="submissions of the label the row stands for")
    submission_id: int
    score: float | None
    ate_rmse: float | None
    rpe_rmse: float | None
    drift_pct: float | None
    drift_deg_per_m: float | None
    coverage: float | None
    created_at: datetime


class SubmissionComparison(BaseModel):
    version: int
    a: SubmissionOut
    b: SubmissionOut
    sequences: list[dict[str, Any]]
