"""Read a C3D file (path or bytes) into a :class:`core.trial.Trial`, in SI units and the lab frame.

ezc3d does the reading; this module checks the bytes first (:func:`check_c3d_bytes`), then turns
ezc3d's arrays into the trial: markers in m (NaN when missing), Plug-in Gait segment points and
model outputs apart, analog channels, force plates (``core.forceplates``), EVENT group, subject
(PROCESSING / SUBJECTS). Every file is rotated into the gaitid lab frame (X walking, Y left, Z up):
see docs/c3d-reading.md for how the vertical and the walking direction are found.
"""

from __future__ import annotations

import math
import os
import re
import tempfile
import warnings
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any, Literal

import numpy as np

from core.errors import C3DError, CoreError, MissingDataError, UnsupportedPlateError
from core.filtering import FilterSpec
from core.forceplates import (
    CHANNELS_PER_TYPE,
    SUPPORTED_TYPES,
    plate_local_wrench,
    plates_at_points,
    push_direction,
)
from core.frames import nanmedian_columns
from core.io.c3d_check import check_c3d_bytes, declared_counts, header_and_parameters
from core.trial import Analog, Event, EventKind, ForcePlate, Markers, ModelOutput, Side, Subject, Trial

__all__ = ["check_c3d_bytes", "read_c3d", "read_c3d_isolated", "lab_rotation"]

VerticalAxis = Literal["auto", "x", "y", "z"]

_LENGTH = {"mm": 1e-3, "m": 1.0, "cm": 1e-2, "dm": 0.1}
_OUTPUT_GROUPS = {"ANGLES": "angle", "FORCES": "force", "MOMENTS": "moment", "POWERS": "power"}
_OUTPUT_UNITS = {"angle": "deg", "force": "N/kg", "moment": "N·m/kg", "power": "W/kg"}
_PIG_SEGMENTS = ("PEL", "HED", "TRX", "CSP", "SAC") + tuple(
    s + seg for s in "LR" for seg in ("FE", "TI", "FO", "TO", "CL", "HU", "RA", "HN")
)
_SEGMENT_POINT = re.compile(r"^(" + "|".join(_PIG_SEGMENTS) + r")[OALP]$")
_PELVIS = ("LASI", "RASI", "LPSI", "RPSI", "SACR", "L_IAS", "R_IAS", "L_IPS", "R_IPS", "SACRUM",
           "L ASIS", "R ASIS", "VSAC", "PELO")  # fmt: skip
_FOOT_PART = re.compile("HEE|TOE|FCC|FM1|FM5|MET")
_PELVIS_NORM = frozenset(p.replace(" ", "").replace("_", "") for p in _PELVIS)


# --------------------------------------------------------------------------- ezc3d access


def _load(source: str | Path | bytes) -> Any:
    """ezc3d.c3d of the source, after the structural check; ezc3d errors become C3DError."""
    import ezc3d

    if isinstance(source, bytes | bytearray | memoryview):
        data = bytes(source)
        _precheck(data)
        fd, name = tempfile.mkstemp(suffix=".c3d", prefix="gaitid-")
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
            return _ezc3d_read(ezc3d, name)
        finally:
            os.unlink(name)
    path = Path(source)
    try:
        with path.open("rb") as fh:
            size = os.fstat(fh.fileno()).st_size
            head = header_and_parameters(fh)
    except OSError as exc:
        raise C3DError(f"cannot read C3D file {path.name!r}: {exc.strerror or exc}") from exc
    _precheck(head, size)
    return _ezc3d_read(ezc3d, str(path))


def _precheck(data: bytes, size: int | None = None) -> None:
    if declared_counts(data, size=size).frames == 0:
        raise MissingDataError("the C3D file has zero frames")


def _ezc3d_read(ezc3d: Any, name: str) -> Any:
    try:
        return _lean_c3d(ezc3d, name)
    except CoreError:
        raise
    except Exception as exc:  # ezc3d raises RuntimeError/ValueError/IndexError/MemoryError...
        msg = str(exc).strip() or type(exc).__name__
        raise C3DError(f"not a readable C3D file: {msg}") from exc


