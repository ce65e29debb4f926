"""Trials: validate an uploaded C3D with the core, store it, queue its analysis."""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sqlalchemy.orm import Session

from app.db import after_commit
from app.errors import NotFound
from app.jobs import repository as jobs_repo
from app.jobs.queue import JobQueue
from app.models import Job, Trial, User
from app.sessions import service as sessions
from app.settings import Settings
from app.subjects import repository as subject_repo
from app.trials import repository as repo
from app.trials.summary import trial_summary
from core.errors import MissingDataError, NoForcePlatesError, ParameterError
from core.trial import Trial as CoreTrial

PLATE_SIDES = ("left", "right", "unusable")


@dataclass(frozen=True)
class UploadedFile:
    name: str
    data: bytes


@dataclass(frozen=True)
class Uploaded:
    trial: Trial
    job: Job | None
    static: Trial | None


# Untrusted bytes are read in a forked child (core.io.c3d.read_c3d_isolated): a file that passes the
# structural check but still crashes ezc3d or allocates without bound is refused (422), the server lives.
READ_TIMEOUT_S = 30.0
READ_MEMORY_MB = 1024  # on top of the server's own address space, which the child inherits


# At most this many reader children at once: with 200 concurrent uploads, 200 forks shared two cores
# and 2 valid files were refused when their read passed the 30 s timeout (load_upload.py). Waiting
# here does not count against the timeout.
_READERS = threading.BoundedSemaphore(max(2, os.cpu_count() or 2))


def _address_space_mb() -> int:
    try:
        with open("/proc/self/statm") as fh:
            pages = int(fh.read().split()[0])
        return int(pages * os.sysconf("SC_PAGE_SIZE")) >> 20
    except (OSError, ValueError, IndexError):
        return 2048


def read_trial(data: bytes) -> CoreTrial:
    """Check and read C3D bytes with the core; CoreError (-> 422) names what is wrong."""
    from core.io.c3d import check_c3d_bytes, read_c3d_isolated

    check_c3d_bytes(data)
    # The parent owns the temporary file: a child that ezc3d crashes (SIGSEGV) or that is killed on
    # timeout never runs its clean-up, and each such upload used to leave its bytes in /tmp.
    fd, name = tempfile.mkstemp(prefix="gaitid-upload-", suffix=".c3d")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        with _READERS:
            return read_c3d_isolated(
                Path(name), timeout_s=READ_TIMEOUT_S, memory_mb=_address_space_mb() + READ_MEMORY_MB
            )
    finally:
        os.unlink(name)


def parse_plates(text: str | None) -> dict[int, str] | None:
    """ "1=right,2=left" (or a JSON object) -> {1: "right", 2: "left"}; ParameterError on bad input."""
    if text is None or not text.strip():
        return None
    text = text.strip()
    items: list[tuple[str, Any]]
    if text.startswith("{"):
        try:
            items = list(json.loads(text).items())
        except (ValueError, AttributeError) as exc:
            raise ParameterError("plates", "not a JSON object") from exc
    else:
        items = []
        for part in text.split(","):
            key, sep, value = part.partition("=")
            if not sep:
                raise ParameterError(
                    "plates", f"expected INDEX=SIDE pairs like '1=right,2=left', got {part!r}"
                )
            items.append((key.strip(), value.strip()))
    out: dict[int, str] = {}
    for key, value in items:
        try:
            index = int(key)
        except (TypeError, ValueError) as exc:
            raise ParameterError("plates", f"plate index must be an integer, got {key!r}") from exc
        side = str(value).strip().lower()
        if index < 1 or side not in PLATE_SIDES:
            raise ParameterError("plates", f"plate {key}: expected a 1-based index and one of {PLATE_SIDES}")
        out[index] = side
    return out


def parse_label_map(text: str | None) -> dict[str, str] | None:
    if text is None or not text.strip():
        return None
    try:
        value = json.loads(text)
    except ValueError as exc:
        raise ParameterError("label_map", "not valid JSON") from exc
    if not isinstance(value, dict) or not all(
        isinstance(k, str) and isinstance(v, str) for k, v in value.items()
    ):
        raise ParameterError("label_map", "expected a JSON object of marker label -> gaitid name strings")
    return value


