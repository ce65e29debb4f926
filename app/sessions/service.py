"""Sessions of a subject: create, read, update, delete."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from sqlalchemy.orm import Session

from app.errors import NotFound
from app.models import Session as VisitSession
from app.models import Subject, User
from app.sessions import repository as repo
from app.sessions.schemas import SessionCreate, SessionUpdate
from app.subjects import repository as subject_repo
from app.subjects import service as subjects
from core.segments import LEG_SEGMENTS, THIGH_PER_HEIGHT, segment_parameters

# Nominal segment lengths per body height (Winter 2009 Fig. 4.1), only to check a P.json before it
# is stored: the analysis itself uses the lengths measured in the trial.
_PER_HEIGHT = {"thigh": THIGH_PER_HEIGHT, "shank": 0.285 - 0.039, "foot": 0.152}


def check_params(params: Mapping[str, Any] | None, subject: Subject) -> None:
    """ParameterError (422, naming the field) if ``params`` (P.json) cannot apply to this subject."""
    if params is None:
        return
    lengths = {seg: _PER_HEIGHT[seg.split("_", 1)[1]] * subject.height_m for seg in LEG_SEGMENTS}
    segment_parameters(subject.mass_kg, lengths, params=params, height_m=subject.height_m)


def get(db: Session, user: User, session_id: int) -> VisitSession:
    visit = repo.get(db, user.lab_id, session_id)
    if visit is None:
        raise NotFound(f"session {session_id} not found")
    return visit


def list_for_subject(db: Session, user: User, subject_id: int) -> Sequence[VisitSession]:
    subjects.get(db, user, subject_id)
    return repo.list_for_subject(db, user.lab_id, subject_id)


def create(db: Session, user: User, subject_id: int, data: SessionCreate) -> VisitSession:
    subject = subjects.get(db, user, subject_id)
    check_params(data.params, subject)
    return repo.add(db, VisitSession(lab_id=user.lab_id, subject_id=subject.id, **data.model_dump()))


def update(db: Session, user: User, session_id: int, data: SessionUpdate) -> VisitSession:
    visit = get(db, user, session_id)
    if data.params is not None:
        check_params(data.params, subjects.get(db, user, visit.subject_id))
    for key, value in data.model_dump(exclude_unset=True).items():
        if key in ("label", "is_control") and value is None:
            continue
        setattr(visit, key, value)
    db.flush()
    return visit


def delete(db: Session, user: User, session_id: int) -> dict[str, int]:
    visit = get(db, user, session_id)
    counts = {"sessions": 1, **subject_repo.count_dependents(db, session_id=visit.id)}
    subject_repo.delete(db, visit)
    return counts
