"""Segment poses from a trial: the file's own segment points, or markers (Plug-in Gait/CGM1).

Every segment frame: x anterior, y LEFT on both sides, z proximal (up); the foot: x heel->toe,
y left, z up. Origins: pelvis at the midpoint of the hip joint centres, thigh at the hip centre,
shank at the knee centre, foot at the ankle centre. Lengths in m. See docs/kinematics.md.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from core.errors import MissingDataError, MissingMarkersError, ParameterError
from core.trial import Subject, Trial

SEGMENTS: tuple[str, ...] = (
    "pelvis", "left_thigh", "left_shank", "left_foot", "right_thigh", "right_shank", "right_foot",
)
Source = Literal["auto", "file", "markers"]


@dataclass(frozen=True)
class Pose:
    """origin: (n, 3) m in the lab; rotation: (n, 3, 3), columns = segment x, y, z axes in the lab."""

    origin: np.ndarray
    rotation: np.ndarray


@dataclass(frozen=True)
class SegmentPoses:
    """Poses of all segments of one trial.

    joint_centres: "left_hip", "left_knee", "left_ankle", "right_..." -> (n, 3) m.
    distal_points: segment -> (n, 3) m (thigh: knee centre, shank: ankle centre, foot: toe point).
    source: "file" | "markers". assumed: name -> value used by default or measured from the markers
    because the subject data lacked it (SI units, rad). valid: (n,) bool, every pose finite.
    tibial_torsion_rad: side -> τ, rad: the ankle's proximal frame is the shank frame turned by
    ``Rot(z, τ)`` (Plug-in Gait's "torsioned tibia", whose y axis passes through the ankle
    marker); the knee uses the shank frame itself. Used by the clinical ankle angles only.
    marker_set: the marker convention the labels were read with (source "markers"): a key of
    core.markersets.MARKER_SETS, "none" (labels taken as CGM names), with "+label_map" when the
    user's label map was applied over it. methods: what was done, in words: "marker_set", and per
    side "{side}_knee" / "{side}_ankle" (joint centre: chord or lateral/medial midpoint),
    "{side}_foot" (PiG foot with static offsets, or anatomical), "hip", virtual markers ("LTOE").
    """

    poses: dict[str, Pose]
    joint_centres: dict[str, np.ndarray]
    distal_points: dict[str, np.ndarray]
    source: str
    assumed: dict[str, float] = field(default_factory=dict)
    valid: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    tibial_torsion_rad: dict[str, float] = field(default_factory=dict)
    marker_set: str | None = None
    methods: dict[str, str] = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return int(self.valid.shape[0])

    def lengths_m(self) -> dict[str, float]:
        """Median segment lengths, m: thigh hip->knee, shank knee->ankle, foot ankle->toe point."""
        out = {}
        for seg, distal in self.distal_points.items():
            d = np.linalg.norm(distal - self.poses[seg].origin, axis=1)
            d = d[np.isfinite(d)]
            if d.size:
                out[seg] = float(np.median(d))
        return out


def orthonormalise(axes: np.ndarray) -> np.ndarray:
    """Nearest proper rotation (the orthogonal polar factor) to each (3, 3) of (n, 3, 3) axes.

    Columns are the (approximate) axes. Frames with non-finite input, or whose input is
    left-handed or degenerate, come back NaN. Computed by Newton's iteration for the polar
    factor (:func:`_polar`), which agrees with the SVD's U·Vᵀ to rounding.
    """
    a = np.asarray(axes, dtype=float)
    n = a.shape[0]
    x = np.ascontiguousarray(a.reshape(n, 9).T)  # (9, n): entry-major, each entry contiguous
    out = np.full((9, n), np.nan)
    with np.errstate(invalid="ignore", over="ignore"):
        det, cof = _det_cof(x)
        good = np.isfinite(x).all(axis=0) & (det > 1e-12 * np.max(np.abs(x), axis=0) ** 3)
    if good.all():
        out = _polar(x, det, cof)
    elif good.any():
        out[:, good] = _polar(x[:, good], det[good], cof[:, good])
    return out.T.reshape(a.shape)


# flat (row-major) 3x3 indices: cof[i, j] = r[i+1, j+1] r[i+2, j+2] - r[i+2, j+1] r[i+1, j+2] (mod 3)
_COF = np.array([[3 * ((i + di) % 3) + (j + dj) % 3 for i in range(3) for j in range(3)]
                 for di, dj in ((1, 1), (2, 2), (2, 1), (1, 2))]).ravel()
_POLAR_STEP_TOL = 1e-8  # a Newton step this small leaves an error ~ step²/2, below rounding
_POLAR_MAX_ITER = 30


def _det_cof(r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Determinants (m,) and cofactor matrices (9, m) of 3x3 matrices r (9, m), entries row-major."""
    t = r[_COF].reshape(4, 9, r.shape[1])
    cof = t[0] * t[1] - t[2] * t[3]
    det = r[0] * cof[0] + r[3] * cof[3] + r[6] * cof[6]
    return det, cof


