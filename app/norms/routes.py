"""/api/v1/norms (normative sets) and /api/v1/trials/{id}/corridors"""

from __future__ import annotations

import json
from typing import Any

from fastapi import APIRouter, Request, Response
from fastapi.concurrency import run_in_threadpool
from pydantic import ValidationError
from starlette.datastructures import UploadFile

from app.deps import CurrentUser, SessionDep, SettingsDep
from app.errors import InvalidInput, PayloadTooLarge
from app.norms import service
from app.norms.schemas import NormSetDetail, NormSetPublic, NormsImport, NormsImported
from app.trials.routes import read_limited_form

router = APIRouter(prefix="/api/v1", tags=["norms"])

_IMPORT_BODY: dict[str, Any] = {
    "requestBody": {
        "content": {
            "multipart/form-data": {
                "schema": {
                    "type": "object",
                    "required": ["file", "name"],
                    "properties": {
                        "file": {"type": "string", "format": "binary", "description": "normative JSON"},
                        "name": {"type": "string"},
                        "speed": {"type": "string", "description": "only this speed (default: all)"},
                        "source": {"type": "string"},
                        "licence": {"type": "string"},
                    },
                }
            },
            "application/json": {"schema": NormsImport.model_json_schema()},
        }
    }
}


def _loads(raw: bytes, what: str) -> Any:
    try:
        return json.loads(raw)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InvalidInput(f"{what}: not valid JSON ({exc})") from exc


async def _body(request: Request, limit: int) -> bytes:
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > limit:
            raise PayloadTooLarge(f"the body is larger than the limit of {limit / 1e6:.0f} MB")
        chunks.append(chunk)
    return b"".join(chunks)


def _field(form: Any, name: str) -> str | None:
    value = form.get(name)
    if value is not None and not isinstance(value, str):
        raise InvalidInput(f"{name}: must be a text field")
    return value


@router.post("/norms", status_code=201, response_model=NormsImported, openapi_extra=_IMPORT_BODY)
async def import_norms(
    request: Request, user: CurrentUser, db: SessionDep, settings: SettingsDep
) -> NormsImported:
    """Import a normative file (Plug-in Gait layout, e.g. Schwartz2008.json): one set per walking
    speed (or only `speed`), converted to our units and signs; multipart (`file`, `name`, ...) or
    JSON `{"name", "data", ...}`. 409 if the lab has a set of that name and speed."""
    ctype = request.headers.get("content-type", "")
    limit = settings.upload_limit_bytes
    if ctype.startswith("multipart/form-data"):
        form = await read_limited_form(request, limit)
        upload = form.get("file")
        if not isinstance(upload, UploadFile):
            raise InvalidInput("file: the normative JSON file is required (a file field)")
        fields = {k: _field(form, k) for k in ("name", "speed", "source", "licence")}
        data = _loads(await upload.read(), "file")
    elif ctype.startswith("application/json"):
        try:
            body = NormsImport.model_validate(_loads(await _body(request, limit), "body"))
        except ValidationError as exc:
            parts = [f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors()]
            raise InvalidInput("; ".join(parts)) from exc
        fields = {"name": body.name, "speed": body.speed, "source": body.source, "licence": body.licence}
        data = body.data
    else:
        raise InvalidInput(
            'send the normative file as multipart/form-data (`file`, `name`) or JSON {"name", "data"}'
        )
    rows = await run_in_threadpool(service.import_sets, db, user.lab_id, data, **fields)
    return NormsImported(created=[NormSetPublic.model_validate(r) for r in rows])


@router.get("/norms", response_model=list[NormSetPublic])
def list_norms(user: CurrentUser, db: SessionDep) -> list[NormSetPublic]:
    """The lab's normative sets: imported ones and (once a control session has an analysed trial)
    the lab corridor (`kind: controls`, rebuilt here if the controls changed)."""
    return [NormSetPublic.model_validate(r) for r in service.list_sets(db, user)]


@router.get("/norms/{set_id}", response_model=NormSetDetail)
def read_norms(set_id: int, user: CurrentUser, db: SessionDep) -> NormSetDetail:
    """One set with its corridors (variable, plane 0/1/2 or null for powers, side, mean, sd ...)."""
    row = service.get_set(db, user, set_id)
    return NormSetDetail(
        **NormSetPublic.model_validate(row).model_dump(), corridors=list(row.data.get("corridors", []))
    )


@router.delete("/norms/{set_id}", status_code=204)
def delete_norms(set_id: int, user: CurrentUser, db: SessionDep) -> Response:
    service.delete_set(db, user, set_id)
    return Response(status_code=204)


@router.get("/trials/{trial_id}/corridors")
def trial_corridors(
    trial_id: int, user: CurrentUser, db: SessionDep, norms: str | None = None
) -> dict[str, Any]:
    """`norms` = a set id or `controls`: per side, quantity, joint and plane, the corridor (mean, sd)
    and `fraction_outside`, the share of the trial's mean cycle outside mean ± 1 SD (null if none
    can be judged); curves the set does not cover are absent. `norms` says what was drawn (source,
    licence)."""
    return service.trial_corridors(db, user, trial_id, norms)
