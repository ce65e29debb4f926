"""Security headers on every response (pages, API JSON, errors, downloads) and the login rate limit."""

from __future__ import annotations

from fastapi.testclient import TestClient

from app.main import create_app
from tests.app.conftest import Account


def _check_headers(r, *, page: bool) -> None:  # type: ignore[no-untyped-def]
    h = r.headers
    assert h.get("x-content-type-options") == "nosniff", r.url
    assert h.get("referrer-policy") in ("same-origin", "no-referrer", "strict-origin-when-cross-origin")
    csp = h.get("content-security-policy", "")
    assert csp, f"{r.url}: no Content-Security-Policy"
    assert "frame-ancestors 'none'" in csp or "frame-ancestors 'self'" in csp, (r.url, csp)
    assert h.get("x-frame-options") in ("DENY", "SAMEORIGIN"), r.url
    if page:
        assert "default-src 'none'" in csp, (r.url, csp)  # scripts only where a policy allows them


def test_no_cdn_backed_docs_pages(client: TestClient) -> None:
    """FastAPI's /docs and /redoc would load Swagger UI from a CDN: they are off."""
    for path in ("/docs", "/redoc"):
        assert client.get(path).status_code == 404
    assert client.get("/openapi.json").status_code == 200


def test_headers_on_pages_api_errors_and_downloads(client: TestClient, account: Account) -> None:
    for path in ("/", "/ui/", "/ui/login", "/ui/trial", "/viewer/viser/"):
        r = client.get(path)
        assert r.status_code == 200, path
        _check_headers(r, page=True)
    # the viewer's own policies are kept (not replaced by the default one)
    assert "connect-src 'self'" in client.get("/ui/").headers["content-security-policy"]
    assert "frame-ancestors 'self'" in client.get("/viewer/viser/").headers["content-security-policy"]
    for r in (
        client.get("/api/v1/health"),
        client.get("/openapi.json"),
        client.get("/api/v1/subjects", headers=account.headers),
        client.get("/api/v1/subjects"),  # 401
        client.get("/api/v1/subjects/999999", headers=account.headers),  # 404
        client.post("/api/v1/subjects", json={"name": 3}, headers=account.headers),  # 422
        client.get("/static/js/../../etc/passwd"),
        client.get("/no/such/route"),
    ):
        _check_headers(r, page=False)
    assert "default-src 'none'" in client.get("/api/v1/health").headers["content-security-policy"]


def test_login_is_rate_limited_per_account(client: TestClient, account: Account) -> None:
    bad = {"email": account.email, "password": "wrong"}
    codes = [client.post("/api/v1/auth/token", json=bad).status_code for _ in range(5)]
    assert codes == [401] * 5
    r = client.post("/api/v1/auth/token", json=bad)
    assert r.status_code == 429 and int(r.headers["retry-after"]) > 0
    assert r.json()["error"] == "too_many_requests"
    _check_headers(r, page=False)
    # while limited even the right password is refused (no oracle for a brute force) ...
    good = {"email": account.email.upper(), "password": account.password}
    assert client.post("/api/v1/auth/token", json=good).status_code == 429
    assert client.post("/api/v1/auth/session", json=good).status_code == 429
    # ... and another account from the same address is not locked out by this one
    assert client.post("/api/v1/auth/token", json={"email": "x@y.z", "password": "p"}).status_code == 401


def test_login_is_rate_limited_per_address(client: TestClient, make_account) -> None:  # type: ignore[no-untyped-def]
    accounts = [make_account("lab-a") for _ in range(5)]
    codes = []
    for i in range(25):
        acc = accounts[i % 5]
        r = client.post("/api/v1/auth/token", json={"email": acc.email, "password": "no"})
        codes.append(r.status_code)
    assert codes[:20] == [401] * 20  # 4 failures per account: no account limit reached
    assert set(codes[20:]) == {429}


def test_success_clears_the_account_count(client: TestClient, account: Account) -> None:
    bad = {"email": account.email, "password": "wrong"}
    good = {"email": account.email, "password": account.password}
    for _ in range(3):
        assert client.post("/api/v1/auth/token", json=bad).status_code == 401
        assert client.post("/api/v1/auth/token", json=bad).status_code == 401
        assert client.post("/api/v1/auth/token", json=good).status_code == 200


def test_the_login_limit_is_shared_by_every_api_process(settings, account: Account) -> None:  # type: ignore[no-untyped-def]
    """Two API instances on one database (as two hosts behind the proxy) count into one limit,
    and the table holds neither the e-mail nor the address, only their hashes."""
    from sqlalchemy import select

    from app.db import make_engine, make_sessionmaker
    from app.models import LoginFailure

    bad = {"email": account.email, "password": "wrong"}
    with (
        TestClient(create_app(settings), raise_server_exceptions=False) as one,
        TestClient(create_app(settings), raise_server_exceptions=False) as two,
    ):
        codes = [(one if i % 2 else two).post("/api/v1/auth/token", json=bad).status_code for i in range(5)]
        assert codes == [401] * 5
        assert one.post("/api/v1/auth/token", json=bad).status_code == 429
        assert two.post("/api/v1/auth/token", json=bad).status_code == 429
    engine = make_engine(settings.resolved_database_url)
    with make_sessionmaker(engine)() as db:
        keys = db.scalars(select(LoginFailure.key_hash)).all()
    engine.dispose()
    assert len(keys) == 10 and all(len(k) == 64 for k in keys)  # 5 per account key + 5 per address
    assert not any(account.email.lower() in k or "testclient" in k for k in keys)


def test_failures_older_than_the_window_no_longer_count(settings) -> None:  # type: ignore[no-untyped-def]
    from app.auth.login_limit import FailureWindow
    from app.db import make_engine, make_sessionmaker

    engine = make_engine(settings.resolved_database_url)
    window = FailureWindow(make_sessionmaker(engine), limit=3, window_s=60.0)
    t0 = 1_800_000_000.0
    for dt in (0.0, 10.0, 20.0):
        window.fail("email:a@b.c", now=t0 + dt)
    assert window.retry_after("email:a@b.c", now=t0 + 30.0) == 30.0  # the oldest leaves at t0 + 60
    assert window.retry_after("email:other@b.c", now=t0 + 30.0) == 0.0
    assert window.retry_after("email:a@b.c", now=t0 + 61.0) == 0.0
    window.fail("email:x@b.c", now=t0 + 200.0)  # prunes what the window no longer sees
    with make_sessionmaker(engine)() as db:
        from sqlalchemy import func, select

        from app.models import LoginFailure

        assert db.scalar(select(func.count()).select_from(LoginFailure)) == 1
    window.clear("email:x@b.c")
    assert window.retry_after("email:x@b.c", now=t0 + 200.0) == 0.0
    engine.dispose()
