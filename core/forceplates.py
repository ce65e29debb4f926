"""Force plates: analog channels -> ground reaction wrench, centre of pressure, free moment.

Conventions (C3D user guide, as ezc3d and BTK implement them):

- Plate axes from CORNERS (numbered per the spec): x = c1 - c2, y = c1 - c4, z = x × y (for the
  plates of common labs this z points into the floor). The surface centre C is the corners' mean.
- ORIGIN: if its z > 0 the whole vector is negated ("sign rule"); the result o is used as
  M_C = M_O + F × o, the moment about the surface centre from the one about the sensor origin.
- Types: 1 (Fx, Fy, Fz, COPx, COPy, Tz), 2 (Fx, Fy, Fz, Mx, My, Mz), 3 (Kistler: fx12, fx34,
  fy14, fy23, fz1..fz4 with ORIGIN = (a, b, az0)), 4 (type 2 channels times the 6×6 CAL_MATRIX).
- The channels give the load on the body: in the lab, the loaded vertical force is positive.
- COP on the surface: p = (-M_Cy / Fz, M_Cx / Fz, 0) in plate axes; free moment T = M_C + F × p
  (along the plate normal). Both only where the lab vertical force exceeds the threshold; below it
  force and free moment are 0 and the COP NaN.
- Point rate: the channels' wrench (F, M_C) is low-pass filtered at the analog rate with
  ``core.filtering.lowpass`` and sampled at each point frame's first analog sample; COP and free
  moment are computed from the filtered values.

Foot assignment (``assign_plates``) and per-foot loads (``foot_wrenches``) are below; see
docs/c3d-reading.md for the rules.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from core.errors import NoForcePlatesError, ParameterError, UnsupportedPlateError
from core.filtering import FilterSpec, lowpass
from core.trial import ForcePlate, Side, Trial, Wrench

SUPPORTED_TYPES = (1, 2, 3, 4)
CHANNELS_PER_TYPE = {1: 6, 2: 6, 3: 8, 4: 6}

_FORCE_UNITS = {"n": 1.0, "newton": 1.0, "newtons": 1.0, "kn": 1000.0}
_MOMENT_UNITS = {
    "nmm": 1e-3, "n.mm": 1e-3, "n-mm": 1e-3, "n*mm": 1e-3, "n mm": 1e-3, "nmillimeter": 1e-3,
    "nm": 1.0, "n.m": 1.0, "n-m": 1.0, "n*m": 1.0, "n m": 1.0, "nmeter": 1.0,
}  # fmt: skip
_LENGTH_UNITS = {"mm": 1e-3, "m": 1.0, "cm": 1e-2}


# --------------------------------------------------------------------------- plate maths


def plate_axes(corners: np.ndarray) -> np.ndarray:
    """(3, 3) plate axes as columns (x, y, z) from corners ``(4, 3)`` (any length unit)."""
    c = np.asarray(corners, dtype=float)
    x = c[0] - c[1]
    y = c[0] - c[3]
    z = np.cross(x, y)
    nx, nz = np.linalg.norm(x), np.linalg.norm(z)
    if not (np.isfinite(nx) and np.isfinite(nz)) or nx == 0 or nz == 0:
        raise UnsupportedPlateError("FORCE_PLATFORM:CORNERS are degenerate (the corners do not span a plane)")
    y = np.cross(z, x)
    return np.column_stack([x / nx, y / np.linalg.norm(y), z / nz])


def origin_sign_rule(origin: np.ndarray) -> np.ndarray:
    """(3,) ORIGIN as stored -> as used: negated when its z is positive (ezc3d/BTK rule)."""
    o = np.asarray(origin, dtype=float).copy()
    return -o if o[2] > 0 else o


def channel_scale(unit: str, *, kind: Literal["force", "moment", "length"]) -> float:
    """Factor from a channel's ANALOG:UNITS string to N, N·m or m.

    Force channels labelled in volts (or unlabelled) are assumed to be scaled to N already
    (GaitMotion's type-3 plates: SCALE turns V into N); moments likewise N·mm, lengths mm,
    the C3D defaults for plates in a mm lab.
    """
    u = unit.strip().lower().replace("·", ".")
    table = {"force": _FORCE_UNITS, "moment": _MOMENT_UNITS, "length": _LENGTH_UNITS}[kind]
    if u in table:
        return table[u]
    return {"force": 1.0, "moment": 1e-3, "length": 1e-3}[kind]


def channels_to_si(
    values: np.ndarray,
    units: tuple[str, ...] | list[str],
    plate_type: int,
    cal_matrix: np.ndarray | None = None,
) -> np.ndarray:
    """(n, k) plate channels in their ANALOG:UNITS -> N, N·m (types 2-4) or m (type-1 COP).

    Type 4: the 6×6 CAL_MATRIX is applied first (wrench = CAL @ channels, as ezc3d and BTK do),
    to the channels as scaled in the file; its output carries the channels' units (N, N·mm).
    """
    v = np.asarray(values, dtype=float)
    if plate_type == 4:
        if cal_matrix is None or not np.any(cal_matrix):
            raise UnsupportedPlateError("type-4 force plate without a (non-zero) FORCE_PLATFORM:CAL_MATRIX")
        v = v[:, 0:6] @ np.asarray(cal_matrix, dtype=float).T
    kinds: list[Literal["force", "moment", "length"]]
    if plate_type == 1:
        kinds = ["force", "force", "force", "length", "length", "moment"]
    elif plate_type in (2, 4):
        kinds = ["force", "force", "force", "moment", "moment", "moment"]
    else:
        kinds = ["force"] * 8
    scale = np.array([channel_scale(u, kind=k) for u, k in zip(units, kinds, strict=True)])
    return v * scale


def local_wrench(ch: np.ndarray, *, plate_type: int, origin_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Force ``(n, 3)`` N and moment about the surface centre ``(n, 3)`` N·m, in plate axes.

    ch: ``(n, k)`` channels in SI, calibrated (see :func:`channels_to_si`). origin_m: ``(3,)`` m
    after the sign rule.
    """
    o = np.asarray(origin_m, dtype=float)
    if plate_type == 1:
        f = ch[:, 0:3]
        p = np.column_stack([ch[:, 3], ch[:, 4], np.zeros(len(ch))])
        t = np.column_stack([np.zeros(len(ch)), np.zeros(len(ch)), ch[:, 5]])
        return f, np.cross(p, f) + t
    if plate_type == 3:
        fx12, fx34, fy14, fy23, fz1, fz2, fz3, fz4 = ch.T
        a, b, az0 = o
        f = np.column_stack([fx12 + fx34, fy14 + fy23, fz1 + fz2 + fz3 + fz4])
        m = np.column_stack(
            [
                b * (fz1 + fz2 - fz3 - fz4),
                a * (fz2 + fz3 - fz1 - fz4),
                b * (fx34 - fx12) + a * (fy14 - fy23),
            ]
        )
        return f, m + np.cross(f, np.array([0.0, 0.0, az0]))
    if plate_type in (2, 4):
        f = ch[:, 0:3]
        return f, ch[:, 3:6] + np.cross(f, o)
    raise UnsupportedPlateError(f"force plate type {plate_type} is not supported (types 1-4 are)")


def lab_wrench(
    f_local: np.ndarray,
    m_local: np.ndarray,
    *,
    axes: np.ndarray,
    centre_m: np.ndarray,
    threshold_n: float,
    also_loaded: np.ndarray | None = None,
) -> Wrench:
    """Wrench in the lab from plate-axes force/moment about the surface centre.

    axes: (3, 3) plate axes in the lab (columns); centre_m: (3,) m; threshold_n: vertical force (N)
    above which COP and free moment are defined (lab z is vertical). also_loaded: (n,) bool that
    must hold as well (the unfiltered force above the threshold at that instant).
    """
    f = f_local @ axes.T
    loaded = f[:, 2] > threshold_n
    if also_loaded is not None:
        loaded &= also_loaded
    fz_loc = np.where(loaded, f_local[:, 2], 1.0)
    p_loc = np.column_stack([-m_local[:, 1] / fz_loc, m_local[:, 0] / fz_loc, np.zeros(len(f))])
    t_loc = m_local + np.cross(f_local, p_loc)
    t_loc[:, 0:2] = 0.0  # exactly zero by construction; drop rounding residue
    cop = p_loc @ axes.T + centre_m
    free = t_loc @ axes.T
    cop[~loaded] = np.nan
    f = np.where(loaded[:, None], f, 0.0)
    free[~loaded] = 0.0
    return Wrench(force=f, cop=cop, free_moment=free, loaded=loaded)


def plate_wrenches(
    channels: np.ndarray,
    *,
    units: tuple[str, ...] | list[str],
    plate_type: int,
    corners_m: np.ndarray,
    origin: np.ndarray,
    cal_matrix: np.ndarray | None = None,
    zero_frames: tuple[int, int] | None = None,
    samples_per_frame: int,
    n_frames: int,
    analog_rate_hz: float,
    threshold_n: float = 20.0,
    spec: FilterSpec | None = None,
) -> tuple[Wrench, Wrench]:
    """One plate's wrench per analog sample and per point frame, in the frame of ``corners_m``.

    channels: ``(n_frames * samples_per_frame, k)`` the plate's channels, scaled as in the file,
    in ``units`` (ANALOG:UNITS per channel). corners_m: ``(4, 3)`` m. origin: ``(3,)`` m as
    stored (the sign rule is applied here). zero_frames: FORCE_PLATFORM:ZERO, 1-based inclusive
    point frames whose mean is removed from every channel (None or an empty range: no removal).
    spec: the low-pass filter applied before sampling at the point rate (None: ``FilterSpec()``).
    Returns ``(at_analog, at_points)``.
    """
    if threshold_n < 0 or not np.isfinite(threshold_n):
        raise ParameterError("cop_threshold_n", f"must be a finite force >= 0 N, got {threshold_n!r}")
    ch = channels_to_si(channels, units, plate_type, cal_matrix)
    if zero_frames is not None:
        first, last = zero_frames
        last = min(last, n_frames)
        if 1 <= first <= last:
            window = ch[(first - 1) * samples_per_frame : last * samples_per_frame]
            if plate_type == 1:
                window = window.copy()
                window[:, 3:5] = 0.0  # COP channels are positions, not offsets
            ch = ch - window.mean(axis=0)
    o = origin_sign_rule(origin)
    axes = plate_axes(corners_m)
    centre = np.asarray(corners_m, dtype=float).mean(axis=0)
    f_loc, m_loc = local_wrench(ch, plate_type=plate_type, origin_m=o)
    at_analog = lab_wrench(f_loc, m_loc, axes=axes, centre_m=centre, threshold_n=threshold_n)

    idx = np.arange(n_frames) * samples_per_frame
    both = filtered_windows(np.hstack([f_loc, m_loc]), at_analog.loaded, analog_rate_hz, spec or FilterSpec())
    f_pt, m_pt = both[idx, 0:3], both[idx, 3:6]
    # A frame counts as loaded only if the unfiltered force at that instant is above the threshold
    # too: the low-pass spreads the force onto frames before touch-down, where M/F is meaningless.
    at_points = lab_wrench(
        f_pt, m_pt, axes=axes, centre_m=centre, threshold_n=threshold_n, also_loaded=at_analog.loaded[idx]
    )
    return at_analog, at_points


FILTER_PAD_S = 0.5  # unloaded signal kept on each side of a contact when filtering


def filtered_windows(x: np.ndarray, loaded: np.ndarray, rate_hz: float, spec: FilterSpec) -> np.ndarray:
    """Low-pass ``x`` (n, k) only around the loaded runs (padded by ``FILTER_PAD_S``); raw elsewhere.

    Equivalent to filtering the whole record where it matters (loaded samples): the filter's impulse
    response at gait cutoffs has decayed long before the pad ends (tests check < 0.01 N), and the
    point-rate wrench is zero wherever the unfiltered force is below the threshold anyway.
    """
    out = x.copy()
    pad = int(round(FILTER_PAD_S * rate_hz))
    n = len(x)
    windows: list[list[int]] = []
    for a, b in _segments(loaded):
        lo, hi = max(0, a - pad), min(n, b + pad)
        if windows and lo <= windows[-1][1]:
            windows[-1][1] = hi
        else:
            windows.append([lo, hi])
    for lo, hi in windows:
        out[lo:hi] = lowpass(x[lo:hi], rate_hz, spec)
    return out


def push_direction(
    channels: np.ndarray,
    *,
    units: tuple[str, ...] | list[str],
    plate_type: int,
    corners: np.ndarray,
    origin: np.ndarray,
    cal_matrix: np.ndarray | None = None,
) -> tuple[np.ndarray, float]:
    """Unit direction ``(3,)`` (corners' frame) of the plate's loaded force, and its peak (N).

    The mean direction over the samples whose force is above half its peak; used to find the
    file's vertical. Peak 0 (and a zero vector) for an unloaded plate.
    """
    ch = channels_to_si(channels, units, plate_type, cal_matrix)
    o = origin_sign_rule(origin)
    f_loc, _ = local_wrench(ch, plate_type=plate_type, origin_m=o)
    f = f_loc @ plate_axes(corners).T
    norm = np.linalg.norm(f, axis=1)
    finite = np.isfinite(norm)
    if not finite.any():
        return np.zeros(3), 0.0
    peak = float(np.max(norm[finite]))
    if peak <= 0:
        return np.zeros(3), 0.0
    sel = finite & (norm > 0.5 * peak)
    d = f[sel].sum(axis=0)
    return d / np.linalg.norm(d), peak


# --------------------------------------------------------------------------- assignment

Assigned = Literal["left", "right", "unusable"]

# Foot landmarks per side, most specific first; matched case-insensitively, ignoring spaces/underscores.
_FOOT_NAMES: dict[str, dict[str, tuple[str, ...]]] = {
    "heel": {
        "left": ("LHEE", "LHEEL", "L_FCC", "LCAL", "l heel"),
        "right": ("RHEE", "RHEEL", "R_FCC", "RCAL", "r heel"),
    },
    "toe": {
        "left": ("LTOE", "L_FM2", "L_FM1", "L_FM5", "LMT2", "LMT1", "LMT5", "LMET", "l met", "l toe", "LFOO"),
        "right": (
            "RTOE",
            "R_FM2",
            "R_FM1",
            "R_FM5",
            "RMT2",
            "RMT1",
            "RMT5",
            "RMET",
            "r met",
            "r toe",
            "RFOO",
        ),
    },
    "ankle": {
        "left": ("LANK", "L_FAL", "LLMAL", "LMAL", "l mall", "l ankle", "LTIO"),
        "right": ("RANK", "R_FAL", "RLMAL", "RMAL", "r mall", "r ankle", "RTIO"),
    },
}

SHARED_MIN_FRAMES = 3  # frames the other foot stands (low) inside the outline to call the plate shared
FOOT_COP_MAX_M = 0.12  # the owner's heel-toe line must pass this close to the COP (median)
OFF_PLATE_MARGIN_M = 0.04  # heel/toe marker (low) this far outside the outline while loaded: partly off
LOW_M = 0.02  # a landmark within this of its own lowest level (5th percentile) ...
GROUND_SPEED_M_S = 0.5  # ... and slower than this horizontally is on the ground


def _norm(label: str) -> str:
    return label.replace(" ", "").replace("_", "").upper()


def default_foot_markers(trial: Trial) -> dict[str, list[str]]:
    """Per side the labels found (markers or segment points) for heel, toe, ankle, in that order."""
    have = {_norm(lbl): lbl for lbl in trial.markers.labels}
    have.update({_norm(k): k for k in trial.segment_points if _norm(k) not in have})
    out: dict[str, list[str]] = {}
    for side in ("left", "right"):
        found: list[str] = []
        for role in ("heel", "toe", "ankle"):
            for cand in _FOOT_NAMES[role][side]:
                if _norm(cand) in have:
                    found.append(have[_norm(cand)])
                    break
        out[side] = found
    return out


def _point(trial: Trial, label: str) -> np.ndarray:
    if trial.markers.has(label):
        return trial.markers.get(label)
    if label in trial.segment_points:
        return trial.segment_points[label]
    raise ParameterError("foot_markers", f"no marker or segment point named {label!r}")


@dataclass(frozen=True)
class PlateAssignment:
    """Which foot stood on each plate (1-based plate index -> "left" | "right" | "unusable").

    reasons: per plate, why (e.g. "left foot alone, 1 contact", "touched by both feet").
    involved: per plate, the feet found on it while loaded (also for unusable plates).
    overridden: plates whose side came from the manual override.
    """

    sides: dict[int, str]
    reasons: dict[int, str]
    involved: dict[int, tuple[str, ...]] = field(default_factory=dict)
    overridden: tuple[int, ...] = ()

    def plates_for(self, side: str) -> list[int]:
        return sorted(i for i, s in self.sides.items() if s == side)


def _segments(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open [start, stop) runs of True in a 1-D bool array."""
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    d = np.diff(m)
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True))


def _dist_to_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n,) horizontal distance from points p to segments a-b, all (n, 2); NaN propagates."""
    ab = b - a
    denom = np.einsum("ij,ij->i", ab, ab)
    t = np.where(denom > 0, np.einsum("ij,ij->i", p - a, ab) / np.where(denom > 0, denom, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def _inside(plate: ForcePlate, xy: np.ndarray, margin: float) -> np.ndarray:
    """(n,) True where points xy (n, 2) lie inside the plate outline grown by ``margin`` (m)."""
    lo = plate.corners[:, :2].min(axis=0) - margin
    hi = plate.corners[:, :2].max(axis=0) + margin
    return np.all((xy >= lo) & (xy <= hi), axis=1)


def assign_plates(
    trial: Trial,
    *,
    foot_markers: dict[str, list[str]] | None = None,
    override: dict[int, str] | None = None,
) -> PlateAssignment:
    """Assign each plate to the foot that stood on it alone, or mark it unusable with a reason.

    Per contact (run of point frames with the plate loaded) the owner is the foot whose heel-toe
    line passes nearest the COP (median over the contact, within ``FOOT_COP_MAX_M``). Unusable:
    the other foot is over the plate with the COP nearer to it on >= ``SHARED_MIN_FRAMES`` frames
    ("touched by both feet"); a heel/toe marker of the owner lies outside the outline by more than
    ``OFF_PLATE_MARGIN_M`` while loaded ("partly off"); contacts by different feet; no foot near
    the COP. Never-loaded plates are unusable ("not loaded"). ``override`` (plate -> side or
    "unusable") wins. foot_markers: per side labels (heel first, toe second, ankle third); default
    from common names (Plug-in Gait, Qualisys/ISB, BTS).
    """
    if not trial.plates:
        raise NoForcePlatesError("the trial has no force plates: kinetics need at least one")
    indices = {p.index for p in trial.plates}
    override = dict(override or {})
    for k, v in override.items():
        if k not in indices:
            raise ParameterError("override", f"no force plate {k} (plates: {sorted(indices)})")
        if v not in ("left", "right", "unusable"):
            raise ParameterError("override", f"plate {k}: {v!r} is not left, right or unusable")
    markers = foot_markers if foot_markers is not None else default_foot_markers(trial)
    feet: dict[str, np.ndarray] = {}  # side -> (n, k, 3) landmark trajectories
    for side in ("left", "right"):
        labels = list(markers.get(side, []))
        if labels:
            feet[side] = np.stack([_point(trial, lbl) for lbl in labels], axis=1)

    sides: dict[int, str] = {}
    reasons: dict[int, str] = {}
    involved: dict[int, tuple[str, ...]] = {}
    low = {side: _grounded(pts, trial.rate_hz) for side, pts in feet.items()}
    for plate in trial.plates:
        side, reason, inv = _assign_one(plate, feet, low)
        sides[plate.index], reasons[plate.index], involved[plate.index] = side, reason, inv
    for k, v in override.items():
        sides[k] = v
        reasons[k] = f"manual override ({v}); automatic: {reasons[k]}"
    return PlateAssignment(
        sides=sides, reasons=reasons, involved=involved, overridden=tuple(sorted(override))
    )


def _grounded(pts: np.ndarray, rate_hz: float) -> np.ndarray:
    """(n, k) True where a landmark is on the ground: within ``LOW_M`` of its own lowest level
    (5th percentile) and moving slower than ``GROUND_SPEED_M_S`` horizontally (a swinging toe
    passes low but fast)."""
    z = pts[:, :, 2]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        ground = np.nanpercentile(z, 5, axis=0)
    if pts.shape[0] > 1:
        speed = np.linalg.norm(np.gradient(pts[:, :, :2], axis=0), axis=2) * rate_hz
    else:
        speed = np.zeros(z.shape)
    return np.isfinite(z) & (z < ground + LOW_M) & (speed < GROUND_SPEED_M_S)


def _assign_one(
    plate: ForcePlate, feet: dict[str, np.ndarray], low: dict[str, np.ndarray]
) -> tuple[str, str, tuple[str, ...]]:
    w = plate.at_points
    contacts = [(a, b) for a, b in _segments(w.loaded) if b - a >= 2]
    if not contacts:
        return "unusable", "not loaded", ()
    if not feet:
        return "unusable", "no foot markers to tell which foot stood on it", ("left", "right")
    owners: list[str] = []
    involved: set[str] = set()
    problems: list[str] = []
    for a, b in contacts:
        cop = w.cop[a:b, :2]
        dist: dict[str, np.ndarray] = {}
        on: dict[str, int] = {}
        for side, pts in feet.items():
            seg = pts[a:b, :, :2]
            heel, toe = seg[:, 0], seg[:, 1] if seg.shape[1] > 1 else seg[:, 0]
            dist[side] = _dist_to_segment(cop, heel, toe)
            inside = np.zeros(b - a, dtype=bool)
            for k in range(pts.shape[1]):
                inside |= low[side][a:b, k] & _inside(plate, pts[a:b, k, :2], 0.0)
            on[side] = int(inside.sum())
        med = {s: float(np.nanmedian(d)) if np.isfinite(d).any() else np.inf for s, d in dist.items()}
        owner = min(med, key=lambda s: med[s])
        if not np.isfinite(med[owner]) or med[owner] > FOOT_COP_MAX_M:
            problems.append(f"no foot near the centre of pressure (frames {a}-{b - 1})")
            involved.update(s for s in feet if on[s] > 0)
            continue
        owners.append(owner)
        involved.add(owner)
        for other in feet:
            if other != owner and on[other] >= SHARED_MIN_FRAMES:
                problems.append(f"touched by both feet (frames {a}-{b - 1})")
                involved.add(other)
        pts = feet[owner][a:b, : min(2, feet[owner].shape[1]), :]
        for k in range(pts.shape[1]):
            sel = low[owner][a:b, k]
            if (~_inside(plate, pts[sel, k, :2], OFF_PLATE_MARGIN_M)).any():
                problems.append(f"{owner} foot partly off the plate (frames {a}-{b - 1})")
                break
    if len(set(owners)) > 1:
        problems.append("contacts by different feet")
    if problems:
        return "unusable", "; ".join(dict.fromkeys(problems)), tuple(sorted(involved))
    n = len(contacts)
    return owners[0], f"{owners[0]} foot alone, {n} contact{'s' if n > 1 else ''}", (owners[0],)


# --------------------------------------------------------------------------- per-foot loads


@dataclass(frozen=True)
class FootLoad:
    """Ground reaction on one foot at the point rate, lab frame.

    force: (n, 3) N; cop: (n, 3) m (NaN where not on a plate); free_moment: (n, 3) N·m about the
    vertical through the COP; on_plate: (n,) bool, on an assigned plate and loaded; invalid: (n,)
    bool, the foot is on a plate that is shared/unusable or partly off it (its load is unknown).
    """

    force: np.ndarray
    cop: np.ndarray
    free_moment: np.ndarray
    on_plate: np.ndarray
    invalid: np.ndarray


def foot_wrenches(trial: Trial, assignment: PlateAssignment) -> dict[Side, FootLoad]:
    """Sum, per foot and frame, the plates assigned to it; COP of the sum on the plates' plane.

    Two plates under one foot at the same frame combine as one wrench: total force, moment about
    the lab origin, then the COP at the force-weighted plate height.
    """
    if not trial.plates:
        raise NoForcePlatesError("the trial has no force plates: kinetics need at least one")
    n = trial.n_frames
    by_index = {p.index: p for p in trial.plates}
    out: dict[Side, FootLoad] = {}
    side: Side
    for side in ("left", "right"):
        f = np.zeros((n, 3))
        m0 = np.zeros((n, 3))
        hz = np.zeros(n)
        on = np.zeros(n, dtype=bool)
        invalid = np.zeros(n, dtype=bool)
        for idx, s in assignment.sides.items():
            w = by_index[idx].at_points
            if s == side:
                cop = np.where(w.loaded[:, None], w.cop, 0.0)
                f += w.force
                m0 += np.cross(cop, w.force) + w.free_moment
                hz += cop[:, 2] * w.force[:, 2]
                on |= w.loaded
            elif s == "unusable" and side in assignment.involved.get(idx, ("left", "right")):
                invalid |= w.loaded
        count = np.zeros(n, dtype=int)
        single_cop = np.full((n, 3), np.nan)
        single_free = np.zeros((n, 3))
        for idx, s in assignment.sides.items():
            w = by_index[idx].at_points
            if s == side:
                count += w.loaded
                single_cop[w.loaded] = w.cop[w.loaded]
                single_free[w.loaded] = w.free_moment[w.loaded]
        fz = np.where(on, f[:, 2], 1.0)
        h = hz / fz
        px = (h * f[:, 0] - m0[:, 1]) / fz
        py = (m0[:, 0] + h * f[:, 1]) / fz
        cop = np.column_stack([px, py, h])
        tz = m0[:, 2] - (px * f[:, 1] - py * f[:, 0])
        free = np.column_stack([np.zeros(n), np.zeros(n), np.where(on, tz, 0.0)])
        one = count == 1  # one plate under the foot: its own COP and free moment, exactly
        cop[one] = single_cop[one]
        free[one] = single_free[one]
        cop[~on] = np.nan
        out[side] = FootLoad(force=f, cop=cop, free_moment=free, on_plate=on, invalid=invalid)
    return out
