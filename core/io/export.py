"""Exports of a gaitid.result/1 document: CSV, OpenSim .mot/.sto, and the C3D with our outputs.

All exporters take the result JSON (docs/result-schema.md) as a dict, so the service can export
a stored result without rerunning anything.

- CSV: one row per frame; column names carry side, joint, component and unit.
- OpenSim ``.mot`` (angles, deg) and ``.sto`` (moments, N·m): Storage format, tab separated.
  Coordinates are named as in OpenSim's gait models, with gaitid's signs: flexion +, adduction +,
  internal rotation +, knee flexion +, ankle dorsiflexion +. Moments in ``.sto`` are generalised
  forces, positive in the direction of the coordinate (OpenSim's convention): hip flexor,
  adductor, internal rotator +; knee flexor +; ankle dorsiflexor +. That is the negative of
  gaitid's sagittal and frontal moments (extensor/plantarflexor +, abductor +) and equal to its
  transverse moment (internal rotator +).
- C3D: the uploaded file with added POINT entries ``<L|R><Hip|Knee|Ankle><Angles|Moment|Power>_gaitid``
  in Plug-in Gait's layout and units: angles deg [flexion, adduction, rotation]; moments
  N·mm/kg [sagittal, frontal, transverse]; powers W/kg in the Z component. They are listed in
  POINT:ANGLES, POINT:MOMENTS and POINT:POWERS so Mokka and Nexus show them as model outputs.
"""

from __future__ import annotations

import csv
import io
import math
import os
import tempfile
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from core.errors import C3DError

SIDES = ("left", "right")
JOINTS = ("hip", "knee", "ankle")
ANGLE_COMPONENTS = ("flexion", "adduction", "rotation")
MOMENT_COMPONENTS = ("sagittal", "frontal", "transverse")
OPENSIM_COORDS = {
    "hip": ("hip_flexion", "hip_adduction", "hip_rotation"),
    "knee": ("knee_angle", "knee_adduction", "knee_rotation"),
    "ankle": ("ankle_angle", "ankle_adduction", "ankle_rotation"),
}
# gaitid moment components -> OpenSim generalised force along the coordinate.
OPENSIM_MOMENT_SIGN = (-1.0, -1.0, 1.0)
SUFFIX = "_gaitid"


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, float):
        return "" if not math.isfinite(v) else repr(v)
    return str(v)


def _component(rows: Sequence[Any] | None, k: int | None, n: int) -> list[Any]:
    if not rows:
        return [None] * n
    if k is None:
        return list(rows)
    return [None if r is None else r[k] for r in rows]


def result_csv(doc: Mapping[str, Any]) -> str:
    """One row per frame: frame, time_s, then per side and joint angles (deg), moments (N·m/kg,
    N·m), power (W/kg) and whether the moment is valid. Empty cell = no value."""
    time_s = list(doc["time_s"])
    n = len(time_s)
    first = int(doc.get("first_frame", 0))
    header = ["frame", "time_s"]
    cols: list[list[Any]] = [list(range(first, first + n)), time_s]
    for side in SIDES:
        sd = doc["sides"].get(side)
        if sd is None:
            continue
        for joint in JOINTS:
            for k, comp in enumerate(ANGLE_COMPONENTS):
                header.append(f"{side}_{joint}_{comp}_deg")
                cols.append(_component(sd.get("angles_deg", {}).get(joint), k, n))
            for k, comp in enumerate(MOMENT_COMPONENTS):
                header.append(f"{side}_{joint}_moment_{comp}_nm_per_kg")
                cols.append(_component(sd.get("moments_nm_per_kg", {}).get(joint), k, n))
            for k, comp in enumerate(MOMENT_COMPONENTS):
                header.append(f"{side}_{joint}_moment_{comp}_nm")
                cols.append(_component(sd.get("moments_nm", {}).get(joint), k, n))
            header.append(f"{side}_{joint}_power_w_per_kg")
            cols.append(_component(sd.get("powers_w_per_kg", {}).get(joint), None, n))
        header.append(f"{side}_moment_valid")
        cols.append(_component(sd.get("moment_valid"), None, n))
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    for row in zip(*cols, strict=True):
        writer.writerow([_cell(v) for v in row])
    return buf.getvalue()


def _storage(
    name: str, header: list[str], cols: list[list[Any]], *, in_degrees: bool, notes: list[str]
) -> str:
    n = len(cols[0])
    lines = [
        name,
        "version=1",
        f"nRows={n}",
        f"nColumns={len(header)}",
        f"inDegrees={'yes' if in_degrees else 'no'}",
    ]
    lines += notes
    lines += ["endheader", "\t".join(header)]
    for i in range(n):
        vals = []
        for c in cols:
            v = c[i]
            vals.append(
                "NaN" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{float(v):.8g}"
            )
        lines.append("\t".join(vals))
    return "\n".join(lines) + "\n"


def _opensim_columns(
    doc: Mapping[str, Any], key: str, suffix: str, signs: Sequence[float]
) -> tuple[list[str], list[list[Any]]]:
    """time + one column per side, joint and OpenSim coordinate of ``doc["sides"][side][key]``."""
    time_s = list(doc["time_s"])
    n = len(time_s)
    header, cols = ["time"], [time_s]
    for side in SIDES:
        sd = doc["sides"].get(side)
        if sd is None:
            continue
        for joint in JOINTS:
            for k, coord in enumerate(OPENSIM_COORDS[joint]):
                header.append(f"{coord}_{side[0]}{suffix}")
                comp = _component(sd.get(key, {}).get(joint), k, n)
                cols.append([None if v is None else signs[k] * v for v in comp])
    return header, cols


