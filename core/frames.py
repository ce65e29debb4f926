"""Segment poses from a trial: the file's own segment points, or markers (Plug-in Gait/CGM1).

Every segment frame: x anterior, y LEFT on both sides, z proximal (up); the foot: x heel->toe,
y left, z up. Origins: pelvis at the midpoint of the hip joint centres, thigh at the hip centre,
shank at the knee centre, foot at the ankle centre. Lengths in m. See docs/kinematics.md.
"""

from __future__ import annotations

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
    # (9, n): entry-major, each entry contiguous; the result a view of the same layout
    return _orthonormalise_entries(np.ascontiguousarray(a.reshape(n, 9).T)).T.reshape(a.shape)


def _orthonormalise_entries(x: np.ndarray) -> np.ndarray:
    """:func:`orthonormalise` of 3x3 matrices given entry-major: x (9, m), row 3·i + j the entry
    (i, j) of every matrix (C-contiguous); returns (9, m), NaN columns for the frames refused."""
    with np.errstate(invalid="ignore", over="ignore"):
        det, cof = _det_cof(x)
        good = np.isfinite(x).all(axis=0) & (det > 1e-12 * np.max(np.abs(x), axis=0) ** 3)
    if good.all():
        return _polar(x, det, cof)
    out = np.full(x.shape, np.nan)
    if good.any():
        out[:, good] = _polar(x[:, good], det[good], cof[:, good])
    return out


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
    m = x.shape[1]
    r = np.empty((9, m))
    idx = np.arange(m)
    cur = x
    for it in range(_POLAR_MAX_ITER):
        if it:
            det, cof = _det_cof(cur)
        g = np.cbrt(det)
        new = 0.5 * (cur / g + cof * (g / det))
        moving = np.max(np.abs(new - cur), axis=0) >= _POLAR_STEP_TOL
        if not moving.any():  # the last frames stop here
            if idx.size == m:
                return new
            r[:, idx] = new
            return r
        if not moving.all():  # the frames that stop keep this step
            r[:, idx[~moving]] = new[:, ~moving]
            idx, new = idx[moving], new[:, moving]
        cur = new
    u, _, vt = np.linalg.svd(x[:, idx].T.reshape(-1, 3, 3))  # the frames still moving
    r[:, idx] = (u @ vt).reshape(-1, 9).T
    return r


