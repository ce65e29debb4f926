"""Secrets at rest and in logs; upload file names never used as paths."""

from __future__ import annotations

import hashlib
import logging
import os
from collections.abc import Callable
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import inspect, text

from app.db import make_engine
from tests.app.conftest import C3D_DIR, Account, c3d, make_session, upload, wait_job

PATIENT = "Ada Zyxwvutsrq"


def _all_text(database_url: str) -> str:
    """Every value of every column of every table, as text (blobs decoded loosely)."""
    engine = make_engine(database_url)
    out = []
    with engine.connect() as conn:
        for table in inspect(conn).get_table_names():
            for row in conn.execute(text(f'SELECT * FROM "{table}"')):
                for v in row:
                    out.append(v.decode("latin-1") if isinstance(v, bytes) else str(v))
    engine.dispose()
    return "\n".join(out)


def test_passwords_and_tokens_are_stored_hashed_only(
    client: TestClient, make_account: Callable[..., Account], database_url: str, tmp_path: Path
) -> None:
    acc = make_account("lab-a", password="s3cret-horse-battery")
    login = client.post("/api/v1/auth/token", json={"email": acc.email, "password": acc.password})
    session = client.post("/api/v1/auth/session", json={"email": acc.email, "password": acc.password})
    secrets = [acc.token, login.json()["access_token"], session.cookies["gaitid_session"]]
    engine = make_engine(database_url)
    with engine.connect() as conn:
        hashes = conn.execute(text("SELECT password_hash FROM users")).scalars().all()
        tokens = set(conn.execute(text("SELECT token_hash FROM api_tokens")).scalars().all())
        columns = {c["name"] for c in inspect(conn).get_columns("api_tokens")}
    engine.dispose()
    assert hashes and all(h.startswith("$argon2id$") for h in hashes)
    assert {hashlib.sha256(s.encode()).hexdigest() for s in secrets} <= tokens
    assert not columns & {"token", "secret", "access_token"}
    everything = _all_text(database_url)
    for secret in [acc.password, *secrets]:
        assert secret not in everything
    if database_url.startswith("sqlite"):  # and not in the file's bytes (pages, WAL) either
        for f in tmp_path.glob("gaitid.sqlite3*"):
            raw = f.read_bytes()
            for secret in [acc.password, *secrets]:
                assert secret.encode() not in raw, f.name


def _file_name_in(path: Path) -> str:
    """PROCESSING first + last name of a file (read, never printed)."""
    import ezc3d

    p = ezc3d.c3d(str(path))["parameters"]["PROCESSING"]
    return " ".join(str(p[k]["value"][0]).strip() for k in ("First name", "Last name"))


def test_no_secrets_or_patient_names_in_logs(
    client: TestClient, make_account: Callable[..., Account], caplog: pytest.LogCaptureFixture, capfd
) -> None:  # type: ignore[no-untyped-def]
    caplog.set_level(logging.DEBUG)
    acc = make_account("lab-a", password="pw-Very-Secret-42")
    token = client.post("/api/v1/auth/token", json={"email": acc.email, "password": acc.password}).json()
    client.post("/api/v1/auth/token", json={"email": acc.email, "password": "a-wrong-Secret-99"})
    r = client.post(
        "/api/v1/subjects", json={"name": PATIENT, "mass_kg": 70, "height_m": 1.75}, headers=acc.headers
    )
    sid = r.json()["id"]
    session_id = client.post(
        f"/api/v1/subjects/{sid}/sessions", json={"label": "v"}, headers=acc.headers
    ).json()["id"]
    for name in ("PiGKad_Motion.c3d", "GaitMotion.c3d"):
        up = upload(client, acc, session_id, c3d(name), name=f"{PATIENT}.c3d").json()
        wait_job(client, acc, up["job_id"])
    trial = up["trial_id"]
    for url in (
        f"/api/v1/trials/{trial}",
        f"/api/v1/trials/{trial}/result",
        f"/api/v1/trials/{trial}/exports/csv",
    ):
        client.get(url, headers=acc.headers)
    client.get(f"/api/v1/trials/{trial}", headers={"Authorization": "Bearer gid_not-a-real-token"})
    file_names = [_file_name_in(C3D_DIR / "GaitMotion.c3d")]
    logged = "\n".join(r.getMessage() + (r.exc_text or "") for r in caplog.records)
    out, err = capfd.readouterr()
    assert len(caplog.records) > 3  # the flow did log (job started/done, ...)
    for secret in (acc.password, "a-wrong-Secret-99", acc.token, token["access_token"], PATIENT, *file_names):
        assert secret not in logged, "a secret or a name reached the log records"
        assert secret not in out and secret not in err, "a secret or a name reached stdout/stderr"


@pytest.mark.parametrize(
    "name", ["../../etc/passwd", "/etc/passwd", "..\\..\\windows\\win.ini", 'a"\r\nX-Evil: 1.c3d', "\x00.c3d"]
)
def test_upload_file_names_are_never_paths(
    client: TestClient, account: Account, tmp_path: Path, name: str
) -> None:
    before = {p: p.stat().st_mtime_ns for p in tmp_path.rglob("*")}
    passwd = os.stat("/etc/passwd").st_mtime_ns
    cwd_before = set(os.listdir())
    _, session_id = make_session(client, account)
    r = upload(client, account, session_id, c3d("PiGKad_Calibration.c3d"), name=name, kind="static")
    assert r.status_code == 201, r.text
    trial = client.get(f"/api/v1/trials/{r.json()['trial_id']}", headers=account.headers).json()
    assert trial["original_name"]  # kept as a label only
    r = client.get(f"/api/v1/trials/{trial['id']}/file", headers=account.headers)
    assert r.headers["content-disposition"] == f'attachment; filename="trial-{trial["id"]}.c3d"'
    assert "x-evil" not in r.headers
    assert os.stat("/etc/passwd").st_mtime_ns == passwd
    assert set(os.listdir()) == cwd_before
    new = {p for p in tmp_path.rglob("*") if p not in before}
    assert all(p.name.startswith("gaitid.sqlite3") for p in new), new
