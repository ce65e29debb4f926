"""Which job engine runs, from the settings alone: the queue, the embedded workers, health, start lines.

- ``database`` (default): DatabaseQueue on the service database (SQLite or PostgreSQL), worker
  threads in `gaitid serve` (GAITID_WORKERS) and/or `gaitid worker` processes polling the table.
- ``procrastinate``: PostgreSQL only; tokens in procrastinate's tables, `gaitid worker` processes on
  any number of hosts; `gaitid serve` with GAITID_WORKERS=0 runs none itself.
"""

from __future__ import annotations

import logging
from typing import Any, Protocol

from sqlalchemy import func, select, text
from sqlalchemy.engine import Engine, make_url
from sqlalchemy.orm import Session, sessionmaker

from app.jobs.logs import event
from app.jobs.queue import DatabaseQueue, JobQueue
from app.models import Job
from app.settings import Settings

log = logging.getLogger("gaitid.jobs")

_SECRET_QUERY_KEYS = {"password", "sslpassword", "passfile", "sslkey"}


def mask_url(url: str) -> str:
    """The database URL without secrets (password and secret query values replaced by ***)."""
    try:
        u = make_url(url)
    except Exception:
        return "<unparsable database URL>"
    query = {k: ("***" if k.lower() in _SECRET_QUERY_KEYS else v) for k, v in u.query.items()}
    return u.set(query=query).render_as_string(hide_password=True)


def describe(settings: Settings) -> dict[str, Any]:
    """Mode and database, safe to log."""
    return {"mode": settings.queue, "database": mask_url(settings.resolved_database_url)}


def make_queue(settings: Settings, engine: Engine) -> JobQueue:
    """The queue the settings select (raises QueueConfigError for procrastinate without PostgreSQL)."""
    if settings.queue == "procrastinate":
        from app.jobs.procrastinate_queue import ProcrastinateQueue, build_app, libpq_url

        libpq_url(settings.resolved_database_url)  # refuses SQLite with a message naming the setting
        return ProcrastinateQueue(engine, build_app(settings, sync=True), settings=settings)
    return DatabaseQueue(engine, lease_seconds=settings.lease_seconds)


class Stoppable(Protocol):
    def stop(self, timeout_s: float = 30.0) -> None: ...


def open_queue(queue: JobQueue, engine: Engine) -> None:
    """At service start: open procrastinate's connection pool (creating its tables if absent)."""
    app = getattr(queue, "app", None)
    if app is not None:
        from app.jobs.procrastinate_queue import ensure_schema

        ensure_schema(engine)
        app.open()


def close_queue(queue: JobQueue) -> None:
    app = getattr(queue, "app", None)
    if app is not None:
        app.close()


def start_embedded_workers(
    settings: Settings, engine: Engine, sessions: sessionmaker[Session], queue: JobQueue, *, role: str
) -> Stoppable | None:
    """Start `gaitid serve`'s own workers (GAITID_WORKERS of them, none for 0); log the mode."""
    n = max(0, settings.workers)
    event(log, "start", role=role, **describe(settings), embedded_workers=n)
    if n == 0:
        return None
    if settings.queue == "procrastinate":
        from app.jobs.procrastinate_queue import EmbeddedProcrastinateWorker
        from app.jobs.worker import new_worker_id

        w = EmbeddedProcrastinateWorker(settings, engine, name=new_worker_id("embedded"), concurrency=n)
        w.start()
        return w
    from app.jobs.worker import WorkerPool

    pool = WorkerPool(sessions=sessions, queue=queue, settings=settings, n=n)
    pool.start()
    return pool


def health(engine: Engine, queue: JobQueue, settings: Settings) -> tuple[bool, dict[str, Any]]:
    """(all reachable, the body of /api/v1/health): database and queue reachability, queue depth."""
    db_ok, depth = True, None
    try:
        with engine.connect() as conn:
            depth = int(conn.scalar(select(func.count()).select_from(Job).where(Job.status == "queued")) or 0)
    except Exception:
        db_ok = False
    queue_ok = db_ok
    if db_ok and settings.queue == "procrastinate":
        ping = getattr(queue, "ping", None)
        queue_ok = bool(ping()) if ping is not None else False
        if queue_ok:
            try:
                with engine.connect() as conn:
                    conn.execute(text("SELECT 1 FROM procrastinate_jobs LIMIT 1"))
            except Exception:
                queue_ok = False
    ok = db_ok and queue_ok
    body: dict[str, Any] = {
        "status": "ok" if ok else "unavailable",
        "database": {"reachable": db_ok, "dialect": engine.dialect.name},
        "queue": {"mode": settings.queue, "reachable": queue_ok, "depth": depth},
    }
    return ok, body
