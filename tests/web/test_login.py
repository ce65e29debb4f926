"""The login page in a real browser: wrong password in plain words, then a session and the dashboard."""

from tests.web.conftest import login, shot


def test_login_page_and_session(page, live_server):
    resp = page.goto(f"{live_server.url}/ui/login")
    assert resp is not None and resp.status == 200
    csp = resp.headers["content-security-policy"]
    assert "script-src 'self'" in csp and "connect-src 'self'" in csp and "frame-src 'self'" in csp
    page.get_by_label("Email").fill(live_server.email)
    page.get_by_label("Password").fill("wrong")
    page.get_by_role("button", name="Sign in").click()
    page.get_by_role("alert").filter(has_text="Wrong email or password").wait_for()
    shot(page, "login-error")
    login(page, live_server)
    page.get_by_role("heading", name="Lab dashboard").wait_for()
    page.get_by_text(live_server.email).wait_for()
    shot(page, "dashboard-empty")
    # the wrong password's 401 is the one expected failed request
    errors = [m for m in page.console_log if m.startswith(("error", "pageerror"))]
    errors = [m for m in errors if "status of 401" not in m]
    assert errors == []


def test_pages_need_no_session_but_api_does(page, live_server):
    page.goto(f"{live_server.url}/ui/")
    page.wait_for_url(f"{live_server.url}/ui/login?next=%2Fui%2F")
