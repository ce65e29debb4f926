"""Queries for labs, users and tokens."""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import delete, func, select
from sqlalchemy.orm import Session

from app.models import ApiToken, Lab, LoginFailure, User


def get_lab_by_name(db: Session, name: str) -> Lab | None:
    return db.scalar(select(Lab).where(Lab.name == name))


def add_lab(db: Session, name: str) -> Lab:
    lab = Lab(name=name)
    db.add(lab)
    db.flush()
    return lab


def get_user_by_email(db: Session, email: str) -> User | None:
    return db.scalar(select(User).where(func.lower(User.email) == email.lower()))


def add_user(db: Session, *, lab: Lab, email: str, password_hash: str | None) -> User:
    user = User(lab_id=lab.id, email=email, password_hash=password_hash)
    db.add(user)
    db.flush()
    return user


def count_users(db: Session) -> int:
    return int(db.scalar(select(func.count()).select_from(User)) or 0)


def add_token(
    db: Session, *, user: User, token_hash: str, kind: str, name: str | None, expires_at: datetime | None
) -> ApiToken:
    token = ApiToken(user_id=user.id, token_hash=token_hash, kind=kind, name=name, expires_at=expires_at)
    db.add(token)
    db.flush()
    return token


def get_token_by_hash(db: Session, token_hash: str) -> ApiToken | None:
    return db.scalar(select(ApiToken).where(ApiToken.token_hash == token_hash))


def get_token(db: Session, token_id: int) -> ApiToken | None:
    return db.get(ApiToken, token_id)


def recent_login_failures(db: Session, key_hash: str, *, since: datetime, limit: int) -> list[datetime]:
    """The newest ``limit`` failure times of one key after ``since``, oldest first."""
    rows = db.scalars(
        select(LoginFailure.failed_at)
        .where(LoginFailure.key_hash == key_hash, LoginFailure.failed_at > since)
        .order_by(LoginFailure.failed_at.desc())
        .limit(limit)
    ).all()
    return list(reversed(rows))


def add_login_failure(db: Session, key_hash: str, at: datetime) -> None:
    db.add(LoginFailure(key_hash=key_hash, failed_at=at))


def delete_login_failures(
    db: Session, *, key_hash: str | None = None, before: datetime | None = None
) -> None:
    """Forget one key's failures (``key_hash``), or every failure older than ``before``."""
    stmt = delete(LoginFailure)
    if key_hash is not None:
        stmt = stmt.where(LoginFailure.key_hash == key_hash)
    if before is not None:
        stmt = stmt.where(LoginFailure.failed_at < before)
    db.execute(stmt)
