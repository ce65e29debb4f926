"""Result and variant queries, always scoped to a lab (workers go by the job's ids)."""

from __future__ import annotations

from collections.abc import Sequence

from sqlalchemy import select
from sqlalchemy.orm import Session, undefer

from app.models import Result, Variant


def get_by_hash(db: Session, trial_id: int, params_hash: str) -> Result | None:
    return db.scalar(select(Result).where(Result.trial_id == trial_id, Result.params_hash == params_hash))


def get(db: Session, result_id: int, *, with_json: bool = False, with_arrays: bool = False) -> Result | None:
    q = select(Result).where(Result.id == result_id)
    if with_json:
        q = q.options(undefer(Result.result_gz))
    if with_arrays:
        q = q.options(undefer(Result.arrays_npz))
    return db.scalar(q)


def latest_for_trial(
    db: Session,
    lab_id: int,
    trial_id: int,
    *,
    variant_id: int | None = None,
    with_json: bool = False,
    with_arrays: bool = False,
) -> Result | None:
    q = select(Result).where(Result.lab_id == lab_id, Result.trial_id == trial_id)
    q = q.where(Result.variant_id.is_(None) if variant_id is None else Result.variant_id == variant_id)
    if with_json:
        q = q.options(undefer(Result.result_gz))
    if with_arrays:
        q = q.options(undefer(Result.arrays_npz))
    return db.scalar(q.order_by(Result.id.desc()).limit(1))


def add(db: Session, result: Result) -> Result:
    db.add(result)
    db.flush()
    return result


def get_variant(db: Session, lab_id: int, variant_id: int) -> Variant | None:
    return db.scalar(select(Variant).where(Variant.id == variant_id, Variant.lab_id == lab_id))


def get_variant_any(db: Session, variant_id: int) -> Variant | None:
    return db.get(Variant, variant_id)


def list_variants(db: Session, lab_id: int, trial_id: int) -> Sequence[Variant]:
    q = select(Variant).where(Variant.lab_id == lab_id, Variant.trial_id == trial_id)
    return db.scalars(q.order_by(Variant.id)).all()


def add_variant(db: Session, variant: Variant) -> Variant:
    db.add(variant)
    db.flush()
    return variant
