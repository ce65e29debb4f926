"""Every route of the app (enumerated from app.routes, so a new route is covered without editing this
file) x {no token, wrong token, revoked token, expired session, other lab's token}: 401 or 404 and
never the owner's data. Routes without authentication must be on the PUBLIC list."""

from __future__ import annotations

import re
import secrets
from collections.abc import Callable, Iterator
from datetime import timedelta

from fastapi import FastAPI
from fastapi.dependencies.models import Dependant
from fastapi.routing import APIRoute, iter_route_contexts
from fastapi.testclient import TestClient

from app.auth import service as auth_service
from app.db import make_engine, make_sessionmaker, utcnow
from app.deps import SESSION_COOKIE, get_current_user
from app.models import ApiToken
from tests.app.conftest import Account, upload, wait_job

# Reviewed: no data behind these (static viewer files, schema, health, counts-only metrics, login).
PUBLIC = {
    ("GET", "/"),
    ("GET", "/openapi.json"),
    ("GET", "/api/v1/health"),
    ("GET", "/metrics"),  # job counts by kind/status/error code only (app/metrics.py)
    ("POST", "/api/v1/auth/token"),
    ("POST", "/api/v1/auth/session"),
    ("GET", "/ui"),
    ("GET", "/ui/"),
    ("GET", "/ui/{page}"),
    ("GET", "/static/{path}"),
    ("GET", "/viewer/viser"),
    ("GET", "/viewer/viser/"),
}
PATIENT = "Ada Zyxwvutsrq"  # a distinctive subject name: must never appear in another caller's answer


def _needs_user(dep: Dependant) -> bool:
    return dep.call is get_current_user or any(_needs_user(d) for d in dep.dependencies)


def routes(app: FastAPI) -> Iterator[tuple[str, str, bool]]:
    """(method, path, authenticated) for every route the app serves."""
    for ctx in iter_route_contexts(app.routes):
        route = ctx.original_route
        for method in sorted((ctx.methods or set()) - {"HEAD"}):
            yield method, ctx.path_format, isinstance(route, APIRoute) and _needs_user(route.dependant)


def _owner_data(client: TestClient, a: Account) -> dict[str, object]:
    from core.demo import make_demo_c3d_bytes

    r = client.post(
        "/api/v1/subjects", json={"name": PATIENT, "mass_kg": 70, "height_m": 1.75}, headers=a.headers
    )
    subject_id = r.json()["id"]
    r = client.post(f"/api/v1/subjects/{subject_id}/sessions", json={"label": "visit"}, headers=a.headers)
    session_id = r.json()["id"]
    up = upload(client, a, session_id, make_demo_c3d_bytes(), name="demo.c3d").json()
    assert wait_job(client, a, up["job_id"])["status"] == "done"
    r = client.post(f"/api/v1/trials/{up['trial_id']}/variants", json={"params": {}}, headers=a.headers)
    variant = r.json()
    wait_job(client, a, variant["job_id"])
    sha = client.get(f"/api/v1/trials/{up['trial_id']}", headers=a.headers).json()["sha256"]
    return {
        "subject_id": subject_id,
        "session_id": session_id,
        "trial_id": up["trial_id"],
        "job_id": up["job_id"],
        "variant_id": variant["variant_id"],
        "fmt": "csv",
        "page": "trial",
        "path": "js/api.js",
        "sha": sha,
    }


def _request_kwargs(method: str, path: str) -> dict[str, object]:
    from core.demo import make_demo_c3d_bytes

    if method == "POST" and (path.endswith("/trials") or path.endswith("/inspect")):
        return {"files": {"file": ("demo.c3d", make_demo_c3d_bytes())}}
    bodies = {
        "/api/v1/subjects": {"name": "x", "mass_kg": 60, "height_m": 1.6},
        "/api/v1/subjects/{subject_id}": {"name": "x"},
        "/api/v1/sessions/{session_id}": {"notes": "x"},
        "/api/v1/subjects/{subject_id}/sessions": {"label": "x"},
        "/api/v1/trials/{trial_id}/variants": {"params": {}},
    }
    return {"json": bodies.get(path, {})} if method in ("POST", "PATCH", "PUT") else {}


