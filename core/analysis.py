"""The whole pipeline: a Trial in, joint angles, moments, powers and gait cycles out.

``analyze(trial, subject=..., options=...)`` runs every stage; ``run_variant`` reruns only the
segment parameters, the RNEA and the cycles on the stored kinematic state, which is what makes a
what-if study fast. ``result_to_json`` gives the ``gaitid.result/1`` document (docs/result-schema.md).

Smoothing is applied to the chain coordinates q (root translation, upper-body orientation and the
joint angles), as in the paper: q, q̇ and q̈ are then the value and analytic derivatives of one
spline and are mutually consistent by construction. With no extra smoothing (filter "none") the
derivatives are central finite differences of the samples instead (``derivatives="auto"``): an
interpolating spline differentiates like an ideal differentiator up to the Nyquist frequency and
multiplies the residual noise of the samples by ω² (0.23-0.26 N·m/kg hip error against Plug-in
Gait on PiGKad_Motion), while central differences, which Plug-in Gait uses, attenuate it
(docs/validation.md, "Why the hip differed"). The ground reaction is attached to the
measured foot frame (force and lever arm resolved in it), so the COP-to-ankle lever arm does not
depend on the rigid chain's constant segment lengths.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from functools import lru_cache
from typing import Any, Literal, cast

import numpy as np

from core import cycles as cyc
from core.errors import NoForcePlatesError, ParameterError
from core.filtering import FilterSpec, lowpass, smooth_derivatives
from core.forceplates import assign_plates, foot_wrenches
from core.frames import SegmentPoses, cross, nanmedian_columns, segment_poses
from core.kinematics import chain_coordinates, clinical_angles
from core.model import ChainData, build_model
from core.rnea import joint_moments, rnea, root_residual
from core.segments import segment_parameters
from core.spatial import matvec
from core.trial import Event, Subject, Trial

SCHEMA = "gaitid.result/1"
SIDES: tuple[str, str] = ("left", "right")
JOINTS = ("hip", "knee", "ankle")
# Internal moment resolved in the distal frame (x anterior, y left, z up) -> clinical planes.
# Sagittal: extensor + at hip and knee, plantarflexor + at ankle: +My, -My, +My.
SAGITTAL_SIGN = {"hip": 1.0, "knee": -1.0, "ankle": 1.0}
# Frontal abductor +, transverse internal rotator +: mirrored between sides (y points left).
FRONTAL_SIGN = {"left": 1.0, "right": -1.0}
TRANSVERSE_SIGN = {"left": -1.0, "right": 1.0}
CONVENTIONS = {
    "moments": "internal (proximal segment on distal), about the joint centre, distal frame",
    "sagittal": "extensor + (hip, knee), plantarflexor + (ankle)",
    "frontal": "abductor +",
    "transverse": "internal rotator +",
    "angles": "flexion +, adduction +, internal rotation +; ankle dorsiflexion +",
    "units": "angles deg, moments N·m and N·m/kg, powers W/kg, forces N, time s",
    "reference": "Plug-in Gait moments as stored: X = our sagittal, Y = our frontal, Z = minus our "
    "transverse (PiG's Z is + for an external rotator moment); multiply by reference.plane_sign",
}
# Plug-in Gait's stored X, Y, Z moment components -> our [sagittal, frontal, transverse], both
# sides (established on PiGKad_Motion.c3d and PlugInC3D.c3d; tests/core/test_analysis.py).
PIG_PLANE_SIGN = (1.0, 1.0, -1.0)


@lru_cache(maxsize=1)
def _version() -> str:
    try:
        from importlib.metadata import version

        return version("gaitid")
    except Exception:  # pragma: no cover - running from a source tree without metadata
        return "0+unknown"


@dataclass(frozen=True)
class AnalysisOptions:
    """Options of one analysis; all keyword-only at construction.

    frames: segment frames from the file's own segment points, from markers, or automatic.
    filter: smoothing of the chain coordinates and (same filter) of the plate channels.
    params: segment parameters as in P.json (docs/cli.md); None = the table's defaults.
    plates: manual plate assignment {plate index: "left" | "right" | "unusable"}.
    label_map: lab marker names -> gaitid (CGM) names.
    moment_frame: frame the moment vectors are resolved in ("distal", "proximal", "lab").
    convention: "internal" (net muscle, default) or "external" moments.
    derivatives: q̇, q̈ as the filter's analytic derivatives ("filter"), as central finite
    differences of the filtered samples ("central"), or "auto": central for filter "none"
    (unsmoothed samples, as Plug-in Gait), the filter's own otherwise.
    """

    frames: Literal["auto", "file", "markers"] = "auto"
    filter: FilterSpec = field(default_factory=FilterSpec)
    params: Mapping[str, Any] | None = None
    plates: Mapping[int, str] | None = None
    label_map: Mapping[str, str] | None = None
    moment_frame: Literal["distal", "proximal", "lab"] = "distal"
    convention: Literal["internal", "external"] = "internal"
    derivatives: Literal["auto", "filter", "central"] = "auto"

    def derivative_method(self) -> str:
        """"central" or "filter": what ``derivatives`` resolves to for this filter."""
        if self.derivatives not in ("auto", "filter", "central"):
            raise ParameterError("derivatives", f"must be auto, filter or central, not {self.derivatives!r}")
        if self.derivatives == "auto":
            return "central" if self.filter.method == "none" else "filter"
        return self.derivatives

    def as_dict(self) -> dict[str, Any]:
        return {
            "frames": self.frames,
            "filter": self.filter.as_dict(),
            "params": dict(self.params) if self.params else None,
            "plates": {str(k): v for k, v in self.plates.items()} if self.plates else None,
            "label_map": dict(self.label_map) if self.label_map else None,
            "moment_frame": self.moment_frame,
            "convention": self.convention,
            "derivatives": self.derivatives,
        }


_DEFAULT_OPTIONS = AnalysisOptions()  # frozen: one instance serves every call without options


@dataclass(frozen=True)
class KinematicState:
    """What a what-if variant needs, independent of the C3D: smoothed chain coordinates, the
    measured segment geometry and the ground reaction already attached to the feet.

    q, qd, qdd: (n, 24) m, m/s, m/s² / rad, rad/s, rad/s². offsets: joint name -> (3,) m in the
    parent frame (measured). lengths: segment -> m (measured). foot_load: side -> (force_local
    (n,3) N, moment_local (n,3) N·m about the ankle, foot frame). base_valid: side -> (n,) bool.
    """

    time_s: np.ndarray
    rate_hz: float
    first_frame: int
    mass_kg: float
    height_m: float | None
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    offsets: dict[str, np.ndarray]
    lengths: dict[str, float]
    foot_load: Mapping[str, tuple[np.ndarray, np.ndarray]]
    base_valid: Mapping[str, np.ndarray]
    events: tuple[Event, ...]
    meta: dict[str, Any]
    offset_motion: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=dict)

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Flat name -> array mapping for np.savez_compressed (no pickles)."""
        out: dict[str, np.ndarray] = {
            "time_s": self.time_s,
            "q": self.q,
            "qd": self.qd,
            "qdd": self.qdd,
        }
        for k, v in self.offsets.items():
            out[f"offset__{k}"] = np.asarray(v)
        for side, (f, m) in self.foot_load.items():
            out[f"foot_force__{side}"] = f
            out[f"foot_moment__{side}"] = m
        for side, v in self.base_valid.items():
            out[f"base_valid__{side}"] = v
        for joint, (p, pd, pdd) in self.offset_motion.items():
            out[f"offset_p__{joint}"], out[f"offset_pd__{joint}"], out[f"offset_pdd__{joint}"] = p, pd, pdd
        header = {
            "rate_hz": self.rate_hz,
            "first_frame": self.first_frame,
            "mass_kg": self.mass_kg,
            "height_m": self.height_m,
            "lengths": self.lengths,
            "events": [[e.time_s, e.side, e.kind, e.source] for e in self.events],
            "meta": self.meta,
        }
        out["header_json"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
        return out

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray]) -> KinematicState:
        header = json.loads(bytes(np.asarray(arrays["header_json"], dtype=np.uint8)).decode())
        offsets = {k[len("offset__"):]: np.asarray(v) for k, v in arrays.items() if k.startswith("offset__")}
        foot_load = {
            side: (np.asarray(arrays[f"foot_force__{side}"]), np.asarray(arrays[f"foot_moment__{side}"]))
            for side in SIDES
        }
        base_valid = {side: np.asarray(arrays[f"base_valid__{side}"], dtype=bool) for side in SIDES}
        events = tuple(Event(float(t), s, k, src) for t, s, k, src in header["events"])
        motion = {
            k[len("offset_p__"):]: (
                np.asarray(v),
                np.asarray(arrays["offset_pd__" + k[len("offset_p__"):]]),
                np.asarray(arrays["offset_pdd__" + k[len("offset_p__"):]]),
            )
            for k, v in arrays.items()
            if k.startswith("offset_p__")
        }
        return cls(
            time_s=np.asarray(arrays["time_s"]),
            rate_hz=float(header["rate_hz"]),
            first_frame=int(header["first_frame"]),
            mass_kg=float(header["mass_kg"]),
            height_m=header["height_m"],
            q=np.asarray(arrays["q"]),
            qd=np.asarray(arrays["qd"]),
            qdd=np.asarray(arrays["qdd"]),
            offsets=offsets,
            lengths={k: float(v) for k, v in header["lengths"].items()},
            foot_load=foot_load,
            base_valid=base_valid,
            events=events,
            meta=header["meta"],
            offset_motion=motion,
        )


