"""Service test fixtures: a real, migrated database per test (SQLite file in tmp_path, and the
machine's PostgreSQL when GAITID_TEST_POSTGRES_URL is set), the app through TestClient."""

from __future__ import annotations

import os
import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import create_engine, text
from sqlalchemy.engine import make_url

from app.auth import service as auth_service
from app.db import make_engine, make_sessionmaker
from app.main import create_app
from app.migrate import upgrade
from app.settings import Settings

REPO = Path(__file__).resolve().parents[2]
C3D_DIR = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "c3d"
PG_URL = os.environ.get("GAITID_TEST_POSTGRES_URL")
BACKENDS = ["sqlite"] + (["postgres"] if PG_URL else [])


def c3d(name: str) -> bytes:
    return (C3D_DIR / name).read_bytes()


@pytest.fixture(scope="session")
def _pg_database() -> Iterator[str]:
    """One fresh PostgreSQL database for the test session (dropped after); a schema per test."""
    assert PG_URL
    admin = create_engine(PG_URL, isolation_level="AUTOCOMMIT")
    name = f"gaitid_test_{uuid.uuid4().hex[:12]}"
    with admin.connect() as conn:
        conn.execute(text(f'CREATE DATABASE "{name}"'))
    try:
        yield make_url(PG_URL).set(database=name).render_as_string(hide_password=False)
    finally:
        with admin.connect() as conn:
            conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
        admin.dispose()


@pytest.fixture(params=BACKENDS)
def database_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    """A fresh database at the migrations' head (SQLite file, or a PostgreSQL schema)."""
    if request.param == "sqlite":
        url = f"sqlite:///{tmp_path / 'gaitid.sqlite3'}"
        upgrade(url)
        yield url
        return
    base = request.getfixturevalue("_pg_database")
    schema = f"t_{uuid.uuid4().hex[:12]}"
    engine = create_engine(base, isolation_level="AUTOCOMMIT")
    with engine.connect() as conn:
        conn.execute(text(f'CREATE SCHEMA "{schema}"'))
    url = (
        make_url(base)
        .update_query_dict({"options": f"-csearch_path={schema}"})
        .render_as_string(hide_password=False)
    )
    upgrade(url)
    yield url
    with engine.connect() as conn:
        conn.execute(text(f'DROP SCHEMA "{schema}" CASCADE'))
    engine.dispose()


@pytest.fixture
def make_settings(database_url: str, tmp_path: Path) -> Callable[..., Settings]:
    def _make(**overrides: Any) -> Settings:
        values: dict[str, Any] = {
            "database_url": database_url,
            "data_dir": tmp_path,
            "workers": 1,
            "lease_seconds": 5.0,
            "poll_interval_seconds": 0.05,
            "job_plugins": ["tests.app.plugin_handlers"],
        }
        values.update(overrides)
        return Settings(**values)

    return _make


@pytest.fixture
def settings(make_settings: Callable[..., Settings]) -> Settings:
    return make_settings()


@pytest.fixture
def client(settings: Settings) -> Iterator[TestClient]:
    with TestClient(create_app(settings), raise_server_exceptions=False) as c:
        yield c


@dataclass
class Account:
    email: str
    lab: str
    token: str
    password: str

    @property
    def headers(self) -> dict[str, str]:
        return {"Authorization": f"Bearer {self.token}"}


@pytest.fixture
def make_account(database_url: str) -> Callable[..., Account]:
    engine = make_engine(database_url)
    sessions = make_sessionmaker(engine)

    def _make(lab: str = "lab-a", email: str | None = None, password: str = "correct horse") -> Account:
        email = email or f"{uuid.uuid4().hex[:8]}@{lab}.example"
        with sessions() as db:
            user = auth_service.create_user(db, email=email, lab_name=lab, password=password)
            issued = auth_service.issue_token(db, user)
            db.commit()
        return Account(email=email, lab=lab, token=issued.secret, password=password)

    yield _make  # type: ignore[misc]
    engine.dispose()


@pytest.fixture
def account(make_account: Callable[..., Account]) -> Account:
    return make_account("lab-a")


def make_session(
    client: TestClient,
    acc: Account,
    *,
    mass_kg: float = 70.0,
    height_m: float = 1.75,
    label: str = "baseline",
    params: dict[str, Any] | None = None,
    subject: dict[str, Any] | None = None,
) -> tuple[int, int]:
    r = client.post(
        "/api/v1/subjects",
        json={"name": "Subject A", "mass_kg": mass_kg, "height_m": height_m, **(subject or {})},
        headers=acc.headers,
    )
    assert r.status_code == 201, r.text
    sid = r.json()["id"]
    body: dict[str, Any] = {"label": label}
    if params is not None:
        body["params"] = params
    r = client.post(f"/api/v1/subjects/{sid}/sessions", json=body, headers=acc.headers)
    assert r.status_code == 201, r.text
    return sid, r.json()["id"]


def upload(
    client: TestClient, acc: Account, session_id: int, data: bytes, name: str = "trial.c3d", **fields: str
) -> Any:
    files = {"file": (name, data, "application/octet-stream")}
    if "static" in fields:
        files["static"] = ("static.c3d", fields.pop("static"), "application/octet-stream")  # type: ignore[arg-type]
    return client.post(f"/api/v1/sessions/{session_id}/trials", files=files, data=fields, headers=acc.headers)


def wait_job(client: TestClient, acc: Account, job_id: int, timeout_s: float = 60.0) -> dict[str, Any]:
    deadline = time.monotonic() + timeout_s
    while True:
        r = client.get(f"/api/v1/jobs/{job_id}", headers=acc.headers)
        assert r.status_code == 200, r.text
        job = r.json()
        if job["status"] in ("done", "failed") or time.monotonic() > deadline:
            return job
        time.sleep(0.05)
