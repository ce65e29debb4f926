"""`gaitid users|tokens|worker` and the first-start account of `gaitid serve`."""

from __future__ import annotations

import argparse
import secrets
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from typing import cast

from sqlalchemy.engine import Engine
from sqlalchemy.orm import Session

from app.settings import Settings, get_settings

FIRST_EMAIL = "admin@localhost"
FIRST_LAB = "local"


@contextmanager
def _db(settings: Settings) -> Iterator[Session]:
    """One session; committed once at the end (refuses an outdated schema)."""
    from app.db import make_engine, make_sessionmaker
    from app.migrate import check_schema

    engine = make_engine(settings.resolved_database_url)
    try:
        check_schema(engine)
        with make_sessionmaker(engine)() as db:
            yield db
            db.commit()
    finally:
        engine.dispose()


def _fail(message: str) -> int:
    print(f"gaitid: {message}", file=sys.stderr)
    return 2


def users_create(args: argparse.Namespace) -> int:
    from app.auth import service
    from app.errors import DomainError

    password = None
    if args.password_stdin:
        password = sys.stdin.readline().rstrip("\r\n")
        if not password:
            return _fail("empty password on stdin")
    try:
        with _db(get_settings()) as db:
            user = service.create_user(db, email=args.email, lab_name=args.lab, password=password)
            issued = service.issue_token(db, user, name="cli")
            print(f"created user {user.email} in lab {args.lab!r} (user id {user.id}); API token:")
            print(issued.secret)
    except DomainError as exc:
        return _fail(exc.message)
    return 0


def tokens_create(args: argparse.Namespace) -> int:
    from app.auth import service
    from app.errors import DomainError

    try:
        with _db(get_settings()) as db:
            issued = service.create_token_for(db, email=args.email, name=args.name)
            print(f"token id {issued.token.id} for {args.email}:")
            print(issued.secret)
    except DomainError as exc:
        return _fail(exc.message)
    return 0


def tokens_revoke(args: argparse.Namespace) -> int:
    from app.auth import service
    from app.errors import DomainError

    ref = args.token
    try:
        with _db(get_settings()) as db:
            token = service.revoke(db, token_id=int(ref)) if ref.isdigit() else service.revoke(db, secret=ref)
            print(f"revoked token id {token.id}")
    except DomainError as exc:
        return _fail(exc.message)
    return 0


def worker(args: argparse.Namespace) -> int:
    """Run the worker in this process until SIGINT/SIGTERM (app.jobs.cli; either queue mode)."""
    from app.jobs.cli import run

    return run(args)


def first_start(settings: Settings, *, demo: bool, base_url: str) -> None:
    """On an empty database: create the local account (and a demo trial) and say how to log in."""
    from app.auth import service

    password = secrets.token_urlsafe(12)
    with _db(settings) as db:
        user = service.first_start_account(db, email=FIRST_EMAIL, lab_name=FIRST_LAB, password=password)
        if user is None:
            return
        issued = service.issue_token(db, user, name="first start")
        demo_note = _make_demo(db, user, settings) if demo else None
    print("gaitid: first start on an empty database: created a local account", flush=True)
    print(f"  log in at {base_url}/ui/login with {FIRST_EMAIL} / {password}")
    print(f"  API token (Authorization: Bearer ...): {issued.secret}")
    if demo_note:
        print(f"  {demo_note}")
    print("  more accounts: gaitid users create EMAIL --lab LAB", flush=True)


def _make_demo(db: Session, user: object, settings: Settings) -> str | None:
    """A demo subject, session and trial (core.demo), queued for analysis once the app runs."""
    try:
        from core.demo import make_demo_c3d_bytes
    except ImportError:
        return None
    from app.errors import DomainError
    from app.jobs.queue import DatabaseQueue
    from app.models import Session as VisitSession
    from app.models import Subject, User
    from app.trials import service as trials
    from core.errors import CoreError

    assert isinstance(user, User)
    try:
        subject = Subject(lab_id=user.lab_id, name="Demo subject (synthetic)", mass_kg=70.0, height_m=1.75)
        db.add(subject)
        db.flush()
        visit = VisitSession(lab_id=user.lab_id, subject_id=subject.id, label="demo")
        db.add(visit)
        db.flush()
        # No worker runs yet: the job stays queued in the database until the app's workers start.
        queue = DatabaseQueue(cast(Engine, db.get_bind()), lease_seconds=settings.lease_seconds)
        up = trials.upload(
            db,
            user,
            settings,
            queue,
            session_id=visit.id,
            file=trials.UploadedFile(name="demo.c3d", data=make_demo_c3d_bytes()),
        )
    except (CoreError, DomainError) as exc:
        return f"no demo trial: {exc}"
    return f"demo trial {up.trial.id} queued for analysis (job {up.job.id if up.job else '-'})"


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    users = sub.add_parser("users", help="user accounts")
    users_sub = users.add_subparsers(dest="users_command", required=True)
    uc = users_sub.add_parser(
        "create", help="create a user (and its lab); prints an API token on the last line"
    )
    uc.add_argument("email")
    uc.add_argument("--lab", required=True, help="lab (tenant) name; created if absent")
    uc.add_argument(
        "--password-stdin", action="store_true", help="read a password (for browser login) from stdin"
    )
    uc.set_defaults(func=users_create)

    tokens = sub.add_parser("tokens", help="API tokens")
    tokens_sub = tokens.add_subparsers(dest="tokens_command", required=True)
    tc = tokens_sub.add_parser("create", help="a new API token for a user (printed on the last line)")
    tc.add_argument("email")
    tc.add_argument("--name", help="what the token is for")
    tc.set_defaults(func=tokens_create)
    tr = tokens_sub.add_parser("revoke", help="revoke a token, by id or by the token itself")
    tr.add_argument("token")
    tr.set_defaults(func=tokens_revoke)

    w = sub.add_parser(
        "worker", help="run jobs from the shared database in this process (any number, on any host)"
    )
    w.add_argument("--concurrency", type=int, default=1, help="jobs run at once in this process (threads)")
    w.set_defaults(func=worker)
