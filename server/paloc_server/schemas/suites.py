"""Benchmark suites, their versions and sequences."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any

from pydantic import BaseModel, Field

from paloc_server.schemas.base import ORM, Ident, Request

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
