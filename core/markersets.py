"""Segment poses from markers: the conventional gait model (Plug-in Gait / CGM1 lower body).

Inside, markers carry CGM names (LASI RASI LPSI RPSI | SACR, LTHI LKNE LTIB LANK LHEE LTOE,
R...), plus the medial markers LKNM (medial femoral epicondyle), LMED (medial malleolus) and the
metatarsal heads LFMH (first), LVMH (fifth), as in CGM2. A lab's labels are renamed by a
built-in marker set (:data:`MARKER_SETS`, detected from the labels) and/or the user's
``label_map`` (lab label -> CGM name; its entries win). All lengths in m.

Method (docs/kinematics.md has the details and citations):
- pelvis: y = LASI - RASI, x = mid-ASIS - sacrum (SACR or mid-PSIS) made orthogonal to y,
  z = x × y; hip joint centres by Davis et al. (1991) as in Plug-in Gait;
- knee and ankle joint centres: the midpoint of the lateral and medial markers where the medial
  one exists, else PiG's chord construction: KJC in the plane (HJC, THI, KNE) with
  KNE - KJC ⊥ HJC - KJC and |KNE - KJC| = knee width / 2 + marker radius; AJC likewise from
  (KJC, TIB, ANK) with the ankle width; thigh z = HJC - KJC, y through KNE; shank z = KJC - AJC,
  y through ANK (Plug-in Gait's "torsioned tibia"; with midpoints these are the epicondylar and
  malleolar axes, ISB-like), the shank frame for the knee is that turned back by the tibial torsion;
- foot: PiG's uncorrected foot (z_PiG = AJC - TOE, y from the ankle axis) turned by the static
  offsets StaticPlantFlex (about y) and StaticRotOff (about x_PiG), then mapped to our axes; or,
  for marker sets with calcaneus and metatarsal heads and no static offsets, the tracked-heel foot
  x = TOE - HEE (TOE = mid metatarsal heads), y the ankle axis, every frame.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields, replace
from functools import lru_cache
from typing import Any

import numpy as np

from core.errors import MissingMarkersError, ParameterError
from core.frames import Pose, SegmentPoses, cross, frame_from_z_y, nanmedian_columns, norm, unit
from core.trial import Subject, Trial

MARKER_DIAMETER_DEFAULT_M = 0.014  # Plug-in Gait's default marker diameter
LEG_LENGTH_PER_HEIGHT = 0.530 - 0.039  # Winter (2009) Fig. 4.1: greater trochanter - ankle heights
DAVIS_THETA_RAD = 0.500000178813934  # Plug-in Gait's values of Davis' 28.4° and 18°
DAVIS_BETA_RAD = 0.314000427722931
SIDES: tuple[tuple[str, str, float], ...] = (("left", "L", 1.0), ("right", "R", -1.0))


# --- marker sets ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class MarkerSet:
    """A lab convention: ``labels`` maps the lab's marker labels to CGM names; ``signature`` are
    labels typical of the convention, used to detect it (compared case- and space-insensitively);
    ``medial``: the convention has medial knee/ankle markers and metatarsal heads (error messages
    then name them as the alternatives to the wands and the toe marker)."""

    name: str
    description: str
    labels: Mapping[str, str]
    signature: tuple[str, ...]
    medial: bool = False


def _sided(pairs: Mapping[str, str], left: str, right: str) -> dict[str, str]:
    """Expand {"{s}IAS": "ASI"} to both sides: lab prefix/suffix templates with ``{s}``."""
    out = {}
    for lab, cgm in pairs.items():
        out[lab.format(s=left)] = "L" + cgm
        out[lab.format(s=right)] = "R" + cgm
    return out


_CGM = ("ASI", "PSI", "THI", "KNE", "TIB", "ANK", "HEE", "TOE")
MARKER_SETS: dict[str, MarkerSet] = {
    "cgm1": MarkerSet(
        "cgm1", "Plug-in Gait / CGM1 lower body (Vicon names)",
        {**{s + c: s + c for s in "LR" for c in _CGM}, "SACR": "SACR",
         **{s + c: s + c for s in "LR" for c in ("KNM", "MED", "FMH", "VMH")}},
        ("LASI", "RASI", "LTHI", "RTHI", "LKNE", "RKNE", "LTIB", "RTIB", "LANK", "RANK", "LTOE", "RTOE"),
    ),
    "helen_hayes": MarkerSet(
        "helen_hayes", "Helen Hayes / Motion Analysis (MAC): VSAC sacrum, SHA shank wand",
        {**{s + c: s + c for s in "LR" for c in ("ASI", "THI", "KNE", "ANK", "HEE", "TOE")},
         "VSAC": "SACR", "SACR": "SACR", "LSHA": "LTIB", "RSHA": "RTIB"},
        ("LASI", "RASI", "VSAC", "LTHI", "RTHI", "LKNE", "RKNE", "LSHA", "RSHA", "LANK", "RANK"),
    ),
    "isb_cast": MarkerSet(
        "isb_cast",
        "ISB / CAST anatomical landmarks (Qualisys PAF): IAS, IPS, FLE, FME, FAL, TAM, FCC, FM1, FM5",
        _sided({"{s}_IAS": "ASI", "{s}_IPS": "PSI", "{s}_FLE": "KNE", "{s}_FME": "KNM", "{s}_FAL": "ANK",
                "{s}_TAM": "MED", "{s}_FCC": "HEE", "{s}_FM1": "FMH", "{s}_FM5": "VMH", "{s}_FM2": "TOE",
                "{s}_WAND1": "THI", "{s}_WAND2": "TIB"}, "L", "R"),
        ("L_IAS", "R_IAS", "L_IPS", "R_IPS", "L_FLE", "R_FLE", "L_FME", "R_FME", "L_FAL", "R_FAL",
         "L_TAM", "R_TAM", "L_FCC", "R_FCC", "L_FM1", "R_FM1", "L_FM5", "R_FM5"),
        medial=True,
    ),
    "bts_davis": MarkerSet(
        "bts_davis",
        "Davis (1991) protocol, BTS names (lower case with spaces); 'met' = fifth metatarsal head",
        {**_sided({"{s} asis": "ASI", "{s} bar 1": "THI", "{s} knee 1": "KNE", "{s} bar 2": "TIB",
                   "{s} mall": "ANK", "{s} heel": "HEE", "{s} met": "TOE"}, "l", "r"), "sacrum": "SACR"},
        ("sacrum", "l asis", "r asis", "l bar 1", "r bar 1", "l knee 1", "r knee 1", "l bar 2", "r bar 2",
         "l mall", "r mall", "l heel", "r heel", "l met", "r met"),
    ),
}
"""Built-in lab conventions, detected from a trial's labels (:func:`detect_marker_set`)."""

