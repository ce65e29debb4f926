"""ASGI middleware: security headers on every response, and a rate limit on failed logins.

Both are plain ASGI (no BaseHTTPMiddleware), so streamed responses and uploads stay streamed.
"""

from __future__ import annotations

import json
from collections.abc import Awaitable, Callable, MutableMapping
from typing import Any

from anyio.to_thread import run_sync
from sqlalchemy.orm import Session, sessionmaker

from app.auth.login_limit import FailureWindow

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]

# A response that does not set its own policy (JSON, downloads, the index page) gets this one:
# nothing may load from it, nothing may frame it.
DEFAULT_CSP = "default-src 'none'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'"
SECURITY_HEADERS = {
    "x-content-type-options": "nosniff",
    "x-frame-options": "SAMEORIGIN",  # legacy browsers; CSP frame-ancestors is the rule for others
    "referrer-policy": "same-origin",
    "cross-origin-opener-policy": "same-origin",
}


class SecurityHeadersMiddleware:
    """Adds SECURITY_HEADERS, and a Content-Security-Policy when the route did not set one."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        csp = DEFAULT_CSP

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", []))
                present = {k.decode("latin-1").lower() for k, _ in headers}
                for name, value in SECURITY_HEADERS.items():
                    if name not in present:
                        headers.append((name.encode(), value.encode()))
                if "content-security-policy" not in present:
                    headers.append((b"content-security-policy", csp.encode()))
                message["headers"] = headers
            await send(message)

        await self.app(scope, receive, send_with_headers)


LOGIN_PATHS = frozenset({"/api/v1/auth/token", "/api/v1/auth/session"})
_MAX_LOGIN_BODY = 64 * 1024


class LoginRateLimitMiddleware:
    """429 (with Retry-After) on the login routes after too many failures within a window, counted
    per account (the email, case-insensitive) and per client address, in the database (one limit
    for every API process: app.auth.login_limit). While limited even the right password is
    refused; a success clears the account's count."""

    def __init__(
        self,
        app: ASGIApp,
        *,
        sessions: sessionmaker[Session],
        per_account: int = 5,
        per_address: int = 20,
        window_s: float = 900.0,
    ) -> None:
        self.app = app
        self.accounts = FailureWindow(sessions, limit=per_account, window_s=window_s)
        self.addresses = FailureWindow(sessions, limit=per_address, window_s=window_s)

    def _retry_after(self, address: str, account: str) -> float:
        return max(self.addresses.retry_after(address), self.accounts.retry_after(account))

    def _failed(self, address: str, account: str) -> None:
        self.addresses.fail(address)
        self.accounts.fail(account)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope.get("method") != "POST" or scope.get("path") not in LOGIN_PATHS:
            await self.app(scope, receive, send)
            return
        body = b""
        more = True
        while more:
            message = await receive()
            if message["type"] != "http.request":
                break
            body += message.get("body", b"")
            more = message.get("more_body", False)
            if len(body) > _MAX_LOGIN_BODY:
                await _reply(send, 413, {"error": "payload_too_large", "detail": "login body too large"})
                return
        address = "ip:" + (scope.get("client") or ("unknown",))[0]
        account = "email:" + _email(body)
        wait = await run_sync(self._retry_after, address, account)
        if wait > 0:
            await _reply(
                send,
                429,
                {"error": "too_many_requests", "detail": f"too many failed logins; retry in {wait:.0f} s"},
                {"retry-after": str(max(1, int(wait + 0.999)))},
            )
            return
        status = 0
        replayed = False

        async def replay() -> Message:
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        async def watch(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = int(message["status"])
            await send(message)

        await self.app(scope, replay, watch)
        if status == 401:
            await run_sync(self._failed, address, account)
        elif 200 <= status < 300:
            await run_sync(self.accounts.clear, account)


def _email(body: bytes) -> str:
    try:
        value = json.loads(body).get("email", "")
    except (ValueError, AttributeError):
        return ""
    return value.strip().lower() if isinstance(value, str) else ""


async def _reply(
    send: Send, status: int, content: dict[str, str], headers: dict[str, str] | None = None
) -> None:
    raw = json.dumps(content).encode()
    hdrs = [(b"content-type", b"application/json"), (b"content-length", str(len(raw)).encode())]
    hdrs += [(k.encode(), v.encode()) for k, v in (headers or {}).items()]
    await send({"type": "http.response.start", "status": status, "headers": hdrs})
    await send({"type": "http.response.body", "body": raw})
