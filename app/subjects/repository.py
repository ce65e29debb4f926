"""Subject queries, always scoped to a lab."""

from __future__ import annotations

from collections.abc import Sequence

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.models import Job, Result, Subject, Trial, Variant
from app.models import Session as VisitSession


def get(db: Session, lab_id: int, subject_id: int) -> Subject | None:
    return db.scalar(select(Subject).where(Subject.id == subject_id, Subject.lab_id == lab_id))


def list_(db: Session, lab_id: int) -> Sequence[Subject]:
    return db.scalars(select(Subject).where(Subject.lab_id == lab_id).order_by(Subject.id)).all()


def add(db: Session, subject: Subject) -> Subject:
    db.add(subject)
    db.flush()
    return subject


def count_dependents(
    db: Session, *, subject_id: int | None = None, session_id: int | None = None, trial_id: int | None = None
) -> dict[str, int]:
    """How many sessions, trials, results, variants and jobs hang below one object."""
    trials = select(Trial.id)
    out: dict[str, int] = {}
    if subject_id is not None:
        sessions = select(VisitSession.id).where(VisitSession.subject_id == subject_id)
        out["sessions"] = int(db.scalar(select(func.count()).select_from(sessions.subquery())) or 0)
        trials = trials.where(Trial.session_id.in_(sessions))
    elif session_id is not None:
        trials = trials.where(Trial.session_id == session_id)
    else:
        trials = trials.where(Trial.id == trial_id)
    out["trials"] = int(db.scalar(select(func.count()).select_from(trials.subquery())) or 0)
    for name, model in (("results", Result), ("variants", Variant), ("jobs", Job)):
        out[name] = int(
            db.scalar(select(func.count()).select_from(model).where(model.trial_id.in_(trials))) or 0
        )
    return out


def delete(db: Session, obj: object) -> None:
    db.delete(obj)
    db.flush()
