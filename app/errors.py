"""Domain errors and the one handler that maps them (and the core's errors) to HTTP JSON.

Every error response is ``{"error": code, "detail": message}``; no stack trace reaches a client.
"""

from __future__ import annotations

import logging

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from sqlalchemy.exc import DataError, OperationalError
from sqlalchemy.exc import TimeoutError as PoolTimeout
from starlette.exceptions import HTTPException as StarletteHTTPException

from core.errors import CoreError

log = logging.getLogger("gaitid.app")


class DomainError(Exception):
    """Base of the service's errors; ``status`` is the HTTP status the handler answers with."""

    status = 400
    code = "bad_request"

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message


class NotFound(DomainError):
    status = 404
    code = "not_found"


class Unauthorized(DomainError):
    status = 401
    code = "unauthorized"


class Conflict(DomainError):
    status = 409
    code = "conflict"


class NotReady(Conflict):
    code = "not_ready"


class InvalidInput(DomainError):
    status = 422
    code = "invalid_input"


class PayloadTooLarge(DomainError):
    status = 413
    code = "payload_too_large"


def _json(status: int, code: str, detail: object, headers: dict[str, str] | None = None) -> JSONResponse:
    return JSONResponse(status_code=status, content={"error": code, "detail": detail}, headers=headers)


ERROR_SCHEMA = {
    "title": "Error",
    "type": "object",
    "required": ["error", "detail"],
    "properties": {
        "error": {"type": "string", "description": "stable code, e.g. invalid_input, invalid_c3d"},
        "detail": {"type": "string", "description": "what is wrong, naming the field or the file"},
    },
}


def _document_errors(app: FastAPI) -> None:
    """The OpenAPI document describes the 422 body this handler really sends (not FastAPI's
    default list of validation errors), so clients and schema checks see the true shape."""
    original = app.openapi

    def openapi() -> dict[str, object]:
        if app.openapi_schema is None:
            doc = original()
            schemas = doc.get("components", {}).get("schemas", {})
            if "HTTPValidationError" in schemas:
                schemas["HTTPValidationError"] = ERROR_SCHEMA
                schemas.pop("ValidationError", None)
            app.openapi_schema = doc
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]


def install_error_handlers(app: FastAPI) -> None:
    _document_errors(app)

    @app.exception_handler(DomainError)
    async def _domain(_request: Request, exc: DomainError) -> JSONResponse:
        headers = {"WWW-Authenticate": "Bearer"} if exc.status == 401 else None
        return _json(exc.status, exc.code, exc.message, headers)

    @app.exception_handler(CoreError)
    async def _core(_request: Request, exc: CoreError) -> JSONResponse:
        return _json(422, exc.code, exc.message)

    @app.exception_handler(RequestValidationError)
    async def _validation(_request: Request, exc: RequestValidationError) -> JSONResponse:
        parts = []
        for err in exc.errors():
            loc = ".".join(str(x) for x in err.get("loc", ()) if x not in ("body", "query", "path"))
            parts.append(f"{loc}: {err.get('msg', 'invalid')}" if loc else str(err.get("msg", "invalid")))
        return _json(422, "invalid_input", "; ".join(parts) or "invalid request")

    @app.exception_handler(StarletteHTTPException)
    async def _http(_request: Request, exc: StarletteHTTPException) -> JSONResponse:
        code = {404: "not_found", 405: "method_not_allowed", 401: "unauthorized"}.get(
            exc.status_code, "http_error"
        )
        return _json(exc.status_code, code, exc.detail, getattr(exc, "headers", None))

    @app.exception_handler(OverflowError)
    @app.exception_handler(DataError)
    async def _out_of_range(request: Request, exc: Exception) -> JSONResponse:
        # An id or number beyond the database's integer range (SQLite 64-bit, PostgreSQL 32-bit).
        log.info("out-of-range value on %s %s: %s", request.method, request.url.path, type(exc).__name__)
        return _json(422, "invalid_input", "a number in the request is out of range (ids are < 2**31)")

    @app.exception_handler(PoolTimeout)
    async def _busy(request: Request, exc: Exception) -> JSONResponse:
        # Every database connection stayed busy for the pool timeout: overload, not a bug; say when.
        log.warning("database pool exhausted on %s %s", request.method, request.url.path)
        return _json(503, "busy", "the service is busy; retry shortly", {"Retry-After": "5"})

    @app.exception_handler(OperationalError)
    async def _locked(request: Request, exc: OperationalError) -> JSONResponse:
        # SQLite: another writer held the lock past the busy timeout. Overload, not a bug.
        if "database is locked" in str(exc.orig) or "database is busy" in str(exc.orig):
            log.warning("database locked past the busy timeout on %s %s", request.method, request.url.path)
            return _json(503, "busy", "the database is busy (locked by another writer); retry shortly",
                         {"Retry-After": "5"})
        log.exception("database error on %s %s", request.method, request.url.path)
        return _json(500, "internal_error", "internal error; the server log has the details")

    @app.exception_handler(Exception)
    async def _unexpected(request: Request, exc: Exception) -> JSONResponse:
        # The traceback goes to the server log (ids only, no request bodies), never to the client.
        log.exception("unhandled error on %s %s", request.method, request.url.path)
        return _json(500, "internal_error", "internal error; the server log has the details")
