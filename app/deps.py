"""Request dependencies: the database session (one commit per request) and the current user."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Annotated

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy.orm import Session

from app.auth import service as auth_service
from app.db import run_after_commit
from app.models import User
from app.settings import Settings

SESSION_COOKIE = "gaitid_session"


def get_db(request: Request) -> Iterator[Session]:
    """Open a session; commit once when the route returns without error, then run after-commit hooks."""
    session: Session = request.app.state.sessionmaker()
    try:
        yield session
        session.commit()
    except BaseException:
        session.rollback()
        raise
    finally:
        session.close()
    run_after_commit(session)


def get_settings_dep(request: Request) -> Settings:
    settings: Settings = request.app.state.settings
    return settings


SessionDep = Annotated[Session, Depends(get_db, scope="function")]
SettingsDep = Annotated[Settings, Depends(get_settings_dep)]


_bearer = HTTPBearer(
    auto_error=False, description="an API token (`gaitid users create` or POST /api/v1/auth/token)"
)


def get_current_user(
    request: Request, db: SessionDep, creds: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)]
) -> User:
    """The user behind ``Authorization: Bearer <token>`` or the browser session cookie; else 401."""
    secret = creds.credentials if creds is not None else request.cookies.get(SESSION_COOKIE)
    user = auth_service.authenticate_token(db, secret)
    # End the auth transaction here, in this worker thread: its connection goes back to the pool
    # while the route waits for a request body or reads a C3D (held, 200 concurrent uploads
    # exhausted the pool: scripts/reliability/load_upload.py). The route's queries start afresh.
    db.commit()
    return user


CurrentUser = Annotated[User, Depends(get_current_user)]
