"""Job handlers for the scale-out tests (loaded by `gaitid worker` processes via GAITID_JOB_PLUGINS).

Both append one ``start``/``end`` line per handler call to GAITID_TEST_RUNLOG (O_APPEND, one write
per line), so that a test can tell which process ran which job how many times; the job
GAITID_TEST_HANG_JOB hangs on its first attempt, so that a test can kill its worker mid-run.

- "scale_analyze": the real "analyze" handler (the full pipeline on the trial's stored C3D).
- "scale_store": light: reads the trial's bytes from the shared database, checks their SHA-256 and
  stores a small result (GAITID_TEST_JOB_SECONDS of sleep stands in for the analysis).

No tests here.
"""

from __future__ import annotations

import hashlib
import os
import time
from collections.abc import Callable

from app.jobs import handlers
from app.jobs.handlers import Handler, JobContext, register
from app.models import Result, Trial
from app.results import codec
from app.results import repository as results_repo

HASH = "scale-store"


def _log(line: str) -> None:
    path = os.environ.get("GAITID_TEST_RUNLOG")
    if path:
        fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o600)
        try:
            os.write(fd, (line + "\n").encode())
        finally:
            os.close(fd)


def _logged(fn: Callable[[JobContext], int | None]) -> Handler:
    def run(ctx: JobContext) -> int | None:
        _log(f"start {ctx.job.id} {ctx.job.attempts} {os.getpid()}")
        if str(ctx.job.id) == os.environ.get("GAITID_TEST_HANG_JOB") and ctx.job.attempts == 1:
            ctx.progress(0.5)
            time.sleep(300)
        result_id = fn(ctx)
        _log(f"end {ctx.job.id} {os.getpid()}")
        return result_id

    return run


def _analyze(ctx: JobContext) -> int | None:
    analyze = handlers.get("analyze")
    assert analyze is not None
    return analyze(ctx)


def _store(ctx: JobContext) -> int | None:
    assert ctx.job.trial_id is not None
    trial = ctx.db.get(Trial, ctx.job.trial_id)
    assert trial is not None and hashlib.sha256(trial.data).hexdigest() == trial.sha256
    time.sleep(float(os.environ.get("GAITID_TEST_JOB_SECONDS", "0.05")))
    existing = results_repo.get_by_hash(ctx.db, trial.id, HASH)
    if existing is not None:
        return existing.id
    row = results_repo.add(
        ctx.db,
        Result(
            lab_id=ctx.job.lab_id,
            trial_id=trial.id,
            params_hash=HASH,
            result_gz=codec.encode_json({"schema": "scale-test", "bytes": trial.size_bytes}),
            provenance={"job_id": ctx.job.id},
            compute_seconds=0.0,
        ),
    )
    return row.id


register("scale_analyze")(_logged(_analyze))
register("scale_store")(_logged(_store))
