"""/api/v1/jobs"""

from __future__ import annotations

from fastapi import APIRouter

from app.deps import CurrentUser, SessionDep
from app.jobs import service
from app.jobs.schemas import JobPublic

router = APIRouter(prefix="/api/v1/jobs", tags=["jobs"])


@router.get("/{job_id}", response_model=JobPublic)
def read_job(job_id: int, user: CurrentUser, db: SessionDep) -> JobPublic:
    """Status (queued, running, done, failed), progress 0..1, attempts and the error in words."""
    return JobPublic.model_validate(service.get(db, user, job_id))


@router.get("", response_model=list[JobPublic])
def list_jobs(
    user: CurrentUser,
    db: SessionDep,
    trial_id: int | None = None,
    status: str | None = None,
    limit: int = 100,
) -> list[JobPublic]:
    return [
        JobPublic.model_validate(j)
        for j in service.list_(db, user, trial_id=trial_id, status=status, limit=limit)
    ]