def _lean_c3d(ezc3d: Any, name: str) -> dict[str, Any]:
    """What ``ezc3d.c3d(name)`` holds that read_c3d uses, from the same C++ reader and with the
    same values: header rates and first frame, points, residuals, analogs and the parameters
    (each converted on first look-up, as ``ezc3d.c3d`` converts it). The camera masks, the
    rotations and the parameters nothing asks for are never converted."""
    sw = ezc3d.ezc3d
    c = sw.c3d(name, sw.Options(keepParametersTrailingSpaces=False, ignoreBadFormatting=False))
    h = c.header()
    rate, spf = h.frameRate(), h.nbAnalogByFrame()
    return {
        "header": {"points": {"frame_rate": rate, "first_frame": h.firstFrame()},
                   "analogs": {"frame_rate": spf * rate}},
        "parameters": _Parameters(sw, c),
        "data": {"points": c.get_points(), "meta_points": {"residuals": c.get_point_residuals()},
                 "analogs": c.get_analogs()},
    }


class _Parameters:
    """Group name -> {parameter name -> {"value": ...}} like ``ezc3d.c3d(...)["parameters"]``
    (KeyError if absent); each parameter is converted when it is first looked up."""

    def __init__(self, sw: Any, c: Any) -> None:
        self._sw, self._c, self._params = sw, c, c.parameters()  # c keeps the parameters alive
        self._index: dict[str, list[Any]] = {}
        for i in range(self._params.nbGroups()):
            g = self._params.group(i)
            self._index.setdefault(g.name(), []).append(g)
        self._groups: dict[str, _Group] = {}

    def __getitem__(self, group: str) -> _Group:
        out = self._groups.get(group)
        if out is None:
            out = self._groups[group] = _Group(self._sw, self._index[group], owner=self._c)
        return out


class _Group(Mapping[str, dict[str, Any]]):
    """One group's parameters by name; where a file repeats a group, the last one wins (as in
    ``ezc3d.c3d``). Names come from ezc3d only when iterated; values on first lookup."""

    def __init__(self, sw: Any, groups: list[Any], *, owner: Any) -> None:
        # The ezc3d groups are views into the C++ file object: ``owner`` (that object) keeps it
        # alive. Not the _Parameters: that would be a reference cycle, and the whole C++ file
        # would wait for the garbage collector instead of going when the last user drops it.
        self._sw, self._groups, self._owner = sw, groups, owner
        self._values: dict[str, dict[str, Any]] = {}
        self._listed: dict[str, Any] | None = None  # name -> parameter, once iterated

    def __getitem__(self, name: str) -> dict[str, Any]:
        hit = self._values.get(name)
        if hit is None:
            p = self._find(name)
            if p is None:
                raise KeyError(name)
            hit = self._values[name] = {"value": _parameter_value(self._sw, p)}
        return hit

    def first_number(self, name: str) -> float | None:
        """The parameter's first value if it is a finite number (None: absent, text or empty),
        without converting the rest."""
        hit = self._values.get(name)
        if hit is not None:
            return _first_finite(hit["value"])
        p = self._find(name)
        if p is None:
            return None
        t, sw = p.type(), self._sw
        if t == sw.FLOAT:
            values = p.valuesAsDouble()
        elif t == sw.INT:
            values = p.valuesAsInt()
        elif t == sw.BYTE:
            values = p.valuesAsByte()
        else:
            return None
        x = float(values[0]) if len(values) else math.nan
        return x if math.isfinite(x) else None

    def _find(self, name: str) -> Any:
        if self._listed is not None:
            return self._listed.get(name)
        for g in reversed(self._groups):
            if g.isParameter(name):
                return g.parameter(name)
        return None

    def _all_names(self) -> list[str]:
        if self._listed is None:
            self._listed = {p.name(): p for g in self._groups for p in g.parameters()}  # the last wins
        return list(self._listed)

    def __iter__(self) -> Iterator[str]:
        return iter(self._all_names())

    def __len__(self) -> int:
        return len(self._all_names())


def _parameter_value(sw: Any, p: Any) -> Any:
    """A parameter's value exactly as ``ezc3d.c3d`` converts it (arrays in Fortran order, strings)."""
    t = p.type()
    if t == sw.BYTE:
        return np.array(p.valuesAsByte(), dtype="int").reshape(p.dimension(), order="F")
    if t == sw.INT:
        return np.array(p.valuesAsInt(), dtype="int").reshape(p.dimension(), order="F")
    if t == sw.FLOAT:
        return np.array(p.valuesAsDouble()).reshape(p.dimension(), order="F")
    if t == sw.CHAR:
        return list(p.valuesAsString())
    raise C3DError("not a readable C3D file: parameter data type not recognized")


def _value(params: Any, group: str, name: str, default: Any = None) -> Any:
    try:
        return params[group][name]["value"]
    except (KeyError, TypeError, IndexError):
        return default


