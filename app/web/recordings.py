"""Where the replay route finds a trial's `.viser` recording.

Preferred: the bytes the analysis job stored with the result (`Result.replay_viser`, when the
service has that column). Otherwise the recording is made on first request from the stored trial
and result (`app.replay.recording_for_trial`) and cached under the data dir (`replays/`, never a
served folder), keyed by the result's parameter hash so a re-analysis gets a new file.
"""

from __future__ import annotations

import os
import tempfile
import threading
from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.errors import NotReady
from app.models import Result, User
from app.models import Session as VisitSession
from app.models import Subject as SubjectRow
from app.results import codec
from app.results import repository as results_repo
from app.settings import Settings
from app.trials import repository as trials_repo
from app.trials import service as trials_service

_BUILD_LOCK = threading.Lock()


def cache_path(settings: Settings, trial_id: int, params_hash: str) -> Path:
    return settings.data_dir / "replays" / f"trial-{trial_id}-{params_hash[:16]}.viser"


def load(db: Session, user: User, settings: Settings, trial_id: int) -> bytes:
    """The recording of the trial's base analysis. NotFound outside the caller's lab; NotReady
    (409) before the analysis has a result."""
    trial = trials_service.get(db, user, trial_id)
    result = results_repo.latest_for_trial(db, user.lab_id, trial.id)
    if result is None:
        job = trials_service.latest_job(db, user, trial)
        if job is not None and job.status == "failed":
            raise NotReady(f"trial {trial_id} has no 3D recording: its analysis failed ({job.error_message})")
        raise NotReady(f"trial {trial_id} has no 3D recording yet: its analysis has not finished")
    column = getattr(Result, "replay_viser", None)
    if column is not None:
        stored = db.scalar(select(column).where(Result.id == result.id))
        if stored:
            return bytes(stored)
    path = cache_path(settings, trial.id, result.params_hash)
    if path.is_file():
        return path.read_bytes()
    with _BUILD_LOCK:
        if path.is_file():
            return path.read_bytes()
        data = _build(db, trial.id, result.id)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".part")
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
        return data


def _build(db: Session, trial_id: int, result_id: int) -> bytes:
    from app.replay import recording_for_trial
    from app.results.handlers import core_subject
    from core.io.c3d import read_c3d

    trial = trials_repo.get_any(db, trial_id, with_data=True)
    row = results_repo.get(db, result_id, with_json=True)
    assert trial is not None and row is not None
    doc = codec.decode_json(row.result_gz)
    visit = db.get(VisitSession, trial.session_id)
    subject_row = db.get(SubjectRow, visit.subject_id) if visit is not None else None
    static = trials_repo.get_any(db, trial.static_trial_id, with_data=True) if trial.static_trial_id else None
    options = (doc.get("provenance") or {}).get("options") or {}
    return recording_for_trial(
        read_c3d(trial.data),
        doc.get("ground_reaction") or {},
        frames=str(options.get("frames") or "auto"),
        label_map=trial.label_map,
        static=read_c3d(static.data) if static is not None else None,
        subject=core_subject(subject_row) if subject_row is not None else None,
    )