def _revoked_and_expired(database_url: str, a: Account) -> tuple[str, str]:
    engine = make_engine(database_url)
    with make_sessionmaker(engine)() as db:
        user = auth_service.authenticate_token(db, a.token)
        revoked = auth_service.issue_token(db, user)
        auth_service.revoke(db, secret=revoked.secret)
        expired = auth_service.issue_token(db, user, kind="session")
        db.get(ApiToken, expired.token.id).expires_at = utcnow() - timedelta(seconds=1)  # type: ignore[union-attr]
        db.commit()
    engine.dispose()
    return revoked.secret, expired.secret


def test_every_route_x_every_bad_credential(
    client: TestClient, make_account: Callable[..., Account], database_url: str
) -> None:
    a, b = make_account("lab-a"), make_account("lab-b")
    ids = _owner_data(client, a)
    revoked, expired = _revoked_and_expired(database_url, a)
    leaks = [PATIENT, str(ids["sha"]), a.email]
    bad_credentials = {
        "no token": {},
        "wrong token": {"headers": {"Authorization": f"Bearer gid_{secrets.token_urlsafe(32)}"}},
        "malformed header": {"headers": {"Authorization": "Basic Zm9vOmJhcg=="}},
        "revoked token": {"headers": {"Authorization": f"Bearer {revoked}"}},
        "expired session cookie": {"headers": {"Cookie": f"{SESSION_COOKIE}={expired}"}},
        "wrong session cookie": {"headers": {"Cookie": f"{SESSION_COOKIE}=gid_nope"}},
    }
    table = list(routes(client.app))  # type: ignore[arg-type]
    public = {(m, p) for m, p, auth in table if not auth}
    assert public <= PUBLIC, f"routes without authentication, not reviewed as public: {public - PUBLIC}"
    checked = 0
    for method, path, auth in table:
        if not auth:
            continue
        params = re.findall(r"{(\w+)}", path)
        # a path parameter this file does not know yet (a new resource) gets an id no lab has
        url = path.format(**{p: ids.get(p, 987654) for p in params})
        kwargs = _request_kwargs(method, path)
        for what, cred in bad_credentials.items():
            client.cookies.clear()
            r = client.request(method, url, **kwargs, **cred)  # type: ignore[arg-type]
            assert r.status_code == 401, f"{method} {path} with {what}: {r.status_code} {r.text[:200]}"
            assert r.json()["error"] == "unauthorized" and r.headers.get("www-authenticate") == "Bearer"
            assert not any(x in r.text for x in leaks), f"{method} {path} with {what} leaks data"
        client.cookies.clear()
        r = client.request(method, url, headers=b.headers, **kwargs)  # type: ignore[arg-type]
        if params:
            assert r.status_code == 404, (
                f"{method} {path} with another lab's token: {r.status_code} {r.text[:200]}"
            )
            assert r.json()["error"] == "not_found"
        else:  # the caller's own (empty) lab: an answer, but none of lab a's data
            assert r.status_code < 500, f"{method} {path}: {r.status_code}"
        assert not any(x in r.text for x in leaks), f"{method} {path} with another lab's token leaks data"
        checked += 1
    assert checked >= 25, checked
    # nothing of lab a was changed or deleted by the other lab's requests
    for url in (
        f"/api/v1/subjects/{ids['subject_id']}",
        f"/api/v1/sessions/{ids['session_id']}",
        f"/api/v1/trials/{ids['trial_id']}/result",
        f"/api/v1/variants/{ids['variant_id']}",
    ):
        assert client.get(url, headers=a.headers).status_code == 200, url
    assert client.get(f"/api/v1/subjects/{ids['subject_id']}", headers=a.headers).json()["name"] == PATIENT


def test_a_new_unauthenticated_route_is_caught(client: TestClient) -> None:
    """The enumeration sees routes added after create_app (so the matrix cannot miss one)."""
    app: FastAPI = client.app  # type: ignore[assignment]

    @app.get("/api/v1/oops")
    def oops() -> dict[str, str]:
        return {}

    public = {(m, p) for m, p, auth in routes(app) if not auth}
    assert ("GET", "/api/v1/oops") in public - PUBLIC