def _strings(params: Any, group: str, name: str) -> list[str]:
    """A string parameter plus its continuations (LABELS2, LABELS3, ...), trimmed."""
    out: list[str] = []
    for i in range(1, 10):
        v = _value(params, group, name if i == 1 else f"{name}{i}")
        if v is None:
            if i == 1:
                continue
            break
        out.extend(str(s).strip() for s in (v if isinstance(v, list | tuple) else [v]))
    return out


def _first_number(params: _Parameters, group: str, name: str) -> float | None:
    try:
        return params[group].first_number(name)
    except KeyError:
        return None


def _first_finite(v: Any) -> float | None:
    """The first element of a parameter value if it is a finite number, else None."""
    if v is None:
        return None
    a = np.asarray(v).ravel()
    if a.size == 0 or a.dtype.kind not in "iuf":
        return None
    x = float(a[0])
    return x if np.isfinite(x) else None


def _unique(labels: list[str]) -> list[str]:
    seen: dict[str, int] = {}
    out: list[str] = []
    for i, lbl in enumerate(labels):
        base = lbl or f"point_{i + 1}"
        k = seen.get(base, 0) + 1
        seen[base] = k
        out.append(base if k == 1 else f"{base}_{k}")
    return out


# --------------------------------------------------------------------------- lab frame


def lab_rotation(up: np.ndarray, forward: np.ndarray) -> np.ndarray:
    """(3, 3) R with rows (forward, up × forward, up): x_lab = R @ x_file; both unit file axes."""
    u = [float(x) for x in np.asarray(up).ravel()]
    f = [float(x) for x in np.asarray(forward).ravel()]
    left = [u[1] * f[2] - u[2] * f[1], u[2] * f[0] - u[0] * f[2], u[0] * f[1] - u[1] * f[0]]  # up × forward
    return np.array([f, left, u])


def _snap(v: np.ndarray) -> np.ndarray:
    """The signed file axis nearest to direction v."""
    k = int(np.argmax(np.abs(v)))
    out = np.zeros(3)
    out[k] = 1.0 if v[k] >= 0 else -1.0
    return out


def _nanmean_markers(pos: np.ndarray) -> np.ndarray:
    """``np.nanmean(pos, axis=1)`` of (n_frames, n, 3) (the same sums; NaN, no warning, where a frame
    has no value)."""
    missing = np.isnan(pos)
    total = np.where(missing, 0.0, pos).sum(axis=1)
    count = pos.shape[1] - missing.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return total / count


def _nanmedian(x: np.ndarray) -> float:
    return float(nanmedian_columns(x.reshape(-1, 1))[0])


