"""Failed logins counted in the database, for the login rate limit (app.middleware).

In the database, not in memory, so that the limit is one limit however many API processes and
hosts serve the logins (docs/deploy.md runs several behind a proxy). A key (``email:...`` or
``ip:...``) is stored only as its sha256. Times are wall-clock UTC (monotonic clocks are not
comparable between hosts). Each call is one short transaction.
"""

from __future__ import annotations

import hashlib
import time
from datetime import UTC, datetime, timedelta

from sqlalchemy.orm import Session, sessionmaker

from app.auth import repository as repo


def _hash(key: str) -> str:
    return hashlib.sha256(key.encode()).hexdigest()


def _at(now: float | None) -> datetime:
    return datetime.fromtimestamp(time.time() if now is None else now, UTC)


class FailureWindow:
    """At most ``limit`` failures per key within a sliding window of ``window_s`` seconds."""

    def __init__(self, sessions: sessionmaker[Session], *, limit: int, window_s: float) -> None:
        self.sessions, self.limit, self.window = sessions, limit, timedelta(seconds=window_s)

    def retry_after(self, key: str, now: float | None = None) -> float:
        """Seconds until ``key`` may try again (0: not limited). now: Unix time (s)."""
        at = _at(now)
        with self.sessions() as db:
            hits = repo.recent_login_failures(db, _hash(key), since=at - self.window, limit=self.limit)
        if len(hits) < self.limit:
            return 0.0
        return max(0.0, (hits[0] + self.window - at).total_seconds())

    def fail(self, key: str, now: float | None = None) -> None:
        """Count one failure of ``key``; failures older than the window (any key) are dropped."""
        at = _at(now)
        with self.sessions.begin() as db:
            repo.add_login_failure(db, _hash(key), at)
            repo.delete_login_failures(db, before=at - self.window)

    def clear(self, key: str) -> None:
        with self.sessions.begin() as db:
            repo.delete_login_failures(db, key_hash=_hash(key))
