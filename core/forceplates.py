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
- Point rate: the channels' wrench (F, M_C) goes through an anti-alias FIR to each point frame's
  first analog sample, then ``core.filtering.lowpass`` at the point rate (the markers' filter);
  COP and free moment are computed from the filtered values (:func:`to_point_rate`).

Foot assignment (``assign_plates``) and per-foot loads (``foot_wrenches``) are below; see
docs/c3d-reading.md for the rules.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Literal

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy.signal import firwin, kaiserord, resample_poly

from core.errors import NoForcePlatesError, ParameterError, UnsupportedPlateError
from core.filtering import FilterSpec, lowpass
from core.frames import cross, median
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
    x = (c[0] - c[1]).tolist()
    y0 = (c[0] - c[3]).tolist()
    z = _cross3(x, y0)
    nx, nz = math.hypot(*x), math.hypot(*z)
    if not (math.isfinite(nx) and math.isfinite(nz)) or nx == 0 or nz == 0:
        raise UnsupportedPlateError("FORCE_PLATFORM:CORNERS are degenerate (the corners do not span a plane)")
    y = _cross3(z, x)
    ny = math.hypot(*y)
    return np.array([[x[i] / nx, y[i] / ny, z[i] / nz] for i in range(3)])


def _cross3(a: list[float], b: list[float]) -> list[float]:
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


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
    Returns a new array (``values`` is not modified).
    """
    v = np.array(values, dtype=float)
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
    v *= scale
    return v


def _skew(v: np.ndarray) -> np.ndarray:
    """(3, 3) S with ``f @ S == np.cross(f, v)`` for rows f."""
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def local_wrench(
    ch: np.ndarray, *, plate_type: int, origin_m: np.ndarray, overwrite: bool = False
) -> np.ndarray:
    """``(n, 6)``: force N (columns 0-2) and moment about the surface centre N·m (3-5), plate axes.

    ch: ``(n, k)`` channels in SI, calibrated (see :func:`channels_to_si`); not modified unless
    ``overwrite`` (then types 2 and 4 reuse its memory). origin_m: ``(3,)`` m after the sign rule.
    """
    o = np.asarray(origin_m, dtype=float)
    if overwrite and plate_type in (2, 4) and ch.shape[1] == 6 and ch.dtype == np.float64:
        ch[:, 3:6] += ch[:, 0:3] @ _skew(o)
        return ch
    out = np.empty((len(ch), 6))
    if plate_type == 1:
        out[:, 0:3] = ch[:, 0:3]
        p = np.column_stack([ch[:, 3], ch[:, 4], np.zeros(len(ch))])
        out[:, 3:6] = cross(p, ch[:, 0:3])
        out[:, 5] += ch[:, 5]
        return out
    if plate_type == 3:
        fx12, fx34, fy14, fy23, fz1, fz2, fz3, fz4 = ch.T
        a, b, az0 = o
        out[:, 0], out[:, 1], out[:, 2] = fx12 + fx34, fy14 + fy23, fz1 + fz2 + fz3 + fz4
        out[:, 3] = b * (fz1 + fz2 - fz3 - fz4)
        out[:, 4] = a * (fz2 + fz3 - fz1 - fz4)
        out[:, 5] = b * (fx34 - fx12) + a * (fy14 - fy23)
        out[:, 3:6] += out[:, 0:3] @ _skew(np.array([0.0, 0.0, az0]))
        return out
    if plate_type in (2, 4):
        out[:] = ch[:, 0:6]
        out[:, 3:6] += out[:, 0:3] @ _skew(o)
        return out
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
    px = -m_local[:, 1] / fz_loc
    py = m_local[:, 0] / fz_loc
    tz = np.where(loaded, m_local[:, 2] + f_local[:, 0] * py - f_local[:, 1] * px, 0.0)
    cop = np.multiply.outer(px, axes[:, 0]) + np.multiply.outer(py, axes[:, 1]) + centre_m
    cop[~loaded] = np.nan
    free = np.multiply.outer(tz, axes[:, 2])  # free moment along the plate normal, zero where unloaded
    f[~loaded] = 0.0
    return Wrench(force=f, cop=cop, free_moment=free, loaded=loaded)


def plate_local_wrench(
    channels: np.ndarray,
    *,
    units: tuple[str, ...] | list[str],
    plate_type: int,
    origin: np.ndarray,
    cal_matrix: np.ndarray | None = None,
    zero_frames: tuple[int, int] | None = None,
    samples_per_frame: int,
    n_frames: int,
) -> np.ndarray:
    """One plate's ``(n, 6)`` force N and moment about the surface centre N·m, plate axes.

    channels: ``(n_frames * samples_per_frame, k)`` the plate's channels, scaled as in the file,
    in ``units`` (ANALOG:UNITS per channel). origin: ``(3,)`` m as stored (the sign rule is applied
    here). zero_frames: FORCE_PLATFORM:ZERO, 1-based inclusive point frames whose mean is removed
    from every channel (None or an empty range: no removal). Independent of the lab frame.
    """
    window = None
    if zero_frames is not None:
        first, last = zero_frames[0], min(zero_frames[1], n_frames)
        if 1 <= first <= last:
            window = slice((first - 1) * samples_per_frame, last * samples_per_frame)
    origin_m = origin_sign_rule(origin)
    raw = np.asarray(channels, dtype=float)
    if plate_type != 1 and raw.ndim == 2 and np.isfinite(raw).all():
        # Types 2-4 are linear in the channels: one (k, 6) map (the rows: the wrench of a unit
        # channel), and the baseline of the result is the result of the baseline.
        unit = channels_to_si(np.eye(raw.shape[1]), units, plate_type, cal_matrix)
        out = raw @ local_wrench(unit, plate_type=plate_type, origin_m=origin_m, overwrite=True)
        if window is not None:
            out -= out[window].mean(axis=0)
        return out
    ch = channels_to_si(raw, units, plate_type, cal_matrix)
    if window is not None:
        baseline = ch[window].mean(axis=0)
        if plate_type == 1:
            baseline[3:5] = 0.0  # COP channels are positions, not offsets
        ch -= baseline
    return local_wrench(ch, plate_type=plate_type, origin_m=origin_m, overwrite=True)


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

    :func:`plate_local_wrench` (same arguments) then :func:`plates_at_points`. corners_m:
    ``(4, 3)`` m. Returns ``(at_analog, at_points)``.
    """
    fm = plate_local_wrench(
        channels, units=units, plate_type=plate_type, origin=origin, cal_matrix=cal_matrix,
        zero_frames=zero_frames, samples_per_frame=samples_per_frame, n_frames=n_frames,
    )  # fmt: skip
    at_points = plates_at_points(
        [fm], corners_m=[corners_m], samples_per_frame=samples_per_frame, n_frames=n_frames,
        analog_rate_hz=analog_rate_hz, threshold_n=threshold_n, spec=spec,
    )[0]  # fmt: skip
    axes, centre = plate_axes(corners_m), np.asarray(corners_m, dtype=float).mean(axis=0)
    return lab_wrench(fm[:, 0:3], fm[:, 3:6], axes=axes, centre_m=centre, threshold_n=threshold_n), at_points


def plates_at_points(
    local: list[np.ndarray],
    *,
    corners_m: list[np.ndarray],
    samples_per_frame: int,
    n_frames: int,
    analog_rate_hz: float,
    threshold_n: float = 20.0,
    spec: FilterSpec | None = None,
) -> list[Wrench]:
    """Per plate the lab wrench at the point rate from its local force and moment.

    local: per plate ``(n_frames * samples_per_frame, 6)`` N, N·m in plate axes
    (:func:`plate_local_wrench`). corners_m: per plate ``(4, 3)`` m in the lab. threshold_n:
    vertical force (N) above which a plate is loaded. spec: the kinematics filter, applied at the
    point rate (None: ``FilterSpec()``); the loaded plates are filtered together (the filter works
    per channel, so this equals one call per plate). A frame is loaded where the filtered and the
    unfiltered vertical force (at its first analog sample) are above the threshold: the low-pass
    spreads force onto frames before touch-down, where M/F is meaningless. A plate never loaded at
    the analog rate is so at every frame.
    """
    if threshold_n < 0 or not np.isfinite(threshold_n):
        raise ParameterError("cop_threshold_n", f"must be a finite force >= 0 N, got {threshold_n!r}")
    spec = spec or FilterSpec()
    point_rate = analog_rate_hz / samples_per_frame
    geometry = [(plate_axes(c), np.asarray(c, dtype=float).mean(axis=0)) for c in corners_m]
    idx = np.arange(n_frames) * samples_per_frame
    raw_loaded = [(fm[:, 0:3] @ axes[2]) > threshold_n for fm, (axes, _) in zip(local, geometry, strict=True)]
    used = [k for k, on in enumerate(raw_loaded) if on.any()]
    if not used:
        return [_unloaded(n_frames) for _ in local]
    # one pass over every used plate's channels (the filters work per column)
    stacked = local[used[0]] if len(used) == 1 else np.hstack([local[k] for k in used])
    both = to_point_rate(stacked, samples_per_frame, point_rate, spec)[:n_frames]
    loaded: dict[int, Wrench] = {}
    for j, k in enumerate(used):
        axes, centre = geometry[k]
        pt = both[:, 6 * j : 6 * j + 6]
        loaded[k] = lab_wrench(
            pt[:, 0:3], pt[:, 3:6], axes=axes, centre_m=centre, threshold_n=threshold_n,
            also_loaded=raw_loaded[k][idx],
        )  # fmt: skip
    return [loaded[k] if k in loaded else _unloaded(n_frames) for k in range(len(local))]


def _unloaded(n: int) -> Wrench:
    return Wrench(
        force=np.zeros((n, 3)), cop=np.full((n, 3), np.nan), free_moment=np.zeros((n, 3)),
        loaded=np.zeros(n, dtype=bool),
    )  # fmt: skip


ANTIALIAS_ATTENUATION_DB = 80.0  # what may fold into the kept band is attenuated at least this much


@lru_cache(maxsize=64)
def antialias_taps(samples_per_frame: int, point_rate_hz: float, passband_hz: float) -> np.ndarray:
    """Linear-phase FIR (odd length, unit DC gain) for decimating by ``samples_per_frame``.

    Flat (ripple < 1e-4) up to ``passband_hz``, at least ``ANTIALIAS_ATTENUATION_DB`` down from
    ``point_rate_hz - passband_hz`` on: the frequencies that would fold into the passband. Kaiser
    window design (``scipy.signal.kaiserord`` / ``firwin``) at the analog rate.
    """
    rate = samples_per_frame * point_rate_hz
    width = max(point_rate_hz - 2.0 * passband_hz, 0.1 * point_rate_hz)
    numtaps, beta = kaiserord(ANTIALIAS_ATTENUATION_DB, width / (0.5 * rate))
    numtaps += 1 - numtaps % 2
    cutoff = passband_hz + 0.5 * width
    taps = np.asarray(firwin(numtaps, cutoff, window=("kaiser", beta), fs=rate))
    taps.flags.writeable = False  # shared by the cache
    return taps


def to_point_rate(
    x: np.ndarray, samples_per_frame: int, point_rate_hz: float, spec: FilterSpec
) -> np.ndarray:
    """Analog samples ``(n_frames * samples_per_frame, k)`` -> ``(n_frames, k)`` at the point rate.

    Two stages: :func:`decimate_to_frames` (anti-alias FIR, zero phase, so sample
    ``i * samples_per_frame`` becomes frame ``i``), then ``core.filtering.lowpass`` at the POINT
    rate with ``spec``, the very filter the markers get, so kinetics and kinematics see one
    transfer function. ``"none"``: each frame's first analog sample, unfiltered (what Plug-in Gait
    reports; no protection against aliasing: the caller asked for no filter).
    """
    y = decimate_to_frames(x, samples_per_frame, point_rate_hz, spec)
    return y if spec.method == "none" else lowpass(y, point_rate_hz, spec)


def decimate_to_frames(
    x: np.ndarray, samples_per_frame: int, point_rate_hz: float, spec: FilterSpec
) -> np.ndarray:
    """Anti-alias FIR (:func:`antialias_taps`) evaluated at each frame's first analog sample.

    x: ``(n_frames * samples_per_frame, k)``; returns ``(n_frames, k)``. Flat to twice the
    cutoff of ``spec`` (at most 0.4 x the point rate), so the kinematics filter that follows
    decides the response; frequencies that would fold below that are 80 dB down. ``"none"``: the
    first analog sample of each frame as it is.
    """
    if samples_per_frame <= 1 or spec.method == "none":
        return np.asarray(x[::samples_per_frame], dtype=float)
    passband = min(2.0 * spec.cutoff_hz, 0.4 * point_rate_hz)
    h = antialias_taps(samples_per_frame, point_rate_hz, passband)
    a = np.asarray(x, dtype=float)
    if a.ndim != 2 or a.shape[0] < 2:
        return np.asarray(resample_poly(a, 1, samples_per_frame, axis=0, window=h, padtype="line"))
    return _fir_at_frames(a, h, samples_per_frame)


def _fir_at_frames(x: np.ndarray, h: np.ndarray, step: int) -> np.ndarray:
    """``(ceil(m / step), k)``: the zero-phase FIR h (odd length) at samples 0, step, 2 step, ... of
    x ``(m, k)``, m >= 2, x extended beyond its ends along the line through its first and last
    samples: ``resample_poly(x, 1, step, axis=0, window=h, padtype="line")`` to rounding (its
    polyphase filter computes every output; here one product of the strided windows with h)."""
    m = x.shape[0]
    half = (h.size - 1) // 2
    n_out = -(-m // step)
    k = np.arange(1.0, half + 1.0)[:, None]
    slope = (x[-1] - x[0]) / (m - 1)
    padded = np.concatenate([x[0] - k[::-1] * slope, x, x[-1] + k * slope])
    windows = sliding_window_view(padded, h.size, axis=0)[: (n_out - 1) * step + 1 : step]  # (n_out, k, h)
    return np.asarray(windows @ h)


def push_direction(f_local: np.ndarray, *, corners: np.ndarray) -> tuple[np.ndarray, float]:
    """Unit direction ``(3,)`` (corners' frame) of the plate's loaded force, and its peak (N).

    f_local: ``(n, 3)`` N in plate axes (:func:`plate_local_wrench`); corners: ``(4, 3)`` any
    length unit. The mean direction over the samples whose force is above half its peak; used to
    find the file's vertical. Peak 0 (and a zero vector) for an unloaded plate.
    """
    f = f_local @ plate_axes(corners).T
    norm = np.sqrt(np.einsum("ij,ij->i", f, f))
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
    found = _foot_labels(trial.markers.labels, tuple(trial.segment_points))
    return {side: list(labels) for side, labels in found.items()}


@lru_cache(maxsize=32)
def _foot_labels(markers: tuple[str, ...], segment_points: tuple[str, ...]) -> dict[str, tuple[str, ...]]:
    have = {_norm(lbl): lbl for lbl in markers}
    have.update({_norm(k): k for k in segment_points if _norm(k) not in have})
    out: dict[str, tuple[str, ...]] = {}
    for side in ("left", "right"):
        found: list[str] = []
        for role in ("heel", "toe", "ankle"):
            for cand in _FOOT_NAMES[role][side]:
                if _norm(cand) in have:
                    found.append(have[_norm(cand)])
                    break
        out[side] = tuple(found)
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
    m = np.zeros(mask.size + 2, dtype=np.int8)
    m[1:-1] = mask
    edges = np.flatnonzero(m[1:] != m[:-1]).tolist()  # starts and stops alternate
    return list(zip(edges[0::2], edges[1::2], strict=True))


def _dist_to_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n,) horizontal distance from points p to segments a-b, all (n, 2); NaN propagates."""
    ab, ap = b - a, p - a
    denom = np.einsum("ij,ij->i", ab, ab)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.einsum("ij,ij->i", ap, ab) / denom
    t[~(denom > 0)] = 0.0  # heel on toe: the distance to that point
    np.clip(t, 0.0, 1.0, out=t)
    ap -= t[:, None] * ab
    return np.sqrt(np.einsum("ij,ij->i", ap, ap))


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
    # every side's landmarks in one (n, k_left + k_right, 3) stack; feet[side] are views of it
    spans: dict[str, slice] = {}
    labels: list[str] = []
    for side in ("left", "right"):
        mine = list(markers.get(side, []))
        if mine:
            spans[side] = slice(len(labels), len(labels) + len(mine))
            labels.extend(mine)
    pts = np.stack([_point(trial, lbl) for lbl in labels], axis=1) if labels else None
    feet = {side: pts[:, span] for side, span in spans.items()} if pts is not None else {}
    contacts = {p.index: [(a, b) for a, b in _segments(p.at_points.loaded) if b - a >= 2]
                for p in trial.plates}
    low: dict[str, np.ndarray] = {}
    if pts is not None and any(contacts.values()):  # the ground test only where a contact reads it
        grounded = _grounded(pts, trial.rate_hz)
        low = {side: grounded[:, span] for side, span in spans.items()}

    sides: dict[int, str] = {}
    reasons: dict[int, str] = {}
    involved: dict[int, tuple[str, ...]] = {}
    for plate in trial.plates:
        side, reason, inv = _assign_one(plate, contacts[plate.index], feet, low)
        sides[plate.index], reasons[plate.index], involved[plate.index] = side, reason, inv
    for k, v in override.items():
        sides[k] = v
        reasons[k] = f"manual override ({v}); automatic: {reasons[k]}"
    return PlateAssignment(
        sides=sides, reasons=reasons, involved=involved, overridden=tuple(sorted(override))
    )


def _percentile(v: np.ndarray, q: float) -> np.ndarray | float:
    """``np.nanpercentile(v, q, axis=0)`` (linear interpolation) of the finite values, by one
    partition; NaN where a column has none. v: ``(n,)`` (returns a float) or ``(n, k)`` (``(k,)``)."""
    a = np.asarray(v, dtype=float).reshape(v.shape[0], math.prod(v.shape[1:]))
    finite = np.isfinite(a)
    a = np.where(finite, a, np.nan)  # NaN sorts last, so the finite values come first
    count = np.count_nonzero(finite, axis=0)
    pos = q / 100.0 * (count - 1)
    i = pos.astype(np.intp)  # truncation (pos >= 0 wherever a column has a value)
    j = np.minimum(i + 1, count - 1)
    ok = count > 0
    i, j = np.where(ok, i, 0), np.where(ok, j, 0)
    if a.shape[0]:
        a.partition(np.unique(np.concatenate([i, j])), axis=0)
        cols = np.arange(a.shape[1])
        lo, hi = a[i, cols], a[j, cols]
        out = np.where(ok, lo + (pos - i) * (hi - lo), np.nan)
    else:
        out = np.full(a.shape[1], np.nan)
    return out.reshape(v.shape[1:]) if v.ndim > 1 else float(out[0])


def _median_finite(d: np.ndarray) -> float:
    """``np.nanmedian`` of a 1-D array, inf when no value is finite."""
    v = d[np.isfinite(d)]
    return median(v) if v.size else np.inf


def _grounded(pts: np.ndarray, rate_hz: float) -> np.ndarray:
    """(n, k) True where a landmark is on the ground: within ``LOW_M`` of its own lowest level
    (5th percentile) and moving slower than ``GROUND_SPEED_M_S`` horizontally (a swinging toe
    passes low but fast)."""
    z = pts[:, :, 2]
    finite = np.isfinite(z)
    ground = _percentile(z, 5.0)
    if pts.shape[0] > 1:
        xy = pts[:, :, :2]
        step = np.empty_like(xy)  # np.gradient's values: central inside, one-sided at the ends
        np.subtract(xy[2:], xy[:-2], out=step[1:-1])
        step[1:-1] /= 2.0
        step[0], step[-1] = xy[1] - xy[0], xy[-1] - xy[-2]
        speed = np.sqrt(np.einsum("nkc,nkc->nk", step, step)) * rate_hz
    else:
        speed = np.zeros(z.shape)
    with np.errstate(invalid="ignore"):
        return finite & (z < ground + LOW_M) & (speed < GROUND_SPEED_M_S)


def _assign_one(
    plate: ForcePlate,
    contacts: list[tuple[int, int]],
    feet: dict[str, np.ndarray],
    low: dict[str, np.ndarray],
) -> tuple[str, str, tuple[str, ...]]:
    """One plate's side, reason and involved feet from its contacts ([start, stop) point frames,
    at least 2 long), the feet's landmarks (n, k, 3) and their grounded flags (n, k)."""
    w = plate.at_points
    if not contacts:
        return "unusable", "not loaded", ()
    if not feet:
        return "unusable", "no foot markers to tell which foot stood on it", ("left", "right")
    owners: list[str] = []
    involved: set[str] = set()
    problems: list[str] = []
    # outline tests on the contact frames only (nothing else reads them)
    lo = plate.corners[:, :2].min(axis=0)
    hi = plate.corners[:, :2].max(axis=0)
    margin = OFF_PLATE_MARGIN_M
    for a, b in contacts:
        cop = w.cop[a:b, :2]
        dist: dict[str, np.ndarray] = {}
        on: dict[str, int] = {}
        off: dict[str, bool] = {}
        for side, pts in feet.items():
            seg = pts[a:b, :, :2]
            heel, toe = seg[:, 0], seg[:, 1] if seg.shape[1] > 1 else seg[:, 0]
            dist[side] = _dist_to_segment(cop, heel, toe)
            grounded = low[side][a:b]
            # frames with a grounded landmark inside the outline; the heel or toe grounded but off
            # the outline grown by the margin
            on[side] = int((grounded & ((seg >= lo) & (seg <= hi)).all(axis=-1)).any(axis=1).sum())
            heel_toe = seg[:, :2]
            off[side] = bool((grounded[:, :2] & ~((heel_toe >= lo - margin) & (heel_toe <= hi + margin))
                              .all(axis=-1)).any())
        med = {s: _median_finite(d) for s, d in dist.items()}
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
        if off[owner]:
            problems.append(f"{owner} foot partly off the plate (frames {a}-{b - 1})")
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
        on = np.zeros(n, dtype=bool)
        invalid = np.zeros(n, dtype=bool)
        count = np.zeros(n, dtype=int)
        cop = np.full((n, 3), np.nan)  # where one plate is loaded: its own COP and free moment, exactly
        free = np.zeros((n, 3))
        mine: list[Wrench] = []
        for idx, s in assignment.sides.items():
            w = by_index[idx].at_points
            if s == side:
                mine.append(w)
                f += w.force
                on |= w.loaded
                count += w.loaded
                cop[w.loaded] = w.cop[w.loaded]
                free[w.loaded] = w.free_moment[w.loaded]
            elif s == "unusable" and side in assignment.involved.get(idx, ("left", "right")):
                invalid |= w.loaded
        many = count > 1
        if many.any():  # frames with several loaded plates under the foot: the COP of their sum
            fm = f[many]
            m0 = np.zeros((len(fm), 3))
            hz = np.zeros(len(fm))
            for w in mine:
                force = w.force[many]
                c = np.where(w.loaded[many, None], w.cop[many], 0.0)
                m0 += cross(c, force)
                m0 += w.free_moment[many]
                hz += c[:, 2] * force[:, 2]
            fz = fm[:, 2]
            h = hz / fz
            px = (h * fm[:, 0] - m0[:, 1]) / fz
            py = (m0[:, 0] + h * fm[:, 1]) / fz
            cop[many] = np.column_stack([px, py, h])
            free[many] = 0.0
            free[many, 2] = m0[:, 2] - (px * fm[:, 1] - py * fm[:, 0])
        out[side] = FootLoad(force=f, cop=cop, free_moment=free, on_plate=on, invalid=invalid)
    return out