@dataclass(frozen=True)
class SideResult:
    """Per-frame outputs of one leg (n frames) and its gait cycles."""

    angles_deg: dict[str, np.ndarray]  # joint -> (n, 3) flexion, adduction, internal rotation
    moments_nm: dict[str, np.ndarray]  # joint -> (n, 3) sagittal, frontal, transverse (N·m)
    moments_nm_per_kg: dict[str, np.ndarray]
    tau_nm: dict[str, np.ndarray]  # joint -> (n, 3) the paper's τ (chain signs, N·m)
    joint_forces_n: dict[str, np.ndarray]  # joint -> (n, 3) lab frame, on the distal segment
    powers_w_per_kg: dict[str, np.ndarray]  # joint -> (n,)
    moment_valid: np.ndarray  # (n,) bool
    foot_strike_s: list[float]
    foot_off_s: list[float]
    cycles: list[dict[str, Any]]
    cycle_mean: dict[str, Any]
    cycle_sd: dict[str, Any]


@dataclass(frozen=True)
class Result:
    """Everything one analysis produced, plus the state a variant reuses."""

    state: KinematicState
    options: AnalysisOptions
    params: dict[str, Any]
    sides: dict[str, SideResult]
    residual_force_n: np.ndarray  # (n, 3) lab frame
    residual_moment_nm: np.ndarray  # (n, 3) lab frame
    ground_reaction: dict[str, dict[str, np.ndarray]]
    reference: dict[str, Any] | None
    provenance: dict[str, Any]

    def state_arrays(self) -> dict[str, np.ndarray]:
        return self.state.to_arrays()


