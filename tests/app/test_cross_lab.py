"""Every route is scoped to the caller's lab: another lab's object is a 404, never a 403; every
route except health and login needs a token (401)."""

from __future__ import annotations

import re
from collections.abc import Callable

from fastapi.testclient import TestClient

from tests.app.conftest import REPO, Account, make_session, upload, wait_job

NORMATIVE = REPO.parent / "shared" / "data" / "normative" / "Schwartz2008.json"

PUBLIC = {("GET", "/api/v1/health"), ("POST", "/api/v1/auth/token"), ("POST", "/api/v1/auth/session")}


def _api_routes(client: TestClient) -> list[tuple[str, str]]:
    """Every (method, path) of the API, from the OpenAPI document."""
    paths = client.get("/openapi.json").json()["paths"]
    return [(m.upper(), p) for p, ops in paths.items() if p.startswith("/api/v1") for m in ops]


def test_other_labs_objects_are_404_on_every_route(
    client: TestClient, make_account: Callable[..., Account]
) -> None:
    from core.demo import make_demo_c3d_bytes

    a, b = make_account("lab-a"), make_account("lab-b")
    subject_id, session_id = make_session(client, a)
    up = upload(client, a, session_id, make_demo_c3d_bytes(), name="demo.c3d").json()
    assert wait_job(client, a, up["job_id"])["status"] == "done"
    r = client.post(f"/api/v1/trials/{up['trial_id']}/variants", json={"params": {}}, headers=a.headers)
    assert r.status_code == 202, r.text
    variant = r.json()
    wait_job(client, a, variant["job_id"])
    norms = NORMATIVE.read_bytes()
    r = client.post(
        "/api/v1/norms",
        files={"file": ("n.json", norms)},
        data={"name": "n", "speed": "Free"},
        headers=a.headers,
    )
    assert r.status_code == 201, r.text
    ids = {
        "subject_id": subject_id,
        "session_id": session_id,
        "trial_id": up["trial_id"],
        "job_id": up["job_id"],
        "variant_id": variant["variant_id"],
        "fmt": "csv",
        "set_id": r.json()["created"][0]["id"],
    }
    bodies = {
        "/api/v1/subjects/{subject_id}": {"name": "x"},
        "/api/v1/sessions/{session_id}": {"notes": "x"},
        "/api/v1/subjects/{subject_id}/sessions": {"label": "x"},
        "/api/v1/trials/{trial_id}/variants": {"params": {}},
    }
    checked = []
    for method, path in _api_routes(client):
        params = re.findall(r"{(\w+)}", path)
        if not params:
            continue
        url = path.format(**{p: ids[p] for p in params})
        kwargs: dict[str, object] = {}
        if path.endswith("/trials") and method == "POST":
            kwargs["files"] = {"file": ("demo.c3d", make_demo_c3d_bytes())}
        elif method in ("POST", "PATCH", "PUT"):
            kwargs["json"] = bodies.get(path, {})
        theirs = client.request(method, url, headers=b.headers, **kwargs)  # type: ignore[arg-type]
        assert theirs.status_code == 404, f"{method} {path}: {theirs.status_code} {theirs.text[:200]}"
        assert theirs.json()["error"] == "not_found"
        checked.append((method, path))
    # the owner still sees everything (nothing was changed or deleted by lab b)
    for name, url in (
        ("subject", f"/api/v1/subjects/{subject_id}"),
        ("trial", f"/api/v1/trials/{up['trial_id']}"),
        ("result", f"/api/v1/trials/{up['trial_id']}/result"),
    ):
        assert client.get(url, headers=a.headers).status_code == 200, name
    assert client.get(f"/api/v1/subjects/{subject_id}", headers=a.headers).json()["name"] == "Subject A"
    # lists and compare are scoped too
    assert client.get("/api/v1/subjects", headers=b.headers).json() == []
    assert client.get("/api/v1/jobs", headers=b.headers).json() == []
    t = up["trial_id"]
    assert client.get(f"/api/v1/compare?trial_a={t}&trial_b={t}", headers=b.headers).status_code == 404
    assert (
        client.get(
            f"/api/v1/compare?session_a={session_id}&session_b={session_id}", headers=b.headers
        ).status_code
        == 404
    )
    assert len(checked) >= 20, checked


def test_every_route_needs_a_token(client: TestClient) -> None:
    routes = _api_routes(client)
    for method, path in routes:
        if (method, path) in PUBLIC:
            continue
        url = re.sub(r"{fmt}", "csv", re.sub(r"{\w+_id}", "1", path))
        r = client.request(method, url)
        assert r.status_code == 401, f"{method} {path}: {r.status_code}"
        assert r.json()["error"] == "unauthorized"
        r = client.request(method, url, headers={"Authorization": "Bearer wrong"})
        assert r.status_code == 401, f"{method} {path} with a wrong token: {r.status_code}"