def _polar(x: np.ndarray, det: np.ndarray, cof: np.ndarray) -> np.ndarray:
    """Orthogonal polar factors (9, m) of 3x3 matrices x (9, m) (entries row-major) with positive
    determinant; det (m,) and cof (9, m) are x's (:func:`_det_cof`).

    Newton's iteration with determinant scaling (Higham 1986): X <- (γX + X⁻ᵀ/γ)/2,
    γ = det(X)^(-1/3), X⁻ᵀ = cof(X)/det(X); quadratic convergence, each frame stops on its own
    once its step is below _POLAR_STEP_TOL (so a frame's result does not depend on the others).
    Frames that do not converge fall back to the SVD.
    """
    r = np.array(x, dtype=float)
    idx = np.arange(r.shape[1])
    cur = x
    for it in range(_POLAR_MAX_ITER):
        if it:
            det, cof = _det_cof(cur)
        g = np.cbrt(det)
        new = 0.5 * (cur / g + cof * (g / det))
        moving = np.max(np.abs(new - cur), axis=0) >= _POLAR_STEP_TOL
        r[:, idx] = new
        if not moving.all():
            idx, new = idx[moving], new[:, moving]
        if not idx.size:
            break
        cur = new
    if idx.size:
        u, _, vt = np.linalg.svd(x[:, idx].T.reshape(-1, 3, 3))
        r[:, idx] = (u @ vt).reshape(-1, 9).T
    return r


