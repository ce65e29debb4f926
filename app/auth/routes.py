"""/api/v1/auth: token login, browser session cookie, who am I."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response

from app.auth import service
from app.auth.schemas import LoginRequest, SessionPublic, TokenPublic, UserPublic
from app.deps import SESSION_COOKIE, CurrentUser, SessionDep
from app.models import User

router = APIRouter(prefix="/api/v1/auth", tags=["auth"])


def user_public(user: User) -> UserPublic:
    return UserPublic(id=user.id, email=user.email, lab_id=user.lab_id, lab_name=user.lab.name)


@router.post("/token", response_model=TokenPublic)
def create_token(body: LoginRequest, db: SessionDep) -> TokenPublic:
    """Exchange email and password for an API token (send it as `Authorization: Bearer ...`)."""
    issued = service.login(db, email=body.email, password=body.password, kind="api")
    return TokenPublic(access_token=issued.secret)


@router.post("/session", response_model=SessionPublic)
def create_session(body: LoginRequest, request: Request, response: Response, db: SessionDep) -> SessionPublic:
    """Browser login: sets an HttpOnly, SameSite=Strict session cookie (12 h)."""
    issued = service.login(db, email=body.email, password=body.password, kind="session")
    response.set_cookie(
        SESSION_COOKIE,
        issued.secret,
        httponly=True,
        samesite="strict",
        secure=request.url.scheme == "https",
        max_age=int(service.SESSION_LIFETIME.total_seconds()),
        path="/",
    )
    return SessionPublic(user=user_public(issued.token.user), expires_at=issued.token.expires_at)


@router.post("/logout", status_code=204)
def logout(request: Request, response: Response, user: CurrentUser, db: SessionDep) -> Response:
    """End the browser session (the cookie's token is revoked)."""
    secret = request.cookies.get(SESSION_COOKIE)
    if secret:
        service.revoke(db, secret=secret)
    response = Response(status_code=204)
    response.delete_cookie(SESSION_COOKIE, path="/")
    return response


@router.get("/me", response_model=UserPublic)
def me(user: CurrentUser) -> UserPublic:
    return user_public(user)