QUALISYS_CAST_MAP: dict[str, str] = dict(MARKER_SETS["isb_cast"].labels)
"""The ISB/CAST map as a plain label map (kept for callers of the earlier example)."""


@lru_cache(maxsize=4096)
def _norm(label: str) -> str:
    return " ".join(label.split()).casefold()


def detect_marker_set(labels: Sequence[str]) -> MarkerSet | None:
    """The built-in set whose signature labels are most completely present (at least 60 %), else None.

    Ties go to the earlier set in MARKER_SETS (cgm1 first)."""
    have = {_norm(lab) for lab in labels}
    best, best_score = None, 0.6
    for ms in MARKER_SETS.values():
        score = sum(_norm(s) in have for s in ms.signature) / len(ms.signature)
        if score > best_score:
            best, best_score = ms, score
    return best


def resolve_labels(
    labels: Sequence[str], *, label_map: Mapping[str, str] | None = None, marker_set: str = "auto"
) -> tuple[str, dict[str, str]]:
    """(name of the set used, {lab label -> CGM name}) for a trial's labels.

    marker_set: "auto" (detected; "none" if nothing matches: labels are taken as CGM names), a
    key of MARKER_SETS, or "none". label_map: the user's lab label -> CGM name, applied over the
    set's names (exact label first, then case/space-insensitive); a CGM name the user assigns
    is not also taken from the built-in map. Depends on the labels only: cached.
    """
    try:
        key = (tuple(labels), tuple(label_map.items()) if label_map else (), marker_set)
        hash(key)
    except TypeError:  # unhashable entries: checked (and refused) by the uncached path
        return _resolve_labels(labels, label_map=label_map, marker_set=marker_set)
    name, mapping = _resolve_cached(*key)
    return name, dict(mapping)


