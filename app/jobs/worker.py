"""The worker loop: claim, run the handler with a heartbeat, commit the result and the job once.

The same loop runs as threads inside `gaitid serve` (GAITID_WORKERS) and as `gaitid worker`.
"""

from __future__ import annotations

import logging
import os
import socket
import threading
import time
import uuid
from typing import Any

from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, sessionmaker

from app.jobs import handlers
from app.jobs import repository as repo
from app.jobs.handlers import JobContext
from app.jobs.logs import event
from app.jobs.queue import ClaimedJob, JobQueue
from app.settings import Settings
from core.errors import CoreError

log = logging.getLogger("gaitid.worker")


def new_worker_id(prefix: str = "w") -> str:
    return f"{prefix}-{socket.gethostname()}-{os.getpid()}-{uuid.uuid4().hex[:6]}"


class _Heartbeat(threading.Thread):
    """Extends the job's lease every lease/3 seconds while the handler runs."""

    def __init__(self, queue: JobQueue, job_id: int, worker_id: str, interval_s: float) -> None:
        super().__init__(daemon=True, name=f"heartbeat-{job_id}")
        self.queue, self.job_id, self.worker_id, self.interval_s = queue, job_id, worker_id, interval_s
        self.stop = threading.Event()
        self.lost = False

    def run(self) -> None:
        while not self.stop.wait(self.interval_s):
            try:
                if not self.queue.heartbeat(self.job_id, self.worker_id):
                    self.lost = True
                    return
            except Exception:  # a transient database error: try again at the next beat
                event(log, "heartbeat_failed", level=logging.WARNING, job=self.job_id, worker=self.worker_id)


class Worker:
    def __init__(
        self,
        *,
        sessions: sessionmaker[Session],
        queue: JobQueue,
        settings: Settings,
        worker_id: str | None = None,
        poll_interval_s: float = 0.5,
    ) -> None:
        self.sessions, self.queue, self.settings = sessions, queue, settings
        self.worker_id = worker_id or new_worker_id()
        self.poll_interval_s = poll_interval_s
        self._last_reclaim = 0.0

    def run(self, stop: threading.Event) -> None:
        event(log, "worker_started", worker=self.worker_id)
        while not stop.is_set():
            try:
                if not self.run_one():
                    self.queue.wait(self.poll_interval_s)
            except Exception:  # the database went away, etc.: keep the loop alive
                log.exception("event=worker_loop_error worker=%s", self.worker_id)
                stop.wait(self.poll_interval_s)
        event(log, "worker_stopped", worker=self.worker_id)

    def run_one(self) -> bool:
        """Claim and run one job; False when the queue is empty."""
        now = time.monotonic()
        if now - self._last_reclaim > min(5.0, self.settings.lease_seconds / 2):
            self._last_reclaim = now
            n = self.queue.reclaim_expired()
            if n:
                event(log, "leases_reclaimed", level=logging.WARNING, jobs=n, worker=self.worker_id)
        job = self.queue.claim(self.worker_id)
        if job is None:
            return False
        self._execute(job)
        return True

    def _execute(self, job: ClaimedJob) -> None:
        handler = handlers.get(job.kind)
        if handler is None:
            self.queue.fail(
                job.id,
                self.worker_id,
                code="unknown_job_kind",
                message=f"no handler for job kind {job.kind!r}",
                retry=False,
            )
            return
        beat = _Heartbeat(self.queue, job.id, self.worker_id, max(0.05, self.settings.lease_seconds / 3))
        beat.start()
        t0 = time.perf_counter()
        fields: dict[str, Any] = {
            "job": job.id,
            "kind": job.kind,
            "trial": job.trial_id,
            "worker": self.worker_id,
        }
        event(log, "job_started", **fields, attempt=job.attempts)
        try:
            with self.sessions() as db:
                ctx = JobContext(
                    job=job, db=db, settings=self.settings, progress=lambda p: self._progress(job.id, p)
                )
                try:
                    result_id = handler(ctx)
                    if not repo.mark_done(db, job.id, self.worker_id, result_id):
                        db.rollback()
                        event(log, "job_lease_lost", level=logging.WARNING, **fields)
                        return
                    db.commit()
                except IntegrityError:
                    # The same result (trial + parameter hash) was stored meanwhile: use that one.
                    db.rollback()
                    retry_ctx = JobContext(job=job, db=db, settings=self.settings, progress=lambda p: None)
                    result_id = handler(retry_ctx)
                    if repo.mark_done(db, job.id, self.worker_id, result_id):
                        db.commit()
            event(log, "job_done", **fields, seconds=time.perf_counter() - t0)
        except CoreError as exc:
            event(log, "job_failed", **fields, code=exc.code, seconds=time.perf_counter() - t0)
            self.queue.fail(job.id, self.worker_id, code=exc.code, message=exc.message, retry=False)
        except Exception as exc:
            log.exception(
                "event=job_error job=%s trial=%s attempt=%d max_attempts=%d error=%s",
                job.id,
                job.trial_id,
                job.attempts,
                job.max_attempts,
                type(exc).__name__,
            )
            status = self.queue.fail(
                job.id,
                self.worker_id,
                code="internal_error",
                retry=True,
                message=f"the job failed with an internal error ({type(exc).__name__}) on attempt "
                f"{job.attempts} of {job.max_attempts}",
            )
            event(log, "job_retry" if status == "queued" else "job_failed", **fields, code="internal_error")
        finally:
            beat.stop.set()

    def _progress(self, job_id: int, value: float) -> None:
        try:
            self.queue.heartbeat(job_id, self.worker_id, progress=value)
        except Exception:
            event(log, "progress_failed", level=logging.WARNING, job=job_id, worker=self.worker_id)


class WorkerPool:
    """N worker threads in this process (the embedded default of `gaitid serve`)."""

    def __init__(
        self, *, sessions: sessionmaker[Session], queue: JobQueue, settings: Settings, n: int
    ) -> None:
        self.stop_event = threading.Event()
        self.workers = [
            Worker(sessions=sessions, queue=queue, settings=settings, worker_id=new_worker_id(f"embedded{i}"))
            for i in range(n)
        ]
        self.threads: list[threading.Thread] = []

    def start(self) -> None:
        for w in self.workers:
            t = threading.Thread(target=w.run, args=(self.stop_event,), daemon=True, name=w.worker_id)
            t.start()
            self.threads.append(t)

    def stop(self, timeout_s: float = 30.0) -> None:
        self.stop_event.set()
        for w in self.workers:
            w.queue.enqueue([0])  # wake sleepers
        for t in self.threads:
            t.join(timeout_s)
