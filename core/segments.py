"""Body segment parameters: mass, centre of mass and inertia of each segment, kg and m.

Tables (fractions of body mass and of segment length; radii of gyration about the COM as
fractions of length, about the segment's x, y, z axes — see docs/kinematics.md):
- ``winter`` (default, the paper's): Winter D.A. (2009) Biomechanics and Motor Control of Human
  Movement, 4th ed., Table 4.1 (after Dempster 1955). One radius per segment, used about the
  two transverse axes; the longitudinal radius is taken from de Leva (1996, male).
- ``dempster``: Dempster W.T. (1955) Space requirements of the seated operator, WADC TR 55-159,
  as tabulated by Winter (2009) Table 4.1: the same numbers as ``winter`` for these segments.
- ``de_leva_male`` / ``de_leva_female``: de Leva P. (1996) Adjustments to Zatsiorsky-Seluyanov's
  segment inertia parameters, J Biomech 29:1223-1230, Table 4 (thigh hip->knee centre, shank
  knee centre->lateral malleolus, foot heel->toe tip; here applied to our joint-centre lengths).
Upper body (head, arms, trunk and pelvis as one body): mass = 1 - legs; COM on the pelvis z axis
at 0.626 of the trunk length (greater trochanter -> glenohumeral joint = 0.288·height, Winter
2009 Fig. 4.1 and Table 4.1 "HAT"), radius 0.496 of that length (Winter), for every table.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from core.errors import ParameterError

LEG_SEGMENTS = ("left_thigh", "left_shank", "left_foot", "right_thigh", "right_shank", "right_foot")
SEGMENTS = ("upper_body", *LEG_SEGMENTS)
MAX_BODY_MASS_KG = 500.0
TRUNK_PER_HEIGHT = 0.818 - 0.530  # Winter 2009 Fig. 4.1: shoulder - greater trochanter heights
THIGH_PER_HEIGHT = 0.530 - 0.285  # Winter 2009 Fig. 4.1: greater trochanter - knee heights


@dataclass(frozen=True)
class SegmentInertia:
    """mass_kg; com_m (3,) m in the segment frame from its origin; inertia_kgm2 (3, 3) kg·m²
    about the COM in the segment frame; length_m, proximal -> distal joint (or end)."""

    mass_kg: float
    com_m: np.ndarray
    inertia_kgm2: np.ndarray
    length_m: float


@dataclass(frozen=True)
class TableRow:
    """mass fraction of body mass; com fraction of length from the proximal end; radii (about
    x, y, z of the segment frame) as fractions of length."""

    mass: float
    com: float
    radii: tuple[float, float, float]


def _limb(mass: float, com: float, sag: float, trans: float, long: float) -> TableRow:
    # thigh/shank: x anteroposterior (de Leva "sagittal" axis), y mediolateral, z longitudinal
    return TableRow(mass, com, (sag, trans, long))


def _foot(mass: float, com: float, sag: float, trans: float, long: float) -> TableRow:
    # foot: x is the long axis, y mediolateral, z vertical
    return TableRow(mass, com, (long, trans, sag))


_WINTER = {
    "thigh": _limb(0.100, 0.433, 0.323, 0.323, 0.149),
    "shank": _limb(0.0465, 0.433, 0.302, 0.302, 0.103),
    "foot": _foot(0.0145, 0.50, 0.475, 0.475, 0.124),
}
TABLES: dict[str, dict[str, TableRow]] = {
    "winter": _WINTER,
    "dempster": _WINTER,
    "de_leva_male": {
        "thigh": _limb(0.1416, 0.4095, 0.329, 0.329, 0.149),
        "shank": _limb(0.0433, 0.4459, 0.255, 0.249, 0.103),
        "foot": _foot(0.0137, 0.4415, 0.257, 0.245, 0.124),
    },
    "de_leva_female": {
        "thigh": _limb(0.1478, 0.3612, 0.369, 0.364, 0.162),
        "shank": _limb(0.0481, 0.4416, 0.271, 0.267, 0.093),
        "foot": _foot(0.0129, 0.4014, 0.299, 0.279, 0.139),
    },
}
CITATIONS = {
    "winter": "Winter D.A. (2009) Biomechanics and Motor Control of Human Movement, 4th ed., Table 4.1",
    "dempster": "Dempster W.T. (1955) WADC TR 55-159, via Winter (2009) Table 4.1",
    "de_leva_male": "de Leva P. (1996) J Biomech 29(9):1223-1230, Table 4 (male)",
    "de_leva_female": "de Leva P. (1996) J Biomech 29(9):1223-1230, Table 4 (female)",
}
HAT_COM_FRACTION = 0.626
HAT_RADIUS_FRACTION = 0.496

# Proximal -> distal unit direction in each segment frame (thigh/shank: -z; foot: +x).
DEFAULT_DISTAL_DIRECTION = {"thigh": np.array([0.0, 0.0, -1.0]), "shank": np.array([0.0, 0.0, -1.0]),
                            "foot": np.array([1.0, 0.0, 0.0])}
_DEFAULT_DIRECTION = {k: v.tolist() for k, v in DEFAULT_DISTAL_DIRECTION.items()}

_TOP_KEYS = {"table", "inertia", "segments", "added_masses"}
_SEG_KEYS = {"mass_scale", "mass_kg", "com_fraction", "com_m", "radii_fraction", "inertia_kgm2",
             "length_scale", "length_m"}
_ADDED_KEYS = {"segment", "mass_kg", "position_fraction", "offset_m", "inertia_kgm2"}


def parallel_axis(mass_kg: float, offset_m: np.ndarray) -> np.ndarray:
    """(3, 3) kg·m² inertia of a point mass at ``offset_m`` (3,) m: m (|d|² E - d dᵀ)."""
    d = np.asarray(offset_m, dtype=float)
    return mass_kg * (float(d @ d) * np.eye(3) - np.outer(d, d))


def combine(parts: list[tuple[float, np.ndarray, np.ndarray]]) -> tuple[float, np.ndarray, np.ndarray]:
    """Combine rigidly joined bodies [(mass kg, com (3,) m, inertia about own COM (3,3))] into
    one: total mass, common COM, inertia about the common COM (parallel-axis theorem)."""
    mass = float(sum(p[0] for p in parts))
    if mass <= 0:
        return 0.0, np.asarray(parts[0][1], dtype=float), np.zeros((3, 3))
    com = sum(p[0] * np.asarray(p[1], dtype=float) for p in parts) / mass
    inertia = sum(np.asarray(p[2], dtype=float) + parallel_axis(p[0], np.asarray(p[1]) - com) for p in parts)
    return mass, np.asarray(com), np.asarray(inertia)


def _num(value: Any, field: str, *, positive: bool = False, nonneg: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ParameterError(field, f"must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ParameterError(field, "must be finite")
    if positive and v <= 0:
        raise ParameterError(field, f"must be > 0, got {v}")
    if nonneg and v < 0:
        raise ParameterError(field, f"must be >= 0, got {v}")
    return v


def _vec(value: Any, field: str, shape: tuple[int, ...]) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(field, f"must be numbers of shape {shape}") from exc
    if a.shape != shape:
        raise ParameterError(field, f"must have shape {shape}, got {a.shape}")
    if not all(math.isfinite(x) for x in a.ravel().tolist()):  # a few numbers: no numpy call
        raise ParameterError(field, "must be finite")
    return a


def _inertia(value: Any, field: str) -> np.ndarray:
    i = _vec(value, field, (3, 3))
    if not np.allclose(i, i.T, rtol=1e-9, atol=1e-12):
        raise ParameterError(field, "inertia tensor must be symmetric")
    if np.min(np.linalg.eigvalsh(i)) <= 0:
        raise ParameterError(field, "inertia tensor must be positive definite")
    return i


def _kind(segment: str) -> str:
    return segment.split("_", 1)[1]


def segment_parameters(
    body_mass_kg: float,
    lengths_m: Mapping[str, float],
    *,
    table: str = "winter",
    params: Mapping[str, Any] | None = None,
    height_m: float | None = None,
    distal_m: Mapping[str, np.ndarray] | None = None,
) -> dict[str, SegmentInertia]:
    """Mass, COM and inertia of ``upper_body`` and the six leg segments.

    body_mass_kg: kg. lengths_m: segment -> length in m (thigh hip->knee, shank knee->ankle,
    foot ankle->toe; ``upper_body`` optional, else 0.288·height_m, else estimated from the thigh
    as 0.288/0.245 of its length). distal_m: segment -> (3,) m, the distal end in the segment
    frame; the COM lies on the line origin -> distal end (default: -z for thigh/shank, +x for
    the foot). params: the P.json dict (table, inertia, segments, added_masses; see
    docs/kinematics.md); its ``table`` wins over the keyword. The table / ``mass_kg`` masses must
    not sum above the body mass; ``mass_scale`` (a what-if) is applied after that check.
    """
    mass_total = _num(body_mass_kg, "body_mass_kg", positive=True)
    if mass_total > MAX_BODY_MASS_KG:
        raise ParameterError("body_mass_kg", f"{mass_total} kg is not a plausible body mass")
    p = dict(params or {})
    unknown = set(p) - _TOP_KEYS
    if unknown:
        raise ParameterError("params", "unknown key(s): " + ", ".join(sorted(unknown)))
    table = p.get("table", table)
    if table not in TABLES:
        raise ParameterError("table", f"unknown table {table!r}; one of {', '.join(TABLES)}")
    rows = TABLES[table]
    with_inertia = p.get("inertia", True)
    if not isinstance(with_inertia, bool):
        raise ParameterError("inertia", "must be true or false")
    overrides = p.get("segments", {}) or {}
    if not isinstance(overrides, Mapping):
        raise ParameterError("segments", "must be an object segment -> overrides")
    for seg, ov in overrides.items():
        if seg not in SEGMENTS:
            raise ParameterError(f"segments.{seg}", f"unknown segment; one of {', '.join(SEGMENTS)}")
        if not isinstance(ov, Mapping):
            raise ParameterError(f"segments.{seg}", "must be an object")
        bad = set(ov) - _SEG_KEYS
        if bad:
            raise ParameterError(f"segments.{seg}", "unknown key(s): " + ", ".join(sorted(bad)))

    lengths = {}
    for seg in LEG_SEGMENTS:
        if seg not in lengths_m:
            raise ParameterError(f"lengths_m.{seg}", "segment length is missing")
        lengths[seg] = _num(lengths_m[seg], f"lengths_m.{seg}", positive=True)
    if "upper_body" in lengths_m:
        lengths["upper_body"] = _num(lengths_m["upper_body"], "lengths_m.upper_body", positive=True)
    elif height_m is not None:
        lengths["upper_body"] = TRUNK_PER_HEIGHT * _num(height_m, "height_m", positive=True)
    else:
        thigh = 0.5 * (lengths["left_thigh"] + lengths["right_thigh"])
        lengths["upper_body"] = TRUNK_PER_HEIGHT / THIGH_PER_HEIGHT * thigh

    # unit directions as Python floats: the per-segment sums below are a few numbers each, cheaper
    # (and the same IEEE operations) in Python than as numpy calls
    directions: dict[str, list[float]] = {}
    for seg in LEG_SEGMENTS:
        if distal_m is not None and seg in distal_m:
            d = _vec(distal_m[seg], f"distal_m.{seg}", (3,))
            n = math.sqrt(d.dot(d))  # np.linalg.norm's value
            if n <= 0:
                raise ParameterError(f"distal_m.{seg}", "distal end coincides with the origin")
            directions[seg] = [x / n for x in d.tolist()]
        else:
            directions[seg] = _DEFAULT_DIRECTION[_kind(seg)]
    directions["upper_body"] = [0.0, 0.0, 1.0]

    out: dict[str, SegmentInertia] = {}
    base_mass: dict[str, float] = {}
    leg_fraction = 2.0 * sum(r.mass for r in rows.values())
    for seg in SEGMENTS:
        ov = overrides.get(seg, {})
        f = f"segments.{seg}"
        if seg == "upper_body":
            row = TableRow(1.0 - leg_fraction, HAT_COM_FRACTION, (HAT_RADIUS_FRACTION,) * 3)
        else:
            row = rows[_kind(seg)]
        length = _num(ov["length_m"], f + ".length_m", positive=True) if "length_m" in ov else lengths[seg]
        if "length_scale" in ov:
            length *= _num(ov["length_scale"], f + ".length_scale", positive=True)
        mass = _num(ov["mass_kg"], f + ".mass_kg", nonneg=True) if "mass_kg" in ov else row.mass * mass_total
        base_mass[seg] = mass
        if "mass_scale" in ov:
            mass *= _num(ov["mass_scale"], f + ".mass_scale", nonneg=True)
        if "com_m" in ov:
            com = _vec(ov["com_m"], f + ".com_m", (3,)).tolist()
        else:
            frac = _num(ov["com_fraction"], f + ".com_fraction") if "com_fraction" in ov else row.com
            scale = frac * length
            com = [scale * x for x in directions[seg]]
        com_norm = math.sqrt(sum(x * x for x in com))
        if com_norm > 1.5 * length:
            raise ParameterError(f + ".com", f"centre of mass {com_norm:.3f} m from the origin "
                                 f"is far outside the segment (length {length:.3f} m)")
        if "inertia_kgm2" in ov:
            inertia = _inertia(ov["inertia_kgm2"], f + ".inertia_kgm2")
        else:
            radii = _vec(ov["radii_fraction"], f + ".radii_fraction", (3,)).tolist() \
                if "radii_fraction" in ov else row.radii
            if any(r < 0 for r in radii):
                raise ParameterError(f + ".radii_fraction", "radii of gyration must be >= 0")
            ix, iy, iz = (mass * ((r * length) * (r * length)) for r in radii)  # m (r L)², diagonal
            inertia = np.array([[ix, 0.0, 0.0], [0.0, iy, 0.0], [0.0, 0.0, iz]])
        out[seg] = SegmentInertia(mass, np.array(com, dtype=float), inertia, length)

    # mass_scale is a what-if (the paper's x0/x1/x2 study) and may exceed the body mass; the
    # masses themselves (table or mass_kg) may not.
    total = sum(base_mass.values())
    if total > mass_total * (1.0 + 1e-9):
        raise ParameterError("segments", f"segment masses sum to {total:.2f} kg, above the body mass "
                             f"{mass_total:.2f} kg")

    added = p.get("added_masses", []) or []
    if not isinstance(added, list):
        raise ParameterError("added_masses", "must be a list")
    for k, am in enumerate(added):
        f = f"added_masses[{k}]"
        if not isinstance(am, Mapping):
            raise ParameterError(f, "must be an object")
        bad = set(am) - _ADDED_KEYS
        if bad:
            raise ParameterError(f, "unknown key(s): " + ", ".join(sorted(bad)))
        seg = am.get("segment")
        if seg not in out:
            raise ParameterError(f + ".segment", f"unknown segment {seg!r}")
        if "mass_kg" not in am:
            raise ParameterError(f + ".mass_kg", "added mass needs mass_kg")
        m_add = _num(am["mass_kg"], f + ".mass_kg", nonneg=True)
        base = out[seg]
        frac = _num(am.get("position_fraction", 0.5), f + ".position_fraction")
        pos = frac * base.length_m * np.array(directions[seg])
        if "offset_m" in am:
            pos = pos + _vec(am["offset_m"], f + ".offset_m", (3,))
        if np.linalg.norm(pos) > 1.5 * base.length_m:
            raise ParameterError(f + ".position", "added mass lies far outside the segment")
        own = _inertia(am["inertia_kgm2"], f + ".inertia_kgm2") if "inertia_kgm2" in am else np.zeros((3, 3))
        mass, com, inertia = combine([(base.mass_kg, base.com_m, base.inertia_kgm2), (m_add, pos, own)])
        out[seg] = SegmentInertia(mass, com, inertia, base.length_m)

    if not with_inertia:
        out = {k: SegmentInertia(v.mass_kg, v.com_m, np.zeros((3, 3)), v.length_m) for k, v in out.items()}
    return out