def frame_from_z_y(z: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(n, 3, 3) right-handed frame with z exactly along ``z`` and y in the (z, y) plane."""
    ez = unit(z)
    ex = unit(cross(y, ez))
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


def unit(v: np.ndarray) -> np.ndarray:
    """v / |v| of (..., 3) vectors; NaN vectors where |v| is 0 or not a number."""
    n = norm(v)
    with np.errstate(invalid="ignore", divide="ignore"):
        u = v / n
    u[~(n[..., 0] > 0)] = np.nan  # (np.where(n > 0, v / n, nan)'s values, without its pass)
    return u


# --- source 1: the file's own segment points (Plug-in Gait O, A, L, P) -------------------------

_PIG_SEGMENTS: dict[str, str] = {
    "pelvis": "PEL", "left_thigh": "LFE", "left_shank": "LTI", "left_foot": "LFO",
    "right_thigh": "RFE", "right_shank": "RTI", "right_foot": "RFO",
}


# Every point the file source reads: (segment, O A L P) in _PIG_SEGMENTS order, (28,).
_FILE_LABELS: tuple[str, ...] = tuple(code + k for code in _PIG_SEGMENTS.values() for k in "OALP")
_FILE_LABEL_SET = frozenset(_FILE_LABELS)
# our origins: pelvis PELO, thigh the hip centre (FEP), shank the knee (FEO), foot the ankle (TIO)
_FILE_ORIGIN: dict[str, str] = {
    "pelvis": "PELO", "left_thigh": "LFEP", "left_shank": "LFEO", "left_foot": "LTIO",
    "right_thigh": "RFEP", "right_shank": "RFEO", "right_foot": "RTIO",
}
# per segment, the labels it needs (as MissingMarkersError lists them): its four points, then
# the thigh's distal end (the knee centre FEO), the shank's and the foot's origins (FEO, TIO)
_FILE_NEED: dict[str, tuple[str, ...]] = {
    seg: tuple(code + k for k in "OALP") + ((code[0] + "FEO",) if seg.endswith("thigh") else ())
    + ((_FILE_ORIGIN[seg],) if seg.endswith(("shank", "foot")) else ())
    for seg, code in _PIG_SEGMENTS.items()
}
# our axes (x, y, z) as a PiG point minus the segment's O: A, L, P; the foot P, L, A (x negated)
_FILE_AXES = np.array([[4 * k + "OALP".index(p) for p in ("PLA" if seg.endswith("foot") else "ALP")]
                       for k, seg in enumerate(_PIG_SEGMENTS)])
_FILE_FEET = [k for k, seg in enumerate(_PIG_SEGMENTS) if seg.endswith("foot")]
_FILE_ORIGINS = np.array([_FILE_LABELS.index(_FILE_ORIGIN[seg]) for seg in _PIG_SEGMENTS])


def _file_points(trial: Trial) -> tuple[np.ndarray | None, dict[str, list[str]]]:
    """The file's PiG segment points and what is missing of them.

    Returns (points, missing): points (28, n, 3) m, the series of _FILE_LABELS stacked (None
    unless every one is present and ever finite); missing: segment -> the labels it needs that
    are absent or never finite (:func:`file_points_missing`).
    """
    sp = trial.segment_points
    if sp.keys() >= _FILE_LABEL_SET:
        points = np.stack([sp[lab] for lab in _FILE_LABELS], dtype=float)
        seen = dict(zip(_FILE_LABELS, np.isfinite(points).any(axis=(1, 2)).tolist(), strict=True))
        if all(seen.values()):
            return points, {}
    else:
        points = None
        seen = {lab: bool(np.isfinite(sp[lab]).any()) for lab in _FILE_LABELS if lab in sp}
    missing = {}
    for seg, need in _FILE_NEED.items():
        gone = [lab for lab in need if not seen.get(lab, False)]
        if gone:
            missing[seg] = gone
    return None, missing



def file_points_missing(trial: Trial) -> dict[str, list[str]]:
    """Segment -> PiG segment point labels absent (or never finite) in the trial."""
    return _file_points(trial)[1]


def poses_from_file(trial: Trial) -> SegmentPoses:
    """Segment poses from Plug-in Gait's stored points (PELO/PELA/PELL/PELP, LFEO.., LTIO.., LFOO..).

    PiG axes x = (A-O)/s, y = (L-O)/s, z = (P-O)/s; pelvis, femur and tibia map 1:1 onto ours.
    PiG's foot has x dorsal, y left, z toe->heel: ours is x = -z_PiG, y = y_PiG, z = x_PiG, and
    Origins: pelvis PELO; thigh the hip centre FEP; shank the knee centre FEO (PiG's TIO is the
    ankle); foot the ankle centre TIO (PiG's FOO is a toe point).
    """
    points, missing = _file_points(trial)
    if points is None:
        raise MissingMarkersError(missing)
    return _poses_from_file(trial, points)


def _poses_from_file(trial: Trial, points: np.ndarray) -> SegmentPoses:
    """:func:`poses_from_file` from the trial's points stacked by :func:`_file_points`, (28, n, 3) m."""
    n = points.shape[1]
    k = len(_PIG_SEGMENTS)
    at = {lab: points[i] for i, lab in enumerate(_FILE_LABELS)}  # (n, 3) views
    # every segment's axes at once: d[k, j, frame] = axis j of segment k, (7, 3, n, 3)
    d = points[_FILE_AXES] - points[0::4, None]
    d[_FILE_FEET, 0] *= -1.0  # the foot: our x = -z_PiG, y = y_PiG, z = x_PiG
    # entry-major (9, 7·n): row 3·i + j the lab component i of axis j, column k·n + frame
    rot = _orthonormalise_entries(d.transpose(3, 1, 0, 2).reshape(9, k * n))
    rotations = rot.T.reshape(k, n, 3, 3)
    poses = {seg: Pose(origin=at[_FILE_ORIGIN[seg]], rotation=rotations[i])
             for i, seg in enumerate(_PIG_SEGMENTS)}
    centres = {}
    distal = {}
    for side, s in (("left", "L"), ("right", "R")):
        centres[f"{side}_hip"] = at[s + "FEP"]
        centres[f"{side}_knee"] = distal[f"{side}_thigh"] = at[s + "FEO"]
        centres[f"{side}_ankle"] = distal[f"{side}_shank"] = at[s + "TIO"]
        distal[f"{side}_foot"] = at[s + "FOO"]
    torsion = {}
    for side, s in (("left", "L"), ("right", "R")):
        if trial.markers.has(s + "ANK"):
            torsion[side] = ankle_axis_torsion(poses[f"{side}_shank"], trial.markers.get(s + "ANK"), side)
    # every pose finite: the rotations, and the origins (points O, FEP of the thighs), frame by frame
    valid = np.isfinite(rot).all(axis=0).reshape(k, n).all(axis=0)
    valid &= np.isfinite(points[_FILE_ORIGINS]).all(axis=(0, 2))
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
        points, missing = _file_points(trial)
        if points is not None:
            return _poses_from_file(trial, points)
        if source == "file":
            raise MissingMarkersError(missing)
    from core.markersets import poses_from_markers

    return poses_from_markers(trial, label_map=label_map, static=static, subject=subject,
                              marker_set=marker_set)


__all__ = [
    "SEGMENTS", "Pose", "SegmentPoses", "MissingDataError", "cross", "frame_from_z_y", "norm",
    "orthonormalise", "poses_from_file", "segment_poses", "unit",
]
