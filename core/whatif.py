"""Named what-if presets: the paper's sensitivity studies as P.json parameter sets.

Each preset changes the leg segments (thigh, shank, foot of both sides) the way the paper's
figures 13-17 do; ``preset(name, base)`` merges a preset into an existing parameter set.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from typing import Any

from core.errors import ParameterError

LEG_SEGMENTS = tuple(f"{side}_{seg}" for side in ("left", "right") for seg in ("thigh", "shank", "foot"))


def _each_leg_segment(**values: float) -> dict[str, Any]:
    return {"segments": {seg: dict(values) for seg in LEG_SEGMENTS}}


PRESETS: dict[str, dict[str, Any]] = {
    "inertia_off": {"inertia": False},
    "mass_x0": _each_leg_segment(mass_scale=0.0),
    "mass_x1": _each_leg_segment(mass_scale=1.0),
    "mass_x2": _each_leg_segment(mass_scale=2.0),
    "com_proximal": _each_leg_segment(com_fraction=0.0),
    "com_distal": _each_leg_segment(com_fraction=1.0),
    "length_plus_10pct": {"segments": {s: {"length_scale": 1.1} for s in LEG_SEGMENTS if "foot" not in s}},
    "length_minus_10pct": {"segments": {s: {"length_scale": 0.9} for s in LEG_SEGMENTS if "foot" not in s}},
    "added_4kg_left_shank": {
        "added_masses": [{"segment": "left_shank", "mass_kg": 4.0, "position_fraction": 0.5}]
    },
}


def preset(name: str, base: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The preset merged over ``base`` (segment entries merged key by key)."""
    if name not in PRESETS:
        raise ParameterError("preset", f"unknown preset {name!r}; known: {', '.join(sorted(PRESETS))}")
    out: dict[str, Any] = copy.deepcopy(dict(base or {}))
    extra = copy.deepcopy(PRESETS[name])
    for seg, values in extra.pop("segments", {}).items():
        out.setdefault("segments", {}).setdefault(seg, {}).update(values)
    if "added_masses" in extra:
        out["added_masses"] = list(out.get("added_masses", [])) + extra.pop("added_masses")
    out.update(extra)
    return out
