"""Service settings, from environment variables prefixed GAITID_."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Literal

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="GAITID_", extra="ignore")

    data_dir: Path = Field(default=Path("var"), description="where the SQLite file and uploads live")
    database_url: str | None = Field(default=None, description="SQLAlchemy URL; default SQLite in data_dir")
    host: str = "127.0.0.1"
    port: int = 8000
    upload_limit_bytes: int = 200 * 1024 * 1024
    workers: int = Field(default=1, description="embedded worker threads inside `gaitid serve` (0 = none)")
    lease_seconds: float = 120.0
    max_attempts: int = 3
    allowed_origins: list[str] = Field(default_factory=list)
    job_plugins: list[str] = Field(
        default_factory=list, description="modules imported by workers that register more job handlers"
    )
    poll_interval_seconds: float = Field(default=0.5, description="how often an idle worker looks for jobs")
    queue: Literal["database", "procrastinate"] = Field(
        default="database",
        description="job engine: 'database' (the jobs table, in-process wake-up) or 'procrastinate' "
        "(PostgreSQL only: workers on any host, LISTEN/NOTIFY dispatch)",
    )
    sqlite_busy_timeout_seconds: float = Field(
        default=30.0, gt=0, description="SQLite: how long a write waits for another writer's lock"
    )
    queue_name: str = Field(default="gaitid", description="procrastinate queue the jobs go to")
    sweep_interval_seconds: float = Field(
        default=5.0, description="procrastinate mode: how often each worker requeues expired leases"
    )
    log_format: Literal["text", "json"] = Field(
        default="text", description="worker logs: key=value text lines or JSON lines"
    )

    @property
    def resolved_database_url(self) -> str:
        if self.database_url:
            return self.database_url
        return f"sqlite:///{(self.data_dir / 'gaitid.sqlite3').resolve()}"


@lru_cache
def get_settings() -> Settings:
    return Settings()