@lru_cache(maxsize=64)
def _resolve_cached(
    labels: tuple[str, ...], label_map: tuple[tuple[str, str], ...], marker_set: str
) -> tuple[str, dict[str, str]]:
    return _resolve_labels(labels, label_map=dict(label_map) or None, marker_set=marker_set)


def _resolve_labels(
    labels: Sequence[str], *, label_map: Mapping[str, str] | None = None, marker_set: str = "auto"
) -> tuple[str, dict[str, str]]:
    """:func:`resolve_labels` without the cache."""
    if marker_set == "auto":
        found = detect_marker_set(labels)
        name = found.name if found else "none"
    elif marker_set in MARKER_SETS or marker_set == "none":
        name = marker_set
    else:
        raise ParameterError("marker_set", f"unknown marker set {marker_set!r}; known: "
                             + ", ".join(["auto", "none", *MARKER_SETS]))
    builtin = {_norm(k): v for k, v in MARKER_SETS[name].labels.items()} if name != "none" else {}
    user = dict(label_map or {})
    for k, v in user.items():
        if not isinstance(k, str) or not isinstance(v, str):
            raise ParameterError("label_map", "expected marker label -> CGM name strings")
    user_norm = {_norm(k): v for k, v in user.items()}
    mapping: dict[str, str] = {}
    for lab in labels:
        if lab in user:
            mapping[lab] = user[lab]
        elif _norm(lab) in user_norm:
            mapping[lab] = user_norm[_norm(lab)]
    taken = set(mapping.values())
    for lab in labels:
        if lab not in mapping:
            target = builtin.get(_norm(lab), lab)
            if target not in taken:
                mapping[lab] = target
    if user:
        name = f"{name}+label_map" if name != "none" else "label_map"
    return name, mapping


@dataclass(frozen=True)
class _Named:
    """Markers by CGM name, (n, 3) m each, and the lab label each came from (for messages)."""

    pos: dict[str, np.ndarray]
    lab: dict[str, str]
    set_name: str
    virtual: dict[str, str]

    def __contains__(self, name: str) -> bool:
        return name in self.pos

    def __getitem__(self, name: str) -> np.ndarray:
        return self.pos[name]

    @property
    def base(self) -> MarkerSet | None:
        return MARKER_SETS.get(self.set_name.split("+")[0])

    def label(self, name: str) -> str:
        """A CGM name as the lab would know it: "r mall (RANK)"; the CGM name alone if the same."""
        lab = self.lab.get(name)
        if lab is None and self.base is not None:
            inverse = {v: k for k, v in self.base.labels.items()}
            lab = inverse.get(name)
        return name if lab is None or lab == name else f"{lab} ({name})"


def named_markers(trial: Trial, *, label_map: Mapping[str, str] | None = None,
                  marker_set: str = "auto") -> _Named:
    """The trial's markers under CGM names; a TOE missing is the midpoint of FMH and VMH."""
    name, mapping = resolve_labels(trial.markers.labels, label_map=label_map, marker_set=marker_set)
    pos: dict[str, np.ndarray] = {}
    lab: dict[str, str] = {}
    # every marker's (n, 3) view at once (iterating the marker axis)
    series = list(np.asarray(trial.markers.positions, dtype=float).transpose(1, 0, 2))
    for label, xyz in zip(trial.markers.labels, series, strict=True):
        cgm = mapping.get(label)
        if cgm is not None and cgm not in pos:
            pos[cgm] = xyz
            lab[cgm] = label
    virtual = {}
    for s in "LR":
        if s + "TOE" not in pos and s + "FMH" in pos and s + "VMH" in pos:
            pos[s + "TOE"] = 0.5 * (pos[s + "FMH"] + pos[s + "VMH"])
            virtual[s + "TOE"] = "midpoint of first and fifth metatarsal heads"
    return _Named(pos, lab, name, virtual)


