"""/metrics: Prometheus text exposition (format 0.0.4), written by hand, read from the shared database.

Every figure is computed from the ``jobs`` table at scrape time, so one scrape of any API instance
covers the whole cluster (workers on other hosts expose no port). Only counts, job kinds, statuses,
error codes and durations appear: no lab, subject, trial name or error message.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable

from fastapi import APIRouter, Request
from fastapi.responses import PlainTextResponse
from sqlalchemy import Float, case, cast, func, select
from sqlalchemy.engine import Engine
from sqlalchemy.sql.elements import ColumnElement

from app.db import utcnow
from app.models import JOB_STATUSES, Job

router = APIRouter(tags=["health"])
log = logging.getLogger("gaitid.metrics")

# Job durations (claim to done of the last attempt), seconds.
BUCKETS = (0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0, 120.0, 300.0)
CONTENT_TYPE = "text/plain; version=0.0.4; charset=utf-8"


def _seconds(engine: Engine) -> ColumnElement[float]:
    if engine.dialect.name == "postgresql":
        return cast(func.extract("epoch", Job.finished_at - Job.started_at), Float)
    return cast((func.julianday(Job.finished_at) - func.julianday(Job.started_at)) * 86400.0, Float)


def _fmt(v: float) -> str:
    if math.isinf(v):
        return "+Inf"
    return repr(float(v)) if not float(v).is_integer() else str(int(v))


def _label(v: str) -> str:
    return v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")


def _family(
    name: str, kind: str, help_: str, samples: Iterable[tuple[str, dict[str, str], float]]
) -> list[str]:
    out = [f"# HELP {name} {help_}", f"# TYPE {name} {kind}"]
    for suffix, labels, value in samples:
        lab = ",".join(f'{k}="{_label(v)}"' for k, v in labels.items())
        out.append(f"{name}{suffix}{{{lab}}} {_fmt(value)}" if lab else f"{name}{suffix} {_fmt(value)}")
    return out


def render(engine: Engine, *, live_workers: int | None = None) -> str:
    """The exposition text (raises if the database is unreachable)."""
    lines: list[str] = []
    with engine.connect() as conn:
        by_status = {
            (k, s): int(n)
            for k, s, n in conn.execute(
                select(Job.kind, Job.status, func.count()).group_by(Job.kind, Job.status)
            )
        }
        kinds = sorted({k for k, _ in by_status}) or ["analyze"]
        failures = [
            (k, c or "unknown", n)
            for k, c, n in conn.execute(
                select(Job.kind, Job.error_code, func.count())
                .where(Job.status == "failed")
                .group_by(Job.kind, Job.error_code)
            )
        ]
        retried = {
            k: int(n)
            for k, n in conn.execute(
                select(Job.kind, func.count()).where(Job.attempts > 1).group_by(Job.kind)
            )
        }
        oldest = conn.scalar(select(func.min(Job.created_at)).where(Job.status == "queued"))
        secs = _seconds(engine)
        done = Job.status == "done"
        hist_cols = [func.sum(case((secs <= b, 1), else_=0)) for b in BUCKETS]
        hist = conn.execute(
            select(Job.kind, func.count(), func.coalesce(func.sum(secs), 0.0), *hist_cols)
            .where(done, Job.started_at.is_not(None), Job.finished_at.is_not(None))
            .group_by(Job.kind)
        ).all()

    def status_samples(status: str) -> list[tuple[str, dict[str, str], float]]:
        return [("", {"kind": k}, by_status.get((k, status), 0)) for k in kinds]

    lines += _family("gaitid_queue_depth", "gauge", "Jobs waiting in the queue.", status_samples("queued"))
    lines += _family(
        "gaitid_jobs_running", "gauge", "Jobs a worker is running now.", status_samples("running")
    )
    lines += _family(
        "gaitid_jobs",
        "gauge",
        "Jobs in the database by kind and status.",
        [("", {"kind": k, "status": s}, by_status.get((k, s), 0)) for k in kinds for s in JOB_STATUSES],
    )
    lines += _family(
        "gaitid_job_failures",
        "gauge",
        "Jobs that ended failed, by kind and error code.",
        [("", {"kind": k, "code": c}, n) for k, c, n in failures],
    )
    lines += _family(
        "gaitid_jobs_retried",
        "gauge",
        "Jobs that needed more than one attempt (retries or a lost worker).",
        [("", {"kind": k}, retried.get(k, 0)) for k in kinds],
    )
    age = 0.0 if oldest is None else max(0.0, (utcnow() - oldest).total_seconds())
    lines += _family(
        "gaitid_queue_oldest_age_seconds", "gauge", "Age of the oldest queued job.", [("", {}, age)]
    )
    samples: list[tuple[str, dict[str, str], float]] = []
    for kind, count, total, *cum in hist:
        for b, c in zip(BUCKETS, cum, strict=True):
            samples.append(("_bucket", {"kind": kind, "le": _fmt(b)}, int(c or 0)))
        samples.append(("_bucket", {"kind": kind, "le": "+Inf"}, int(count)))
        samples.append(("_sum", {"kind": kind}, float(total or 0.0)))
        samples.append(("_count", {"kind": kind}, int(count)))
    lines += _family(
        "gaitid_job_duration_seconds",
        "histogram",
        "Duration of finished jobs, claim to done of the last attempt.",
        samples,
    )
    if live_workers is not None:
        lines += _family(
            "gaitid_workers",
            "gauge",
            "procrastinate workers with a heartbeat in the last minute.",
            [("", {}, live_workers)],
        )
    return "\n".join(lines) + "\n"


@router.get("/metrics", response_class=PlainTextResponse, include_in_schema=False)
def metrics(request: Request) -> PlainTextResponse:
    engine: Engine = request.app.state.engine
    queue = request.app.state.queue
    workers = None
    live = getattr(queue, "live_workers", None)
    try:
        if live is not None:
            workers = live()
        body = render(engine, live_workers=workers)
    except Exception:
        log.warning("event=metrics_unavailable", exc_info=True)
        return PlainTextResponse("# database unreachable\n", status_code=503, media_type=CONTENT_TYPE)
    return PlainTextResponse(body, media_type=CONTENT_TYPE)
