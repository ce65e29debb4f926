"""Normative set queries, always scoped to a lab."""

from __future__ import annotations

from collections.abc import Sequence

from sqlalchemy import func, select
from sqlalchemy.orm import Session, undefer

from app.models import NormSet, Result, Trial
from app.models import Session as VisitSession

CONTROLS_SLOT = "controls"


def get(db: Session, lab_id: int, set_id: int, *, with_data: bool = False) -> NormSet | None:
    q = select(NormSet).where(NormSet.id == set_id, NormSet.lab_id == lab_id)
    if with_data:
        q = q.options(undefer(NormSet.data))
    return db.scalar(q)


def get_slot(db: Session, lab_id: int, slot: str, *, with_data: bool = False) -> NormSet | None:
    q = select(NormSet).where(NormSet.lab_id == lab_id, NormSet.slot == slot)
    if with_data:
        q = q.options(undefer(NormSet.data))
    return db.scalar(q)


def list_(db: Session, lab_id: int) -> Sequence[NormSet]:
    return db.scalars(select(NormSet).where(NormSet.lab_id == lab_id).order_by(NormSet.id)).all()


def add(db: Session, row: NormSet) -> NormSet:
    db.add(row)
    db.flush()
    return row


def delete(db: Session, row: NormSet) -> None:
    db.delete(row)
    db.flush()


def control_inputs(db: Session, lab_id: int) -> list[tuple[int, int, int, int]]:
    """(subject id, session id, trial id, latest result id) of every analysed walking trial of
    the lab's control sessions (the trial's own analysis, not a what-if variant)."""
    q = (
        select(VisitSession.subject_id, VisitSession.id, Trial.id, func.max(Result.id))
        .join(Trial, Trial.session_id == VisitSession.id)
        .join(Result, (Result.trial_id == Trial.id) & Result.variant_id.is_(None))
        .where(
            VisitSession.lab_id == lab_id,
            VisitSession.is_control.is_(True),
            Trial.kind == "walking",
            Result.lab_id == lab_id,
        )
        .group_by(VisitSession.subject_id, VisitSession.id, Trial.id)
        .order_by(VisitSession.id, Trial.id)
    )
    return [(int(a), int(b), int(c), int(d)) for a, b, c, d in db.execute(q).all()]


def results_json(db: Session, result_ids: Sequence[int]) -> list[bytes]:
    """The gzip'd result JSON of these results, in the given order."""
    q = select(Result.id, Result.result_gz).where(Result.id.in_(list(result_ids)))
    by_id = {int(i): gz for i, gz in db.execute(q).all()}
    return [by_id[i] for i in result_ids if i in by_id]
