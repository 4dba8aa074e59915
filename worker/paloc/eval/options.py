"""The choices that change an evaluation's numbers, validated where they are made.

Pydantic models with enums for the alignment, the association, the RPE unit and the ICP
method: a wrong value fails when the options are built, as one ``ConfigError`` naming the
field, and ``to_dict`` is what the report stores next to the numbers.
"""

from __future__ import annotations

from enum import StrEnum
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from paloc.core.arrays import FloatArray
from paloc.errors import ConfigError
from paloc.eval.kitti_drift import KITTI_LENGTHS

MAPEVAL_THRESHOLDS = (0.2, 0.1, 0.08, 0.05, 0.01)


class Align(StrEnum):
    """How the estimate is aligned to the reference before APE."""

    NONE = "none"
    SE3 = "se3"
    SIM3 = "sim3"
    ORIGIN = "origin"


class Sync(StrEnum):
    """How estimate and reference poses are paired in time."""

    NEAREST = "nearest"
    INTERPOLATE = "interpolate"  # the denser trajectory is resampled at the other's stamps


class DeltaUnit(StrEnum):
    """The unit of an RPE step: frames or metres travelled."""

    FRAMES = "f"
    METRES = "m"


class IcpMethod(StrEnum):
    """small_gicp's registration types for refining a map's alignment."""

    ICP = "ICP"
    PLANE_ICP = "PLANE_ICP"
    GICP = "GICP"
    VGICP = "VGICP"


class EvalOptions(BaseModel):
    """Options whose errors are one ``ConfigError`` naming the field (as the CLI and the API
    report them), not pydantic's multi-line message."""

    model_config = ConfigDict(
        extra="forbid", validate_assignment=True, arbitrary_types_allowed=True
    )

    def __init__(self, **data: Any) -> None:
        try:
            super().__init__(**data)
        except ValidationError as error:
            raise _config_error(error) from error

    def __setattr__(self, name: str, value: Any) -> None:
        try:
            super().__setattr__(name, value)
        except ValidationError as error:
            raise _config_error(error) from error

    def to_dict(self) -> dict[str, Any]:
        return self.model_dump(mode="json")


def _config_error(error: ValidationError) -> ConfigError:
    first = error.errors()[0]
    field = str(first["loc"][0]) if first["loc"] else "options"
    value = first.get("input")
    return ConfigError(field, f"{first['msg']} (got {value!r})")


class TrajectoryEvalOptions(EvalOptions):
    align: Align = Align.NONE
    n_align: int | None = None  # first N matched poses for se3/sim3; None (or -1) = all
    t_max_diff: float = Field(default=0.01, ge=0)
    t_offset: float | Literal["auto"] = 0.0  # seconds added to the estimate's stamps
    sync: Sync = Sync.NEAREST
    offset_search_s: float = Field(default=1.0, gt=0)
    rpe_deltas: tuple[float, ...] = (1.0,)
    rpe_unit: DeltaUnit = DeltaUnit.FRAMES
    rpe_all_pairs: bool = False
    rpe_pairs_from_reference: bool = False
    rel_delta_tol: float = Field(default=0.1, gt=0)
    kitti_lengths: tuple[float, ...] = KITTI_LENGTHS

    @field_validator("n_align")
    @classmethod
    def _enough_poses(cls, value: int | None) -> int | None:
        if value is not None and value != -1 and value < 3:
            raise ValueError("needs at least 3 poses")
        return value


class MapEvalOptions(EvalOptions):
    thresholds: tuple[float, ...] = MAPEVAL_THRESHOLDS
    icp_max_distance: float = Field(default=1.0, gt=0)  # for N_corr and for ICP
    voxel: float | None = Field(default=None, gt=0)  # downsample both maps (MapEval: 0.01 m)
    icp: bool = False
    icp_method: IcpMethod = IcpMethod.GICP
    icp_voxel: float = Field(default=0.1, gt=0)  # downsampling used inside ICP only
    initial_transform: FloatArray | None = None  # 4x4 applied to the estimate first
    workers: int = -1

    @field_validator("thresholds")
    @classmethod
    def _positive(cls, value: tuple[float, ...]) -> tuple[float, ...]:
        if not value or any(not t > 0 for t in value):
            raise ValueError(f"need positive values, got {list(value)}")
        return value

    @field_validator("initial_transform", mode="before")
    @classmethod
    def _matrix(cls, value: Any) -> FloatArray | None:
        if value is None:
            return None
        T = np.asarray(value, dtype=float)
        if T.shape != (4, 4) or not np.isfinite(T).all():
            raise ValueError(f"must be a finite 4x4 matrix, got shape {T.shape}")
        return T

    def to_dict(self) -> dict[str, Any]:
        out = self.model_dump(mode="json", exclude={"initial_transform"})
        T = self.initial_transform
        out["initial_transform"] = None if T is None else T.tolist()
        return out
