"""Trial queries, always scoped to a lab."""

from __future__ import annotations

from collections.abc import Sequence

from sqlalchemy import select
from sqlalchemy.orm import Session, undefer

from app.models import Trial


def get(db: Session, lab_id: int, trial_id: int, *, with_data: bool = False) -> Trial | None:
    q = select(Trial).where(Trial.id == trial_id, Trial.lab_id == lab_id)
    if with_data:
        q = q.options(undefer(Trial.data))
    return db.scalar(q)


def get_any(db: Session, trial_id: int, *, with_data: bool = False) -> Trial | None:
    """For workers: by id (the job already carries the lab)."""
    q = select(Trial).where(Trial.id == trial_id)
    if with_data:
        q = q.options(undefer(Trial.data))
    return db.scalar(q)


def list_for_session(db: Session, lab_id: int, session_id: int) -> Sequence[Trial]:
    q = select(Trial).where(Trial.lab_id == lab_id, Trial.session_id == session_id)
    return db.scalars(q.order_by(Trial.id)).all()


def add(db: Session, trial: Trial) -> Trial:
    db.add(trial)
    db.flush()
    return trial
