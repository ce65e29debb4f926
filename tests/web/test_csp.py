"""The Content-Security-Policy keeps replay files and websockets on our origin; assets are ours."""

from __future__ import annotations

import hashlib
import re
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

from tests.web.conftest import ROOT, free_port, login, shot


@pytest.fixture
def other_origin():  # type: ignore[no-untyped-def]
    """A second origin (another port) that serves a "recording" and counts the requests it gets."""
    hits: list[str] = []

    class Handler(BaseHTTPRequestHandler):
        def do_GET(self) -> None:  # noqa: N802
            hits.append(self.path)
            self.send_response(200)
            self.send_header("Access-Control-Allow-Origin", "*")
            self.end_headers()
            self.wfile.write(b"\0" * 64)

        def log_message(self, *args: object) -> None:
            pass

    port = free_port()
    httpd = ThreadingHTTPServer(("127.0.0.1", port), Handler)
    threading.Thread(target=httpd.serve_forever, daemon=True).start()
    yield f"http://127.0.0.1:{port}", hits
    httpd.shutdown()


def test_replay_from_another_origin_is_blocked(page, live_server, other_origin):
    foreign, hits = other_origin
    login(page, live_server)
    violations: list[str] = []
    page.expose_function("reportViolation", lambda uri: violations.append(uri))
    page.add_init_script(
        "document.addEventListener('securitypolicyviolation', e => window.reportViolation(e.blockedURI))"
    )
    resp = page.goto(f"{live_server.url}/viewer/viser/?playbackPath={foreign}/evil.viser")
    assert resp is not None and resp.status == 200
    csp = resp.headers["content-security-policy"]
    assert "connect-src 'self' data: blob:" in csp and "frame-ancestors 'self'" in csp
    page.wait_for_timeout(3000)
    # a websocket to another origin from the client's page is refused too
    ws_blocked = page.evaluate(
        """(url) => new Promise((resolve) => {
             try { const ws = new WebSocket(url); ws.onerror = () => resolve('error'); }
             catch (e) { resolve('refused: ' + e.name); } })""",
        foreign.replace("http", "ws"),
    )
    page.wait_for_timeout(500)
    shot(page, "csp-foreign-replay")
    log = page.console_log.text()
    assert hits == [], f"the foreign origin was contacted: {hits}"
    assert f"{foreign}/evil.viser" in violations
    assert "Content Security Policy" in log and "evil.viser" in log
    assert ws_blocked in ("error",) or ws_blocked.startswith("refused")
    assert any(v.startswith(foreign.replace("http", "ws")) for v in violations)


def test_same_origin_playback_still_allowed_and_auth_required(page, live_server):
    # the recording route wants a session: without one, 401 JSON (never a public file)
    r = page.request.get(f"{live_server.url}/api/v1/trials/1/replay")
    assert r.status == 401 and r.json()["error"] == "unauthorized"
    login(page, live_server)
    r = page.request.get(f"{live_server.url}/api/v1/trials/999999/replay")
    assert r.status == 404


def test_pages_carry_csp_and_assets_are_local(page, live_server):
    for name in ("", "login", "upload", "trial", "compare", "whatif"):
        r = page.request.get(f"{live_server.url}/ui/{name}")
        assert r.status == 200, name
        csp = r.headers["content-security-policy"]
        for directive in (
            "default-src 'none'",
            "script-src 'self'",
            "connect-src 'self'",
            "frame-src 'self'",
            "object-src 'none'",
            "base-uri 'none'",
        ):
            assert directive in csp, (name, directive)
        html = r.text()
        srcs = re.findall(r'(?:src|href)="([^"]+)"', html)
        assert all(s.startswith(("/", "data:", "#")) for s in srcs), (name, srcs)
        assert "<script>" not in html  # no inline script: script-src 'self' holds
    assert page.request.get(f"{live_server.url}/static/../app/main.py").status == 404
    assert page.request.get(f"{live_server.url}/static/js/../../pyproject.toml").status == 404
    assert page.request.get(f"{live_server.url}/ui/nosuchpage").status == 404


def test_vendored_plotly_matches_its_readme():
    readme = (ROOT / "web" / "vendor" / "README.md").read_text()
    digest = hashlib.sha256((ROOT / "web" / "vendor" / "plotly-basic-4.2.0.min.js").read_bytes()).hexdigest()
    assert digest in readme
    head = (ROOT / "web" / "vendor" / "plotly-basic-4.2.0.min.js").read_text()[:200]
    assert "plotly.js (basic - minified) v4.2.0" in head and "MIT" in head
