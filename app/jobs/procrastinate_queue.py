"""The distributed mode (GAITID_QUEUE=procrastinate): procrastinate dispatches, the jobs table decides.

procrastinate (PostgreSQL is the queue: ``procrastinate_jobs`` with LISTEN/NOTIFY, no broker) carries
one task, ``gaitid.run_job(job_id)``: a token saying "run gaitid job N". The ``jobs`` row stays the
single source of truth, so every guarantee of the embedded queue holds unchanged:

- enqueued after commit, ids only: the token is deferred by the request's after-commit hook and
  holds the job id alone; ``queueing_lock=gaitid-job-N`` keeps at most one waiting token per job;
- one run at a time, a result written once: the task claims the row (``queued -> running``, atomic
  UPDATE) and marks it done only while it still owns the lease, in the result's transaction; a
  token whose row is not queued (a duplicate, a job already done) does nothing;
- bounded retries: ``attempts < max_attempts`` on the row; a retryable failure requeues the row and
  defers a new token;
- a dead worker's job: its lease expires; every worker process runs a sweeper (every
  GAITID_SWEEP_INTERVAL_SECONDS) that requeues expired leases, defers a token for any queued row
  without a waiting one (a token lost between commit and defer, or held by a dead worker) and
  closes procrastinate's stalled tokens (workers whose heartbeat stopped).
"""

from __future__ import annotations

import asyncio
import logging
import threading
from collections.abc import Sequence
from datetime import timedelta
from typing import Any

import procrastinate
from procrastinate import exceptions as pexc
from procrastinate.jobs import Status
from sqlalchemy import select, text
from sqlalchemy.engine import Engine, make_url
from sqlalchemy.orm import Session, sessionmaker

from app.db import utcnow
from app.jobs.logs import event
from app.jobs.queue import DatabaseQueue
from app.models import Job
from app.settings import Settings

log = logging.getLogger("gaitid.worker")

TASK = "gaitid.run_job"
_SCHEMA_LOCK = 0x6761697469  # pg_advisory_xact_lock key while creating procrastinate's tables


class QueueConfigError(ValueError):
    """The settings ask for a mode the database cannot serve."""


def libpq_url(sqlalchemy_url: str) -> str:
    """The libpq URI of a SQLAlchemy PostgreSQL URL (``postgresql+psycopg://`` -> ``postgresql://``)."""
    url = make_url(sqlalchemy_url)
    if url.get_backend_name() != "postgresql":
        raise QueueConfigError(
            "GAITID_QUEUE=procrastinate needs a PostgreSQL database: set GAITID_DATABASE_URL to "
            f"postgresql+psycopg://USER:PASSWORD@HOST:5432/DB (got a {url.get_backend_name()} URL)"
        )
    return url.set(drivername="postgresql").render_as_string(hide_password=False)


def lock_for(job_id: int) -> str:
    return f"gaitid-job-{job_id}"


def ensure_schema(engine: Engine) -> bool:
    """Create procrastinate's tables in the database (schema on search_path) once; True if created.

    Several workers may start together: an advisory lock makes one of them create it.
    """
    with engine.begin() as conn:
        conn.execute(text("SELECT pg_advisory_xact_lock(:k)"), {"k": _SCHEMA_LOCK})
        if conn.scalar(text("SELECT to_regclass('procrastinate_jobs')")) is not None:
            return False
        dbapi = conn.connection.dbapi_connection
        assert dbapi is not None
        cur = dbapi.cursor()  # no parameters: psycopg must not parse the '%' in the schema
        try:
            cur.execute(procrastinate.schema.SchemaManager.get_schema())
        finally:
            cur.close()
    return True


def build_app(settings: Settings, *, sync: bool) -> procrastinate.App:
    """A procrastinate App on the settings' database (sync connector for the web side)."""
    conninfo = libpq_url(settings.resolved_database_url)
    connector: procrastinate.BaseConnector
    if sync:
        connector = procrastinate.SyncPsycopgConnector(conninfo=conninfo, min_size=1, max_size=4)
    else:
        connector = procrastinate.PsycopgConnector(conninfo=conninfo, min_size=1, max_size=4)
    return procrastinate.App(connector=connector)


