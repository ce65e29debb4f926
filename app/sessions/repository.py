"""Session queries, always scoped to a lab."""

from __future__ import annotations

from collections.abc import Sequence

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.models import Session as VisitSession


def get(db: Session, lab_id: int, session_id: int) -> VisitSession | None:
    return db.scalar(select(VisitSession).where(VisitSession.id == session_id, VisitSession.lab_id == lab_id))


def list_for_subject(db: Session, lab_id: int, subject_id: int) -> Sequence[VisitSession]:
    q = select(VisitSession).where(VisitSession.lab_id == lab_id, VisitSession.subject_id == subject_id)
    return db.scalars(q.order_by(VisitSession.id)).all()


def add(db: Session, visit: VisitSession) -> VisitSession:
    db.add(visit)
    db.flush()
    return visit
