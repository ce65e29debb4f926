"""Viewer routes: pages (`/ui/...`), assets (`/static/...`), viser's client (`/viewer/viser/`) and the
authenticated 3D recording (`GET /api/v1/trials/{id}/replay`).

Pages are static files; they hold no data and call the JSON API with the browser's session cookie.
Every page and the viser client carry a Content-Security-Policy (see `app.web.csp`).
"""

from __future__ import annotations

import mimetypes
from pathlib import Path

import viser
from fastapi import APIRouter
from fastapi.responses import FileResponse, RedirectResponse, Response

from app.deps import CurrentUser, SessionDep, SettingsDep
from app.errors import NotFound
from app.web import recordings
from app.web.csp import PAGE_CSP, viser_csp

WEB_DIR = Path(__file__).resolve().parents[2] / "web"
VISER_INDEX = Path(viser.__file__).resolve().parent / "client" / "build" / "index.html"
PAGES = {
    "": "index.html",
    "login": "login.html",
    "upload": "upload.html",
    "trial": "trial.html",
    "compare": "compare.html",
    "whatif": "whatif.html",
}
ASSET_DIRS = ("css", "js", "vendor")
ASSET_TYPES = {".js": "text/javascript", ".css": "text/css", ".svg": "image/svg+xml", ".png": "image/png"}

_SECURITY_HEADERS = {
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "same-origin",
    "Cross-Origin-Opener-Policy": "same-origin",
}

router = APIRouter(include_in_schema=False)


def page_headers(csp: str = PAGE_CSP) -> dict[str, str]:
    return {"Content-Security-Policy": csp, "Cache-Control": "no-cache", **_SECURITY_HEADERS}


@router.get("/ui")
def ui_root() -> RedirectResponse:
    return RedirectResponse("/ui/", status_code=307)


@router.get("/ui/")
def ui_index() -> FileResponse:
    return ui_page("")


@router.get("/ui/{page}")
def ui_page(page: str) -> FileResponse:
    """A viewer page (`/ui/`, `/ui/login`, `/ui/upload`, `/ui/trial?id=`, `/ui/compare`, `/ui/whatif?id=`)."""
    name = PAGES.get(page.removesuffix(".html"))
    if name is None:
        raise NotFound(f"no page {page!r}")
    return FileResponse(WEB_DIR / name, media_type="text/html; charset=utf-8", headers=page_headers())


@router.get("/static/{path:path}")
def asset(path: str) -> FileResponse:
    """A file under web/css, web/js or web/vendor (nothing else of the checkout is reachable)."""
    parts = Path(path).parts
    target = (WEB_DIR / path).resolve()
    suffix = target.suffix.lower()
    if (
        len(parts) < 2
        or parts[0] not in ASSET_DIRS
        or not target.is_relative_to(WEB_DIR / parts[0])
        or suffix not in ASSET_TYPES
        or not target.is_file()
    ):
        raise NotFound(f"no asset {path!r}")
    media = ASSET_TYPES.get(suffix) or mimetypes.guess_type(target.name)[0] or "application/octet-stream"
    headers = {"Cache-Control": "no-cache", **_SECURITY_HEADERS}
    return FileResponse(target, media_type=media, headers=headers)


@router.get("/viewer/viser")
def viser_root() -> RedirectResponse:
    return RedirectResponse("/viewer/viser/", status_code=307)


@router.get("/viewer/viser/")
def viser_client() -> FileResponse:
    """viser's own static client (from the installed wheel); plays `?playbackPath=<same-origin URL>`."""
    return FileResponse(
        VISER_INDEX, media_type="text/html; charset=utf-8", headers=page_headers(viser_csp(VISER_INDEX))
    )


@router.get("/api/v1/trials/{trial_id}/replay", include_in_schema=True, tags=["trials"])
def trial_replay(trial_id: int, user: CurrentUser, db: SessionDep, settings: SettingsDep) -> Response:
    """The trial's 3D recording (`.viser`, made by the analysis job) for viser's client.

    404 if the trial is not in the caller's lab, 409 `not_ready` while its job has not finished.
    """
    data = recordings.load(db, user, settings, trial_id)
    return Response(
        data,
        media_type="application/octet-stream",
        headers={
            "Content-Disposition": f'attachment; filename="trial-{trial_id}.viser"',
            "Cache-Control": "private, no-store",
            **_SECURITY_HEADERS,
        },
    )
