"""Job queries (the queue's own statements live in app.jobs.queue)."""

from __future__ import annotations

from collections.abc import Sequence

from sqlalchemy import select, update
from sqlalchemy.orm import Session

from app.db import utcnow
from app.models import Job


def add(
    db: Session,
    *,
    lab_id: int,
    kind: str,
    trial_id: int | None,
    variant_id: int | None = None,
    max_attempts: int,
) -> Job:
    job = Job(
        lab_id=lab_id,
        kind=kind,
        trial_id=trial_id,
        variant_id=variant_id,
        status="queued",
        attempts=0,
        max_attempts=max_attempts,
        progress=0.0,
    )
    db.add(job)
    db.flush()
    return job


def get(db: Session, lab_id: int, job_id: int) -> Job | None:
    return db.scalar(select(Job).where(Job.id == job_id, Job.lab_id == lab_id))


def list_(
    db: Session, lab_id: int, *, trial_id: int | None = None, status: str | None = None, limit: int = 100
) -> Sequence[Job]:
    q = select(Job).where(Job.lab_id == lab_id)
    if trial_id is not None:
        q = q.where(Job.trial_id == trial_id)
    if status is not None:
        q = q.where(Job.status == status)
    return db.scalars(q.order_by(Job.id.desc()).limit(limit)).all()


def latest_for_trial(db: Session, lab_id: int, trial_id: int, kind: str = "analyze") -> Job | None:
    q = select(Job).where(Job.lab_id == lab_id, Job.trial_id == trial_id, Job.kind == kind)
    return db.scalar(q.order_by(Job.id.desc()).limit(1))


def mark_done(db: Session, job_id: int, worker_id: str, result_id: int | None) -> bool:
    """In the job's transaction: done, if this worker still holds the job."""
    res = db.execute(
        update(Job)
        .where(Job.id == job_id, Job.worker_id == worker_id, Job.status == "running")
        .values(
            status="done",
            progress=1.0,
            finished_at=utcnow(),
            lease_expires_at=None,
            result_id=result_id,
            error_code=None,
            error_message=None,
        )
    )
    return bool(res.rowcount)  # type: ignore[attr-defined]
