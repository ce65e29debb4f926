"""Subjects: create, read, update, delete (delete reports what it removed)."""

from __future__ import annotations

from collections.abc import Sequence

from sqlalchemy.orm import Session

from app.errors import NotFound
from app.models import Subject, User
from app.subjects import repository as repo
from app.subjects.schemas import SubjectCreate, SubjectUpdate


def get(db: Session, user: User, subject_id: int) -> Subject:
    subject = repo.get(db, user.lab_id, subject_id)
    if subject is None:
        raise NotFound(f"subject {subject_id} not found")
    return subject


def list_(db: Session, user: User) -> Sequence[Subject]:
    return repo.list_(db, user.lab_id)


def create(db: Session, user: User, data: SubjectCreate) -> Subject:
    return repo.add(db, Subject(lab_id=user.lab_id, **data.model_dump()))


def update(db: Session, user: User, subject_id: int, data: SubjectUpdate) -> Subject:
    subject = get(db, user, subject_id)
    for key, value in data.model_dump(exclude_unset=True).items():
        if key in ("name", "mass_kg", "height_m") and value is None:
            continue  # required fields cannot be cleared
        setattr(subject, key, value)
    return subject


def delete(db: Session, user: User, subject_id: int) -> dict[str, int]:
    subject = get(db, user, subject_id)
    counts = {"subjects": 1, **repo.count_dependents(db, subject_id=subject.id)}
    repo.delete(db, subject)
    return counts
