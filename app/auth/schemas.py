"""Login and account schemas."""

from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel, Field


class LoginRequest(BaseModel):
    email: str = Field(max_length=320)
    password: str = Field(max_length=1000)


class TokenPublic(BaseModel):
    access_token: str
    token_type: str = "bearer"


class UserPublic(BaseModel):
    id: int
    email: str
    lab_id: int
    lab_name: str


class SessionPublic(BaseModel):
    user: UserPublic
    expires_at: datetime | None