def frame_from_z_y(z: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(n, 3, 3) right-handed frame with z exactly along ``z`` and y in the (z, y) plane."""
    ez = _unit(z)
    ex = _unit(cross(y, ez))
    r = np.empty((*ex.shape, 3))
    r[..., 0], r[..., 1], r[..., 2] = ex, cross(ez, ex), ez
    return r


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b of (..., 3) arrays (broadcast): np.cross's values without its axis handling."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def norm(v: np.ndarray) -> np.ndarray:
    """|v| of (..., 3) vectors, shape (..., 1): np.linalg.norm(v, axis=-1, keepdims=True)'s values."""
    x, y, z = v[..., 0:1], v[..., 1:2], v[..., 2:3]
    return np.sqrt(x * x + y * y + z * z)


def nanmedian_columns(x: np.ndarray) -> np.ndarray:
    """np.nanmedian(x, axis=0) of a (n, k) array (same values, NaN for an all-NaN column, no warning)."""
    if x.shape[0] == 0:
        return np.full(x.shape[1], np.nan)
    s = np.sort(x, axis=0)  # NaN sorts last
    count = np.count_nonzero(~np.isnan(x), axis=0)
    cols = np.arange(x.shape[1])
    lo, hi = np.maximum((count - 1) // 2, 0), count // 2
    return np.where(count > 0, (s[lo, cols] + s[hi, cols]) / 2.0, np.nan)


def _unit(v: np.ndarray) -> np.ndarray:
    n = norm(v)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, v / n, np.nan)


# --- source 1: the file's own segment points (Plug-in Gait O, A, L, P) -------------------------

_PIG_SEGMENTS: dict[str, str] = {
    "pelvis": "PEL", "left_thigh": "LFE", "left_shank": "LTI", "left_foot": "LFO",
    "right_thigh": "RFE", "right_shank": "RTI", "right_foot": "RFO",
}


def file_points_missing(trial: Trial) -> dict[str, list[str]]:
    """Segment -> PiG segment point labels absent (or never finite) in the trial."""
    missing: dict[str, list[str]] = {}
    for seg, code in _PIG_SEGMENTS.items():
        need = [code + k for k in "OALP"]
        if seg.endswith("thigh"):
            need.append(code[0] + "FEO")  # the distal end, the knee centre
        if seg.endswith("shank") or seg.endswith("foot"):
            need.append(code[0] + ("FEO" if seg.endswith("shank") else "TIO"))  # our origin
        gone = [lab for lab in need if lab not in trial.segment_points
                or not _any_finite(trial.segment_points[lab])]
        if gone:
            missing[seg] = gone
    return missing


def _any_finite(x: np.ndarray) -> bool:
    """np.isfinite(x).any() of a (n, 3) series; a finite first frame answers without numpy."""
    if x.size and all(math.isfinite(v) for v in x[0].tolist()):
        return True
    return bool(np.isfinite(x).any())


def poses_from_file(trial: Trial) -> SegmentPoses:
    """Segment poses from Plug-in Gait's stored points (PELO/PELA/PELL/PELP, LFEO.., LTIO.., LFOO..).

    PiG axes x = (A-O)/s, y = (L-O)/s, z = (P-O)/s; pelvis, femur and tibia map 1:1 onto ours.
    PiG's foot has x dorsal, y left, z toe->heel: ours is x = -z_PiG, y = y_PiG, z = x_PiG, and
    Origins: pelvis PELO; thigh the hip centre FEP; shank the knee centre FEO (PiG's TIO is the
    ankle); foot the ankle centre TIO (PiG's FOO is a toe point).
    """
    missing = file_points_missing(trial)
    if missing:
        raise MissingMarkersError(missing)
    return _poses_from_file(trial)


def _poses_from_file(trial: Trial) -> SegmentPoses:
    """:func:`poses_from_file` once the points are known to be present."""
    sp = trial.segment_points
    n = np.shape(sp["PELO"])[0]
    axes = np.empty((len(_PIG_SEGMENTS), n, 3, 3))
    origins = {}
    for k, (seg, code) in enumerate(_PIG_SEGMENTS.items()):
        o = sp[code + "O"]
        for j, point in enumerate("PLA" if seg.endswith("foot") else "ALP"):
            axes[k, :, :, j] = sp[code + point] - o
        if seg.endswith("foot"):
            axes[k, :, :, 0] *= -1.0  # our x = -z_PiG, y = y_PiG, z = x_PiG
        # our origins: thigh at the hip centre (FEP), shank at the knee (FEO), foot at the ankle (TIO)
        origin_label = {"FE": "FEP", "TI": "FEO", "FO": "TIO"}.get(code[1:])
        origins[seg] = np.array(sp[code[0] + origin_label] if origin_label else o, dtype=float)
    rotations = orthonormalise(axes.reshape(-1, 3, 3)).reshape(axes.shape)  # one call for every segment
    poses = {seg: Pose(origin=origins[seg], rotation=rotations[k]) for k, seg in enumerate(_PIG_SEGMENTS)}
    centres = {}
    distal = {}
    for side, s in (("left", "L"), ("right", "R")):
        centres[f"{side}_hip"] = np.array(sp[s + "FEP"], dtype=float)
        centres[f"{side}_knee"] = np.array(sp[s + "FEO"], dtype=float)
        centres[f"{side}_ankle"] = np.array(sp[s + "TIO"], dtype=float)
        distal[f"{side}_thigh"] = centres[f"{side}_knee"]
        distal[f"{side}_shank"] = centres[f"{side}_ankle"]
        distal[f"{side}_foot"] = np.array(sp[s + "FOO"], dtype=float)
    torsion = {}
    for side, s in (("left", "L"), ("right", "R")):
        if trial.markers.has(s + "ANK"):
            torsion[side] = ankle_axis_torsion(poses[f"{side}_shank"], trial.markers.get(s + "ANK"), side)
    valid = np.isfinite(rotations).all(axis=(0, 2, 3))
    valid &= np.isfinite(np.stack(list(origins.values()))).all(axis=(0, 2))
    return SegmentPoses(poses, centres, distal, "file", {}, valid, torsion)


def ankle_axis_torsion(shank: Pose, ankle_marker: np.ndarray, side: str) -> float:
    """τ, rad, that turns the shank frame about its z so its y axis points at the ankle marker.

    ankle_marker: (n, 3) m. Left: the marker is on +y (lateral), right: on -y. Median over
    frames; 0 if the marker is never seen.
    """
    local = np.einsum("nji,nj->ni", shank.rotation, ankle_marker - shank.origin)
    a, b = local[:, 0], local[:, 1]
    tau = np.arctan2(-a, b) if side == "left" else np.arctan2(a, -b)
    tau = tau[np.isfinite(tau)]
    return median(tau) if tau.size else 0.0


def median(x: np.ndarray) -> float:
    """np.median of a 1-D array without NaN (one sort; the same value: the middle element, or
    the mean of the two middle ones)."""
    s = np.sort(x)
    return float((s[(s.size - 1) // 2] + s[s.size // 2]) / 2.0)


# --- entry point --------------------------------------------------------------------------------


def segment_poses(
    trial: Trial,
    *,
    source: Source = "auto",
    label_map: Mapping[str, str] | None = None,
    static: Trial | None = None,
    subject: Subject | None = None,
    marker_set: str = "auto",
) -> SegmentPoses:
    """Segment poses of every segment in SEGMENTS.

    source: "file" (the file's PiG segment points), "markers" (PiG/CGM1 lower body from the
    markers, see core.markersets), or "auto" (file if all its segment points are present, else
    markers). label_map: lab label -> CGM label (e.g. {"L_IAS": "LASI"}), applied over the
    built-in marker set ``marker_set`` ("auto": detected from the labels, see
    core.markersets.MARKER_SETS; "none": labels are CGM names already). static: a static
    trial of the same subject for the foot offsets. subject: anthropometrics overriding
    ``trial.subject`` field by field (fields left None fall back to the trial's).
    """
    if source not in ("auto", "file", "markers"):
        raise ParameterError("source", f"must be 'auto', 'file' or 'markers', not {source!r}")
    if source in ("auto", "file"):
        missing = file_points_missing(trial)
        if not missing:
            return _poses_from_file(trial)
        if source == "file":
            raise MissingMarkersError(missing)
    from core.markersets import poses_from_markers

    return poses_from_markers(trial, label_map=label_map, static=static, subject=subject,
                              marker_set=marker_set)


__all__ = [
    "SEGMENTS", "Pose", "SegmentPoses", "MissingDataError", "cross", "frame_from_z_y", "norm",
    "orthonormalise", "poses_from_file", "segment_poses",
]
