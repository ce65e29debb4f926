"""Subject schemas; every quantity carries its unit in its name (SI)."""

from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel, ConfigDict, Field

_len = Field(default=None, gt=0, le=2.0)
_width = Field(default=None, gt=0, le=0.5)


class SubjectFields(BaseModel):
    model_config = ConfigDict(extra="forbid")

    code: str | None = Field(default=None, max_length=100)
    leg_length_left_m: float | None = _len
    leg_length_right_m: float | None = _len
    knee_width_left_m: float | None = _width
    knee_width_right_m: float | None = _width
    ankle_width_left_m: float | None = _width
    ankle_width_right_m: float | None = _width
    inter_asis_m: float | None = _width
    marker_diameter_m: float | None = Field(default=None, gt=0, le=0.1)
    notes: str | None = Field(default=None, max_length=10000)


class SubjectCreate(SubjectFields):
    name: str = Field(min_length=1, max_length=200)
    mass_kg: float = Field(gt=0, le=500)
    height_m: float = Field(gt=0.3, le=2.8)


class SubjectUpdate(SubjectFields):
    name: str | None = Field(default=None, min_length=1, max_length=200)
    mass_kg: float | None = Field(default=None, gt=0, le=500)
    height_m: float | None = Field(default=None, gt=0.3, le=2.8)


class SubjectPublic(SubjectCreate):
    model_config = ConfigDict(from_attributes=True, extra="ignore")

    id: int
    created_at: datetime
    updated_at: datetime


class Deleted(BaseModel):
    """What a delete removed, by kind (e.g. {"subjects": 1, "sessions": 2, "trials": 5})."""

    deleted: dict[str, int]