class ProcrastinateQueue(DatabaseQueue):
    """JobQueue whose wake-up is a procrastinate token; the row operations are DatabaseQueue's.

    ``app`` is a procrastinate App opened by the owner (sync in the web service, async in a worker).
    """

    def __init__(self, engine: Engine, app: procrastinate.App, *, settings: Settings) -> None:
        super().__init__(engine, lease_seconds=settings.lease_seconds)
        self.app, self.queue_name = app, settings.queue_name

    def _deferrer(self, job_id: int) -> Any:
        return self.app.configure_task(TASK, queue=self.queue_name, queueing_lock=lock_for(job_id))

    def enqueue(self, job_ids: Sequence[int]) -> None:
        """After the commit: one token per job (a lost one is re-deferred by the sweeper)."""
        for job_id in job_ids:
            if job_id <= 0:
                continue
            try:
                self._deferrer(job_id).defer(job_id=job_id)
            except pexc.AlreadyEnqueued:
                pass
            except Exception:  # the row is committed: the sweeper defers its token later
                event(log, "defer_failed", level=logging.WARNING, job=job_id)

    async def enqueue_async(self, job_ids: Sequence[int]) -> int:
        n = 0
        for job_id in job_ids:
            try:
                await self._deferrer(job_id).defer_async(job_id=job_id)
                n += 1
            except pexc.AlreadyEnqueued:
                pass
        return n

    def wait(self, timeout_s: float) -> None:  # procrastinate's workers LISTEN; nothing polls here
        threading.Event().wait(timeout_s)

    def fail(self, job_id: int, worker_id: str, *, code: str, message: str, retry: bool) -> str:
        status = super().fail(job_id, worker_id, code=code, message=message, retry=retry)
        if status == "queued":
            self.enqueue([job_id])
        return status

    def ping(self) -> bool:
        """procrastinate's tables reachable through its own connector."""
        try:
            return bool(self.app.check_connection())
        except Exception:
            return False

    def live_workers(self) -> int | None:
        with self.engine.connect() as conn:
            n = conn.scalar(
                text("SELECT count(*) FROM procrastinate_workers WHERE last_heartbeat > now() - :age"),
                {"age": timedelta(seconds=60)},
            )
        return int(n or 0)


# -- the worker process --------------------------------------------------------------------------


class WorkerRuntime:
    """What the task needs in a worker process: settings, sessions, the queue, a Worker."""

    def __init__(self, settings: Settings, engine: Engine, app: procrastinate.App, name: str) -> None:
        from app.jobs.worker import Worker

        self.settings, self.engine, self.app = settings, engine, app
        self.queue = ProcrastinateQueue(engine, app, settings=settings)
        self.worker = Worker(
            sessions=sessionmaker(bind=engine, class_=Session, expire_on_commit=False),
            queue=self.queue,
            settings=settings,
            worker_id=name,
        )

    def run_job(self, job_id: int) -> str:
        """The task body (a worker thread): claim the row by id and run it; 'skipped' if not queued."""
        claimed = self.queue.claim_job(job_id, self.worker.worker_id)
        if claimed is None:
            return "skipped"
        self.worker._execute(claimed)
        return "ran"

    async def sweep(self) -> dict[str, int]:
        """Requeue expired leases, re-defer tokens for queued rows without one, close stalled tokens."""
        reclaimed = await asyncio.to_thread(self.queue.reclaim_expired)
        orphans = await asyncio.to_thread(self._orphans)
        deferred = await self.queue.enqueue_async(orphans)
        closed = 0
        stale_after = max(30.0, 3 * 10.0)  # procrastinate's worker heartbeat is every 10 s
        for token in await self.app.job_manager.get_stalled_jobs(
            queue=self.settings.queue_name, task_name=TASK, seconds_since_heartbeat=stale_after
        ):
            try:
                await self.app.job_manager.finish_job(token, status=Status.FAILED, delete_job=False)
                closed += 1
            except Exception:
                pass
        out = {"reclaimed": reclaimed, "deferred": deferred, "stalled_closed": closed}
        if any(out.values()):
            event(log, "sweep", level=logging.WARNING, worker=self.worker.worker_id, **out)
        return out

    def _orphans(self) -> list[int]:
        """Queued rows with no waiting token (older than a few seconds, to let the API defer first)."""
        grace = utcnow() - timedelta(seconds=2.0)
        with self.engine.connect() as conn:
            rows = conn.execute(
                select(Job.id)
                .where(Job.status == "queued", Job.created_at < grace)
                .where(
                    text(
                        "NOT EXISTS (SELECT 1 FROM procrastinate_jobs p WHERE p.status = 'todo' "
                        "AND p.queueing_lock = 'gaitid-job-' || jobs.id)"
                    )
                )
                .order_by(Job.id)
                .limit(1000)
            )
            return [int(r[0]) for r in rows]


