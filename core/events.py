"""Gait events: the file's own, from the force plates, and from kinematics (Zeni 2008); merged.

- file: ``Trial.events`` (EVENT group, read by ``core.io.c3d``).
- plate: per plate assigned to a foot, the analog-rate vertical force crossing ``threshold_n``
  upwards (foot strike) and downwards (foot off); contacts shorter than ``MIN_CONTACT_S`` are
  ignored, and no event is made where the plate is already loaded at the first / still loaded at
  the last sample.
- kinematics (Zeni et al. 2008, Gait & Posture 27:710): along the walking direction (+X lab),
  foot strike = local maximum of heel minus pelvis centre, foot off = local minimum of toe minus
  pelvis centre; peaks at least ``MIN_STEP_S`` apart and ``MIN_PROMINENCE_M`` prominent.

Merging: events of the same side and kind closer than ``merge_window_s`` describe one contact;
one is kept, by source priority plate > file > kinematics (the plate is the measurement the
kinetics use, with the same threshold; the file's events come next; Zeni's estimate last).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.signal import find_peaks

from core.errors import ParameterError
from core.forceplates import PlateAssignment, _segments, default_foot_markers
from core.trial import Event, EventKind, EventSource, Side, Trial

MIN_CONTACT_S = 0.05
MIN_STEP_S = 0.5
MIN_PROMINENCE_M = 0.05
PRIORITY: dict[str, int] = {"plate": 0, "file": 1, "kinematics": 2}

_PELVIS = ("LASI", "RASI", "LPSI", "RPSI", "SACR", "L_IAS", "R_IAS", "L_IPS", "R_IPS", "SACRUM",
           "LASIS", "RASIS", "VSAC")  # fmt: skip


def _norm(label: str) -> str:
    return label.replace(" ", "").replace("_", "").upper()


def plate_events(trial: Trial, assignment: PlateAssignment, *, threshold_n: float = 20.0) -> list[Event]:
    """Foot strike / off from each plate assigned to a foot (analog rate, threshold crossings)."""
    by_index = {p.index: p for p in trial.plates}
    out: list[Event] = []
    if trial.analog is None:
        return out
    rate_a = trial.analog.rate_hz
    t0 = trial.first_frame / trial.rate_hz
    for idx, assigned in assignment.sides.items():
        if idx not in by_index:
            continue
        side: Side
        if assigned == "left":
            side = "left"
        elif assigned == "right":
            side = "right"
        else:
            continue
        plate = by_index[idx]
        loaded = plate.vertical_force_analog > max(threshold_n, plate.threshold_n)
        n = loaded.size
        for a, b in _segments(loaded):
            if (b - a) / rate_a < MIN_CONTACT_S:
                continue
            if a > 0:
                out.append(Event(time_s=t0 + a / rate_a, side=side, kind="foot_strike", source="plate"))
            if b < n:
                out.append(Event(time_s=t0 + b / rate_a, side=side, kind="foot_off", source="plate"))
    return out


@lru_cache(maxsize=32)
def _pelvis_columns(labels: tuple[str, ...]) -> tuple[int, ...]:
    """Columns of the pelvis markers found among ``labels``, in ``_PELVIS`` order."""
    have = {_norm(lbl): i for i, lbl in enumerate(labels)}
    return tuple(have[_norm(p)] for p in _PELVIS if _norm(p) in have)


def _pelvis_centre(trial: Trial) -> np.ndarray | None:
    sel = _pelvis_columns(trial.markers.labels)
    if sel:
        pts = trial.markers.positions[:, list(sel), :]
        ok = np.isfinite(pts).all(axis=2)
        cnt = ok.sum(axis=1)
        total = np.where(ok[:, :, None], pts, 0.0).sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            c = total / cnt[:, None]
        c[cnt < max(1, len(sel) // 2)] = np.nan
        return c
    if "PELO" in trial.segment_points:
        return trial.segment_points["PELO"]
    return None


def _extrema(y: np.ndarray, rate: float, *, maxima: bool) -> list[int]:
    """Frames of local maxima (or minima) of y, searched within each run of finite samples."""
    out: list[int] = []
    finite = np.isfinite(y)
    for a, b in [(0, y.size)] if finite.all() else _segments(finite):
        if b - a < 5 or y[a:b].max() - y[a:b].min() < MIN_PROMINENCE_M:
            continue  # no peak is more prominent than the segment's range
        seg = y[a:b] if maxima else -y[a:b]
        peaks, _ = find_peaks(seg, distance=max(1, int(MIN_STEP_S * rate)), prominence=MIN_PROMINENCE_M)
        out.extend(int(p) + a for p in peaks)
    return out


def kinematic_events(trial: Trial, *, foot_markers: dict[str, list[str]] | None = None) -> list[Event]:
    """Zeni (2008) foot strike / off from heel and toe relative to the pelvis along +X."""
    pelvis = _pelvis_centre(trial)
    if pelvis is None:
        return []
    markers = foot_markers if foot_markers is not None else default_foot_markers(trial)
    out: list[Event] = []
    t = trial.time_s
    side: Side
    for side in ("left", "right"):
        labels = markers.get(side, [])
        if len(labels) < 2:
            continue
        heel, toe = (_get(trial, lbl) for lbl in labels[:2])
        for kind, pts, maxima in (("foot_strike", heel, True), ("foot_off", toe, False)):
            rel = pts[:, 0] - pelvis[:, 0]
            k: EventKind = kind  # type: ignore[assignment]
            for i in _extrema(rel, trial.rate_hz, maxima=maxima):
                out.append(Event(time_s=float(t[i]), side=side, kind=k, source="kinematics"))
    return out


def _get(trial: Trial, label: str) -> np.ndarray:
    if trial.markers.has(label):
        return trial.markers.get(label)
    if label in trial.segment_points:
        return trial.segment_points[label]
    raise ParameterError("foot_markers", f"no marker or segment point named {label!r}")


def merge_events(events: list[Event], *, merge_window_s: float = 0.15) -> tuple[Event, ...]:
    """Sorted events with one per contact: same side and kind within the window, by priority."""
    ranked = sorted(events, key=lambda e: (PRIORITY[e.source], e.time_s))
    kept: list[Event] = []
    times: dict[tuple[str, str], list[float]] = {}  # (side, kind) -> times kept so far
    for e in ranked:
        same = times.setdefault((e.side, e.kind), [])
        if not any(abs(t - e.time_s) < merge_window_s for t in same):
            same.append(e.time_s)
            kept.append(e)
    return tuple(sorted(kept, key=lambda e: (e.time_s, e.side, e.kind)))


def detect_events(
    trial: Trial,
    assignment: PlateAssignment | None,
    *,
    threshold_n: float = 20.0,
    merge_window_s: float = 0.15,
    sources: tuple[EventSource, ...] = ("file", "plate", "kinematics"),
) -> tuple[Event, ...]:
    """File, plate and kinematic events merged and sorted, each with its ``source``.

    assignment: from ``core.forceplates.assign_plates`` (None: no plate events, e.g. no plates).
    threshold_n: vertical force (N) for plate contact; the plate wrench is already zero below the
    read threshold (``read_c3d(cop_threshold_n=...)``), so values below it act as that threshold.
    merge_window_s: events of one side and kind closer than this are one contact (s).
    """
    if not np.isfinite(threshold_n) or threshold_n < 0:
        raise ParameterError("threshold_n", f"must be a finite force >= 0 N, got {threshold_n!r}")
    if not np.isfinite(merge_window_s) or merge_window_s < 0:
        raise ParameterError("merge_window_s", f"must be a finite time >= 0 s, got {merge_window_s!r}")
    found: list[Event] = []
    if "file" in sources:
        found.extend(trial.events)
    if "plate" in sources and assignment is not None and trial.plates:
        found.extend(plate_events(trial, assignment, threshold_n=threshold_n))
    if "kinematics" in sources:
        found.extend(kinematic_events(trial))
    return merge_events(found, merge_window_s=merge_window_s)
