"""The job queue: a small interface, implemented on the service's own database.

Jobs are rows of ``jobs`` created in the request's transaction, so they become visible to workers
only when that transaction commits; ``enqueue`` (called after the commit) only wakes the workers.
A claim takes a lease that heartbeats extend; a job whose lease expired (its worker died) is put
back in the queue by ``reclaim_expired`` until ``max_attempts`` is reached, then failed.

Claiming is ``SELECT ... FOR UPDATE SKIP LOCKED`` on PostgreSQL and one atomic
``UPDATE ... WHERE id = (SELECT ...) AND status = 'queued'`` on SQLite (which has a single writer).
A distributed engine can take over by implementing the same ``JobQueue`` protocol.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import timedelta
from typing import Protocol

from sqlalchemy import select, update
from sqlalchemy.engine import Engine

from app.db import utcnow
from app.models import Job


@dataclass(frozen=True)
class ClaimedJob:
    """What a worker gets: ids only."""

    id: int
    kind: str
    lab_id: int
    trial_id: int | None
    variant_id: int | None
    attempts: int
    max_attempts: int


class JobQueue(Protocol):
    def enqueue(self, job_ids: Sequence[int]) -> None: ...
    def claim(self, worker_id: str) -> ClaimedJob | None: ...
    def heartbeat(self, job_id: int, worker_id: str, *, progress: float | None = None) -> bool: ...
    def fail(self, job_id: int, worker_id: str, *, code: str, message: str, retry: bool) -> str: ...
    def reclaim_expired(self) -> int: ...
    def wait(self, timeout_s: float) -> None: ...


_CLAIM_COLUMNS = (Job.id, Job.kind, Job.lab_id, Job.trial_id, Job.variant_id, Job.attempts, Job.max_attempts)


class DatabaseQueue:
    """JobQueue on the service database (SQLite or PostgreSQL)."""

    def __init__(self, engine: Engine, *, lease_seconds: float) -> None:
        self.engine = engine
        self.lease = timedelta(seconds=lease_seconds)
        self._wake = threading.Event()

    # -- producer side -------------------------------------------------------------------------
    def enqueue(self, job_ids: Sequence[int]) -> None:
        """Called after the commit that created the jobs: wake the workers in this process."""
        if job_ids:
            self._wake.set()

    def wait(self, timeout_s: float) -> None:
        """Block until something is enqueued in this process or ``timeout_s`` passes."""
        self._wake.wait(timeout_s)
        self._wake.clear()

    # -- worker side ---------------------------------------------------------------------------
    def _claim_values(self, worker_id: str) -> dict[str, object]:
        now = utcnow()
        return {
            "status": "running",
            "worker_id": worker_id,
            "attempts": Job.attempts + 1,
            "lease_expires_at": now + self.lease,
            "started_at": now,
            "progress": 0.0,
        }

    def claim_job(self, job_id: int, worker_id: str) -> ClaimedJob | None:
        """Claim this job if it is still queued (a distributed engine hands out ids); else None."""
        with self.engine.begin() as conn:
            row = conn.execute(
                update(Job)
                .where(Job.id == job_id, Job.status == "queued")
                .values(**self._claim_values(worker_id))
                .returning(*_CLAIM_COLUMNS)
            ).first()
        return None if row is None else ClaimedJob(*row)

    def claim(self, worker_id: str) -> ClaimedJob | None:
        values = self._claim_values(worker_id)
        with self.engine.begin() as conn:
            if conn.dialect.name == "postgresql":
                job_id = conn.scalar(
                    select(Job.id)
                    .where(Job.status == "queued")
                    .order_by(Job.id)
                    .limit(1)
                    .with_for_update(skip_locked=True)
                )
                if job_id is None:
                    return None
                target = Job.id == job_id
            else:
                first = (
                    select(Job.id).where(Job.status == "queued").order_by(Job.id).limit(1).scalar_subquery()
                )
                target = Job.id == first
            row = conn.execute(
                update(Job).where(target, Job.status == "queued").values(**values).returning(*_CLAIM_COLUMNS)
            ).first()
        if row is None:
            return None
        return ClaimedJob(*row)

    def heartbeat(self, job_id: int, worker_id: str, *, progress: float | None = None) -> bool:
        """Extend the lease (and record progress 0..1); False if this worker no longer owns the job."""
        values: dict[str, object] = {"lease_expires_at": utcnow() + self.lease}
        if progress is not None:
            values["progress"] = max(0.0, min(1.0, float(progress)))
        with self.engine.begin() as conn:
            res = conn.execute(
                update(Job)
                .where(Job.id == job_id, Job.worker_id == worker_id, Job.status == "running")
                .values(**values)
            )
        return bool(res.rowcount)

    def fail(self, job_id: int, worker_id: str, *, code: str, message: str, retry: bool) -> str:
        """Record a failure; requeue when ``retry`` and attempts remain. Returns the new status."""
        now = utcnow()
        owned = (Job.id == job_id, Job.worker_id == worker_id, Job.status == "running")
        with self.engine.begin() as conn:
            if retry:
                res = conn.execute(
                    update(Job)
                    .where(*owned, Job.attempts < Job.max_attempts)
                    .values(
                        status="queued",
                        worker_id=None,
                        lease_expires_at=None,
                        error_code=code,
                        error_message=message,
                    )
                )
                if res.rowcount:
                    return "queued"
            conn.execute(
                update(Job)
                .where(*owned)
                .values(
                    status="failed",
                    lease_expires_at=None,
                    finished_at=now,
                    error_code=code,
                    error_message=message,
                )
            )
        return "failed"

    def reclaim_expired(self) -> int:
        """Requeue (or fail, when out of attempts) running jobs whose lease expired. Returns the count."""
        now = utcnow()
        expired = (Job.status == "running", Job.lease_expires_at < now)
        with self.engine.begin() as conn:
            requeued = conn.execute(
                update(Job)
                .where(*expired, Job.attempts < Job.max_attempts)
                .values(
                    status="queued",
                    worker_id=None,
                    lease_expires_at=None,
                    error_code="worker_lost",
                    error_message="the worker running this job stopped; the job was queued again",
                )
            ).rowcount
            failed = conn.execute(
                update(Job)
                .where(*expired)
                .values(
                    status="failed",
                    lease_expires_at=None,
                    finished_at=now,
                    error_code="worker_lost",
                    error_message="the workers running this job stopped too many times; giving up",
                )
            ).rowcount
        return int(requeued or 0) + int(failed or 0)
