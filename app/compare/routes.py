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
    alpha: float = 0.05,
    norms: str | None = None,
) -> dict[str, Any]:
    """Two trials (`trial_a`, `trial_b`) or two sessions (`session_a`, `session_b`): mean ± SD cycle
    curves (0..100 % of the gait cycle, 101 points) per side, joint and plane, b - a, and `spm`:
    the two-sample SPM{t} clusters (start %, end %, p, sign +1 where b > a) at `alpha`, or
    `test: null` with the `reason` (e.g. too few cycles). `quantity`: moments_nm_per_kg (default),
    angles_deg or powers_w_per_kg. `norms` (a set id or `controls`) adds each curve's `corridor`."""
    return service.compare(
        db,
        user,
        trial_a=trial_a,
        trial_b=trial_b,
        session_a=session_a,
        session_b=session_b,
        quantity=quantity,
        alpha=alpha,
        norms_ref=norms,
    )


@router.get("/sessions/{session_id}/asymmetry")
def asymmetry(
    session_id: int,
    user: CurrentUser,
    db: SessionDep,
    quantity: str = "moments_nm_per_kg",
    alpha: float = 0.05,
    norms: str | None = None,
) -> dict[str, Any]:
    """Left vs right over all cycles of the session's analysed walking trials: mean ± SD per side,
    left - right, the symmetry index (%) and two-sample SPM{t} clusters (sign +1: left > right)."""
    return service.asymmetry(db, user, session_id, quantity=quantity, alpha=alpha, norms_ref=norms)
