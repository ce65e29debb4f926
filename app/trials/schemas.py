"""Trial schemas."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, ConfigDict


class JobRef(BaseModel):
    id: int
    status: str
    error_code: str | None = None
    error_message: str | None = None


class TrialPublic(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    session_id: int
    kind: str
    original_name: str
    size_bytes: int
    sha256: str
    summary: dict[str, Any]
    plate_override: dict[str, str] | None
    label_map: dict[str, str] | None
    static_trial_id: int | None
    created_at: datetime
    job: JobRef | None = None


class TrialUploaded(BaseModel):
    """Answer to an upload: the job analyses the trial in the background (poll /api/v1/jobs/{job_id})."""

    trial_id: int
    job_id: int | None
    static_trial_id: int | None = None
    summary: dict[str, Any]


class C3DSummary(BaseModel):
    """What a C3D holds (no storage): rates, frames, markers, plates, events, subject fields."""

    summary: dict[str, Any]
