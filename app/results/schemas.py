"""Variant schemas (results themselves are the gaitid.result/1 JSON, see docs/result-schema.md)."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from app.trials.schemas import JobRef


class VariantCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    params: dict[str, Any] = Field(description="segment parameters as in P.json (docs/cli.md)")
    label: str | None = Field(default=None, max_length=200, examples=["shank mass x1.5"])


class VariantPublic(BaseModel):
    id: int
    trial_id: int
    label: str | None
    params: dict[str, Any]
    created_at: datetime
    job: JobRef | None = None
    result_id: int | None = None


class VariantQueued(BaseModel):
    variant_id: int
    job_id: int