def _vertical_from_markers(pos: np.ndarray, labels: list[str]) -> np.ndarray:
    """Up axis from marker geometry: little centroid travel, largest body extent, pelvis above feet."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        centroid = _nanmean_markers(pos)
        ok = np.isfinite(centroid).all(axis=1)
        travel = np.ptp(centroid[ok], axis=0) if ok.any() else np.zeros(3)
        spread = nanmedian_columns(np.nanmax(pos, axis=1) - np.nanmin(pos, axis=1))
    spread = np.nan_to_num(spread)
    candidates = [k for k in range(3) if travel[k] < max(0.3, 0.5 * travel.max())]
    k = max(candidates or [0, 1, 2], key=lambda i: spread[i])
    up = np.zeros(3)
    norm = [lbl.replace(" ", "").replace("_", "").upper() for lbl in labels]
    pelvis = [i for i, n in enumerate(norm) if n in _PELVIS_NORM]
    feet = [i for i, n in enumerate(norm) if _FOOT_PART.search(n)]
    if pelvis and feet:
        d = _nanmedian(pos[:, pelvis, k]) - _nanmedian(pos[:, feet, k])
    else:
        d = _nanmedian(pos[:, :, k])
    up[k] = 1.0 if not np.isfinite(d) or d >= 0 else -1.0
    return up


def _forward_from_markers(
    pos: np.ndarray, labels: list[str], up: np.ndarray, cols: list[int] | None = None
) -> np.ndarray:
    """Walking direction: horizontal travel of the pelvis (or all-marker) centroid, snapped to an axis.

    pos: (n_frames, n, 3) file frame; labels: of the markers, which are ``pos[:, cols]`` (None:
    every column of pos)."""
    cols = list(range(pos.shape[1])) if cols is None else cols
    norm = [lbl.replace(" ", "").replace("_", "").upper() for lbl in labels]
    sel = [cols[i] for i, n in enumerate(norm) if n in _PELVIS_NORM]
    c = _nanmean_markers(pos[:, sel or cols, :])
    ok = np.flatnonzero(np.isfinite(c).all(axis=1))
    horizontal = [k for k in range(3) if up[k] == 0]
    default = np.zeros(3)
    default[horizontal[0]] = 1.0
    if ok.size < 2:
        return default
    d = c[ok[-1]] - c[ok[0]]
    d[up != 0] = 0.0
    if np.linalg.norm(d) < 0.25:  # standing still: keep the file's first horizontal axis
        return default
    return _snap(d)


# --------------------------------------------------------------------------- pieces


def _points(c: Any, params: Any) -> tuple[list[str], np.ndarray]:
    """Labels (trimmed) and (n_frames, n_points, 3) positions in m; NaN where missing."""
    pts = np.asarray(c["data"]["points"], dtype=float)
    n_points = pts.shape[1]
    labels = _strings(params, "POINT", "LABELS")[:n_points]
    labels += [""] * (n_points - len(labels))
    units = (_strings(params, "POINT", "UNITS") or ["mm"])[0].lower()
    factor = _LENGTH.get(units, 1e-3)
    p3 = pts[:3] * factor  # (3, n_points, n_frames), contiguous: each coordinate a plane
    res = c["data"]["meta_points"].get("residuals")
    missing = (p3[0] == 0.0) & (p3[1] == 0.0) & (p3[2] == 0.0)  # (n_points, n_frames)
    if res is not None:
        r = np.asarray(res, dtype=float)
        if r.ndim == 3 and r.shape[1:] == (n_points, p3.shape[2]):
            missing |= r[0] < 0
    np.copyto(p3, np.nan, where=missing)
    return labels, p3.transpose(2, 1, 0)


def _rotated(xyz: np.ndarray, cols: list[int], R: np.ndarray) -> np.ndarray:
    """(n_frames, len(cols), 3) C-ordered ``xyz[:, cols, :] @ R.T``; xyz (n_frames, n_points, 3) the
    transposed view :func:`_points` returns. The lab rotation is a signed permutation of the file
    axes: then each lab axis is one file plane times +-1, the same values as the product."""
    perm = np.argmax(np.abs(R), axis=1)
    sign = R[np.arange(3), perm]
    if not (np.all(np.abs(sign) == 1.0) and np.count_nonzero(R) == 3):
        return xyz[:, cols, :] @ R.T
    planes = xyz.transpose(2, 1, 0)  # (3, n_points, n_frames)
    out = np.empty((xyz.shape[0], len(cols), 3))
    for i in range(3):
        np.multiply(planes[perm[i]][cols].T, sign[i], out=out[:, :, i])
    return out


def _analog(c: Any, params: Any, point_rate: float, n_frames: int) -> Analog | None:
    a = np.asarray(c["data"]["analogs"], dtype=float)
    if a.ndim != 3 or a.shape[1] == 0 or a.shape[2] == 0:
        return None
    values = a[0].T
    n_ch = values.shape[1]
    rate = float(c["header"]["analogs"]["frame_rate"] or 0.0) or (
        _first_number(params, "ANALOG", "RATE") or 0.0
    )
    spf = int(round(rate / point_rate)) if point_rate > 0 else 0
    if spf < 1 or values.shape[0] != n_frames * spf:
        spf = values.shape[0] // max(n_frames, 1)
        if spf < 1 or values.shape[0] != n_frames * spf:
            raise C3DError(
                f"analog data has {values.shape[0]} samples, not a whole number per point frame ({n_frames})"
            )
        rate = spf * point_rate
    labels = _strings(params, "ANALOG", "LABELS")[:n_ch]
    labels = _unique(labels + [""] * (n_ch - len(labels)))
    units = _strings(params, "ANALOG", "UNITS")[:n_ch]
    units += [""] * (n_ch - len(units))
    return Analog(
        labels=tuple(labels[:n_ch]), units=tuple(units), values=values, rate_hz=rate, samples_per_frame=spf
    )


def _plate_table(params: Any, n_channels: int) -> list[dict[str, Any]]:
    """FORCE_PLATFORM entries as dicts; raise on unsupported types or channel layouts."""
    used = _first_number(params, "FORCE_PLATFORM", "USED")
    n = int(used) if used else 0
    if n <= 0:
        return []
    types = np.asarray(_value(params, "FORCE_PLATFORM", "TYPE", []), dtype=float).ravel()
    if types.size < n:
        raise UnsupportedPlateError(f"FORCE_PLATFORM:TYPE lists {types.size} types for {n} plates")
    channel = np.asarray(_value(params, "FORCE_PLATFORM", "CHANNEL", []), dtype=float)
    if channel.ndim == 1:
        channel = channel.reshape(-1, 1) if n == 1 else channel.reshape(-1, n)  # (k, n)
    if channel.ndim != 2 or channel.shape[1] < n:
        raise UnsupportedPlateError(f"FORCE_PLATFORM:CHANNEL does not list channels for {n} plates")
    corners = np.asarray(_value(params, "FORCE_PLATFORM", "CORNERS", []), dtype=float)
    if corners.size < 12 * n:
        raise UnsupportedPlateError(f"FORCE_PLATFORM:CORNERS does not hold 4 corners for {n} plates")
    corners = corners.reshape(3, 4, -1) if corners.ndim != 3 else corners
    origin = np.asarray(_value(params, "FORCE_PLATFORM", "ORIGIN", []), dtype=float)
    if origin.size < 3 * n:
        raise UnsupportedPlateError(f"FORCE_PLATFORM:ORIGIN does not hold 3 values for {n} plates")
    origin = origin.reshape(3, -1) if origin.ndim != 2 else origin
    cal = np.asarray(_value(params, "FORCE_PLATFORM", "CAL_MATRIX", []), dtype=float)
    zero = np.asarray(_value(params, "FORCE_PLATFORM", "ZERO", []), dtype=float).ravel()
    out = []
    for i in range(n):
        t = int(types[i])
        if t not in SUPPORTED_TYPES:
            raise UnsupportedPlateError(f"force plate {i + 1} has type {t}; supported types are 1, 2, 3, 4")
        k = CHANNELS_PER_TYPE[t]
        if channel.shape[0] < k:
            raise UnsupportedPlateError(
                f"force plate {i + 1} (type {t}) needs {k} channels, "
                f"FORCE_PLATFORM:CHANNEL lists {channel.shape[0]}"
            )
        chans = [int(x) for x in channel[:k, i]]
        bad = [x for x in chans if not 1 <= x <= n_channels]
        if bad:
            raise UnsupportedPlateError(
                f"force plate {i + 1} uses analog channel(s) {bad}, "
                f"but the file has {n_channels} analog channels"
            )
        cm = None
        if t == 4:
            if (
                cal.ndim != 3
                or cal.shape[0] < 6
                or cal.shape[1] < 6
                or cal.shape[2] <= i
                or not np.any(cal[:6, :6, i])
            ):
                raise UnsupportedPlateError(f"force plate {i + 1} is type 4 but has no (non-zero) CAL_MATRIX")
            cm = cal[:6, :6, i]
        c_i = corners[:, :, i].T
        if not np.all(np.isfinite(c_i)) or not np.all(np.isfinite(origin[:, i])):
            raise UnsupportedPlateError(f"force plate {i + 1} has non-finite CORNERS or ORIGIN")
        z = (int(zero[0]), int(zero[1])) if zero.size >= 2 and np.all(np.isfinite(zero[:2])) else None
        out.append(
            {
                "index": i + 1,
                "type": t,
                "channels": chans,
                "corners": c_i,
                "origin": origin[:, i],
                "cal": cm,
                "zero": z,
            }
        )
    return out


def _events(params: Any) -> list[Event]:
    """EVENT:TIMES (2 x N or flattened minute/second pairs), CONTEXTS, LABELS -> events."""
    used = _first_number(params, "EVENT", "USED")
    if not used:
        return []
    n = int(used)
    times = np.asarray(_value(params, "EVENT", "TIMES", []), dtype=float)
    if times.ndim == 2 and times.shape[0] == 2:
        t = 60.0 * times[0] + times[1]
    elif times.ndim == 1 and times.size >= 2 * n:
        t = 60.0 * times[0 : 2 * n : 2] + times[1 : 2 * n : 2]
    elif times.ndim == 2 and times.shape[1] == 2:
        t = 60.0 * times[:, 0] + times[:, 1]
    else:
        return []
    labels = _strings(params, "EVENT", "LABELS")
    contexts = _strings(params, "EVENT", "CONTEXTS")
    out: list[Event] = []
    for i in range(min(n, t.size)):
        label = labels[i] if i < len(labels) else ""
        ctx = contexts[i] if i < len(contexts) else ""
        parsed = _parse_event(label, ctx)
        if parsed is None or not np.isfinite(t[i]):
            continue
        side, kind = parsed
        out.append(Event(time_s=float(t[i]), side=side, kind=kind, source="file"))
    return sorted(out, key=lambda e: e.time_s)


def _parse_event(label: str, context: str) -> tuple[Side, EventKind] | None:
    lab = label.strip().lower()
    ctx = context.strip().lower()
    side: Side | None = None
    if ctx.startswith("l"):
        side = "left"
    elif ctx.startswith("r"):
        side = "right"
    compact = lab.replace(" ", "").replace("_", "")
    if side is None:
        if compact.startswith("left") or (compact[:1] == "l" and len(compact) <= 4):
            side = "left"
        elif compact.startswith("right") or (compact[:1] == "r" and len(compact) <= 4):
            side = "right"
    for prefix in ("left", "right"):
        if compact.startswith(prefix):
            compact = compact[len(prefix) :]
    if len(compact) <= 4 and compact[:1] in ("l", "r"):
        compact = compact[1:]
    if compact in ("footstrike", "hs", "fs", "ic", "heelstrike", "initialcontact", "strike"):
        kind: EventKind = "foot_strike"
    elif compact in ("footoff", "to", "fo", "toeoff", "off"):
        kind = "foot_off"
    else:
        return None
    return (side, kind) if side else None


_OFFSET_KEYS = (
    ("static_plantar_flexion", "staticplantflex"),
    ("static_rotation_offset", "staticrotoff"),
    ("thigh_rotation", "thighrotation"),
    ("shank_rotation", "shankrotation"),
    ("tibial_torsion", "tibialtorsion"),
)
_LENGTH_KEYS = {
    "height_m": ("height", "bodyheight"),
    "leg_length_left_m": ("lleglength", "leglengthleft"),
    "leg_length_right_m": ("rleglength", "leglengthright"),
    "knee_width_left_m": ("lkneewidth", "kneewidthleft"),
    "knee_width_right_m": ("rkneewidth", "kneewidthright"),
    "ankle_width_left_m": ("lanklewidth", "anklewidthleft"),
    "ankle_width_right_m": ("ranklewidth", "anklewidthright"),
    "inter_asis_m": ("interasisdistance", "interasis", "asisdistance"),
    "marker_diameter_m": ("markerdiameter",),
}
_MASS_KEYS = ("bodymass", "weight", "mass")
# Parameter names (spaces and underscores dropped, lower case) that _subject reads.
_SUBJECT_KEYS = frozenset(
    _MASS_KEYS
    + tuple(k for names in _LENGTH_KEYS.values() for k in names)
    + tuple(s + key for s in "lr" for _, key in _OFFSET_KEYS)
)


def _subject(params: _Parameters) -> Subject:
    """Anthropometrics from PROCESSING (Vicon and Qualisys names) or SUBJECTS; zeros are unknown."""
    found: dict[str, float] = {}
    for group in ("SUBJECTS", "PROCESSING"):
        try:
            g = params[group]
        except KeyError:
            continue
        for key in g:
            norm = key.replace(" ", "").replace("_", "").lower()
            if norm not in _SUBJECT_KEYS:
                continue
            x = g.first_number(key)
            if x is not None:
                found[norm] = x

    def pick(*names: str) -> float | None:
        for n in names:
            v = found.get(n)
            if v is not None and v != 0.0:
                return v
        return None

    def length(*names: str) -> float | None:
        v = pick(*names)
        if v is None or v <= 0:
            return None
        return v * 1e-3 if v > 3.0 else v  # mm above 3, m below (no gait length in m exceeds 3)

    mass = pick(*_MASS_KEYS)
    offsets_raw = {
        f"{side}_{name}": pick(f"{s}{key}")
        for side, s in (("left", "l"), ("right", "r"))
        for name, key in _OFFSET_KEYS
    }
    values = {k: v for k, v in offsets_raw.items() if v is not None}
    # Plug-in Gait stores radians; a value beyond pi/2 cannot be one of these offsets in radians.
    degrees = any(abs(v) > np.pi / 2 for v in values.values())
    offsets = {k: float(np.deg2rad(v)) if degrees else float(v) for k, v in values.items()}
    return Subject(
        mass_kg=mass if mass is not None and mass > 0 else None,
        **{field: length(*names) for field, names in _LENGTH_KEYS.items()},
        static_offsets_rad=offsets,
    )


# --------------------------------------------------------------------------- read_c3d


def read_c3d(
    source: str | Path | bytes,
    *,
    vertical_axis: VerticalAxis = "auto",
    cop_threshold_n: float = 20.0,
    plate_filter: FilterSpec | None = None,
) -> Trial:
    """Read a C3D file into a Trial (SI units, lab frame X walking, Y left, Z up).

    source: a path or the file's bytes (checked with :func:`check_c3d_bytes` before ezc3d).
    vertical_axis: "auto" (from the loaded plates' push, else the marker geometry) or the file
    axis that points up ("x", "y", "z"). cop_threshold_n: vertical force (N) above which a plate
    is loaded (COP defined). plate_filter: low-pass applied to plate channels before sampling at
    the point rate (None: ``FilterSpec()``, the kinematics default).
    Raises C3DError (unreadable), MissingDataError (no frames / markers / all NaN),
    UnsupportedPlateError (plate type or channel layout).
    """
    if vertical_axis not in ("auto", "x", "y", "z"):
        from core.errors import ParameterError

        raise ParameterError("vertical_axis", f"must be auto, x, y or z, got {vertical_axis!r}")
    c = _load(source)
    params = c["parameters"]
    rate = float(c["header"]["points"]["frame_rate"] or 0.0) or (
        _first_number(params, "POINT", "RATE") or 0.0
    )
    if not np.isfinite(rate) or rate <= 0:
        raise C3DError(f"C3D point rate is {rate} Hz")
    labels, xyz = _points(c, params)
    n_frames = xyz.shape[0]
    if n_frames == 0:
        raise MissingDataError("the C3D file has zero frames")
    # ezc3d's header first_frame is the C3D first frame minus one: (first_frame + i) / rate is the
    # capture time the EVENT group and the other tools use.
    first_frame = int(c["header"]["points"]["first_frame"])

    output_labels: dict[str, str] = {}
    for grp, kind in _OUTPUT_GROUPS.items():
        for lbl in _strings(params, "POINT", grp):
            output_labels.setdefault(lbl, kind)
    unique = _unique(labels)
    marker_idx, seg_idx, out_idx = [], [], []
    for i, raw in enumerate(labels):
        if raw in output_labels:
            out_idx.append(i)
        elif _SEGMENT_POINT.match(raw):
            seg_idx.append(i)
        else:
            marker_idx.append(i)
    if not marker_idx:
        raise MissingDataError("the C3D file has no markers")
    if not any(np.isfinite(xyz[:, i, :]).any() for i in marker_idx):
        raise MissingDataError("every marker is missing (NaN) in every frame")
    mlabels = [unique[i] for i in marker_idx]

    analog = _analog(c, params, rate, n_frames)
    table = _plate_table(params, analog.values.shape[1] if analog is not None else 0)
    if table and analog is None:
        raise UnsupportedPlateError("FORCE_PLATFORM lists plates but the file has no analog channels")

    # Lab frame: up from the plates' loaded push (force-weighted), else markers or the override.
    length = _LENGTH.get((_strings(params, "POINT", "UNITS") or ["mm"])[0].lower(), 1e-3)
    local = []  # per plate: force and moment in plate axes (analog rate), independent of the lab frame
    for p in table:
        assert analog is not None
        cols = [ch - 1 for ch in p["channels"]]
        contiguous = cols == list(range(cols[0], cols[0] + len(cols)))  # then a view, copied once below
        channels = analog.values[:, cols[0] : cols[0] + len(cols)] if contiguous else analog.values[:, cols]
        local.append(
            plate_local_wrench(
                channels, units=[analog.units[j] for j in cols], plate_type=p["type"],
                origin=p["origin"] * length, cal_matrix=p["cal"], zero_frames=p["zero"],
                samples_per_frame=analog.samples_per_frame, n_frames=n_frames,
            )  # fmt: skip
        )
    if vertical_axis != "auto":
        up = np.zeros(3)
        up["xyz".index(vertical_axis)] = 1.0
    else:
        push = np.zeros(3)
        for p, fm in zip(table, local, strict=True):
            assert analog is not None  # one sample per frame is plenty to tell which way is up
            d, peak = push_direction(fm[:: analog.samples_per_frame, 0:3], corners=p["corners"])
            if peak > 4 * cop_threshold_n:
                push += d * peak
        if np.linalg.norm(push) > 0:
            up = _snap(push)
        else:
            up = _vertical_from_markers(xyz[:, marker_idx, :], mlabels)
    forward = _forward_from_markers(xyz, mlabels, up, marker_idx)
    R = lab_rotation(up, forward)

    plates: list[ForcePlate] = []
    spec = plate_filter or FilterSpec()
    corners_lab = [(p["corners"] * length) @ R.T for p in table]
    at_points = (
        plates_at_points(
            local, corners_m=corners_lab, samples_per_frame=analog.samples_per_frame, n_frames=n_frames,
            analog_rate_hz=analog.rate_hz, threshold_n=cop_threshold_n, spec=spec,
        )  # fmt: skip
        if analog is not None and table
        else []
    )
    for p, c_lab, fm, at_p in zip(table, corners_lab, local, at_points, strict=True):
        origin_used = p["origin"] * length
        if origin_used[2] > 0:
            origin_used = -origin_used
        plates.append(
            ForcePlate(index=p["index"], plate_type=p["type"], corners=c_lab, origin=origin_used,
                       channels=tuple(p["channels"]), at_points=at_p, local_force=fm[:, 0:3],
                       local_moment=fm[:, 3:6], threshold_n=cop_threshold_n)
        )  # fmt: skip

    markers = Markers(labels=tuple(mlabels), positions=_rotated(xyz, marker_idx, R), rate_hz=rate,
                      first_frame=first_frame)
    seg_lab = _rotated(xyz, seg_idx, R)
    segment_points = {unique[i]: seg_lab[:, k, :] for k, i in enumerate(seg_idx)}
    outputs: dict[str, ModelOutput] = {}
    raw_pts = np.transpose(np.asarray(c["data"]["points"], dtype=float)[:3], (2, 1, 0))  # a view
    angle_units = (_strings(params, "POINT", "ANGLE_UNITS") or ["deg"])[0].lower() if out_idx else "deg"
    for i in out_idx:
        kind = output_labels[labels[i]]
        v = raw_pts[:, i, :].copy()
        v[np.isnan(xyz[:, i, 0])] = np.nan  # missing (residual < 0 or all zero)
        if kind == "moment":
            v = v * 1e-3  # Plug-in Gait: N·mm/kg whatever POINT:MOMENT_UNITS says
        elif kind == "angle":
            if angle_units.startswith("rad"):
                v = np.rad2deg(v)
        outputs[unique[i]] = ModelOutput(label=unique[i], kind=kind, unit=_OUTPUT_UNITS[kind], values=v)

    mtype = _strings(params, "PROCESSING", "Measurement type")
    return Trial(
        markers=markers,
        analog=analog,
        plates=tuple(plates),
        events=tuple(_events(params)),
        subject=_subject(params),
        segment_points=segment_points,
        model_outputs=outputs,
        lab_rotation=R,
        measurement_type=mtype[0] if mtype and mtype[0] else None,
    )


def _child(conn: Any, source: str | Path | bytes, kwargs: dict[str, Any], memory_mb: int) -> None:
    import faulthandler
    import resource

    faulthandler.disable()  # a crash here is expected and reported by the parent
    resource.setrlimit(resource.RLIMIT_AS, (memory_mb << 20, memory_mb << 20))
    try:
        conn.send(("ok", read_c3d(source, **kwargs)))
    except CoreError as exc:
        conn.send(("core", exc))
    except BaseException as exc:  # MemoryError and the like inside the limited child
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
    finally:
        conn.close()


def read_c3d_isolated(
    source: str | Path | bytes, *, timeout_s: float = 30.0, memory_mb: int = 2048, **kwargs: Any
) -> Trial:
    """``read_c3d`` in a forked child with a memory limit (MiB) and a timeout (s).

    For untrusted uploads: some corrupted files that pass ``check_c3d_bytes`` still make ezc3d
    crash (segfault) or allocate without bound; here that becomes a ``C3DError`` instead of taking
    the caller down. kwargs are passed to ``read_c3d``. Costs a fork and a pickle of the Trial.
    """
    import multiprocessing as mp

    ctx = mp.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(child, source, kwargs, memory_mb), daemon=True)
    proc.start()
    child.close()
    try:
        if not parent.poll(timeout_s):
            raise C3DError(f"reading the C3D file took longer than {timeout_s:g} s (corrupt counts?)")
        try:
            status, payload = parent.recv()
        except EOFError as exc:
            raise C3DError("the C3D reader crashed on this file (corrupt parameter section?)") from exc
    finally:
        if proc.is_alive():
            proc.kill()
        proc.join(5)
        parent.close()
    if status == "ok":
        return payload
    if status == "core":
        raise payload
    raise C3DError(f"not a readable C3D file: {payload}")
