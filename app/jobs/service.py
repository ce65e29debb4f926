"""Reading jobs (the queue creates and advances them)."""

from __future__ import annotations

from collections.abc import Sequence

from sqlalchemy.orm import Session

from app.errors import InvalidInput, NotFound
from app.jobs import repository as repo
from app.models import JOB_STATUSES, Job, User


def get(db: Session, user: User, job_id: int) -> Job:
    job = repo.get(db, user.lab_id, job_id)
    if job is None:
        raise NotFound(f"job {job_id} not found")
    return job


def list_(db: Session, user: User, *, trial_id: int | None, status: str | None, limit: int) -> Sequence[Job]:
    if status is not None and status not in JOB_STATUSES:
        raise InvalidInput(f"status: expected one of {JOB_STATUSES}")
    return repo.list_(db, user.lab_id, trial_id=trial_id, status=status, limit=max(1, min(limit, 1000)))
