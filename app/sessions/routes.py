"""/api/v1/subjects/{id}/sessions and /api/v1/sessions/{id}"""

from __future__ import annotations

from fastapi import APIRouter

from app.deps import CurrentUser, SessionDep
from app.sessions import service
from app.sessions.schemas import SessionCreate, SessionPublic, SessionUpdate
from app.subjects.schemas import Deleted

router = APIRouter(prefix="/api/v1", tags=["sessions"])


@router.post("/subjects/{subject_id}/sessions", status_code=201, response_model=SessionPublic)
def create_session(subject_id: int, body: SessionCreate, user: CurrentUser, db: SessionDep) -> SessionPublic:
    return SessionPublic.model_validate(service.create(db, user, subject_id, body))


@router.get("/subjects/{subject_id}/sessions", response_model=list[SessionPublic])
def list_sessions(subject_id: int, user: CurrentUser, db: SessionDep) -> list[SessionPublic]:
    return [SessionPublic.model_validate(s) for s in service.list_for_subject(db, user, subject_id)]


@router.get("/sessions/{session_id}", response_model=SessionPublic)
def read_session(session_id: int, user: CurrentUser, db: SessionDep) -> SessionPublic:
    return SessionPublic.model_validate(service.get(db, user, session_id))


@router.patch("/sessions/{session_id}", response_model=SessionPublic)
def update_session(session_id: int, body: SessionUpdate, user: CurrentUser, db: SessionDep) -> SessionPublic:
    return SessionPublic.model_validate(service.update(db, user, session_id, body))


@router.delete("/sessions/{session_id}", response_model=Deleted)
def delete_session(session_id: int, user: CurrentUser, db: SessionDep) -> Deleted:
    """Delete the session with its trials, results, variants and jobs; returns the counts."""
    return Deleted(deleted=service.delete(db, user, session_id))
