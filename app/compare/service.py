"""Compare two trials or two sessions: mean cycle curves side by side, their difference and the
SPM{t} clusters where they differ; left vs right within one session.

A session pools the gait cycles of all its analysed walking trials. Moments and powers use only
cycles whose every frame had a valid moment; angles use every cycle. difference = b - a.
Statistics (core.stats, docs/statistics.md): two-sample SPM{t} (spm1d ttest2, unequal variances);
t and a cluster's sign are reported for b - a (sign +1 means b > a), like the difference. Cycles
of two sessions (or two trials) are not pairs, so no paired test is offered here.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
from sqlalchemy.orm import Session

from app.errors import InvalidInput, NotReady
from app.models import User
from app.norms import service as norms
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


def _spm(comparison: Any, *, flip: bool = False) -> dict[str, Any]:
    """The test part of a core.stats.Comparison (means and SDs are given beside it). flip: report
    t and the clusters' signs for b - a (core's a is our a: its sign +1 means a > b)."""
    d = comparison.as_dict()
    keep = ("test", "reason", "alpha", "paired", "n_a", "n_b", "dropped_a", "dropped_b", "tested_pct")
    out = {k: d[k] for k in keep}
    sign = -1 if flip else 1
    out.update(
        threshold=d["threshold"],
        fwhm_pct=d["fwhm_pct"],
        clusters=[{**c, "sign": sign * c["sign"]} for c in d["clusters"]],
        notes=d["notes"],
        t=None if d["t"] is None else [None if v is None else sign * v for v in d["t"]],
    )
    return out


def _check(quantity: str, alpha: float) -> None:
    if quantity not in QUANTITIES:
        raise InvalidInput(f"quantity: expected one of {', '.join(QUANTITIES)}")
    if not 0.0 < alpha < 0.5:
        raise InvalidInput("alpha: must be between 0 and 0.5 (e.g. 0.05)")


def compare(
    db: Session,
    user: User,
    *,
    trial_a: int | None,
    trial_b: int | None,
    session_a: int | None,
    session_b: int | None,
    quantity: str,
    alpha: float = 0.05,
    norms_ref: str | None = None,
) -> dict[str, Any]:
    from core.stats import compare_conditions

    _check(quantity, alpha)
    chosen = norms.resolve(db, user, norms_ref)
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
            sides[side][joint] = {}
            for k, plane in enumerate(planes):
                entry: dict[str, Any] = {
                    "a_mean": _list(ma[:, k]),
                    "a_sd": _list(sa[:, k]),
                    "b_mean": _list(mb[:, k]),
                    "b_sd": _list(sb[:, k]),
                    "difference": _list(mb[:, k] - ma[:, k]),
                    "spm": _spm(compare_conditions(ca[:, :, k], cb[:, :, k], alpha=alpha), flip=True),
                }
                if chosen is not None:
                    entry["corridor"] = norms.corridor_for(chosen[1], quantity, joint, k, side)
                sides[side][joint][plane] = entry
    return {
        "quantity": quantity,
        "planes": list(planes),
        "cycle_pct": list(range(101)),
        "statistics": {
            "test": "two-sample SPM{t} (spm1d ttest2, unequal variances), two-tailed, random field "
            "theory threshold over the whole cycle; t and a cluster's sign for b - a (+1: b > a)",
            "alpha": alpha,
            "unit": "every cycle counts as an independent observation (docs/statistics.md)",
        },
        "norms": None if chosen is None else norms.meta(chosen[0]),
        "a": {**ref_a, "n_cycles": n_cycles["a"], "foot_off_pct": {s: _foot_off(docs_a, s) for s in SIDES}},
        "b": {**ref_b, "n_cycles": n_cycles["b"], "foot_off_pct": {s: _foot_off(docs_b, s) for s in SIDES}},
        "difference": "b - a",
        "sides": sides,
    }


def asymmetry(
    db: Session,
    user: User,
    session_id: int,
    *,
    quantity: str,
    alpha: float = 0.05,
    norms_ref: str | None = None,
) -> dict[str, Any]:
    """Left vs right within one session: mean ± SD per side, left - right, Robinson's symmetry index
    and two-sample SPM{t} (core.stats.compare_sides: a cluster's sign +1 means left > right)."""
    from core.stats import compare_sides, symmetry_index

    _check(quantity, alpha)
    chosen = norms.resolve(db, user, norms_ref)
    ref, docs = _docs_for_session(db, user, session_id)
    planes = QUANTITIES[quantity]
    joints: dict[str, Any] = {}
    n_cycles = {}
    for joint in JOINTS:
        cl, cr = _pool(docs, quantity, "left", joint), _pool(docs, quantity, "right", joint)
        n_cycles = {"left": int(cl.shape[0]), "right": int(cr.shape[0])}
        (ml, sl), (mr, sr) = _stats(cl), _stats(cr)
        joints[joint] = {}
        for k, plane in enumerate(planes):
            entry: dict[str, Any] = {
                "left_mean": _list(ml[:, k]),
                "left_sd": _list(sl[:, k]),
                "right_mean": _list(mr[:, k]),
                "right_sd": _list(sr[:, k]),
                "difference": _list(ml[:, k] - mr[:, k]),
                "symmetry_index_pct": _list(symmetry_index(ml[:, k], mr[:, k])),
                "spm": _spm(compare_sides(cl[:, :, k], cr[:, :, k], alpha=alpha)),
            }
            if chosen is not None:
                entry["corridor"] = {
                    side: norms.corridor_for(chosen[1], quantity, joint, k, side) for side in SIDES
                }
            joints[joint][plane] = entry
    return {
        "quantity": quantity,
        "planes": list(planes),
        "cycle_pct": list(range(101)),
        "session": {**ref, "n_cycles": n_cycles, "foot_off_pct": {s: _foot_off(docs, s) for s in SIDES}},
        "difference": "left - right",
        "symmetry_index": "Robinson: 100 (L - R) / |(L + R) / 2|, % (null where |(L + R) / 2| is below 5 % "
        "of the larger range: the variable crosses zero)",
        "statistics": {
            "test": "two-sample SPM{t} (spm1d ttest2, unequal variances), left against right: a "
            "cluster's sign +1 means left > right",
            "alpha": alpha,
        },
        "norms": None if chosen is None else norms.meta(chosen[0]),
        "joints": joints,
    }
