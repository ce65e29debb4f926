"""Accounts and tokens: create users (and their lab), log in, authenticate, revoke."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import timedelta

from sqlalchemy.orm import Session

from app.auth import repository as repo
from app.auth.security import hash_password, new_token_secret, token_hash, verify_password
from app.db import utcnow
from app.errors import Conflict, InvalidInput, NotFound, Unauthorized
from app.models import ApiToken, User

SESSION_LIFETIME = timedelta(hours=12)
# Refresh last_used_at at most this often, so that every request is not a write.
LAST_USED_RESOLUTION = timedelta(seconds=60)


@dataclass(frozen=True)
class IssuedToken:
    token: ApiToken
    secret: str


def create_user(db: Session, *, email: str, lab_name: str, password: str | None) -> User:
    """Create a user in lab ``lab_name`` (created if absent); the email must be new."""
    email = email.strip()
    if "@" not in email or len(email) > 320:
        raise InvalidInput(f"email: not an email address: {email!r}")
    if not lab_name.strip():
        raise InvalidInput("lab: must not be empty")
    if repo.get_user_by_email(db, email) is not None:
        raise Conflict(f"a user with email {email} already exists")
    lab = repo.get_lab_by_name(db, lab_name.strip()) or repo.add_lab(db, lab_name.strip())
    return repo.add_user(
        db, lab=lab, email=email, password_hash=hash_password(password) if password else None
    )


def issue_token(db: Session, user: User, *, kind: str = "api", name: str | None = None) -> IssuedToken:
    secret = new_token_secret()
    expires = utcnow() + SESSION_LIFETIME if kind == "session" else None
    token = repo.add_token(
        db, user=user, token_hash=token_hash(secret), kind=kind, name=name, expires_at=expires
    )
    return IssuedToken(token=token, secret=secret)


def login(db: Session, *, email: str, password: str, kind: str = "api") -> IssuedToken:
    user = repo.get_user_by_email(db, email)
    if user is None or not verify_password(user.password_hash, password):
        raise Unauthorized("wrong email or password")
    return issue_token(db, user, kind=kind, name="login")


def authenticate_token(db: Session, secret: str | None) -> User:
    if not secret:
        raise Unauthorized("authentication required: send `Authorization: Bearer <token>`")
    token = repo.get_token_by_hash(db, token_hash(secret))
    now = utcnow()
    if (
        token is None
        or token.revoked_at is not None
        or (token.expires_at is not None and token.expires_at < now)
    ):
        raise Unauthorized("invalid, expired or revoked token")
    if token.last_used_at is None or now - token.last_used_at > LAST_USED_RESOLUTION:
        token.last_used_at = now
    return token.user


def create_token_for(db: Session, *, email: str, name: str | None) -> IssuedToken:
    user = repo.get_user_by_email(db, email)
    if user is None:
        raise NotFound(f"no user with email {email}")
    return issue_token(db, user, name=name)


def revoke(db: Session, *, token_id: int | None = None, secret: str | None = None) -> ApiToken:
    token = (
        repo.get_token(db, token_id)
        if token_id is not None
        else (repo.get_token_by_hash(db, token_hash(secret)) if secret else None)
    )
    if token is None:
        raise NotFound("no such token")
    if token.revoked_at is None:
        token.revoked_at = utcnow()
    return token


def first_start_account(db: Session, *, email: str, lab_name: str, password: str) -> User | None:
    """Create the local account when the database has no user yet; None if users exist."""
    if repo.count_users(db) > 0:
        return None
    return create_user(db, email=email, lab_name=lab_name, password=password)
