"""The FastAPI application: routers, the error handler, the database and the embedded workers."""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import APIRouter, FastAPI
from fastapi.middleware.cors import CORSMiddleware
from fastapi.responses import HTMLResponse, JSONResponse

from app.auth.routes import router as auth_router
from app.compare.routes import router as compare_router
from app.db import make_engine, make_sessionmaker
from app.errors import install_error_handlers
from app.jobs import handlers
from app.jobs import mode as job_mode
from app.jobs.routes import router as jobs_router
from app.metrics import router as metrics_router
from app.middleware import LoginRateLimitMiddleware, SecurityHeadersMiddleware
from app.migrate import check_schema
from app.norms.routes import router as norms_router
from app.results.routes import router as results_router
from app.sessions.routes import router as sessions_router
from app.settings import Settings, get_settings
from app.subjects.routes import router as subjects_router
from app.trials.routes import router as trials_router
from app.web import router as web_router

log = logging.getLogger("gaitid.app")

# Every API router; other modules add theirs with app.include_router (see create_app).
ROUTERS: list[APIRouter] = [
    auth_router,
    subjects_router,
    sessions_router,
    trials_router,
    jobs_router,
    results_router,
    compare_router,
    norms_router,
]


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or get_settings()
    engine = make_engine(
        settings.resolved_database_url, sqlite_busy_timeout_s=settings.sqlite_busy_timeout_seconds
    )
    queue = job_mode.make_queue(settings, engine)  # GAITID_QUEUE: database or procrastinate

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        check_schema(engine)  # refuses to start on an outdated schema, saying what to run
        handlers.load(settings.job_plugins)
        job_mode.open_queue(queue, engine)
        pool = job_mode.start_embedded_workers(
            settings, engine, app.state.sessionmaker, queue, role="serve"
        )  # logs the mode and the database (no password)
        app.state.worker_pool = pool
        try:
            yield
        finally:
            if pool is not None:
                pool.stop()
            job_mode.close_queue(queue)
            engine.dispose()

    # No /docs or /redoc: FastAPI's pages load Swagger UI / ReDoc from a CDN, and nothing here may
    # reach the internet at run time. The schema itself is served at /openapi.json.
    app = FastAPI(
        title="gaitid", version="0.1.0", openapi_url="/openapi.json", docs_url=None, redoc_url=None,
        lifespan=lifespan,
    )
    app.state.settings = settings
    app.state.engine = engine
    app.state.sessionmaker = make_sessionmaker(engine)
    app.state.queue = queue
    install_error_handlers(app)
    if settings.allowed_origins:
        app.add_middleware(
            CORSMiddleware,
            allow_origins=settings.allowed_origins,
            allow_credentials=True,
            allow_methods=["*"],
            allow_headers=["*"],
        )
    app.add_middleware(LoginRateLimitMiddleware, sessions=app.state.sessionmaker)
    app.add_middleware(SecurityHeadersMiddleware)  # outermost: also on 429s and CORS answers

    @app.get("/api/v1/health", tags=["health"])
    def health() -> JSONResponse:
        """Database and queue reachability (503 when either is down) and the queue depth."""
        ok, body = job_mode.health(engine, queue, settings)
        return JSONResponse(body, status_code=200 if ok else 503)

    for router in ROUTERS:
        app.include_router(router)
    app.include_router(metrics_router)  # /metrics, Prometheus text
    app.include_router(web_router)  # the viewer: /ui/ pages, /static/, /viewer/viser/, the replay route

    @app.get("/", response_class=HTMLResponse, include_in_schema=False)
    def index() -> str:
        return "<!doctype html><title>gaitid</title><h1>gaitid</h1><p>API: <a href=/docs>/docs</a></p>"

    return app
