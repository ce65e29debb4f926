"""/api/v1/sessions/{id}/trials (upload, list) and /api/v1/trials/{id}."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse, Response
from starlette.datastructures import FormData, UploadFile
from starlette.formparsers import MultiPartException

from app.deps import CurrentUser, SessionDep, SettingsDep
from app.errors import InvalidInput, PayloadTooLarge
from app.subjects.schemas import Deleted
from app.trials import service
from app.trials.schemas import C3DSummary, JobRef, TrialPublic, TrialUploaded
from app.trials.summary import trial_summary

router = APIRouter(prefix="/api/v1", tags=["trials"])

_MULTIPART_SCHEMA: dict[str, Any] = {
    "requestBody": {
        "required": True,
        "content": {
            "multipart/form-data": {
                "schema": {
                    "type": "object",
                    "required": ["file"],
                    "properties": {
                        "file": {
                            "type": "string",
                            "format": "binary",
                            "description": "the walking trial (C3D)",
                        },
                        "static": {
                            "type": "string",
                            "format": "binary",
                            "description": "optional static standing trial (C3D)",
                        },
                        "plates": {
                            "type": "string",
                            "example": "1=right,2=left",
                            "description": "plate assignment override: INDEX=left|right|unusable",
                        },
                        "label_map": {
                            "type": "string",
                            "example": '{"L_IAS": "LASI"}',
                            "description": "JSON object: marker label in the file -> gaitid name",
                        },
                        "kind": {"type": "string", "enum": ["walking", "static"], "default": "walking"},
                    },
                }
            }
        },
    }
}


async def read_limited_form(request: Request, limit_bytes: int) -> FormData:
    """Parse a multipart body, refusing (413) as soon as more than ``limit_bytes`` arrived."""
    declared = request.headers.get("content-length")
    too_large = PayloadTooLarge(
        f"the upload is larger than the limit of {limit_bytes / 1e6:.0f} MB (GAITID_UPLOAD_LIMIT_BYTES)"
    )
    if declared and declared.isdigit() and int(declared) > limit_bytes:
        raise too_large
    received = 0
    receive = request.receive

    async def limited_receive() -> Any:
        nonlocal received
        message = await receive()
        if message.get("type") == "http.request":
            received += len(message.get("body", b""))
            if received > limit_bytes:
                raise too_large
        return message

    if not request.headers.get("content-type", "").startswith("multipart/form-data"):
        raise InvalidInput("send the trial as multipart/form-data with a `file` field")
    try:
        return await Request(request.scope, limited_receive).form(max_files=3, max_fields=20)
    except MultiPartException as exc:
        raise InvalidInput(f"multipart body: {exc.message}") from exc


async def _file(form: FormData, name: str, *, required: bool) -> service.UploadedFile | None:
    value = form.get(name)
    if value is None or (isinstance(value, str) and not value):
        if required:
            raise InvalidInput(f"{name}: a C3D file is required")
        return None
    if not isinstance(value, UploadFile):
        raise InvalidInput(f"{name}: must be a file, not a text field")
    return service.UploadedFile(name=value.filename or f"{name}.c3d", data=await value.read())


def _text(form: FormData, name: str) -> str | None:
    value = form.get(name)
    if value is None:
        return None
    if not isinstance(value, str):
        raise InvalidInput(f"{name}: must be a text field")
    return value


def trial_public(trial: Any, job: Any) -> TrialPublic:
    out = TrialPublic.model_validate(trial)
    if job is not None:
        out.job = JobRef(
            id=job.id, status=job.status, error_code=job.error_code, error_message=job.error_message
        )
    return out


@router.post(
    "/sessions/{session_id}/trials",
    status_code=202,
    response_model=TrialUploaded,
    openapi_extra=_MULTIPART_SCHEMA,
)
async def upload_trial(
    session_id: int, request: Request, user: CurrentUser, db: SessionDep, settings: SettingsDep
) -> Response:
    """Upload a C3D: validated now (422 names the problem), analysed by a job (202 + job_id)."""
    form = await read_limited_form(request, settings.upload_limit_bytes)
    main = await _file(form, "file", required=True)
    static = await _file(form, "static", required=False)
    assert main is not None
    kind = _text(form, "kind") or "walking"
    outcome = await run_in_threadpool(
        service.upload,
        db,
        user,
        settings,
        request.app.state.queue,
        session_id=session_id,
        file=main,
        static=static,
        plates=_text(form, "plates"),
        label_map=_text(form, "label_map"),
        kind=kind,
    )
    body = TrialUploaded(
        trial_id=outcome.trial.id,
        job_id=outcome.job.id if outcome.job else None,
        static_trial_id=outcome.static.id if outcome.static else None,
        summary=outcome.trial.summary,
    )
    return JSONResponse(status_code=202 if outcome.job else 201, content=body.model_dump(mode="json"))


@router.post("/inspect", response_model=C3DSummary)
async def inspect_c3d(request: Request, user: CurrentUser, settings: SettingsDep) -> C3DSummary:
    """Read a C3D without storing it: rates, frames, markers, plates, events, subject fields (to pre-fill
    a form)."""
    form = await read_limited_form(request, settings.upload_limit_bytes)
    upload = await _file(form, "file", required=True)
    assert upload is not None
    trial = await run_in_threadpool(service.read_trial, upload.data)
    return C3DSummary(summary=trial_summary(trial))


@router.get("/sessions/{session_id}/trials", response_model=list[TrialPublic])
def list_trials(session_id: int, user: CurrentUser, db: SessionDep) -> list[TrialPublic]:
    return [
        trial_public(t, service.latest_job(db, user, t))
        for t in service.list_for_session(db, user, session_id)
    ]


@router.get("/trials/{trial_id}", response_model=TrialPublic)
def read_trial(trial_id: int, user: CurrentUser, db: SessionDep) -> TrialPublic:
    trial = service.get(db, user, trial_id)
    return trial_public(trial, service.latest_job(db, user, trial))


@router.get(
    "/trials/{trial_id}/file",
    response_class=Response,
    responses={200: {"content": {"application/octet-stream": {}}}},
)
def download_trial(trial_id: int, user: CurrentUser, db: SessionDep) -> Response:
    """The C3D as uploaded."""
    trial = service.get(db, user, trial_id, with_data=True)
    return Response(
        trial.data,
        media_type="application/octet-stream",
        headers={"Content-Disposition": f'attachment; filename="trial-{trial.id}.c3d"'},
    )


@router.delete("/trials/{trial_id}", response_model=Deleted)
def delete_trial(trial_id: int, user: CurrentUser, db: SessionDep) -> Deleted:
    """Delete the trial with its results, variants and jobs; returns the counts."""
    return Deleted(deleted=service.delete(db, user, trial_id))
