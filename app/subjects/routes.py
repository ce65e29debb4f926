"""/api/v1/subjects"""

from __future__ import annotations

from fastapi import APIRouter

from app.deps import CurrentUser, SessionDep
from app.subjects import service
from app.subjects.schemas import Deleted, SubjectCreate, SubjectPublic, SubjectUpdate

router = APIRouter(prefix="/api/v1/subjects", tags=["subjects"])


@router.post("", status_code=201, response_model=SubjectPublic)
def create_subject(body: SubjectCreate, user: CurrentUser, db: SessionDep) -> SubjectPublic:
    return SubjectPublic.model_validate(service.create(db, user, body))


@router.get("", response_model=list[SubjectPublic])
def list_subjects(user: CurrentUser, db: SessionDep) -> list[SubjectPublic]:
    return [SubjectPublic.model_validate(s) for s in service.list_(db, user)]


@router.get("/{subject_id}", response_model=SubjectPublic)
def read_subject(subject_id: int, user: CurrentUser, db: SessionDep) -> SubjectPublic:
    return SubjectPublic.model_validate(service.get(db, user, subject_id))


@router.patch("/{subject_id}", response_model=SubjectPublic)
def update_subject(subject_id: int, body: SubjectUpdate, user: CurrentUser, db: SessionDep) -> SubjectPublic:
    subject = service.update(db, user, subject_id, body)
    db.flush()
    return SubjectPublic.model_validate(subject)


@router.delete("/{subject_id}", response_model=Deleted)
def delete_subject(subject_id: int, user: CurrentUser, db: SessionDep) -> Deleted:
    """Delete the subject with its sessions, trials, results, variants and jobs; returns the counts."""
    return Deleted(deleted=service.delete(db, user, subject_id))
