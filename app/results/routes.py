"""/api/v1/trials/{id}/result, exports and what-if variants."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import Response
from sqlalchemy.orm import Session

from app.deps import CurrentUser, SessionDep, SettingsDep
from app.models import User, Variant
from app.results import service
from app.results.schemas import VariantCreate, VariantPublic, VariantQueued
from app.trials.schemas import JobRef

router = APIRouter(prefix="/api/v1", tags=["results"])

_JSON: dict[int | str, dict[str, Any]] = {
    200: {"content": {"application/json": {}}, "description": "gaitid.result/1 (docs/result-schema.md)"}
}


@router.get("/trials/{trial_id}/result", response_class=Response, responses=_JSON)
def read_result(trial_id: int, user: CurrentUser, db: SessionDep) -> Response:
    """The analysis of the trial, schema gaitid.result/1 (the same JSON as `gaitid analyze`).
    409 `not_ready` while its job is queued or running, or with the reason when it failed."""
    return Response(service.trial_result_json_bytes(db, user, trial_id), media_type="application/json")


@router.get(
    "/trials/{trial_id}/exports/{fmt}",
    response_class=Response,
    responses={200: {"content": {"text/csv": {}, "application/octet-stream": {}, "text/plain": {}}}},
)
async def export_result(trial_id: int, fmt: str, user: CurrentUser, db: SessionDep) -> Response:
    """Export: `csv` (per frame), `c3d` (the upload with our angles and moments added as points),
    `mot` (OpenSim angles, deg) or `sto` (OpenSim moments, N·m)."""
    out = await run_in_threadpool(service.export, db, user, trial_id, fmt)
    return Response(
        out.content,
        media_type=out.media_type,
        headers={"Content-Disposition": f'attachment; filename="{out.filename}"'},
    )


def _variant_public(db: Session, user: User, v: Variant) -> VariantPublic:
    job, result = service.variant_state(db, user, v)
    return VariantPublic(
        id=v.id,
        trial_id=v.trial_id,
        label=v.label,
        params=v.params,
        created_at=v.created_at,
        job=JobRef(id=job.id, status=job.status, error_code=job.error_code, error_message=job.error_message)
        if job
        else None,
        result_id=result.id if result else None,
    )


@router.post("/trials/{trial_id}/variants", status_code=202, response_model=VariantQueued)
def create_variant(
    trial_id: int,
    body: VariantCreate,
    request: Request,
    user: CurrentUser,
    db: SessionDep,
    settings: SettingsDep,
) -> VariantQueued:
    """What-if: the same trial with other segment parameters (P.json); reuses the stored kinematics."""
    variant, job = service.create_variant(
        db, user, settings, request.app.state.queue, trial_id, params=body.params, label=body.label
    )
    return VariantQueued(variant_id=variant.id, job_id=job.id)


@router.get("/trials/{trial_id}/variants", response_model=list[VariantPublic])
def list_variants(trial_id: int, user: CurrentUser, db: SessionDep) -> list[VariantPublic]:
    return [_variant_public(db, user, v) for v in service.list_variants(db, user, trial_id)]


@router.get("/variants/{variant_id}", response_model=VariantPublic)
def read_variant(variant_id: int, user: CurrentUser, db: SessionDep) -> VariantPublic:
    return _variant_public(db, user, service.get_variant(db, user, variant_id))


@router.get("/variants/{variant_id}/result", response_class=Response, responses=_JSON)
def read_variant_result(variant_id: int, user: CurrentUser, db: SessionDep) -> Response:
    return Response(service.variant_result_json_bytes(db, user, variant_id), media_type="application/json")
