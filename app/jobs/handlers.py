"""The job-handler registry: job kind -> function run by the worker.

A handler gets a ``JobContext`` (ids, the job's database session, a progress callback), does its
work, adds its rows to ``ctx.db`` and returns the id of the result it stored (or None). It must not
commit: the worker marks the job done in the same transaction and commits once. A ``CoreError``
fails the job at once (bad input); any other exception is retried up to the job's max attempts.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from sqlalchemy.orm import Session

from app.jobs.queue import ClaimedJob
from app.settings import Settings


@dataclass
class JobContext:
    job: ClaimedJob
    db: Session
    settings: Settings
    progress: Callable[[float], None]


Handler = Callable[[JobContext], int | None]
_HANDLERS: dict[str, Handler] = {}


def register(kind: str) -> Callable[[Handler], Handler]:
    def deco(fn: Handler) -> Handler:
        _HANDLERS[kind] = fn
        return fn

    return deco


def get(kind: str) -> Handler | None:
    return _HANDLERS.get(kind)


def kinds() -> list[str]:
    return sorted(_HANDLERS)


def load(plugins: Iterable[str] = ()) -> None:
    """Import the built-in handlers and any plugin modules (GAITID_JOB_PLUGINS) that register more."""
    importlib.import_module("app.results.handlers")
    for name in plugins:
        importlib.import_module(name)
