"""Queries for labs, users and tokens."""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.models import ApiToken, Lab, User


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
