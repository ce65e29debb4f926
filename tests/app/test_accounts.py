"""Login, tokens (wrong, revoked, none: 401), the browser session cookie, the CLI."""

from __future__ import annotations

import os
import subprocess
import sys

from fastapi.testclient import TestClient

from tests.app.conftest import REPO, Account


def test_token_login_and_me(client: TestClient, account: Account) -> None:
    r = client.post("/api/v1/auth/token", json={"email": account.email, "password": account.password})
    assert r.status_code == 200, r.text
    token = r.json()["access_token"]
    me = client.get("/api/v1/auth/me", headers={"Authorization": f"Bearer {token}"})
    assert me.status_code == 200
    assert me.json()["email"] == account.email and me.json()["lab_name"] == "lab-a"


def test_wrong_password_is_401(client: TestClient, account: Account) -> None:
    r = client.post("/api/v1/auth/token", json={"email": account.email, "password": "nope"})
    assert r.status_code == 401
    assert r.json()["error"] == "unauthorized"
    r = client.post("/api/v1/auth/token", json={"email": "nobody@x.org", "password": "nope"})
    assert r.status_code == 401


def test_no_wrong_and_revoked_tokens_are_401(client: TestClient, account: Account) -> None:
    assert client.get("/api/v1/subjects").status_code == 401
    bad = client.get("/api/v1/subjects", headers={"Authorization": "Bearer gid_not-a-token"})
    assert bad.status_code == 401 and bad.json()["error"] == "unauthorized"
    assert client.get("/api/v1/subjects", headers=account.headers).status_code == 200
    from app.auth import service

    with client.app.state.sessionmaker() as db:  # type: ignore[attr-defined]
        service.revoke(db, secret=account.token)
        db.commit()
    r = client.get("/api/v1/subjects", headers=account.headers)
    assert r.status_code == 401
    assert "revoked" in r.json()["detail"]


def test_browser_session_cookie(client: TestClient, account: Account) -> None:
    r = client.post("/api/v1/auth/session", json={"email": account.email, "password": account.password})
    assert r.status_code == 200, r.text
    cookie = r.headers["set-cookie"].lower()
    assert "httponly" in cookie and "samesite=strict" in cookie
    assert client.get("/api/v1/subjects").status_code == 200  # the cookie jar carries it
    assert client.post("/api/v1/auth/logout").status_code == 204
    client.cookies.clear()
    assert client.get("/api/v1/subjects").status_code == 401


def test_token_last_used_is_recorded(client: TestClient, account: Account) -> None:
    from app.auth.repository import get_token_by_hash
    from app.auth.security import token_hash

    client.get("/api/v1/subjects", headers=account.headers)
    with client.app.state.sessionmaker() as db:  # type: ignore[attr-defined]
        token = get_token_by_hash(db, token_hash(account.token))
        assert token is not None and token.last_used_at is not None
        assert token.token_hash != account.token  # only the hash is stored


def _gaitid(database_url: str, *args: str, stdin: str | None = None) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "GAITID_DATABASE_URL": database_url}
    return subprocess.run(
        [sys.executable, "-m", "app.cli", *args],
        input=stdin,
        capture_output=True,
        text=True,
        env=env,
        cwd=REPO,
        timeout=60,
    )


def test_cli_users_and_tokens(database_url: str, client: TestClient) -> None:
    p = _gaitid(
        database_url,
        "users",
        "create",
        "doc@clinic.example",
        "--lab",
        "Clinic",
        "--password-stdin",
        stdin="s3cret pass\n",
    )
    assert p.returncode == 0, p.stderr
    token = p.stdout.strip().splitlines()[-1]
    assert token.startswith("gid_")
    h = {"Authorization": f"Bearer {token}"}
    assert client.get("/api/v1/auth/me", headers=h).json()["lab_name"] == "Clinic"
    r = client.post("/api/v1/auth/token", json={"email": "doc@clinic.example", "password": "s3cret pass"})
    assert r.status_code == 200
    dup = _gaitid(database_url, "users", "create", "doc@clinic.example", "--lab", "Clinic")
    assert dup.returncode == 2 and "already exists" in dup.stderr

    p2 = _gaitid(database_url, "tokens", "create", "doc@clinic.example", "--name", "script")
    assert p2.returncode == 0, p2.stderr
    token2 = p2.stdout.strip().splitlines()[-1]
    assert client.get("/api/v1/subjects", headers={"Authorization": f"Bearer {token2}"}).status_code == 200
    p3 = _gaitid(database_url, "tokens", "revoke", token2)
    assert p3.returncode == 0, p3.stderr
    assert client.get("/api/v1/subjects", headers={"Authorization": f"Bearer {token2}"}).status_code == 401
    assert client.get("/api/v1/subjects", headers=h).status_code == 200
