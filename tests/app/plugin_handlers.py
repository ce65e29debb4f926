"""Small real job handlers for the queue tests (loaded through GAITID_JOB_PLUGINS)."""

from __future__ import annotations

import os
import time

from app.jobs.handlers import JobContext, register
from app.models import Result
from app.results import codec
from app.results import repository as results_repo

HASH = "test-store"


@register("test_store")
def store(ctx: JobContext) -> int | None:
    """Store one small result for the job's trial (unique per trial and hash); hangs on the first
    attempt when GAITID_TEST_HANG_FIRST=1 so that a test can kill the worker mid-job."""
    if ctx.job.attempts == 1 and os.environ.get("GAITID_TEST_HANG_FIRST") == "1":
        ctx.progress(0.5)
        time.sleep(120)
    assert ctx.job.trial_id is not None
    existing = results_repo.get_by_hash(ctx.db, ctx.job.trial_id, HASH)
    if existing is not None:
        return existing.id
    row = results_repo.add(
        ctx.db,
        Result(
            lab_id=ctx.job.lab_id,
            trial_id=ctx.job.trial_id,
            params_hash=HASH,
            result_gz=codec.encode_json({"schema": "test", "job": ctx.job.id}),
            provenance={"job_id": ctx.job.id},
            compute_seconds=0.0,
        ),
    )
    return row.id


@register("test_flaky")
def flaky(ctx: JobContext) -> int | None:
    """Raises a non-domain error every time: retried up to max_attempts, then failed."""
    raise RuntimeError("simulated crash")