def _store(
    db: Session,
    user: User,
    session_id: int,
    upload: UploadedFile,
    trial: CoreTrial,
    *,
    kind: str,
    plates: dict[int, str] | None = None,
    label_map: dict[str, str] | None = None,
) -> Trial:
    return repo.add(
        db,
        Trial(
            lab_id=user.lab_id,
            session_id=session_id,
            kind=kind,
            original_name=upload.name[:500] or "upload.c3d",
            size_bytes=len(upload.data),
            sha256=hashlib.sha256(upload.data).hexdigest(),
            data=upload.data,
            summary=trial_summary(trial),
            label_map=label_map,
            plate_override={str(k): v for k, v in plates.items()} if plates else None,
        ),
    )


def upload(
    db: Session,
    user: User,
    settings: Settings,
    queue: JobQueue,
    *,
    session_id: int,
    file: UploadedFile,
    static: UploadedFile | None = None,
    plates: str | None = None,
    label_map: str | None = None,
    kind: str = "walking",
) -> Uploaded:
    """Validate and store a walking trial (and its optional static trial); queue the analysis.

    A static-only upload (kind="static") is stored without a job.
    """
    if kind not in ("walking", "static"):
        raise ParameterError("kind", "must be 'walking' or 'static'")
    plate_map = parse_plates(plates)
    labels = parse_label_map(label_map)
    # The slow reads first, before the first query takes a database connection for the request.
    core_trial = read_trial(file.data)
    static_trial = read_trial(static.data) if static is not None and kind != "static" else None
    visit = sessions.get(db, user, session_id)
    if core_trial.n_frames == 0 or not core_trial.markers.labels:
        raise MissingDataError(f"{file.name}: the file has no marker frames")
    if kind == "static":
        return Uploaded(
            trial=_store(db, user, visit.id, file, core_trial, kind="static"), job=None, static=None
        )
    if not core_trial.plates:
        raise NoForcePlatesError(f"{file.name}: the file has no force plates; joint moments need them")
    if plate_map:
        known = {p.index for p in core_trial.plates}
        unknown = sorted(set(plate_map) - known)
        if unknown:
            raise ParameterError("plates", f"no plate {unknown[0]} in the file (it has {sorted(known)})")
    static_row = None
    if static is not None and static_trial is not None:
        if static_trial.n_frames == 0 or not static_trial.markers.labels:
            raise MissingDataError(f"{static.name}: the static file has no marker frames")
        static_row = _store(db, user, visit.id, static, static_trial, kind="static")
    row = _store(db, user, visit.id, file, core_trial, kind="walking", plates=plate_map, label_map=labels)
    row.static_trial_id = static_row.id if static_row is not None else None
    job = jobs_repo.add(
        db, lab_id=user.lab_id, kind="analyze", trial_id=row.id, max_attempts=settings.max_attempts
    )
    job_id = job.id
    after_commit(db, lambda: queue.enqueue([job_id]))
    return Uploaded(trial=row, job=job, static=static_row)


def get(db: Session, user: User, trial_id: int, *, with_data: bool = False) -> Trial:
    trial = repo.get(db, user.lab_id, trial_id, with_data=with_data)
    if trial is None:
        raise NotFound(f"trial {trial_id} not found")
    return trial


def list_for_session(db: Session, user: User, session_id: int) -> Sequence[Trial]:
    sessions.get(db, user, session_id)
    return repo.list_for_session(db, user.lab_id, session_id)


def latest_job(db: Session, user: User, trial: Trial) -> Job | None:
    return jobs_repo.latest_for_trial(db, user.lab_id, trial.id)


def delete(db: Session, user: User, trial_id: int) -> dict[str, int]:
    trial = get(db, user, trial_id)
    counts = {
        "trials": 1,
        **{k: v for k, v in subject_repo.count_dependents(db, trial_id=trial.id).items() if k != "trials"},
    }
    subject_repo.delete(db, trial)
    return counts