# --------------------------------------------------------------------------- subject


def merge_subject(from_file: Subject, given: Subject | None) -> Subject:
    """Values the user gave win over those stored in the file."""
    if given is None:
        return from_file
    updates = {k: v for k, v in vars(given).items() if v not in (None, {})}
    return replace(from_file, **updates)


def _check_mass(subject: Subject) -> float:
    m = subject.mass_kg
    if m is None:
        raise ParameterError("mass_kg", "body mass is required for joint moments (not in the file)")
    if not np.isfinite(m) or m <= 0 or m > 500:
        raise ParameterError("mass_kg", f"body mass must be between 0 and 500 kg, got {m}")
    return float(m)


# --------------------------------------------------------------------------- stages


_PARENTS = (("hip", "pelvis"), ("knee", "thigh"), ("ankle", "shank"))


def _local_series(poses: SegmentPoses) -> dict[str, np.ndarray]:
    """Joint centres (and the toe point) in their parent frames per frame: name -> (n, 3) m.

    Names "{side}_hip", "{side}_knee", "{side}_ankle" (joint origins) and "{side}_toe" (the
    foot's distal point in the foot frame)."""
    jc = poses.joint_centres
    out: dict[str, np.ndarray] = {}

    def local(parent: str, point: np.ndarray) -> np.ndarray:
        pose = poses.poses[parent]
        return np.einsum("nji,nj->ni", pose.rotation, point - pose.origin)

    for side in SIDES:
        for joint, parent in _PARENTS:
            out[f"{side}_{joint}"] = local(parent if parent == "pelvis" else f"{side}_{parent}",
                                           jc[f"{side}_{joint}"])
        out[f"{side}_toe"] = local(f"{side}_foot", poses.distal_points[f"{side}_foot"])
    return out


def _segment_lengths(
    poses: SegmentPoses, series: Mapping[str, np.ndarray] | None = None
) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    """Constant joint offsets in the parent frame (median over frames) and segment lengths.

    series: :func:`_local_series` of ``poses`` when already computed."""
    local = dict(series) if series is not None else _local_series(poses)
    medians = nanmedian_columns(np.concatenate(list(local.values()), axis=1))  # one sort for every series
    offsets = {k: medians[3 * i : 3 * i + 3].copy() for i, k in enumerate(local)}
    lengths: dict[str, float] = {}
    for side in SIDES:  # |offset|: np.linalg.norm's value, sqrt(x·x)
        for seg, joint in (("thigh", "knee"), ("shank", "ankle"), ("foot", "toe")):
            x = offsets[f"{side}_{joint}"]
            lengths[f"{side}_{seg}"] = math.sqrt(x.dot(x))
    if not all(math.isfinite(v) and v > 0 for v in lengths.values()):
        bad = [k for k, v in lengths.items() if not (math.isfinite(v) and v > 0)]
        raise ParameterError("segments", f"segment length could not be measured for {', '.join(bad)}")
    return offsets, lengths