def opensim_angles_mot(doc: Mapping[str, Any]) -> str:
    """Joint angles (deg) as an OpenSim .mot; NaN where gaitid has no value."""
    header, cols = _opensim_columns(doc, "angles_deg", "", (1.0, 1.0, 1.0))
    notes = [
        "# gaitid joint angles, deg: flexion +, adduction +, internal rotation +, knee flexion +, "
        "ankle dorsiflexion +"
    ]
    return _storage("gaitid_angles", header, cols, in_degrees=True, notes=notes)


def opensim_moments_sto(doc: Mapping[str, Any]) -> str:
    """Joint moments (N·m) as an OpenSim .sto of generalised forces (positive along the coordinate)."""
    header, cols = _opensim_columns(doc, "moments_nm", "_moment", OPENSIM_MOMENT_SIGN)
    notes = [
        "# gaitid inverse dynamics, N.m, generalised forces positive along each coordinate "
        "(flexor, adductor, internal rotator, knee flexor, ankle dorsiflexor +)"
    ]
    return _storage("gaitid_inverse_dynamics", header, cols, in_degrees=False, notes=notes)


def _array(rows: Sequence[Any] | None, n: int, width: int) -> np.ndarray:
    out = np.full((n, width), np.nan)
    if rows:
        for i, r in enumerate(rows[:n]):
            if r is None:
                continue
            vals = r if isinstance(r, list | tuple) else [r]
            out[i, : len(vals)] = [np.nan if v is None else v for v in vals]
    return out


def _output_points(doc: Mapping[str, Any], n: int) -> dict[str, tuple[str, np.ndarray]]:
    """label -> (group, (n, 3) values in the C3D units)."""
    out: dict[str, tuple[str, np.ndarray]] = {}
    for side in SIDES:
        sd = doc["sides"].get(side)
        if sd is None:
            continue
        s = side[0].upper()
        for joint in JOINTS:
            j = joint.capitalize()
            out[f"{s}{j}Angles{SUFFIX}"] = ("ANGLES", _array(sd.get("angles_deg", {}).get(joint), n, 3))
            out[f"{s}{j}Moment{SUFFIX}"] = (
                "MOMENTS",
                1000.0 * _array(sd.get("moments_nm_per_kg", {}).get(joint), n, 3),
            )
            power = np.full((n, 3), np.nan)
            power[:, 2] = _array(sd.get("powers_w_per_kg", {}).get(joint), n, 1)[:, 0]
            out[f"{s}{j}Power{SUFFIX}"] = ("POWERS", power)
    return out


def _strings(params: Any, group: str, name: str) -> list[str]:
    try:
        value = params[group][name]["value"]
    except KeyError:
        return []
    return [str(v).strip() for v in value]


def c3d_with_results(c3d_bytes: bytes, doc: Mapping[str, Any]) -> bytes:
    """The uploaded C3D with gaitid's angles, moments and powers added as POINT entries."""
    import ezc3d

    with tempfile.TemporaryDirectory(prefix="gaitid-export-") as tmp:
        src = os.path.join(tmp, "in.c3d")
        dst = os.path.join(tmp, "out.c3d")
        with open(src, "wb") as fh:
            fh.write(c3d_bytes)
        try:
            c3d = ezc3d.c3d(src)
        except Exception as exc:  # ezc3d raises RuntimeError/IndexError on bad files
            raise C3DError(f"cannot reopen the stored C3D: {exc}") from None
        points = np.asarray(c3d["data"]["points"])  # (4, n_points, n_frames)
        n = points.shape[2]
        if len(doc["time_s"]) != n:
            raise C3DError(f"the result has {len(doc['time_s'])} frames, the C3D {n}")
        params = c3d["parameters"]
        labels = _strings(params, "POINT", "LABELS") + _strings(params, "POINT", "LABELS2")
        labels = labels[: points.shape[1]]
        new = {k: v for k, v in _output_points(doc, n).items() if k not in labels}
        extra = np.zeros((4, len(new), n))
        for i, (_group, values) in enumerate(new.values()):
            extra[:3, i, :] = values.T
            extra[3, i, :] = 1.0
        c3d["data"]["points"] = np.concatenate([points, extra], axis=1)
        all_labels = labels + list(new)
        c3d["parameters"]["POINT"]["LABELS"]["value"] = all_labels
        descriptions = _strings(params, "POINT", "DESCRIPTIONS")[: points.shape[1]]
        descriptions += [""] * (points.shape[1] - len(descriptions))
        descriptions += [f"gaitid {g.lower()}" for g, _ in new.values()]
        if "DESCRIPTIONS" in params["POINT"]:
            c3d["parameters"]["POINT"]["DESCRIPTIONS"]["value"] = descriptions
        else:
            c3d.add_parameter("POINT", "DESCRIPTIONS", descriptions)
        for group, unit_name, unit in (
            ("ANGLES", "ANGLE_UNITS", "deg"),
            ("MOMENTS", "MOMENT_UNITS", "Nmm"),
            ("POWERS", "POWER_UNITS", "W"),
        ):
            listed = _strings(params, "POINT", group) + [k for k, (g, _) in new.items() if g == group]
            if group in params["POINT"]:
                c3d["parameters"]["POINT"][group]["value"] = listed
            else:
                c3d.add_parameter("POINT", group, listed)
            if unit_name not in params["POINT"]:
                c3d.add_parameter("POINT", unit_name, [unit])
        if "meta_points" in c3d["data"]:
            del c3d["data"]["meta_points"]
        c3d.write(dst)
        with open(dst, "rb") as fh:
            return fh.read()
