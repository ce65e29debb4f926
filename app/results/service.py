"""Results of trials and variants; what-if variants; exports."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from sqlalchemy.orm import Session

from app.db import after_commit
from app.errors import NotFound, NotReady
from app.jobs import repository as jobs_repo
from app.jobs.queue import JobQueue
from app.models import Job, Result, User, Variant
from app.results import codec
from app.results import repository as repo
from app.sessions import service as sessions
from app.settings import Settings
from app.subjects import service as subjects
from app.trials import service as trials
from core.errors import ParameterError

EXPORT_FORMATS = {
    "csv": ("text/csv", "csv"),
    "c3d": ("application/octet-stream", "c3d"),
    "mot": ("text/plain", "mot"),
    "sto": ("text/plain", "sto"),
}


def _not_ready(db: Session, user: User, trial_id: int, job: Job | None) -> NotReady:
    if job is None:
        return NotReady(f"trial {trial_id} has no analysis")
    if job.status == "failed":
        return NotReady(f"the analysis of trial {trial_id} failed: {job.error_code}: {job.error_message}")
    return NotReady(f"the analysis of trial {trial_id} is {job.status} (job {job.id}); try again later")


def trial_result(db: Session, user: User, trial_id: int, *, with_json: bool = True) -> Result:
    trial = trials.get(db, user, trial_id)
    result = repo.latest_for_trial(db, user.lab_id, trial.id, with_json=with_json)
    if result is None:
        raise _not_ready(db, user, trial.id, jobs_repo.latest_for_trial(db, user.lab_id, trial.id))
    return result


def trial_result_json_bytes(db: Session, user: User, trial_id: int) -> bytes:
    return codec.decode_json_bytes(trial_result(db, user, trial_id).result_gz)


def trial_result_doc(db: Session, user: User, trial_id: int) -> dict[str, Any]:
    return codec.decode_json(trial_result(db, user, trial_id).result_gz)


@dataclass(frozen=True)
class Export:
    content: bytes
    media_type: str
    filename: str


def export(db: Session, user: User, trial_id: int, fmt: str) -> Export:
    import core.io.export as exporters

    if fmt not in EXPORT_FORMATS:
        raise NotFound(f"no export format {fmt!r}; available: {', '.join(EXPORT_FORMATS)}")
    doc = trial_result_doc(db, user, trial_id)
    media, ext = EXPORT_FORMATS[fmt]
    if fmt == "csv":
        content = exporters.result_csv(doc).encode()
    elif fmt == "mot":
        content = exporters.opensim_angles_mot(doc).encode()
    elif fmt == "sto":
        content = exporters.opensim_moments_sto(doc).encode()
    else:
        trial = trials.get(db, user, trial_id, with_data=True)
        content = exporters.c3d_with_results(trial.data, doc)
    return Export(content=content, media_type=media, filename=f"trial-{trial_id}.{ext}")


# -- variants ------------------------------------------------------------------------------------
def create_variant(
    db: Session,
    user: User,
    settings: Settings,
    queue: JobQueue,
    trial_id: int,
    *,
    params: dict[str, Any],
    label: str | None,
) -> tuple[Variant, Job]:
    trial = trials.get(db, user, trial_id)
    if trial.kind != "walking":
        raise ParameterError("trial", "what-if variants need a walking trial")
    base = repo.latest_for_trial(db, user.lab_id, trial.id)
    if base is None:
        raise _not_ready(db, user, trial.id, jobs_repo.latest_for_trial(db, user.lab_id, trial.id))
    visit = sessions.get(db, user, trial.session_id)
    sessions.check_params(params, subjects.get(db, user, visit.subject_id))
    variant = repo.add_variant(db, Variant(lab_id=user.lab_id, trial_id=trial.id, params=params, label=label))
    job = jobs_repo.add(
        db,
        lab_id=user.lab_id,
        kind="variant",
        trial_id=trial.id,
        variant_id=variant.id,
        max_attempts=settings.max_attempts,
    )
    job_id = job.id
    after_commit(db, lambda: queue.enqueue([job_id]))
    return variant, job


def get_variant(db: Session, user: User, variant_id: int) -> Variant:
    variant = repo.get_variant(db, user.lab_id, variant_id)
    if variant is None:
        raise NotFound(f"variant {variant_id} not found")
    return variant


def variant_state(db: Session, user: User, variant: Variant) -> tuple[Job | None, Result | None]:
    jobs = [
        j for j in jobs_repo.list_(db, user.lab_id, trial_id=variant.trial_id) if j.variant_id == variant.id
    ]
    result = repo.latest_for_trial(db, user.lab_id, variant.trial_id, variant_id=variant.id)
    return (jobs[0] if jobs else None), result


def list_variants(db: Session, user: User, trial_id: int) -> Sequence[Variant]:
    trial = trials.get(db, user, trial_id)
    return repo.list_variants(db, user.lab_id, trial.id)


def variant_result_json_bytes(db: Session, user: User, variant_id: int) -> bytes:
    variant = get_variant(db, user, variant_id)
    result = repo.latest_for_trial(db, user.lab_id, variant.trial_id, variant_id=variant.id, with_json=True)
    if result is None:
        job, _ = variant_state(db, user, variant)
        if job is not None and job.status == "failed":
            raise NotReady(f"variant {variant_id} failed: {job.error_code}: {job.error_message}")
        raise NotReady(f"variant {variant_id} is {job.status if job else 'not queued'}; try again later")
    return codec.decode_json_bytes(result.result_gz)
