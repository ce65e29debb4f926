"""A synthetic walking trial whose joint moments are known exactly.

The motion is analytic (sums of sines of the chain coordinates q, so q̇ and q̈ are exact), the
segment geometry is fixed, and the ground reactions are smooth stance profiles applied at a
centre of pressure that rolls from heel to toe. Everything a C3D holds is generated from that:
Plug-in Gait style segment points (O, A, L, P per segment), conventional markers, two type-2
force plates (one stance of each foot on a plate, the next stances off the plates) and the
EVENT group. ``DemoTrial.truth_state`` is the exact kinematic state: running the dynamics on it
gives the moments the pipeline must recover from the file.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from core.kinematics import rot_yxz
from core.trial import Event, Subject

if TYPE_CHECKING:
    from core.analysis import KinematicState

GRAVITY = 9.81
SIDE_SIGN = {"left": 1.0, "right": -1.0}  # +y is the subject's left


@dataclass(frozen=True)
class DemoPlate:
    """A type-2 plate: corners (4, 3) m lab, ORIGIN as stored (3,) m, channels (n_samples, 6)
    [Fx, Fy, Fz in N, Mx, My, Mz in N·m] in the plate frame (x lab, y and z opposite to the lab)."""

    corners: np.ndarray
    origin_stored: np.ndarray
    channels: np.ndarray


@dataclass(frozen=True)
class DemoTrial:
    """Everything the generator made. points: label -> (n, 3) m; time_s: (n,) s."""

    rate_hz: float
    analog_rate_hz: float
    first_frame: int
    time_s: np.ndarray
    points: dict[str, np.ndarray]
    segment_point_labels: tuple[str, ...]
    plates: tuple[DemoPlate, ...]
    events: tuple[Event, ...]
    subject: Subject
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    offsets: dict[str, np.ndarray]
    lengths: dict[str, float]
    grf: dict[str, dict[str, np.ndarray]]  # side -> force (n,3) N, cop (n,3) m, free_moment (n,3) N·m


# Stance schedule (s): the first stance of each foot is on a plate, the next one is not.
STANCES = {"left": [(0.20, 0.80, 1), (1.20, 1.80, None)], "right": [(0.70, 1.30, 2), (1.70, 2.30, None)]}
PRIOR_FOOT_OFF = {"right": 0.30}
GAIT_HZ = 1.0
SPEED_M_S = 1.2
THIGH_M, SHANK_M, HIP_HALF_WIDTH_M = 0.42, 0.41, 0.09
TOE_IN_FOOT_M = np.array([0.16, 0.0, -0.06])
HEEL_IN_FOOT_M = np.array([-0.05, 0.0, -0.05])


def _sines(t: np.ndarray, terms: list[tuple[float, float, float]], const: float = 0.0
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sum of a*cos(2π f t + φ) for (a, f, φ) and its first two time derivatives."""
    x = np.full_like(t, const)
    xd = np.zeros_like(t)
    xdd = np.zeros_like(t)
    for a, f, phi in terms:
        w = 2 * np.pi * f
        x += a * np.cos(w * t + phi)
        xd += -a * w * np.sin(w * t + phi)
        xdd += -a * w * w * np.cos(w * t + phi)
    return x, xd, xdd