async def _sweeper(runtime: WorkerRuntime, stop: asyncio.Event) -> None:
    while not stop.is_set():
        try:
            await runtime.sweep()
        except Exception:
            log.exception("event=sweep_error worker=%s", runtime.worker.worker_id)
        try:
            await asyncio.wait_for(stop.wait(), runtime.settings.sweep_interval_seconds)
        except TimeoutError:
            pass


async def run_worker_async(
    settings: Settings, engine: Engine, *, name: str, concurrency: int, install_signal_handlers: bool
) -> None:
    """Run one procrastinate worker (``concurrency`` job threads) plus the sweeper until stopped."""
    app = build_app(settings, sync=False)
    runtime = WorkerRuntime(settings, engine, app, name)

    @app.task(name=TASK, queue=settings.queue_name)
    def run_job(job_id: int) -> str:
        return runtime.run_job(int(job_id))

    stop = asyncio.Event()
    async with app.open_async():
        sweeper = asyncio.create_task(_sweeper(runtime, stop))
        try:
            await app.run_worker_async(
                queues=[settings.queue_name],
                name=name,
                concurrency=max(1, concurrency),
                fetch_job_polling_interval=max(0.2, settings.poll_interval_seconds * 4),
                install_signal_handlers=install_signal_handlers,
                delete_jobs="successful",
                shutdown_graceful_timeout=settings.lease_seconds,
            )
        finally:
            stop.set()
            await sweeper


class EmbeddedProcrastinateWorker:
    """A procrastinate worker on its own event loop in a thread of `gaitid serve` (GAITID_WORKERS > 0)."""

    def __init__(self, settings: Settings, engine: Engine, *, name: str, concurrency: int) -> None:
        self.settings, self.engine, self.name, self.concurrency = settings, engine, name, concurrency
        self.loop: asyncio.AbstractEventLoop | None = None
        self.task: asyncio.Task[None] | None = None
        self.ready = threading.Event()
        self.thread = threading.Thread(target=self._main, daemon=True, name=name)

    def _main(self) -> None:
        async def main() -> None:
            self.loop = asyncio.get_running_loop()
            self.task = asyncio.create_task(
                run_worker_async(
                    self.settings,
                    self.engine,
                    name=self.name,
                    concurrency=self.concurrency,
                    install_signal_handlers=False,
                )
            )
            self.ready.set()
            try:
                await self.task
            except asyncio.CancelledError:
                pass

        try:
            asyncio.run(main())
        except Exception:
            log.exception("event=embedded_worker_error worker=%s", self.name)
        finally:
            self.ready.set()

    def start(self) -> None:
        self.thread.start()
        self.ready.wait(10)

    def stop(self, timeout_s: float = 30.0) -> None:
        if self.loop is not None and self.task is not None and not self.task.done():
            self.loop.call_soon_threadsafe(self.task.cancel)
        self.thread.join(timeout_s)
