"""Job handlers: "analyze" (a trial, with its session's parameters) and "variant" (what-if).

Each handler computes the parameter hash first and reuses a stored result with that hash, so a
job run again after a crash, or racing another worker, never stores a second copy.
"""

from __future__ import annotations

import logging
import time
from dataclasses import asdict
from typing import Any

from app.jobs.handlers import JobContext, register
from app.models import Result
from app.models import Session as VisitSession
from app.models import Subject as SubjectRow
from app.results import codec
from app.results import repository as repo
from app.trials import repository as trials_repo
from core.errors import MissingDataError
from core.trial import Subject

log = logging.getLogger("gaitid.worker")

SUBJECT_FIELDS = (
    "mass_kg",
    "height_m",
    "leg_length_left_m",
    "leg_length_right_m",
    "knee_width_left_m",
    "knee_width_right_m",
    "ankle_width_left_m",
    "ankle_width_right_m",
    "inter_asis_m",
    "marker_diameter_m",
)


def core_subject(row: SubjectRow) -> Subject:
    return Subject(**{name: getattr(row, name) for name in SUBJECT_FIELDS})


def _analysis_version() -> str:
    from core.analysis import _version

    return str(_version())


def _recording(
    trial: Any, doc: dict[str, Any], *, options: Any, static: Any, subject: Subject, job_id: int
) -> bytes | None:
    """The 3D replay; a failure here leaves the result without a replay rather than failing it."""
    try:
        from app.replay import recording_for_trial

        return recording_for_trial(
            trial,
            doc.get("ground_reaction") or {},
            frames=options.frames,
            label_map=options.label_map,
            static=static,
            subject=subject,
        )
    except Exception:
        log.warning("job %s: no 3D recording", job_id, exc_info=True)
        return None


@register("analyze")
def analyze_trial(ctx: JobContext) -> int | None:
    from core.analysis import AnalysisOptions, analyze, result_to_json
    from core.io.c3d import read_c3d

    db, job = ctx.db, ctx.job
    assert job.trial_id is not None
    trial = trials_repo.get_any(db, job.trial_id, with_data=True)
    if trial is None:
        raise MissingDataError(f"trial {job.trial_id} no longer exists")
    visit = db.get(VisitSession, trial.session_id)
    assert visit is not None
    subject_row = db.get(SubjectRow, visit.subject_id)
    assert subject_row is not None
    static = trials_repo.get_any(db, trial.static_trial_id, with_data=True) if trial.static_trial_id else None

    options = AnalysisOptions(
        params=visit.params or None,
        plates={int(k): v for k, v in trial.plate_override.items()} if trial.plate_override else None,
        label_map=trial.label_map or None,
    )
    subject = core_subject(subject_row)
    spec = {
        "kind": "analyze",
        "options": options.as_dict(),
        "subject": asdict(subject),
        "static_sha256": static.sha256 if static else None,
        "version": _analysis_version(),
    }
    phash = codec.params_hash(spec)
    existing = repo.get_by_hash(db, trial.id, phash)
    if existing is not None:
        return existing.id

    t0 = time.perf_counter()
    ctx.progress(0.05)
    core_trial = read_c3d(trial.data)
    core_static = read_c3d(static.data) if static is not None else None
    ctx.progress(0.3)
    result = analyze(core_trial, subject=subject, static=core_static, options=options)
    ctx.progress(0.8)
    doc = result_to_json(result)
    ctx.progress(0.85)
    replay = _recording(core_trial, doc, options=options, static=core_static, subject=subject, job_id=job.id)
    row = repo.add(
        db,
        Result(
            lab_id=trial.lab_id,
            trial_id=trial.id,
            variant_id=None,
            params_hash=phash,
            result_gz=codec.encode_json(doc),
            arrays_npz=codec.encode_arrays(result.state_arrays()),
            replay_viser=replay,
            provenance={
                **doc.get("provenance", {}),
                "params_hash": phash,
                "job_id": job.id,
                "static_trial_id": static.id if static else None,
                "trial_sha256": trial.sha256,
            },
            compute_seconds=time.perf_counter() - t0,
        ),
    )
    return row.id


@register("variant")
def run_variant(ctx: JobContext) -> int | None:
    from core.analysis import result_to_json, run_variant_from_arrays

    db, job = ctx.db, ctx.job
    assert job.variant_id is not None and job.trial_id is not None
    variant = repo.get_variant_any(db, job.variant_id)
    if variant is None:
        raise MissingDataError(f"variant {job.variant_id} no longer exists")
    base = repo.latest_for_trial(db, variant.lab_id, variant.trial_id, with_arrays=True)
    if base is None or base.arrays_npz is None:
        raise MissingDataError("the trial has no stored analysis to base the variant on")
    params: dict[str, Any] = dict(variant.params)
    phash = codec.params_hash(
        {"kind": "variant", "base": base.params_hash, "params": params, "version": _analysis_version()}
    )
    existing = repo.get_by_hash(db, variant.trial_id, phash)
    if existing is not None:
        return existing.id
    t0 = time.perf_counter()
    result = run_variant_from_arrays(codec.decode_arrays(base.arrays_npz), params)
    doc = result_to_json(result)
    row = repo.add(
        db,
        Result(
            lab_id=variant.lab_id,
            trial_id=variant.trial_id,
            variant_id=variant.id,
            params_hash=phash,
            result_gz=codec.encode_json(doc),
            arrays_npz=None,
            provenance={
                **doc.get("provenance", {}),
                "params_hash": phash,
                "base_result_id": base.id,
                "job_id": job.id,
            },
            compute_seconds=time.perf_counter() - t0,
        ),
    )
    return row.id