def _coordinates(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Chain coordinates (n, 24): Ty, Tx, Tz, Ry, Rx, Rz, then hip, knee, ankle (θ1, θ2, θ3)
    left, then right, all in chain signs (docs/conventions.md)."""
    w = 2 * np.pi * GAIT_HZ
    cols: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    cols.append(_sines(t, [(0.015, GAIT_HZ, -np.pi / 2)]))  # Ty lateral sway
    x = (SPEED_M_S * t, np.full_like(t, SPEED_M_S), np.zeros_like(t))
    cols.append(x)  # Tx walking
    cols.append(_sines(t, [(0.012, 2 * GAIT_HZ, 0.0)], const=0.0))  # Tz (offset added below)
    cols.append(_sines(t, [(0.02, 2 * GAIT_HZ, 0.3)], const=-0.05))  # Ry: anterior tilt
    cols.append(_sines(t, [(0.04, GAIT_HZ, 0.2)]))  # Rx obliquity
    cols.append(_sines(t, [(0.06, GAIT_HZ, 0.0)]))  # Rz rotation
    for side in ("left", "right"):
        strike = STANCES[side][0][0]
        ph = -w * strike
        m = SIDE_SIGN[side]
        hip_flex = _sines(t, [(0.35, GAIT_HZ, ph)], const=0.17)
        cols.append((-hip_flex[0], -hip_flex[1], -hip_flex[2]))  # θ1 = -hip flexion
        cols.append(_sines(t, [(0.06 * m, GAIT_HZ, ph + 1.0)], const=-0.02 * m))
        cols.append(_sines(t, [(0.08 * m, GAIT_HZ, ph + 0.5)]))
        knee = _sines(t, [(0.45, GAIT_HZ, ph - w * 0.73), (0.15, 2 * GAIT_HZ, ph * 2 - 2 * w * 0.15)],
                      const=0.55)
        cols.append(knee)  # θ1 = +knee flexion
        cols.append(_sines(t, [(0.03 * m, GAIT_HZ, ph)]))
        cols.append(_sines(t, [(0.05 * m, GAIT_HZ, ph + 2.0)]))
        ankle = _sines(t, [(0.15, GAIT_HZ, ph - 1.2), (0.05, 2 * GAIT_HZ, ph)], const=0.02)
        cols.append((-ankle[0], -ankle[1], -ankle[2]))  # θ1 = -dorsiflexion
        cols.append(_sines(t, [(0.05 * m, GAIT_HZ, ph + 0.7)]))
        cols.append(_sines(t, [(0.04 * m, GAIT_HZ, ph - 0.4)]))
    q = np.stack([c[0] for c in cols], axis=1)
    qd = np.stack([c[1] for c in cols], axis=1)
    qdd = np.stack([c[2] for c in cols], axis=1)
    return q, qd, qdd


def _offsets() -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    for side, m in SIDE_SIGN.items():
        out[f"{side}_hip"] = np.array([0.0, m * HIP_HALF_WIDTH_M, 0.0])
        out[f"{side}_knee"] = np.array([0.0, 0.0, -THIGH_M])
        out[f"{side}_ankle"] = np.array([0.0, 0.0, -SHANK_M])
    return out


def _poses(q: np.ndarray, offsets: dict[str, np.ndarray]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Forward kinematics: segment -> (origin (n, 3) m, rotation (n, 3, 3))."""
    origin = q[:, [1, 0, 2]]
    rot = rot_yxz(q[:, 3:6])
    poses = {"pelvis": (origin, rot)}
    col = 6
    for side in ("left", "right"):
        o, r = origin, rot
        for joint, seg in (("hip", "thigh"), ("knee", "shank"), ("ankle", "foot")):
            o = o + np.einsum("nij,j->ni", r, offsets[f"{side}_{joint}"])
            r = r @ rot_yxz(q[:, col:col + 3])
            poses[f"{side}_{seg}"] = (o, r)
            col += 3
    return poses


def _stance_profiles(t: np.ndarray, side: str, foot: tuple[np.ndarray, np.ndarray], mass_kg: float
                     ) -> dict[str, np.ndarray]:
    """Ground reaction on one foot: force (n,3) N, cop (n,3) m (z = 0), free moment (n,3) N·m."""
    n = t.size
    bw = mass_kg * GRAVITY
    force = np.zeros((n, 3))
    cop = np.full((n, 3), np.nan)
    free = np.zeros((n, 3))
    o, r = foot
    for t0, t1, _plate in STANCES[side]:
        sel = (t >= t0) & (t <= t1)
        s = (t[sel] - t0) / (t1 - t0)
        force[sel, 2] = bw * (1.1 * np.sin(np.pi * s) + 0.25 * np.sin(3 * np.pi * s))
        force[sel, 0] = -0.18 * bw * np.sin(2 * np.pi * s)
        force[sel, 1] = -SIDE_SIGN[side] * 0.05 * bw * np.sin(np.pi * s)
        along = -0.04 + 0.20 * s
        p = o[sel] + r[sel][:, :, 0] * along[:, None]
        p[:, 2] = 0.0
        cop[sel] = p
        free[sel, 2] = 3.0 * np.sin(2 * np.pi * s)
    return {"force": force, "cop": cop, "free_moment": free}


def _plate_for(stance: tuple[float, float, int | None], side: str, t: np.ndarray,
               grf: dict[str, np.ndarray], analog_t: np.ndarray) -> DemoPlate:
    t0, t1, _ = stance
    sel = (t >= t0) & (t <= t1)
    centre = np.nanmean(grf["cop"][sel], axis=0)
    half = np.array([0.30, 0.25])
    x0, x1 = centre[0] - half[0], centre[0] + half[0]
    y0, y1 = centre[1] - half[1], centre[1] + half[1]
    # Corner order as Vicon writes it: plate x along lab x, plate y and z opposite to the lab.
    corners = np.array([[x1, y0, 0.0], [x0, y0, 0.0], [x0, y1, 0.0], [x1, y1, 0.0]])
    origin_stored = np.array([0.0, 0.0, 0.040])  # z > 0: the sensor is 40 mm below the surface
    sensor = np.array([centre[0], centre[1], -0.040])
    flip = np.array([1.0, -1.0, -1.0])
    # The plate's own analog signal, interpolated from the point-rate profile onto analog time.
    f_lab = np.stack([np.interp(analog_t, t, grf["force"][:, k]) for k in range(3)], axis=1)
    f_lab[(analog_t < t0) | (analog_t > t1)] = 0.0
    copx = np.interp(analog_t, t[sel], grf["cop"][sel, 0])
    copy = np.interp(analog_t, t[sel], grf["cop"][sel, 1])
    cop = np.stack([copx, copy, np.zeros_like(copx)], axis=1)
    tz = np.interp(analog_t, t, grf["free_moment"][:, 2])
    tz[(analog_t < t0) | (analog_t > t1)] = 0.0
    m_lab = np.cross(cop - sensor, f_lab)
    m_lab[:, 2] += tz
    channels = np.concatenate([f_lab * flip, m_lab * flip], axis=1)
    return DemoPlate(corners=corners, origin_stored=origin_stored, channels=channels)


def _segment_points(poses: dict[str, tuple[np.ndarray, np.ndarray]]) -> dict[str, np.ndarray]:
    """Plug-in Gait style O, A, L, P points (docs/kinematics.md has the mapping)."""
    pts: dict[str, np.ndarray] = {}

    def opal(prefix: str, o: np.ndarray, axes: np.ndarray, s: float) -> None:
        pts[prefix + "O"] = o
        for k, letter in enumerate("ALP"):
            pts[prefix + letter] = o + s * axes[:, :, k]

    o, r = poses["pelvis"]
    opal("PEL", o, r, 0.1)
    for side, p in (("left", "L"), ("right", "R")):
        _, rt = poses[f"{side}_thigh"]
        knee, rs = poses[f"{side}_shank"]
        ankle, rf = poses[f"{side}_foot"]
        opal(p + "FE", knee, rt, THIGH_M)
        opal(p + "TI", ankle, rs, SHANK_M - 0.02)
        toe = ankle + np.einsum("nij,j->ni", rf, TOE_IN_FOOT_M)
        pig_foot = np.stack([rf[:, :, 2], rf[:, :, 1], -rf[:, :, 0]], axis=2)
        opal(p + "FO", toe, pig_foot, 0.1)
    return pts


def _markers(poses: dict[str, tuple[np.ndarray, np.ndarray]], marker_radius: float,
             knee_width: float, ankle_width: float) -> dict[str, np.ndarray]:
    """Conventional lower-body markers fixed in the segment frames."""
    out: dict[str, np.ndarray] = {}

    def put(label: str, seg: str, local: list[float]) -> None:
        o, r = poses[seg]
        out[label] = o + np.einsum("nij,j->ni", r, np.asarray(local))

    for side, p in (("left", "L"), ("right", "R")):
        m = SIDE_SIGN[side]
        put(p + "ASI", "pelvis", [0.05, m * 0.125, 0.07])
        put(p + "PSI", "pelvis", [-0.12, m * 0.045, 0.09])
        put(p + "THI", f"{side}_thigh", [0.02, m * 0.08, -0.22])
        put(p + "KNE", f"{side}_thigh", [0.0, m * (knee_width / 2 + marker_radius), -THIGH_M])
        put(p + "TIB", f"{side}_shank", [0.02, m * 0.06, -0.20])
        put(p + "ANK", f"{side}_shank", [0.0, m * (ankle_width / 2 + marker_radius), -SHANK_M])
        put(p + "HEE", f"{side}_foot", list(HEEL_IN_FOOT_M))
        put(p + "TOE", f"{side}_foot", list(TOE_IN_FOOT_M))
    return out


def make_demo(*, rate_hz: float = 100.0, analog_rate_hz: float = 1000.0, mass_kg: float = 70.0,
              height_m: float = 1.75) -> DemoTrial:
    """Generate the demo trial (2.3 s of walking, two plates)."""
    first_frame = 0  # as ezc3d reports a file it wrote itself
    n = int(round(2.3 * rate_hz))
    t = (first_frame + np.arange(n)) / rate_hz
    q, qd, qdd = _coordinates(t)
    offsets = _offsets()
    poses = _poses(q, offsets)
    # Put the floor under the left ankle's mid-stance height of 8 cm.
    mid = np.argmin(np.abs(t - 0.5))
    lift = 0.08 - poses["left_foot"][0][mid, 2]
    q[:, 2] += lift
    poses = _poses(q, offsets)

    spf = int(round(analog_rate_hz / rate_hz))
    analog_t = (first_frame + np.arange(n * spf) / spf) / rate_hz
    grf = {side: _stance_profiles(t, side, poses[f"{side}_foot"], mass_kg) for side in ("left", "right")}
    plates = tuple(_plate_for(STANCES[side][0], side, t, grf[side], analog_t) for side in ("left", "right"))

    events: list[Event] = []
    for side, stances in STANCES.items():
        for t0, t1, _ in stances:
            events.append(Event(t0, side, "foot_strike", "file"))  # type: ignore[arg-type]
            if t1 < t[-1]:
                events.append(Event(t1, side, "foot_off", "file"))  # type: ignore[arg-type]
    for side, t_off in PRIOR_FOOT_OFF.items():
        events.append(Event(t_off, side, "foot_off", "file"))  # type: ignore[arg-type]
    events.sort(key=lambda e: e.time_s)

    marker_radius, knee_width, ankle_width = 0.007, 0.10, 0.07
    points = _markers(poses, marker_radius, knee_width, ankle_width)
    seg_points = _segment_points(poses)
    points.update(seg_points)
    lengths = {"left_thigh": THIGH_M, "right_thigh": THIGH_M, "left_shank": SHANK_M, "right_shank": SHANK_M}
    subject = Subject(
        mass_kg=mass_kg, height_m=height_m, leg_length_left_m=0.90, leg_length_right_m=0.90,
        knee_width_left_m=knee_width, knee_width_right_m=knee_width, ankle_width_left_m=ankle_width,
        ankle_width_right_m=ankle_width, inter_asis_m=0.25, marker_diameter_m=2 * marker_radius,
    )
    return DemoTrial(
        rate_hz=rate_hz, analog_rate_hz=analog_rate_hz, first_frame=first_frame, time_s=t,
        points=points, segment_point_labels=tuple(seg_points), plates=plates, events=tuple(events),
        subject=subject, q=q, qd=qd, qdd=qdd, offsets=offsets, lengths=lengths, grf=grf,
    )


def demo_poses(demo: DemoTrial) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Exact segment poses of the demo: segment -> (origin (n, 3) m, rotation (n, 3, 3))."""
    return _poses(demo.q, demo.offsets)


def make_demo_c3d_bytes(**kwargs: float) -> bytes:
    """The demo trial as C3D bytes (see core.io.c3d_write)."""
    from core.io.c3d_write import demo_to_c3d_bytes

    return demo_to_c3d_bytes(make_demo(**kwargs))


def exact_state(demo: DemoTrial) -> KinematicState:
    """The demo's exact kinematic state (analytic q, q̇, q̈; exact geometry and loads).

    Running ``core.analysis.run_state`` on it gives the moments the pipeline must recover. Frames
    of a stance off the plates are invalid, as the pipeline would flag them.
    """
    from core.analysis import KinematicState

    poses = demo_poses(demo)
    n = demo.time_s.size
    foot_load: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    base_valid: dict[str, np.ndarray] = {}
    for side in ("left", "right"):
        o, r = poses[f"{side}_foot"]
        g = demo.grf[side]
        arm = np.where(np.isfinite(g["cop"]), g["cop"] - o, 0.0)
        moment = np.cross(arm, g["force"]) + g["free_moment"]
        rt = np.swapaxes(r, 1, 2)
        foot_load[side] = (np.einsum("nij,nj->ni", rt, g["force"]), np.einsum("nij,nj->ni", rt, moment))
        valid = np.ones(n, bool)
        for t0, t1, plate in STANCES[side]:
            if plate is None:
                valid[(demo.time_s >= t0) & (demo.time_s <= t1)] = False
        if side in PRIOR_FOOT_OFF:
            valid[demo.time_s <= PRIOR_FOOT_OFF[side]] = False
        base_valid[side] = valid
    lengths = dict(demo.lengths)
    offsets = dict(demo.offsets)
    for side in ("left", "right"):
        lengths[f"{side}_foot"] = float(np.linalg.norm(TOE_IN_FOOT_M))
        offsets[f"{side}_toe"] = TOE_IN_FOOT_M
    return KinematicState(
        time_s=demo.time_s, rate_hz=demo.rate_hz, first_frame=demo.first_frame,
        mass_kg=float(demo.subject.mass_kg or 0.0), height_m=demo.subject.height_m,
        q=demo.q, qd=demo.qd, qdd=demo.qdd, offsets=offsets, lengths=lengths,
        foot_load=foot_load, base_valid=base_valid, events=demo.events,
        meta={"frames_source": "exact"},
    )
