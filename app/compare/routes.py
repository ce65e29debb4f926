"""/api/v1/compare"""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

from app.compare import service
from app.deps import CurrentUser, SessionDep

router = APIRouter(prefix="/api/v1", tags=["compare"])


@router.get("/compare")
def compare(
    user: CurrentUser,
    db: SessionDep,
    trial_a: int | None = None,
    trial_b: int | None = None,
    session_a: int | None = None,
    session_b: int | None = None,
    quantity: str = "moments_nm_per_kg",
) -> dict[str, Any]:
    """Two trials (`trial_a`, `trial_b`) or two sessions (`session_a`, `session_b`): mean ± SD cycle
    curves (0..100 % of the gait cycle, 101 points) per side, joint and plane, and b - a.
    `quantity`: moments_nm_per_kg (default), angles_deg or powers_w_per_kg."""
    return service.compare(
        db,
        user,
        trial_a=trial_a,
        trial_b=trial_b,
        session_a=session_a,
        session_b=session_b,
        quantity=quantity,
    )
