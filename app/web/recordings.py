"""Where the replay route finds a trial's `.viser` recording (written by the analysis job)."""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.errors import NotFound, NotReady
from app.models import Result, Trial, User


def load(db: Session, user: User, trial_id: int) -> bytes:
    """The recording bytes of the trial's base analysis; NotFound outside the caller's lab."""
    trial = db.scalar(select(Trial).where(Trial.id == trial_id, Trial.lab_id == user.lab_id))
    if trial is None:
        raise NotFound(f"trial {trial_id} not found")
    column = getattr(Result, "replay_viser", None)
    if column is None:
        raise NotReady(f"trial {trial_id} has no 3D recording yet")
    data = db.scalar(
        select(column).where(Result.trial_id == trial.id, Result.variant_id.is_(None)).order_by(Result.id.desc())
    )
    if not data:
        raise NotReady(f"trial {trial_id} has no 3D recording yet")
    return bytes(data)
