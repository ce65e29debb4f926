"""Fill a queue fast for scale tests and benchmarks: one stored trial copied into N trials, a job each."""

from __future__ import annotations

from sqlalchemy import update
from sqlalchemy.orm import Session

from app.jobs import repository as jobs_repo
from app.models import Job, Trial


def copy_trial_jobs(db: Session, *, first_trial: int, first_job: int, n: int, kind: str) -> list[int]:
    """Set ``first_job``'s kind, add n - 1 copies of ``first_trial`` with one ``kind`` job each.

    Returns the n job ids (first_job first). The caller commits and then enqueues them.
    """
    db.execute(update(Job).where(Job.id == first_job).values(kind=kind))
    src = db.get(Trial, first_trial)
    assert src is not None
    ids = [first_job]
    for _ in range(n - 1):
        t = Trial(
            lab_id=src.lab_id,
            session_id=src.session_id,
            kind="walking",
            original_name=src.original_name,
            size_bytes=src.size_bytes,
            sha256=src.sha256,
            data=src.data,
            summary=src.summary,
        )
        db.add(t)
        db.flush()
        ids.append(jobs_repo.add(db, lab_id=src.lab_id, kind=kind, trial_id=t.id, max_attempts=3).id)
    return ids
