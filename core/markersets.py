"""Segment poses from markers: the conventional gait model (Plug-in Gait / CGM1 lower body).

Marker names are CGM's (LASI RASI LPSI RPSI | SACR, LTHI LKNE LTIB LANK LHEE LTOE, R...); a
``label_map`` (lab label -> CGM label) renames a lab's markers first. All lengths in m.

Method (docs/kinematics.md has the details and citations):
- pelvis: y = LASI - RASI, x = mid-ASIS - sacrum (SACR or mid-PSIS) made orthogonal to y,
  z = x × y; hip joint centres by Davis et al. (1991) as in Plug-in Gait;
- knee and ankle joint centres by PiG's chord construction: KJC in the plane (HJC, THI, KNE)
  with KNE - KJC ⊥ HJC - KJC and |KNE - KJC| = knee width / 2 + marker radius; AJC likewise
  from (KJC, TIB, ANK) with ankle width; thigh z = HJC - KJC, y through KNE; shank z =
  KJC - AJC, y through ANK (Plug-in Gait's "torsioned tibia"), the shank frame for the knee
  is that turned back by the tibial torsion;
- foot: PiG's uncorrected foot (z_PiG = AJC - TOE, y from the ankle axis) turned by the static
  offsets StaticPlantFlex (about y) and StaticRotOff (about x_PiG), then mapped to our axes.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields, replace

import numpy as np

from core.errors import MissingMarkersError, ParameterError
from core.frames import Pose, SegmentPoses, frame_from_z_y
from core.trial import Subject, Trial

MARKER_DIAMETER_DEFAULT_M = 0.014  # Plug-in Gait's default marker diameter
LEG_LENGTH_PER_HEIGHT = 0.530 - 0.039  # Winter (2009) Fig. 4.1: greater trochanter - ankle heights
DAVIS_THETA_RAD = 0.500000178813934  # Plug-in Gait's values of Davis' 28.4° and 18°
DAVIS_BETA_RAD = 0.314000427722931

REQUIRED: dict[str, tuple[str, ...]] = {
    "pelvis": ("LASI", "RASI"),
    "left_thigh": ("LTHI", "LKNE"),
    "left_shank": ("LTIB", "LANK"),
    "left_foot": ("LTOE",),
    "right_thigh": ("RTHI", "RKNE"),
    "right_shank": ("RTIB", "RANK"),
    "right_foot": ("RTOE",),
}
"""Markers each segment needs (besides those of its proximal segments); the pelvis also needs
SACR or both LPSI and RPSI; a static trial also needs LHEE / RHEE."""

QUALISYS_CAST_MAP: dict[str, str] = {
    "L_IAS": "LASI", "R_IAS": "RASI", "L_IPS": "LPSI", "R_IPS": "RPSI",
    "L_FLE": "LKNE", "R_FLE": "RKNE", "L_FAL": "LANK", "R_FAL": "RANK",
    "L_FCC": "LHEE", "R_FCC": "RHEE", "L_FM2": "LTOE", "R_FM2": "RTOE",
    "L_WAND1": "LTHI", "R_WAND1": "RTHI", "L_WAND2": "LTIB", "R_WAND2": "RTIB",
    "L_FME": "LKNM", "R_FME": "RKNM", "L_TAM": "LMED", "R_TAM": "RMED",
}
"""An example label map (Qualisys CAST names -> CGM names). L_FM2 is not in every CAST set;
map another forefoot marker to LTOE if so."""


def _markers(trial: Trial, label_map: Mapping[str, str] | None) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    rename = dict(label_map or {})
    for i, lab in enumerate(trial.markers.labels):
        name = rename.get(lab, lab)
        if name not in out or lab in rename:
            out[name] = np.asarray(trial.markers.positions[:, i, :], dtype=float)
    return out


def check_markers(m: Mapping[str, np.ndarray], *, static: bool = False) -> None:
    """Raise MissingMarkersError listing, per segment, the CGM markers absent from ``m``."""
    missing: dict[str, list[str]] = {}
    for seg, labels in REQUIRED.items():
        need = list(labels)
        if seg == "pelvis" and "SACR" not in m:
            need += ["LPSI", "RPSI"]
        if static and seg.endswith("foot"):
            need.append(seg[0].upper() + "HEE")
        gone = [lab for lab in need if lab not in m]
        if seg == "pelvis" and "SACR" not in m and any(x in gone for x in ("LPSI", "RPSI")):
            gone = [g for g in gone if g not in ("LPSI", "RPSI")] + ["SACR (or LPSI and RPSI)"]
        if gone:
            missing[seg] = gone
    if missing:
        raise MissingMarkersError(missing)


def _median_norm(v: np.ndarray) -> float:
    d = np.linalg.norm(v, axis=1)
    d = d[np.isfinite(d)]
    return float(np.median(d)) if d.size else float("nan")


def _merged_subject(trial: Trial, subject: Subject | None) -> Subject:
    if subject is None:
        return trial.subject
    over = {f.name: getattr(subject, f.name) for f in fields(Subject) if getattr(subject, f.name)}
    return replace(trial.subject, **over)


def _positive(value: float | None, name: str) -> float | None:
    if value is None or value == 0:
        return None
    if not np.isfinite(value) or value < 0:
        raise ParameterError(name, f"must be a positive length in m, got {value!r}")
    return float(value)


def anthropometrics(
    m: Mapping[str, np.ndarray], subject: Subject
) -> tuple[dict[str, float], dict[str, float]]:
    """The lengths the model needs, m, and the subset that was assumed or measured from markers.

    Defaults: marker diameter 14 mm (PiG); inter-ASIS distance measured from the markers; leg
    length from height (0.491·H, Winter 2009 segment proportions) or, without height, measured
    as |ASI - KNE| + |KNE - ANK|; ASIS-trochanter distance 0.1288·leg - 48.56 mm (Davis 1991).
    Knee or ankle width: measured between lateral and medial markers (LKNM, LMED) if present,
    else ParameterError (no published regression).
    """
    val: dict[str, float] = {}
    assumed: dict[str, float] = {}

    def put(key: str, given: float | None, default: float | None) -> None:
        if given is not None:
            val[key] = given
        elif default is not None and np.isfinite(default):
            val[key] = assumed[key] = float(default)

    d = _positive(subject.marker_diameter_m, "marker_diameter_m")
    put("marker_diameter_m", d, MARKER_DIAMETER_DEFAULT_M)
    put("inter_asis_m", _positive(subject.inter_asis_m, "inter_asis_m"), _median_norm(m["LASI"] - m["RASI"]))
    height = _positive(subject.height_m, "height_m")
    for side, s in (("left", "L"), ("right", "R")):
        given = _positive(getattr(subject, f"leg_length_{side}_m"), f"leg_length_{side}_m")
        if height is not None:
            default = LEG_LENGTH_PER_HEIGHT * height
        else:
            default = _median_norm(m[s + "ASI"] - m[s + "KNE"]) + _median_norm(m[s + "KNE"] - m[s + "ANK"])
        put(f"leg_length_{side}_m", given, default)
        for part, medial in (("knee", s + "KNM"), ("ankle", s + "MED")):
            key = f"{part}_width_{side}_m"
            w = _positive(getattr(subject, key), key)
            lateral = s + ("KNE" if part == "knee" else "ANK")
            measured = None
            if medial in m:
                measured = _median_norm(m[lateral] - m[medial]) - val["marker_diameter_m"]
            put(key, w, measured)
            if key not in val:
                raise ParameterError(key, f"{part} width is not given and there is no medial {part} marker "
                                     f"({medial}); no published regression exists to assume it")
    return val, assumed


def pelvis_axes(m: Mapping[str, np.ndarray]) -> np.ndarray:
    """(n, 3, 3) pelvis axes (x anterior, y left, z up) from ASIS and SACR / mid-PSIS."""
    sacrum = m["SACR"] if "SACR" in m else 0.5 * (m["LPSI"] + m["RPSI"])
    mid_asis = 0.5 * (m["LASI"] + m["RASI"])
    y = m["LASI"] - m["RASI"]
    fwd = mid_asis - sacrum
    z = np.cross(fwd, y)
    return frame_from_z_y(z, y)


def davis_hip_centres(
    m: Mapping[str, np.ndarray], axes: np.ndarray, val: Mapping[str, float], subject: Subject
) -> dict[str, np.ndarray]:
    """Hip joint centres (n, 3) m by Davis et al. (1991), as implemented in Plug-in Gait.

    In the pelvis frame from mid-ASIS (mm in the regression): C = 0.115·L̄ - 15.3,
    X = (-a - r)·cos β + C·cos θ·sin β, |Y| = d/2 - C·sin θ (to each side),
    Z = (-a - r)·sin β - C·cos θ·cos β; L̄ mean leg length, a ASIS-trochanter distance
    (0.1288·L - 48.56 if not given), r marker radius, d inter-ASIS distance.
    """
    mm = 1000.0
    leg_mean = 0.5 * (val["leg_length_left_m"] + val["leg_length_right_m"]) * mm
    c = 0.115 * leg_mean - 15.3
    r = 0.5 * val["marker_diameter_m"] * mm
    origin = 0.5 * (m["LASI"] + m["RASI"])
    out = {}
    for side, sign in (("left", 1.0), ("right", -1.0)):
        at = val.get(f"asis_trochanter_{side}_m")
        a = at * mm if at else 0.1288 * val[f"leg_length_{side}_m"] * mm - 48.56
        x = (-a - r) * np.cos(DAVIS_BETA_RAD) + c * np.cos(DAVIS_THETA_RAD) * np.sin(DAVIS_BETA_RAD)
        y = sign * (0.5 * val["inter_asis_m"] * mm - c * np.sin(DAVIS_THETA_RAD))
        z = (-a - r) * np.sin(DAVIS_BETA_RAD) - c * np.cos(DAVIS_THETA_RAD) * np.cos(DAVIS_BETA_RAD)
        out[side] = origin + axes @ (np.array([x, y, z]) / mm)
    return out


def chord(a: np.ndarray, b: np.ndarray, c: np.ndarray, delta: float) -> np.ndarray:
    """PiG's chord function: the point D, (n, 3) m, in the plane (a, b, c) with |D - c| = delta,
    (b - D) ⊥ (c - D), on the side of line b-c away from the wand ``a``.

    a: wand marker, b: proximal joint centre, c: lateral marker at the joint; (n, 3) m.
    """
    bc = b - c
    n_bc = np.linalg.norm(bc, axis=1, keepdims=True)
    e1 = bc / n_bc
    ac = a - c
    perp = ac - np.sum(ac * e1, axis=1, keepdims=True) * e1
    e2 = perp / np.linalg.norm(perp, axis=1, keepdims=True)
    cos_t = np.clip(delta / n_bc, -1.0, 1.0)
    sin_t = np.sqrt(1.0 - cos_t**2)
    return c + delta * (cos_t * e1 - sin_t * e2)


def rotate_about(p: np.ndarray, axis_from: np.ndarray, axis_to: np.ndarray, angle: float) -> np.ndarray:
    """Rotate points p (n, 3) by ``angle`` rad about the line axis_from -> axis_to (right hand)."""
    if angle == 0:
        return p
    k = axis_to - axis_from
    k = k / np.linalg.norm(k, axis=1, keepdims=True)
    v = p - axis_from
    cos, sin = np.cos(angle), np.sin(angle)
    kv = np.sum(k * v, axis=1, keepdims=True)
    return axis_from + v * cos + np.cross(k, v) * sin + k * kv * (1.0 - cos)


def _rot_axis(axis: int, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    r = np.eye(3)
    r[i, i], r[i, j], r[j, i], r[j, j] = c, -s, s, c
    return r


# Our foot axes in PiG's foot axes: x = -z_PiG, y = y_PiG, z = x_PiG, i.e. Rot(y, +90°).
PIG_FOOT_TO_OURS = _rot_axis(1, np.pi / 2)


def uncorrected_foot(ajc: np.ndarray, toe: np.ndarray, ankle_axes: np.ndarray) -> np.ndarray:
    """(n, 3, 3) PiG's uncorrected foot axes (x dorsal, y left, z toe->ankle), before offsets.

    ajc, toe: (n, 3) m; ankle_axes: (n, 3, 3) the torsioned tibia (its y is the ankle axis).
    """
    return frame_from_z_y(ajc - toe, ankle_axes[:, :, 1])


def static_offsets_from_trial(static: Trial, *, label_map: Mapping[str, str] | None = None,
                              subject: Subject | None = None) -> dict[str, float]:
    """PiG static foot offsets, rad, from a static standing trial: for each side the Y-X Cardan
    angles [plantar flexion, rotation offset] between the uncorrected foot (TOE -> AJC) and the
    foot with z along TOE -> HEE (medians over the static frames)."""
    m = _markers(static, label_map)
    check_markers(m, static=True)
    chain = _leg_chain(m, _merged_subject(static, subject), {})
    out = {}
    for side, s in (("left", "L"), ("right", "R")):
        unc = uncorrected_foot(chain[side]["ajc"], m[s + "TOE"], chain[side]["ankle_axes"])
        flat = frame_from_z_y(m[s + "HEE"] - m[s + "TOE"], chain[side]["ankle_axes"][:, :, 1])
        rel = np.einsum("nki,nkj->nij", unc, flat)
        beta = np.arctan2(rel[:, 0, 2], rel[:, 2, 2])
        alpha = np.arctan2(-rel[:, 1, 2], np.hypot(rel[:, 1, 0], rel[:, 1, 1]))
        out[f"{side}_static_plantar_flexion"] = float(np.nanmedian(beta))
        out[f"{side}_static_rotation_offset"] = float(np.nanmedian(alpha))
    return out


def _leg_chain(m: Mapping[str, np.ndarray], subject: Subject, offsets: Mapping[str, float]) -> dict:
    val, assumed = anthropometrics(m, subject)
    for side in ("left", "right"):
        at = getattr(subject, f"asis_trochanter_{side}_m", None)
        if at:
            val[f"asis_trochanter_{side}_m"] = at
    axes = pelvis_axes(m)
    hips = davis_hip_centres(m, axes, val, subject)
    r = 0.5 * val["marker_diameter_m"]
    out: dict = {"pelvis_axes": axes, "val": val, "assumed": assumed}
    for side, s, sign in (("left", "L", 1.0), ("right", "R", -1.0)):
        hjc = hips[side]
        thigh_rot = -sign * offsets.get(f"{side}_thigh_rotation", 0.0)
        thi = rotate_about(m[s + "THI"], m[s + "KNE"], hjc, thigh_rot)
        kjc = chord(thi, hjc, m[s + "KNE"], 0.5 * val[f"knee_width_{side}_m"] + r)
        thigh = frame_from_z_y(hjc - kjc, sign * (m[s + "KNE"] - kjc))
        shank_rot = -sign * offsets.get(f"{side}_shank_rotation", 0.0)
        tib = rotate_about(m[s + "TIB"], m[s + "ANK"], kjc, shank_rot)
        ajc = chord(tib, kjc, m[s + "ANK"], 0.5 * val[f"ankle_width_{side}_m"] + r)
        ankle_axes = frame_from_z_y(kjc - ajc, sign * (m[s + "ANK"] - ajc))
        out[side] = {"hjc": hjc, "kjc": kjc, "ajc": ajc, "thigh": thigh, "ankle_axes": ankle_axes}
    return out


def poses_from_markers(
    trial: Trial,
    *,
    label_map: Mapping[str, str] | None = None,
    static: Trial | None = None,
    subject: Subject | None = None,
) -> SegmentPoses:
    """Segment poses by the conventional gait model (see the module docstring).

    Static offsets (``subject.static_offsets_rad`` keys ``{side}_static_plantar_flexion``,
    ``{side}_static_rotation_offset``, ``{side}_thigh_rotation``, ``{side}_shank_rotation``,
    ``{side}_tibial_torsion``) come from the subject / the file's PROCESSING; missing foot
    offsets are computed from ``static`` if given, else 0 (recorded in ``assumed``).
    """
    m = _markers(trial, label_map)
    check_markers(m)
    subj = _merged_subject(trial, subject)
    offsets = dict(subj.static_offsets_rad)
    offset_assumed: dict[str, float] = {}
    foot_keys = [f"{s}_static_{k}" for s in ("left", "right") for k in ("plantar_flexion", "rotation_offset")]
    if static is not None and any(k not in offsets for k in foot_keys):
        computed = static_offsets_from_trial(static, label_map=label_map, subject=subject)
        for k in foot_keys:
            if k not in offsets:
                offsets[k] = offset_assumed[k] = computed[k]
    for side in ("left", "right"):
        for k in ("static_plantar_flexion", "static_rotation_offset", "thigh_rotation", "shank_rotation",
                  "tibial_torsion"):
            key = f"{side}_{k}"
            if key not in offsets:
                offsets[key] = offset_assumed[key] = 0.0
            elif not np.isfinite(offsets[key]):
                raise ParameterError(f"static_offsets_rad.{key}", "must be a finite angle in rad")
    chain = _leg_chain(m, subj, offsets)
    poses: dict[str, Pose] = {}
    centres: dict[str, np.ndarray] = {}
    distal: dict[str, np.ndarray] = {}
    torsion: dict[str, float] = {}
    hip_mid = 0.5 * (chain["left"]["hjc"] + chain["right"]["hjc"])
    poses["pelvis"] = Pose(origin=hip_mid, rotation=chain["pelvis_axes"])
    for side, s in (("left", "L"), ("right", "R")):
        c = chain[side]
        tau = offsets[f"{side}_tibial_torsion"]
        torsion[side] = tau
        shank = c["ankle_axes"] @ _rot_axis(2, -tau)
        unc = uncorrected_foot(c["ajc"], m[s + "TOE"], c["ankle_axes"])
        corr = _rot_axis(1, -offsets[f"{side}_static_plantar_flexion"]) @ _rot_axis(
            0, offsets[f"{side}_static_rotation_offset"])
        foot = unc @ corr @ PIG_FOOT_TO_OURS
        poses[f"{side}_thigh"] = Pose(origin=c["hjc"], rotation=c["thigh"])
        poses[f"{side}_shank"] = Pose(origin=c["kjc"], rotation=shank)
        poses[f"{side}_foot"] = Pose(origin=c["ajc"], rotation=foot)
        centres[f"{side}_hip"] = c["hjc"]
        centres[f"{side}_knee"] = c["kjc"]
        centres[f"{side}_ankle"] = c["ajc"]
        distal[f"{side}_thigh"], distal[f"{side}_shank"] = c["kjc"], c["ajc"]
        distal[f"{side}_foot"] = m[s + "TOE"]
    valid = np.ones(trial.n_frames, dtype=bool)
    for p in poses.values():
        valid &= np.all(np.isfinite(p.origin), axis=1) & np.all(np.isfinite(p.rotation), axis=(1, 2))
    assumed = {**chain["assumed"], **{f"static_offsets_rad.{k}": v for k, v in offset_assumed.items()}}
    return SegmentPoses(poses, centres, distal, "markers", assumed, valid, torsion)
