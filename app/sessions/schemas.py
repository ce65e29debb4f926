"""Session (visit / condition) schemas. ``params`` is a P.json (see docs/cli.md)."""

from __future__ import annotations

import datetime as dt
from typing import Any

from pydantic import BaseModel, ConfigDict, Field


class SessionCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    label: str = Field(min_length=1, max_length=200, examples=["4 kg left shank"])
    date: dt.date | None = None
    notes: str | None = Field(default=None, max_length=10000)
    params: dict[str, Any] | None = Field(
        default=None, description="segment overrides and added masses (P.json)"
    )
    is_control: bool = Field(
        default=False, description="a control session: its cycles build the lab's own corridor (norms)"
    )


class SessionUpdate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    label: str | None = Field(default=None, min_length=1, max_length=200)
    date: dt.date | None = None
    notes: str | None = Field(default=None, max_length=10000)
    params: dict[str, Any] | None = None
    is_control: bool | None = None


class SessionPublic(SessionCreate):
    model_config = ConfigDict(from_attributes=True, extra="ignore")

    id: int
    subject_id: int
    created_at: dt.datetime
    updated_at: dt.datetime