def check_markers(m: _Named | Mapping[str, np.ndarray], *, static: bool = False) -> None:
    """Raise MissingMarkersError listing, per segment, the markers absent (lab names where known).

    Thigh: KNE and (KNM or THI); shank: ANK and (MED or TIB); foot: TOE (or FMH and VMH), and
    HEE for a static trial; pelvis: LASI, RASI and (SACR or LPSI and RPSI).
    """
    if not isinstance(m, _Named):
        m = _Named(dict(m), {}, "none", {})
    lab = m.label
    alternatives = m.base is not None and m.base.medial
    missing: dict[str, list[str]] = {}
    gone = [lab(x) for x in ("LASI", "RASI") if x not in m]
    if "SACR" not in m and not ("LPSI" in m and "RPSI" in m):
        gone.append(f"{lab('SACR')} (or {lab('LPSI')} and {lab('RPSI')})")
    if gone:
        missing["pelvis"] = gone
    for side, s, _ in SIDES:
        need = {
            "thigh": [s + "KNE"] + ([] if s + "KNM" in m else [s + "THI"]),
            "shank": [s + "ANK"] + ([] if s + "MED" in m else [s + "TIB"]),
            "foot": [s + "TOE"] + ([s + "HEE"] if static else []),
        }
        for seg, labels in need.items():
            gone = [lab(x) for x in labels if x not in m]
            if not gone:
                continue
            for alt, medial in ((s + "THI", s + "KNM"), (s + "TIB", s + "MED")):
                if alternatives and lab(alt) in gone:
                    gone[gone.index(lab(alt))] = f"{lab(alt)} (or {lab(medial)})"
            toe = lab(s + "TOE")
            if alternatives and toe in gone:
                gone[gone.index(toe)] = f"{toe} (or {lab(s + 'FMH')} and {lab(s + 'VMH')})"
            if gone:
                missing[f"{side}_{seg}"] = gone
    if missing:
        raise MissingMarkersError(missing)


def _median_norms(
    m: _Named | Mapping[str, np.ndarray], pairs: Sequence[tuple[str, str]]
) -> dict[tuple[str, str], float]:
    """Median over the finite frames of |m[a] - m[b]| per pair (a, b), m; NaN when never finite.
    One sort for every pair (np.median's values)."""
    if not pairs:
        return {}
    # every pair's differences in one (pairs, n, 3) array: one norm (frame by frame, the same values)
    diff = np.subtract(np.stack([m[a] for a, _ in pairs]), np.stack([m[b] for _, b in pairs]))
    d = norm(diff)[..., 0].T  # (n, pairs)
    return dict(zip(pairs, nanmedian_columns(d).tolist(), strict=True))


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
    m: _Named | Mapping[str, np.ndarray], subject: Subject
) -> tuple[dict[str, float], dict[str, float]]:
    """The lengths the model needs, m, and the subset that was assumed or measured from markers.

    Defaults: marker diameter 14 mm (PiG); inter-ASIS distance measured from the markers; leg
    length from height (0.491·H, Winter 2009 segment proportions) or, without height, measured
    as |ASI - KNE| + |KNE - ANK|; ASIS-trochanter distance 0.1288·leg - 48.56 mm (Davis 1991).
    Knee or ankle width: measured as the lateral-medial marker distance minus one marker diameter
    (KNE-KNM, ANK-MED) where the medial marker exists (the joint centre is then their midpoint
    and the width is only reported); else given, else ParameterError (no published regression).
    """
    val: dict[str, float] = {}
    assumed: dict[str, float] = {}
    leg_from_markers = subject.height_m is None or subject.height_m == 0  # as _positive reads it
    pairs = [("LASI", "RASI")]
    for _, s, _ in SIDES:
        if leg_from_markers:
            pairs += [(s + "ASI", s + "KNE"), (s + "KNE", s + "ANK")]
        pairs += [(s + lat, s + med) for lat, med in (("KNE", "KNM"), ("ANK", "MED")) if s + med in m]
    median = _median_norms(m, pairs)

    def put(key: str, given: float | None, default: float | None) -> None:
        if given is not None:
            val[key] = given
        elif default is not None and np.isfinite(default):
            val[key] = assumed[key] = float(default)

    d = _positive(subject.marker_diameter_m, "marker_diameter_m")
    put("marker_diameter_m", d, MARKER_DIAMETER_DEFAULT_M)
    put("inter_asis_m", _positive(subject.inter_asis_m, "inter_asis_m"), median["LASI", "RASI"])
    height = _positive(subject.height_m, "height_m")
    for side, s, _ in SIDES:
        given = _positive(getattr(subject, f"leg_length_{side}_m"), f"leg_length_{side}_m")
        if height is not None:
            default = LEG_LENGTH_PER_HEIGHT * height
        else:
            default = median[s + "ASI", s + "KNE"] + median[s + "KNE", s + "ANK"]
        put(f"leg_length_{side}_m", given, default)
        for part, lateral, medial in (("knee", s + "KNE", s + "KNM"), ("ankle", s + "ANK", s + "MED")):
            key = f"{part}_width_{side}_m"
            w = _positive(getattr(subject, key), key)
            if medial in m:
                measured = median[lateral, medial] - val["marker_diameter_m"]
                if w is None or not np.isfinite(measured):
                    put(key, None, measured)
                else:
                    val[key] = w
            else:
                put(key, w, None)
            if key not in val and medial not in m:
                raise ParameterError(key, f"{part} width is not given and there is no medial {part} marker "
                                     f"({medial}); no published regression exists to assume it")
    return val, assumed


