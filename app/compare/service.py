"""Compare two trials or two sessions: mean cycle curves side by side and their difference.

A session pools the gait cycles of all its analysed walking trials. Moments and powers use only
cycles whose every frame had a valid moment; angles use every cycle. difference = b - a.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
from sqlalchemy.orm import Session

from app.errors import InvalidInput, NotReady
from app.models import User
from app.results import codec
from app.results import repository as results_repo
from app.sessions import service as sessions
from app.trials import service as trials

QUANTITIES = {
    "moments_nm_per_kg": ("sagittal", "frontal", "transverse"),
    "angles_deg": ("flexion", "adduction", "rotation"),
    "powers_w_per_kg": ("total",),
}
JOINTS = ("hip", "knee", "ankle")
SIDES = ("left", "right")


def _docs_for_trial(db: Session, user: User, trial_id: int) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    trial = trials.get(db, user, trial_id)
    doc = _doc(db, user, trial.id)
    if doc is None:
        raise NotReady(f"trial {trial.id} has no result yet")
    return {"kind": "trial", "id": trial.id, "label": trial.original_name}, [doc]


def _doc(db: Session, user: User, trial_id: int) -> dict[str, Any] | None:
    result = results_repo.latest_for_trial(db, user.lab_id, trial_id, with_json=True)
    return None if result is None else codec.decode_json(result.result_gz)


def _docs_for_session(
    db: Session, user: User, session_id: int
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    visit = sessions.get(db, user, session_id)
    docs = [
        d
        for t in trials.list_for_session(db, user, visit.id)
        if t.kind == "walking"
        for d in [_doc(db, user, t.id)]
        if d is not None
    ]
    if not docs:
        raise NotReady(f"session {visit.id} has no analysed trial yet")
    return {"kind": "session", "id": visit.id, "label": visit.label, "n_trials": len(docs)}, docs


def _as_array(rows: Any, n_planes: int) -> np.ndarray:
    a = np.array(
        [[np.nan if v is None else v for v in (r if isinstance(r, list) else [r])] for r in rows], float
    )
    return a.reshape(len(rows), n_planes)


def _pool(docs: list[dict[str, Any]], quantity: str, side: str, joint: str) -> np.ndarray:
    """(n_cycles, 101, n_planes)"""
    n_planes = len(QUANTITIES[quantity])
    curves = []
    for doc in docs:
        for cycle in doc["sides"].get(side, {}).get("cycles", []):
            if quantity != "angles_deg" and not cycle.get("valid", False):
                continue
            rows = cycle.get(quantity, {}).get(joint)
            if rows:
                curves.append(_as_array(rows, n_planes))
    return np.stack(curves) if curves else np.zeros((0, 101, n_planes))


def _stats(curves: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if curves.shape[0] == 0:
        nan = np.full(curves.shape[1:], np.nan)
        return nan, nan
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns stay NaN (-> null)
        mean = np.nanmean(curves, axis=0)
        sd = np.nanstd(curves, axis=0, ddof=1) if curves.shape[0] > 1 else np.zeros_like(mean)
    return mean, sd


def _list(a: np.ndarray) -> list[float | None]:
    return [None if not np.isfinite(v) else round(float(v), 6) for v in a]


def _foot_off(docs: list[dict[str, Any]], side: str) -> float | None:
    vals = [
        c["foot_off_pct"]
        for d in docs
        for c in d["sides"].get(side, {}).get("cycles", [])
        if c.get("foot_off_pct") is not None
    ]
    return float(np.mean(vals)) if vals else None


def compare(
    db: Session,
    user: User,
    *,
    trial_a: int | None,
    trial_b: int | None,
    session_a: int | None,
    session_b: int | None,
    quantity: str,
) -> dict[str, Any]:
    if quantity not in QUANTITIES:
        raise InvalidInput(f"quantity: expected one of {', '.join(QUANTITIES)}")
    if trial_a is not None and trial_b is not None and session_a is None and session_b is None:
        (ref_a, docs_a), (ref_b, docs_b) = (
            _docs_for_trial(db, user, trial_a),
            _docs_for_trial(db, user, trial_b),
        )
    elif session_a is not None and session_b is not None and trial_a is None and trial_b is None:
        (ref_a, docs_a), (ref_b, docs_b) = (
            _docs_for_session(db, user, session_a),
            _docs_for_session(db, user, session_b),
        )
    else:
        raise InvalidInput("give either trial_a and trial_b, or session_a and session_b")
    planes = QUANTITIES[quantity]
    sides: dict[str, Any] = {}
    n_cycles: dict[str, dict[str, int]] = {"a": {}, "b": {}}
    for side in SIDES:
        sides[side] = {}
        for joint in JOINTS:
            ca, cb = _pool(docs_a, quantity, side, joint), _pool(docs_b, quantity, side, joint)
            n_cycles["a"][side], n_cycles["b"][side] = int(ca.shape[0]), int(cb.shape[0])
            (ma, sa), (mb, sb) = _stats(ca), _stats(cb)
            sides[side][joint] = {
                plane: {
                    "a_mean": _list(ma[:, k]),
                    "a_sd": _list(sa[:, k]),
                    "b_mean": _list(mb[:, k]),
                    "b_sd": _list(sb[:, k]),
                    "difference": _list(mb[:, k] - ma[:, k]),
                }
                for k, plane in enumerate(planes)
            }
    return {
        "quantity": quantity,
        "planes": list(planes),
        "cycle_pct": list(range(101)),
        "a": {**ref_a, "n_cycles": n_cycles["a"], "foot_off_pct": {s: _foot_off(docs_a, s) for s in SIDES}},
        "b": {**ref_b, "n_cycles": n_cycles["b"], "foot_off_pct": {s: _foot_off(docs_b, s) for s in SIDES}},
        "difference": "b - a",
        "sides": sides,
    }