def central_differences(x: np.ndarray, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """First and second derivatives of ``x`` (n, ...) sampled at ``rate_hz``: central differences,
    ẋ_i = (x_{i+1} - x_{i-1}) / 2h and ẍ the same applied to ẋ (second-order one-sided at the
    ends); units u/s and u/s². NaN spreads to the neighbours of a missing sample."""
    x = np.asarray(x, dtype=float)
    if x.shape[0] < 3:
        raise ParameterError("n_frames", f"central differences need at least 3 frames, got {x.shape[0]}")
    h = 1.0 / float(rate_hz)
    xd = np.gradient(x, h, axis=0, edge_order=2)
    return xd, np.gradient(xd, h, axis=0, edge_order=2)


def _derivatives(
    x: np.ndarray, rate_hz: float, options: AnalysisOptions
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x_s, ẋ, ẍ) of a (n, ...) series by the options' filter and derivative method."""
    if options.derivative_method() == "central":
        xs = lowpass(x, rate_hz, options.filter)
        return (xs, *central_differences(xs, rate_hz))
    return smooth_derivatives(x, rate_hz, options.filter)


def _stance_mask(events: tuple[Event, ...], side: str, time_s: np.ndarray) -> np.ndarray:
    """(n,) int: 1 in stance, 0 in swing, -1 where the events do not tell."""
    ev = sorted((e for e in events if e.side == side), key=lambda e: e.time_s)
    state = np.full(time_s.shape, -1, dtype=np.int8)
    if len(ev) > 1 and time_s.ndim == 1 and all(math.isfinite(e.time_s) for e in ev) \
            and bool((time_s[1:] > time_s[:-1]).all()):
        # finite events, increasing times: the frames of [a, b) are searchsorted(a) .. searchsorted(b)
        at = np.searchsorted(time_s, [e.time_s for e in ev]).tolist()
        for i, a in enumerate(ev[:-1]):
            state[at[i] : at[i + 1]] = 1 if a.kind == "foot_strike" else 0
    else:
        for a, b in zip(ev, ev[1:], strict=False):
            sel = (time_s >= a.time_s) & (time_s < b.time_s)
            state[sel] = 1 if a.kind == "foot_strike" else 0
    if ev:
        last = ev[-1]
        sel = time_s >= last.time_s
        # after the last foot off the foot swings until the next strike (at most a swing's length)
        if last.kind == "foot_off":
            state[sel & (time_s < last.time_s + 0.5)] = 0
        first = ev[0]
        sel0 = time_s < first.time_s
        if first.kind == "foot_strike":
            state[sel0 & (time_s >= first.time_s - 0.5)] = 0
    return state


def _nan_to_num(x: np.ndarray, *, copy: bool = True) -> np.ndarray:
    """np.nan_to_num(x, copy=copy): x itself (or its copy) when every value is finite, which skips
    numpy's masks."""
    a = np.asarray(x, dtype=float)
    if np.isfinite(a).all():
        return a.copy() if copy else a
    return np.nan_to_num(a, copy=copy)


def _foot_attachment(
    poses: SegmentPoses, loads: Mapping[Any, Any], n: int
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Ground reaction on each foot resolved in the measured foot frame, moment about the ankle."""
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for side in SIDES:
        pose = poses.poses[f"{side}_foot"]
        load = loads.get(side)
        if load is None:
            out[side] = (np.zeros((n, 3)), np.zeros((n, 3)))
            continue
        force = _nan_to_num(load.force)
        cop = load.cop
        arm = np.where(np.isfinite(cop), cop - pose.origin, 0.0)
        moment = cross(arm, force) + _nan_to_num(load.free_moment)
        rt = np.swapaxes(pose.rotation, 1, 2)
        f_local = np.einsum("nij,nj->ni", rt, force)
        m_local = np.einsum("nij,nj->ni", rt, moment)
        out[side] = (_nan_to_num(f_local, copy=False), _nan_to_num(m_local, copy=False))
    return out


def _reference(trial: Trial) -> dict[str, Any] | None:
    """Plug-in Gait outputs stored in the file, mapped to our names (values as stored)."""
    outputs = trial.model_outputs
    if not outputs:
        return None
    sides: dict[str, Any] = {}
    for side, prefix in (("left", "L"), ("right", "R")):
        entry: dict[str, Any] = {}
        for joint in JOINTS:
            cap = joint.capitalize()
            mom = outputs.get(f"{prefix}{cap}Moment")
            ang = outputs.get(f"{prefix}{cap}Angles")
            pw = outputs.get(f"{prefix}{cap}Power")
            if mom is not None:
                entry.setdefault("moments_nm_per_kg", {})[joint] = mom.values
            if ang is not None:
                entry.setdefault("angles_deg", {})[joint] = ang.values
            if pw is not None:
                entry.setdefault("powers_w_per_kg", {})[joint] = pw.values
        if entry:
            sides[side] = entry
    if not sides:
        return None
    return {
        "source": "Plug-in Gait (stored in the file)",
        "conventions": "moments N·m/kg as stored, internal: X sagittal extensor/plantarflexor + (= ours), "
        "Y frontal (= ours), Z transverse external rotator + (= minus ours); angles deg",
        "plane_sign": list(PIG_PLANE_SIGN),
        "sides": sides,
    }


def analyze(
    trial: Trial,
    *,
    subject: Subject | None = None,
    static: Trial | None = None,
    options: AnalysisOptions | None = None,
) -> Result:
    """Run the whole pipeline on one walking trial.

    subject: anthropometrics that override the file's (mass_kg is required, from one or the other).
    static: an optional static standing trial of the same subject (foot offsets).
    Raises CoreError subclasses for bad input (no plates, missing markers, absurd parameters).
    """
    options = options or _DEFAULT_OPTIONS
    subj = merge_subject(trial.subject, subject)
    mass = _check_mass(subj)
    if not trial.plates:
        raise NoForcePlatesError("the trial has no force plates: joint moments need ground reactions")

    poses = segment_poses(
        trial, source=options.frames, label_map=dict(options.label_map or {}) or None, static=static,
        subject=subj,
    )
    local = _local_series(poses)
    offsets, lengths = _segment_lengths(poses, local)

    assignment = assign_plates(trial, override=dict(options.plates) if options.plates else None)
    loads = foot_wrenches(trial, assignment)
    from core.events import detect_events

    events = detect_events(trial, assignment)

    n = trial.n_frames
    q_raw = chain_coordinates(poses)
    # Measured joint centres move in their parent frames (soft tissue, joint-centre estimates):
    # the chain follows them, so lever arms from the ground reaction to each joint are the measured ones.
    # One filter call for q and every joint's series (each column is filtered on its own; columns
    # sharing a NaN pattern share one spline factorisation).
    moving = [k for k in local if not k.endswith("_toe")]
    n_q = q_raw.shape[1]
    xs, xd, xdd = _derivatives(np.concatenate([q_raw, *(local[k] for k in moving)], axis=1),
                               trial.rate_hz, options)

    def cols(lo: int, hi: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return np.ascontiguousarray(xs[:, lo:hi]), np.ascontiguousarray(xd[:, lo:hi]), \
            np.ascontiguousarray(xdd[:, lo:hi])

    q, qd, qdd = cols(0, n_q)
    # the moving joint origins stay views of the filter's output (the RNEA copies them once)
    offset_motion = {joint: (xs[:, lo : lo + 3], xd[:, lo : lo + 3], xdd[:, lo : lo + 3])
                     for joint, lo in zip(moving, range(n_q, n_q + 3 * len(moving), 3), strict=True)}
    feet = _foot_attachment(poses, loads, n)

    time_s = trial.time_s
    base_valid: dict[str, np.ndarray] = {}
    loads_by_side = cast("dict[str, Any]", loads)
    for side in SIDES:
        load = loads_by_side.get(side)
        stance = _stance_mask(events, side, time_s)
        on_plate = np.asarray(load.on_plate, bool) if load is not None else np.zeros(n, bool)
        invalid = np.asarray(load.invalid, bool) if load is not None else np.zeros(n, bool)
        # valid: swing with no load, or on one usable plate alone; anything else has no moment.
        contact_ok = np.where(on_plate, ~invalid, stance == 0)
        base_valid[side] = contact_ok & np.asarray(poses.valid, bool)

    state = KinematicState(
        time_s=time_s,
        rate_hz=float(trial.rate_hz),
        first_frame=int(trial.first_frame),
        mass_kg=mass,
        height_m=subj.height_m,
        q=q,
        qd=qd,
        qdd=qdd,
        offsets=offsets,
        lengths=lengths,
        foot_load=feet,
        base_valid=base_valid,
        events=tuple(events),
        offset_motion=offset_motion,
        meta={
            "frames_source": poses.source,
            "marker_set": getattr(poses, "marker_set", None),
            "methods": getattr(poses, "methods", None),
            "assumed": {k: float(v) for k, v in poses.assumed.items()},
            "plates": {str(k): v for k, v in assignment.sides.items()},
            "plate_reasons": {str(k): v for k, v in assignment.reasons.items()},
            "derivatives": options.derivative_method(),
        },
    )
    ground = {
        side: {
            "force_n": np.asarray(loads[side].force) if side in loads else np.zeros((n, 3)),
            "cop_m": np.asarray(loads[side].cop) if side in loads else np.full((n, 3), np.nan),
        }
        for side in SIDES
    }
    return _dynamics(state, options=options, ground=ground, reference=_reference(trial))


def run_variant(result: Result, params: Mapping[str, Any]) -> Result:
    """The same trial with other segment parameters (P.json): segments + RNEA + cycles only."""
    options = replace(result.options, params=params)
    return _dynamics(result.state, options=options, ground=result.ground_reaction, reference=result.reference)


def run_state(state: KinematicState, *, options: AnalysisOptions | None = None) -> Result:
    """Segments + RNEA + cycles on a given kinematic state (e.g. an exact synthetic one)."""
    return _dynamics(state, options=options or AnalysisOptions(), ground=None, reference=None)


def run_variant_from_arrays(arrays: Mapping[str, np.ndarray], params: Mapping[str, Any], *,
                            options: AnalysisOptions | None = None) -> Result:
    """A variant from a stored state (``Result.state_arrays()``), without the C3D."""
    state = KinematicState.from_arrays(arrays)
    options = replace(options or AnalysisOptions(), params=params)
    return _dynamics(state, options=options, ground=None, reference=None)


def _scaled_offsets(state: KinematicState, inertias: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """Measured offsets, with the distal joint moved when a segment's length was changed."""
    offsets = {k: np.array(v, float) for k, v in state.offsets.items()}
    for side in SIDES:
        for seg, joint in ((f"{side}_thigh", f"{side}_knee"), (f"{side}_shank", f"{side}_ankle")):
            measured = state.lengths[seg]
            wanted = float(inertias[seg].length_m)
            if measured > 0 and abs(wanted - measured) > 1e-12:
                offsets[joint] = offsets[joint] * (wanted / measured)
    return offsets


def _scaled_motion(
    state: KinematicState, inertias: Mapping[str, Any]
) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] | None:
    """Moving joint origins, scaled like the constant ones when a length was changed."""
    if not state.offset_motion:
        return None
    out = dict(state.offset_motion)
    for side in SIDES:
        for seg, joint in ((f"{side}_thigh", f"{side}_knee"), (f"{side}_shank", f"{side}_ankle")):
            measured, wanted = state.lengths[seg], float(inertias[seg].length_m)
            if joint in out and measured > 0 and abs(wanted - measured) > 1e-12:
                ratio = wanted / measured
                p, pd, pdd = out[joint]
                out[joint] = (p * ratio, pd * ratio, pdd * ratio)
    return out


def _dynamics(
    state: KinematicState,
    *,
    options: AnalysisOptions,
    ground: Mapping[Any, Mapping[str, np.ndarray]] | None,
    reference: dict[str, Any] | None,
) -> Result:
    params = dict(options.params or {})
    table = str(params.get("table", "winter"))
    toes = {f"{side}_foot": state.offsets[f"{side}_toe"] for side in SIDES if f"{side}_toe" in state.offsets}
    inertias = segment_parameters(
        state.mass_kg, state.lengths, table=table, params=params, height_m=state.height_m,
        distal_m=toes or None,
    )
    offsets = {k: v for k, v in _scaled_offsets(state, inertias).items() if not k.endswith("_toe")}
    model = build_model(inertias, offsets)
    n = state.q.shape[0]
    data = ChainData(model, n)
    f_ext = {f"{side}_foot": state.foot_load[side] for side in SIDES}
    motion = _scaled_motion(state, inertias)
    tau = rnea(model, data, state.q, state.qd, state.qdd, f_ext, offset_motion=motion)

    angles_chain = joint_angles_from_q(model, state.q)
    clinical = clinical_angles(angles_chain)
    omega_lab = matvec(data.rot, data.omega)
    sides = _side_outputs(model, data, tau, state, clinical, options, omega_lab)

    residual_force, residual_moment = root_residual(model, data)
    options_d = options.as_dict()
    provenance = {
        "gaitid_version": _version(),
        "options": options_d,
        "filter": dict(options_d["filter"]),  # options.filter.as_dict() (flat: a copy will do)
        "table": table,
        "frames_source": state.meta.get("frames_source"),
        "marker_set": state.meta.get("marker_set"),
        "methods": state.meta.get("methods"),
        "assumed": state.meta.get("assumed", {}),
        "plates": state.meta.get("plates", {}),
        "plate_reasons": state.meta.get("plate_reasons", {}),
        "smoothed": "chain coordinates q (root translation, upper-body orientation, joint angles)",
        "derivatives": "central differences" if state.meta.get("derivatives") == "central"
        else "analytic derivatives of the filter",
    }
    if ground is None:
        ground = {side: {} for side in SIDES}
    return Result(
        state=state,
        options=options,
        params=params,
        sides=sides,
        residual_force_n=residual_force,
        residual_moment_nm=residual_moment,
        ground_reaction={k: dict(v) for k, v in ground.items()},
        reference=reference,
        provenance=provenance,
    )


def joint_angles_from_q(model: Any, q: np.ndarray) -> dict[str, np.ndarray]:
    """Chain-sign joint angles (n, 3) rad per joint from the (smoothed) coordinates."""
    out = {}
    for side in SIDES:
        for joint in JOINTS:
            out[f"{side}_{joint}"] = q[:, model.joint_index[f"{side}_{joint}"]]
    out["upper_body"] = q[:, model.joint_index["root"]][:, 3:6]
    return out


# clinical-plane signs per leg joint, in the order (left hip, knee, ankle, right hip, knee, ankle)
_PLANE_SIGNS = np.array([[SAGITTAL_SIGN[joint], FRONTAL_SIGN[side], TRANSVERSE_SIGN[side]]
                         for side in SIDES for joint in JOINTS]).T[:, :, None]  # (3 planes, 6 joints, 1)


def _side_outputs(
    model: Any,
    data: Any,
    tau: np.ndarray,
    state: KinematicState,
    clinical: Mapping[str, np.ndarray],
    options: AnalysisOptions,
    omega_lab: np.ndarray,
) -> dict[str, SideResult]:
    """Both legs' outputs, their six joints at once. omega_lab: (3, n_bodies, n) rad/s, every
    body's angular velocity in the lab (``spatial.matvec(data.rot, data.omega)``)."""
    mass = state.mass_kg
    finite_q = np.all(np.isfinite(state.q), axis=1)
    valid = {side: state.base_valid[side] & finite_q for side in SIDES}
    names = [f"{side}_{joint}" for side in SIDES for joint in JOINTS]
    ks = [model.joints.index(name) for name in names]
    prox = [model.body_index[model.proximal[name]] for name in names]
    n = finite_q.shape[0]
    nj = len(names)
    # (6 joints, n) validity: each joint takes its side's
    joint_valid = np.repeat(np.stack([valid[side] for side in SIDES]), len(JOINTS), axis=0)
    # moments, τ and joint forces of the six joints in one (3, 6 joints, n, 3) block, masked at once
    block = np.empty((3, nj, n, 3))
    moments_all, taus_all, forces_all = block
    if options.moment_frame == "distal":
        # internal moments in the distal frame -> clinical planes
        m_local = data.n_local[:, ks]  # (3 components, 6 joints, n)
        for plane, component in enumerate((1, 0, 2)):  # sagittal = My, frontal = Mx, transverse = Mz
            np.multiply(_PLANE_SIGNS[plane], m_local[component], out=moments_all[:, :, plane])
        if options.convention == "external":
            np.negative(moments_all, out=moments_all)
    else:
        # resolved components (x, y, z) of the requested frame, not clinical planes
        moments_all[...] = np.stack([joint_moments(model, data, name, frame=options.moment_frame,
                                                   convention=options.convention) for name in names])
    first = model.joint_index[names[0]].start
    taus_all[...] = tau[:, first : first + 3 * nj].reshape(n, nj, 3).transpose(1, 0, 2)
    forces_all[...] = data.f_lab[:, ks].transpose(1, 2, 0)
    invalid = ~joint_valid
    np.copyto(block, np.nan, where=invalid[:, :, None])  # NaN where the joint's moment is not valid
    moments_kg_all = moments_all / mass
    w_rel = omega_lab[:, ks] - omega_lab[:, prox]  # (3, 6 joints, n): ω_distal - ω_proximal, lab
    powers_all = np.einsum("ijn,ijn->jn", data.n_lab[:, ks], w_rel)
    powers_all /= mass
    np.copyto(powers_all, np.nan, where=invalid)
    out: dict[str, SideResult] = {}
    for i, side in enumerate(SIDES):
        js = list(enumerate(JOINTS, start=i * len(JOINTS)))
        angles = {joint: np.asarray(clinical[f"{side}_{joint}"]) for _, joint in js}
        moments_kg = {joint: moments_kg_all[j] for j, joint in js}
        powers = {joint: powers_all[j] for j, joint in js}
        strikes = [e.time_s for e in state.events if e.side == side and e.kind == "foot_strike"]
        offs = [e.time_s for e in state.events if e.side == side and e.kind == "foot_off"]
        cycles, mean, sd = _cycles(state, side, angles, moments_kg, powers, valid[side])
        out[side] = SideResult(
            angles_deg=angles,
            moments_nm={joint: moments_all[j] for j, joint in js},
            moments_nm_per_kg=moments_kg,
            tau_nm={joint: taus_all[j] for j, joint in js},
            joint_forces_n={joint: forces_all[j] for j, joint in js},
            powers_w_per_kg=powers,
            moment_valid=valid[side],
            foot_strike_s=sorted(strikes),
            foot_off_s=sorted(offs),
            cycles=cycles,
            cycle_mean=mean,
            cycle_sd=sd,
        )
    return out


def _mean(x: list[float]) -> float:
    """float(np.mean(x)) for a short list (np.mean sums fewer than 8 values one after another)."""
    if len(x) >= 8:
        return float(np.mean(x))
    total = 0.0
    for v in x:
        total += v
    return total / len(x)


def _sd(x: list[float]) -> float:
    """float(np.std(x, ddof=1)) for a list of at least two values (the same operations)."""
    if len(x) >= 8:
        return float(np.std(x, ddof=1))
    mean = _mean(x)
    total = 0.0
    for v in x:
        total += (v - mean) * (v - mean)
    return math.sqrt(total / (len(x) - 1))


def _cycles(
    state: KinematicState,
    side: str,
    angles: Mapping[str, np.ndarray],
    moments_kg: Mapping[str, np.ndarray],
    powers: Mapping[str, np.ndarray],
    valid: np.ndarray,
) -> tuple[list[dict[str, Any]], dict[str, Any], dict[str, Any]]:
    t = state.time_s
    groups = {"angles_deg": angles, "moments_nm_per_kg": moments_kg, "powers_w_per_kg": powers}
    first_t, last_t = float(t[0]), float(t[-1])
    inside_t = [c for c in cyc.split_cycles(state.events, side) if c.start_s >= first_t and c.end_s <= last_t]
    if not inside_t:  # no cycle: 101 NaN points per curve (rows of one NaN block, each its own memory)
        empty: dict[str, Any] = {"n_cycles": 0, "n_valid_cycles": 0, "foot_off_pct": None}
        nan_mean, nan_sd = dict(empty), dict(empty)
        rows = iter(np.full((2 * sum(len(g) for g in groups.values()), 101), np.nan))
        for key, group in groups.items():
            nan_mean[key] = {j: next(rows) for j in group}
            nan_sd[key] = {j: next(rows) for j in group}
        return [], nan_mean, nan_sd
    # every curve side by side in one (n, k) matrix: one resampling and one mean/SD per cycle set
    layout: list[tuple[str, str, int, int, tuple[int, ...]]] = []  # key, joint, columns, shape
    blocks = []
    col = 0
    for key, group in groups.items():
        for j, v in group.items():
            a = np.asarray(v, dtype=float)
            flat = a.reshape(a.shape[0], -1)
            layout.append((key, j, col, col + flat.shape[1], a.shape[1:]))
            blocks.append(flat)
            col += flat.shape[1]
    curves = np.concatenate(blocks, axis=1)

    # how each curve is cut from a (points, k) matrix: a column or a column range is already a view
    # of the curve's shape; other shapes are reshaped
    cuts = [(key, j, lo if shape == () else slice(lo, hi), None if len(shape) <= 1 else shape)
            for key, j, lo, hi, shape in layout]

    def split(mat: np.ndarray) -> dict[str, dict[str, np.ndarray]]:
        out: dict[str, dict[str, np.ndarray]] = {key: {} for key in groups}
        for key, j, ix, shape in cuts:
            out[key][j] = mat[:, ix] if shape is None else mat[:, ix].reshape((mat.shape[0], *shape))
        return out

    out: list[dict[str, Any]] = []
    starts = np.array([c.start_s for c in inside_t])
    ends = np.array([c.end_s for c in inside_t])
    resampled = cyc.resample_cycles(t, curves, starts, ends)
    # the closing strike belongs to the next cycle: validity is judged on the frames of [t0, t1)
    # (t increases), i.e. [searchsorted(t0), searchsorted(t1)), by counting invalid ones
    bad = np.concatenate(([0], np.cumsum(~valid)))
    lo_hi = bad[np.searchsorted(t, np.concatenate((starts, ends)))].tolist()
    ok = [a == b for a, b in zip(lo_hi[: len(inside_t)], lo_hi[len(inside_t):], strict=True)]
    for i, c in enumerate(inside_t):
        off = c.foot_off_pct
        entry: dict[str, Any] = {
            "start_s": float(c.start_s),
            "end_s": float(c.end_s),
            "foot_off_pct": None if off is None else float(off),
            "valid": ok[i],
        }
        entry.update(split(resampled[i]))
        out.append(entry)
    n_valid = sum(1 for c in out if c["valid"])
    mean: dict[str, Any] = {"n_cycles": len(out), "n_valid_cycles": n_valid}
    sd: dict[str, Any] = {"n_cycles": len(out), "n_valid_cycles": n_valid}
    offs = [c["foot_off_pct"] for c in out if c["foot_off_pct"] is not None]
    mean["foot_off_pct"] = _mean(offs) if offs else None
    sd["foot_off_pct"] = _sd(offs) if len(offs) > 1 else None
    # angles average every cycle, kinetics only the cycles whose every frame had a valid moment;
    # each set's mean and SD over its own columns only (angles first in ``curves``)
    n_ang = sum(hi - lo for key, _, lo, hi, _ in layout if key == "angles_deg")
    parts = []
    kept = [i for i, c in enumerate(out) if c["valid"]]
    for use, lo, hi in ((resampled[:, :, :n_ang], 0, n_ang),
                        (resampled[kept, :, n_ang:] if kept else None, n_ang, curves.shape[1])):
        if use is None:  # no valid cycle: NaN curves, shaped as the cycles' curves
            parts.append((np.full((101, hi - lo), np.nan), np.full((101, hi - lo), np.nan)))
        else:
            parts.append(cyc.mean_sd(use))
    m_sd = tuple(split(np.concatenate([a[i] for a in parts], axis=1)) for i in (0, 1))
    for key in groups:
        mean[key], sd[key] = m_sd[0][key], m_sd[1][key]
    return out, mean, sd


# --------------------------------------------------------------------------- JSON


def _jsonable(x: Any) -> Any:
    """numpy -> lists with NaN as None, recursively."""
    if isinstance(x, np.ndarray):
        if x.dtype == bool:
            return x.tolist()
        arr = x.astype(float)
        obj = arr.astype(object)
        obj[~np.isfinite(arr)] = None
        return obj.tolist()
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def result_to_json(result: Result) -> dict[str, Any]:
    """The ``gaitid.result/1`` document (docs/result-schema.md); NaN -> null."""
    st = result.state
    sides: dict[str, Any] = {}
    for side, sr in result.sides.items():
        sides[side] = {
            "angles_deg": sr.angles_deg,
            "moments_nm_per_kg": sr.moments_nm_per_kg,
            "moments_nm": sr.moments_nm,
            "tau_nm": sr.tau_nm,
            "joint_forces_n": sr.joint_forces_n,
            "powers_w_per_kg": sr.powers_w_per_kg,
            "moment_valid": sr.moment_valid,
            "events": {"foot_strike_s": sr.foot_strike_s, "foot_off_s": sr.foot_off_s},
            "cycles": sr.cycles,
            "cycle_mean": sr.cycle_mean,
            "cycle_sd": sr.cycle_sd,
        }
    doc = {
        "schema": SCHEMA,
        "subject": {"mass_kg": st.mass_kg, "height_m": st.height_m},
        "point_rate_hz": st.rate_hz,
        "first_frame": st.first_frame,
        "time_s": st.time_s,
        "provenance": result.provenance,
        "conventions": CONVENTIONS,
        "sides": sides,
        "residuals": {"force_n": result.residual_force_n, "moment_nm": result.residual_moment_nm},
        "ground_reaction": result.ground_reaction,
        "reference": result.reference,
    }
    return _jsonable(doc)
