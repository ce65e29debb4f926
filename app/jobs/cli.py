"""`gaitid worker`: run jobs from the shared database in this process, in either mode.

Any number of these processes may run on any number of hosts against the same database. Stops on
SIGINT/SIGTERM after the running jobs finish (a killed one's jobs are picked up again by the others).
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import signal
import sys
import threading

from sqlalchemy.engine import Engine
from sqlalchemy.orm import Session, sessionmaker

from app.settings import Settings, get_settings

log = logging.getLogger("gaitid.worker")


def _fail(message: str) -> int:
    print(f"gaitid worker: {message}", file=sys.stderr)
    return 2


def run(args: argparse.Namespace) -> int:
    from app.db import make_engine, make_sessionmaker
    from app.jobs import handlers, logs
    from app.jobs.mode import describe
    from app.jobs.procrastinate_queue import QueueConfigError, libpq_url
    from app.migrate import SchemaOutdatedError, check_schema

    settings = get_settings()
    logs.configure(settings.log_format)
    if settings.queue == "procrastinate":
        try:
            libpq_url(settings.resolved_database_url)
        except QueueConfigError as exc:
            return _fail(str(exc))
    engine = make_engine(settings.resolved_database_url)
    try:
        check_schema(engine)
    except SchemaOutdatedError as exc:
        return _fail(str(exc))
    handlers.load(settings.job_plugins)
    concurrency = max(1, args.concurrency)
    where = describe(settings)
    logs.event(
        log, "start", role="worker", **where, concurrency=concurrency, handlers=",".join(handlers.kinds())
    )
    print(
        f"gaitid worker: mode {where['mode']}, database {where['database']}, {concurrency} job slot(s); "
        f"handlers {handlers.kinds()}",
        flush=True,
    )
    try:
        if settings.queue == "procrastinate":
            return _run_procrastinate(settings, engine, concurrency)
        return _run_database(settings, engine, make_sessionmaker(engine), concurrency)
    finally:
        engine.dispose()


def _run_procrastinate(settings: Settings, engine: Engine, concurrency: int) -> int:
    from app.jobs.procrastinate_queue import ensure_schema, run_worker_async
    from app.jobs.worker import new_worker_id

    if ensure_schema(engine):
        log.info("event=procrastinate_schema_created")
    asyncio.run(
        run_worker_async(
            settings,
            engine,
            name=new_worker_id("worker"),
            concurrency=concurrency,
            install_signal_handlers=True,
        )
    )
    return 0


def _run_database(
    settings: Settings, engine: Engine, sessions: sessionmaker[Session], concurrency: int
) -> int:
    from app.jobs.queue import DatabaseQueue
    from app.jobs.worker import Worker, new_worker_id

    queue = DatabaseQueue(engine, lease_seconds=settings.lease_seconds)
    stop = threading.Event()

    def _stop(_sig: int, _frame: object) -> None:
        stop.set()
        queue.enqueue([0])

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    workers = [
        Worker(
            sessions=sessions,
            queue=queue,
            settings=settings,
            worker_id=new_worker_id("worker"),
            poll_interval_s=settings.poll_interval_seconds,
        )
        for _ in range(concurrency)
    ]
    threads = [threading.Thread(target=w.run, args=(stop,), name=w.worker_id) for w in workers]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return 0