def pelvis_axes(m: _Named | Mapping[str, np.ndarray]) -> np.ndarray:
    """(n, 3, 3) pelvis axes (x anterior, y left, z up) from ASIS and SACR / mid-PSIS."""
    sacrum = m["SACR"] if "SACR" in m else 0.5 * (m["LPSI"] + m["RPSI"])
    mid_asis = 0.5 * (m["LASI"] + m["RASI"])
    y = m["LASI"] - m["RASI"]
    fwd = mid_asis - sacrum
    z = cross(fwd, y)
    return frame_from_z_y(z, y)


def davis_hip_centres(
    m: _Named | Mapping[str, np.ndarray], axes: np.ndarray, val: Mapping[str, float], subject: Subject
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
    for side, _, sign in SIDES:
        at = val.get(f"asis_trochanter_{side}_m")
        a = at * mm if at else 0.1288 * val[f"leg_length_{side}_m"] * mm - 48.56
        x = (-a - r) * np.cos(DAVIS_BETA_RAD) + c * np.cos(DAVIS_THETA_RAD) * np.sin(DAVIS_BETA_RAD)
        y = sign * (0.5 * val["inter_asis_m"] * mm - c * np.sin(DAVIS_THETA_RAD))
        z = (-a - r) * np.sin(DAVIS_BETA_RAD) - c * np.cos(DAVIS_THETA_RAD) * np.cos(DAVIS_BETA_RAD)
        # axes @ offset frame by frame, as one matrix-vector product over the (3·n, 3) rows
        out[side] = origin + (axes.reshape(-1, 3) @ (np.array([x, y, z]) / mm)).reshape(origin.shape)
    return out


def chord(a: np.ndarray, b: np.ndarray, c: np.ndarray, delta: float) -> np.ndarray:
    """PiG's chord function: the point D, (n, 3) m, in the plane (a, b, c) with |D - c| = delta,
    (b - D) ⊥ (c - D), on the side of line b-c away from the wand ``a``.

    a: wand marker, b: proximal joint centre, c: lateral marker at the joint; (n, 3) m (or
    stacked (k, n, 3) with delta (k, 1, 1): k constructions at once, the same values).
    """
    bc = b - c
    n_bc = norm(bc)
    e1 = bc / n_bc
    ac = a - c
    perp = ac - np.sum(ac * e1, axis=-1, keepdims=True) * e1
    e2 = perp / norm(perp)
    cos_t = np.clip(delta / n_bc, -1.0, 1.0)
    sin_t = np.sqrt(1.0 - cos_t**2)
    return c + delta * (cos_t * e1 - sin_t * e2)


def rotate_about(p: np.ndarray, axis_from: np.ndarray, axis_to: np.ndarray, angle: float) -> np.ndarray:
    """Rotate points p (n, 3) by ``angle`` rad about the line axis_from -> axis_to (right hand)."""
    if angle == 0:
        return p
    k = axis_to - axis_from
    k = k / norm(k)
    v = p - axis_from
    cos, sin = np.cos(angle), np.sin(angle)
    kv = np.sum(k * v, axis=1, keepdims=True)
    return axis_from + v * cos + cross(k, v) * sin + k * kv * (1.0 - cos)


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
    Stacked (k, n, ...) inputs give k feet at once.
    """
    return frame_from_z_y(ajc - toe, ankle_axes[..., 1])


def static_correction(plantar_flexion: float, rotation_offset: float, side_sign: float) -> np.ndarray:
    """(3, 3) PiG's foot correction in the uncorrected foot: Rot(y, -SPF) · Rot(x, -side·SRO).

    side_sign +1 left, -1 right (the rotation offset is mirrored; fitted on PiGKad_Motion:
    the corrected foot then lies within 0.2° (left) / 0.3° (right) of PiG's stored foot)."""
    return _rot_axis(1, -plantar_flexion) @ _rot_axis(0, -side_sign * rotation_offset)


def anatomical_foot(heel: np.ndarray, toe: np.ndarray, ankle_axes: np.ndarray) -> np.ndarray:
    """(n, 3, 3) our foot axes from the tracked heel: x = toe - heel, y the ankle axis (the y of
    ``ankle_axes``, the torsioned tibia) made orthogonal to x, z = x × y (up).

    heel: calcaneus, toe: mid metatarsal heads; (n, 3) m (or stacked (k, n, 3): k feet). This is
    Plug-in Gait's static-corrected foot rebuilt every frame (the heel is tracked in walking), so
    no static offsets are needed.
    (The line of the metatarsal heads as y was tried: it puts the standing foot of GaitCalib at
    10-11° of inversion; see docs/kinematics.md.)
    """
    ex = unit(toe - heel)
    ez = unit(cross(ex, ankle_axes[..., 1]))
    return np.stack([ex, cross(ez, ex), ez], axis=-1)


def static_offsets_from_trial(static: Trial, *, label_map: Mapping[str, str] | None = None,
                              subject: Subject | None = None, marker_set: str = "auto") -> dict[str, float]:
    """PiG static foot offsets, rad, from a static standing trial, per side
    ``{side}_static_plantar_flexion`` and ``{side}_static_rotation_offset``.

    The Y-X Cardan angles of the foot with z_PiG along TOE -> HEE relative to the uncorrected
    foot (AJC -> TOE), both with y from the ankle axis, signed as :func:`static_correction`
    (medians over the static frames). The static chain uses the static trial's own subject
    values (e.g. PiG's KAD ThighRotation / ShankRotation) overridden by ``subject``. Checked on
    PiGKad_Calibration against PiG's stored StaticPlantFlex / StaticRotOff (docs/kinematics.md).
    """
    m = named_markers(static, label_map=label_map, marker_set=marker_set)
    check_markers(m, static=True)
    subj = _merged_subject(static, subject)
    chain = _leg_chain(m, subj, subj.static_offsets_rad)
    out = {}
    for side, s, sign in SIDES:
        unc = uncorrected_foot(chain[side]["ajc"], m[s + "TOE"], chain[side]["ankle_axes"])
        flat = frame_from_z_y(m[s + "HEE"] - m[s + "TOE"], chain[side]["ankle_axes"][:, :, 1])
        rel = np.einsum("nki,nkj->nij", unc, flat)
        beta = np.arctan2(rel[:, 0, 2], rel[:, 2, 2])
        alpha = np.arctan2(-rel[:, 1, 2], np.hypot(rel[:, 1, 0], rel[:, 1, 1]))
        if not (np.isfinite(beta).any() and np.isfinite(alpha).any()):
            raise MissingMarkersError({f"{side}_foot": ["no frame of the static trial has every marker"]})
        out[f"{side}_static_plantar_flexion"] = float(-np.nanmedian(beta))
        out[f"{side}_static_rotation_offset"] = float(-sign * np.nanmedian(alpha))
    return out


def _batched(fn: Callable[..., np.ndarray], args: list[tuple[Any, ...]]) -> list[np.ndarray]:
    """[fn(*a) for a in args] in one call of ``fn`` on the stacked arguments (fn works frame by
    frame, so each result is the same): fewer numpy calls for the two legs."""
    if len(args) == 1:
        return [fn(*args[0])]
    stacked = [np.stack(col) if isinstance(col[0], np.ndarray) else np.array(col).reshape(-1, 1, 1)
               for col in zip(*args, strict=True)]
    return list(fn(*stacked))


def _leg_chain(m: _Named, subject: Subject, offsets: Mapping[str, float]) -> dict:
    val, assumed = anthropometrics(m, subject)
    axes = pelvis_axes(m)
    hips = davis_hip_centres(m, axes, val, subject)
    r = 0.5 * val["marker_diameter_m"]
    out: dict = {"pelvis_axes": axes, "val": val, "assumed": assumed, "methods": {}}
    kjc: dict[str, np.ndarray] = {}
    ajc: dict[str, np.ndarray] = {}
    chords = []
    for side, s, sign in SIDES:
        if s + "KNM" in m:
            kjc[side] = 0.5 * (m[s + "KNE"] + m[s + "KNM"])
            out["methods"][f"{side}_knee"] = "midpoint of lateral and medial epicondyle markers"
        else:
            thigh_rot = -sign * offsets.get(f"{side}_thigh_rotation", 0.0)
            thi = rotate_about(m[s + "THI"], m[s + "KNE"], hips[side], thigh_rot)
            chords.append((side, (thi, hips[side], m[s + "KNE"], 0.5 * val[f"knee_width_{side}_m"] + r)))
            out["methods"][f"{side}_knee"] = "chord (Plug-in Gait: thigh wand, knee width)"
    if chords:
        kjc.update(zip([c[0] for c in chords], _batched(chord, [c[1] for c in chords]), strict=True))
    chords = []
    for side, s, sign in SIDES:
        if s + "MED" in m:
            ajc[side] = 0.5 * (m[s + "ANK"] + m[s + "MED"])
            out["methods"][f"{side}_ankle"] = "midpoint of lateral and medial malleolus markers"
        else:
            shank_rot = -sign * offsets.get(f"{side}_shank_rotation", 0.0)
            tib = rotate_about(m[s + "TIB"], m[s + "ANK"], kjc[side], shank_rot)
            chords.append((side, (tib, kjc[side], m[s + "ANK"], 0.5 * val[f"ankle_width_{side}_m"] + r)))
            out["methods"][f"{side}_ankle"] = "chord (Plug-in Gait: shank wand, ankle width)"
    if chords:
        ajc.update(zip([c[0] for c in chords], _batched(chord, [c[1] for c in chords]), strict=True))
    # thigh and ankle axes of both legs in one call
    frames = _batched(frame_from_z_y, [
        arg for side, s, sign in SIDES for arg in (
            (hips[side] - kjc[side], sign * (m[s + "KNE"] - kjc[side])),
            (kjc[side] - ajc[side], sign * (m[s + "ANK"] - ajc[side])),
        )
    ])
    for i, (side, _, _) in enumerate(SIDES):
        out[side] = {"hjc": hips[side], "kjc": kjc[side], "ajc": ajc[side], "thigh": frames[2 * i],
                     "ankle_axes": frames[2 * i + 1]}
    return out


_FOOT_KEYS = tuple(f"{s}_static_{k}" for s in ("left", "right")
                   for k in ("plantar_flexion", "rotation_offset"))


def poses_from_markers(
    trial: Trial,
    *,
    label_map: Mapping[str, str] | None = None,
    static: Trial | None = None,
    subject: Subject | None = None,
    marker_set: str = "auto",
) -> SegmentPoses:
    """Segment poses by the conventional gait model (see the module docstring).

    Static offsets (``subject.static_offsets_rad`` keys ``{side}_static_plantar_flexion``,
    ``{side}_static_rotation_offset``, ``{side}_thigh_rotation``, ``{side}_shank_rotation``,
    ``{side}_tibial_torsion``) come from the subject / the file's PROCESSING; missing foot
    offsets are computed from ``static`` if given. Foot per side: PiG's foot with these offsets
    if they are known; else the tracked-heel foot if the walking trial has HEE, FMH and VMH
    (ISB sets); else PiG's foot with offsets 0 (recorded in ``assumed``).
    marker_set: "auto" | a key of MARKER_SETS | "none" (see :func:`resolve_labels`).
    """
    m = named_markers(trial, label_map=label_map, marker_set=marker_set)
    check_markers(m)
    subj = _merged_subject(trial, subject)
    offsets = dict(subj.static_offsets_rad)
    offset_assumed: dict[str, float] = {}
    from_static: set[str] = set()
    if static is not None and any(k not in offsets for k in _FOOT_KEYS):
        computed = static_offsets_from_trial(static, label_map=label_map, subject=subject,
                                             marker_set=marker_set)
        for k in _FOOT_KEYS:
            if k not in offsets:
                offsets[k] = offset_assumed[k] = computed[k]
                from_static.add(k)
    for key, value in offsets.items():
        if not np.isfinite(value):
            raise ParameterError(f"static_offsets_rad.{key}", "must be a finite angle in rad")
    for side, s, _ in SIDES:  # PiG's KAD wand rotations act on the chord construction only
        for part, medial in (("thigh", "KNM"), ("shank", "MED")):
            key = f"{side}_{part}_rotation"
            if s + medial not in m and key not in offsets:
                offsets[key] = offset_assumed[key] = 0.0
    chain = _leg_chain(m, subj, offsets)
    methods: dict[str, str] = {"marker_set": m.set_name, **chain["methods"]}
    methods.update({k: v for k, v in m.virtual.items()})
    poses: dict[str, Pose] = {}
    centres: dict[str, np.ndarray] = {}
    distal: dict[str, np.ndarray] = {}
    torsion: dict[str, float] = {}
    hip_mid = 0.5 * (chain["left"]["hjc"] + chain["right"]["hjc"])
    poses["pelvis"] = Pose(origin=hip_mid, rotation=chain["pelvis_axes"])
    methods["hip"] = "Davis et al. (1991) regression, Plug-in Gait constants"
    tracked: list[tuple[str, tuple[np.ndarray, ...]]] = []  # sides with the tracked-heel foot
    pig: list[tuple[str, tuple[np.ndarray, ...]]] = []  # sides with PiG's foot
    signs = {side: sign for side, _, sign in SIDES}
    for side, s, _ in SIDES:
        c = chain[side]
        key_t = f"{side}_tibial_torsion"
        if key_t not in offsets:
            offsets[key_t] = offset_assumed[key_t] = 0.0
        torsion[side] = offsets[key_t]
        spf, sro = f"{side}_static_plantar_flexion", f"{side}_static_rotation_offset"
        if spf not in offsets and sro not in offsets and all(s + x in m for x in ("HEE", "FMH", "VMH")):
            tracked.append((side, (m[s + "HEE"], m[s + "TOE"], c["ankle_axes"])))
            methods[f"{side}_foot"] = "tracked heel: calcaneus -> mid metatarsal heads, y the ankle axis"
        else:
            for k in (spf, sro):
                if k not in offsets:
                    offsets[k] = offset_assumed[k] = 0.0
            src = "static trial" if spf in from_static else (
                "subject" if spf in subj.static_offsets_rad else "nowhere (0 assumed)")
            pig.append((side, (c["ajc"], m[s + "TOE"], c["ankle_axes"])))
            methods[f"{side}_foot"] = f"Plug-in Gait: ankle -> toe with static offsets from {src}"
    # each kind of foot for both legs in one call
    feet: dict[str, np.ndarray] = {}
    if tracked:
        made = _batched(anatomical_foot, [t[1] for t in tracked])
        feet.update(zip([t[0] for t in tracked], made, strict=True))
    if pig:
        uncorrected = _batched(uncorrected_foot, [t[1] for t in pig])
        for (side, _), unc in zip(pig, uncorrected, strict=True):
            correction = static_correction(offsets[f"{side}_static_plantar_flexion"],
                                           offsets[f"{side}_static_rotation_offset"], signs[side])
            feet[side] = unc @ correction @ PIG_FOOT_TO_OURS
    for side, s, _ in SIDES:
        c = chain[side]
        tau = torsion[side]
        # no torsion: the shank frame is the ankle axes (Rot(z, 0) = I, the product is skipped)
        shank = c["ankle_axes"] @ _rot_axis(2, -tau) if tau else c["ankle_axes"]
        poses[f"{side}_thigh"] = Pose(origin=c["hjc"], rotation=c["thigh"])
        poses[f"{side}_shank"] = Pose(origin=c["kjc"], rotation=shank)
        poses[f"{side}_foot"] = Pose(origin=c["ajc"], rotation=feet[side])
        centres[f"{side}_hip"] = c["hjc"]
        centres[f"{side}_knee"] = c["kjc"]
        centres[f"{side}_ankle"] = c["ajc"]
        distal[f"{side}_thigh"], distal[f"{side}_shank"] = c["kjc"], c["ajc"]
        distal[f"{side}_foot"] = m[s + "TOE"]
    n = trial.n_frames
    # every pose finite: one (n, 7·12) copy of them all
    parts = [a for p in poses.values() for a in (p.origin, p.rotation.reshape(n, 9))]
    valid = np.isfinite(np.concatenate(parts, axis=1)).all(axis=1)
    assumed = {**chain["assumed"], **{f"static_offsets_rad.{k}": v for k, v in offset_assumed.items()}}
    return SegmentPoses(poses, centres, distal, "markers", assumed, valid, torsion,
                        marker_set=m.set_name, methods=methods)
