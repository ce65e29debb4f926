"""Normative set schemas. Corridors are mean ± SD at 101 points (0..100 % of the gait cycle) in our
units and signs (docs/statistics.md)."""

from __future__ import annotations

import datetime as dt
from typing import Any

from pydantic import BaseModel, ConfigDict, Field


class NormsImport(BaseModel):
    """The JSON form of an import (the multipart form has the same fields, the file as `file`)."""

    model_config = ConfigDict(extra="forbid")

    name: str = Field(min_length=1, max_length=200, examples=["Schwartz2008"])
    data: dict[str, Any] = Field(description="the normative file's JSON (Plug-in Gait layout)")
    speed: str | None = Field(default=None, description="import only this speed (default: every speed)")
    source: str | None = Field(
        default=None, max_length=5000, description="credit (known data sets: filled in)"
    )
    licence: str | None = Field(default=None, max_length=2000)


class NormSetPublic(BaseModel):
    model_config = ConfigDict(from_attributes=True, extra="ignore")

    id: int
    kind: str = Field(description="import | controls (the lab's own corridor)")
    name: str
    speed: str | None
    dataset: str | None
    source: str
    licence: str
    n_corridors: int
    summary: dict[str, Any]
    created_at: dt.datetime
    updated_at: dt.datetime


class NormSetDetail(NormSetPublic):
    corridors: list[dict[str, Any]]


class NormsImported(BaseModel):
    created: list[NormSetPublic]
