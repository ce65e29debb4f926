"""Joint angles from segment poses: the paper's eq. 1-3, chain signs and clinical signs.

Chain signs (what the dynamics uses): for joint I -> J (proximal I, distal J),
``R_IJ = R_GI^T R_GJ`` (eq. 1) and ``R_IJ = Rot(y, θ1) Rot(x, θ2) Rot(z, θ3)`` (eq. 2), with
``θ1 = atan2(r13, r33)``, ``θ2 = atan2(-r23, sqrt(r21² + r22²))``, ``θ3 = atan2(r21, r22)`` (eq. 3).
Every segment frame has x anterior, y left (both sides), z proximal/up (see core.frames), so
the same decomposition serves both legs; clinical signs mirror left and right (docs/kinematics.md).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from core.errors import MissingDataError

JOINTS: tuple[tuple[str, str, str], ...] = (
    ("left_hip", "pelvis", "left_thigh"),
    ("left_knee", "left_thigh", "left_shank"),
    ("left_ankle", "left_shank", "left_foot"),
    ("right_hip", "pelvis", "right_thigh"),
    ("right_knee", "right_thigh", "right_shank"),
    ("right_ankle", "right_shank", "right_foot"),
)
"""(joint, proximal segment, distal segment), in chain order per side."""

# Clinical sign of (θ1, θ2, θ3) per joint: [flexion, adduction, internal rotation].
# Flexion: hip = -θ1, knee = +θ1, ankle dorsiflexion = -θ1 (y left: +θ1 tips the distal x down).
# Adduction and internal rotation: +θ2, +θ3 on the right, mirrored (-) on the left.
CLINICAL_SIGNS: dict[str, tuple[float, float, float]] = {
    "left_hip": (-1.0, -1.0, -1.0),
    "right_hip": (-1.0, 1.0, 1.0),
    "left_knee": (1.0, -1.0, -1.0),
    "right_knee": (1.0, 1.0, 1.0),
    "left_ankle": (-1.0, -1.0, -1.0),
    "right_ankle": (-1.0, 1.0, 1.0),
}

CHAIN_ORDER: tuple[str, ...] = (
    "upper_body", "left_hip", "left_knee", "left_ankle", "right_hip", "right_knee", "right_ankle",
)
"""Order of the rotational triples in :func:`chain_coordinates` (after the 3 translations)."""


def rot_yxz(angles: np.ndarray) -> np.ndarray:
    """Eq. 2: ``Rot(y, θ1) Rot(x, θ2) Rot(z, θ3)``.

    angles: (n, 3) rad [θ1, θ2, θ3] (or (3,)). Returns (n, 3, 3) (or (3, 3)).
    """
    a = np.asarray(angles, dtype=float)
    single = a.ndim == 1
    a = np.atleast_2d(a)
    c1, c2, c3 = np.cos(a).T
    s1, s2, s3 = np.sin(a).T
    r = np.empty((a.shape[0], 3, 3))
    r[:, 0, 0] = c1 * c3 + s1 * s2 * s3
    r[:, 0, 1] = -c1 * s3 + s1 * s2 * c3
    r[:, 0, 2] = s1 * c2
    r[:, 1, 0] = c2 * s3
    r[:, 1, 1] = c2 * c3
    r[:, 1, 2] = -s2
    r[:, 2, 0] = -s1 * c3 + c1 * s2 * s3
    r[:, 2, 1] = s1 * s3 + c1 * s2 * c3
    r[:, 2, 2] = c1 * c2
    return r[0] if single else r


def cardan_yxz(rotation: np.ndarray) -> np.ndarray:
    """Eq. 3: the Y-X-Z Cardan angles of rotation matrices.

    rotation: (n, 3, 3) (or (3, 3)). Returns (n, 3) rad [θ1, θ2, θ3] (or (3,)), each in (-π, π];
    θ2 in [-π/2, π/2]. NaN in, NaN out.
    """
    r = np.asarray(rotation, dtype=float)
    out = np.empty(r.shape[:-1])
    np.arctan2(r[..., 0, 2], r[..., 2, 2], out=out[..., 0])
    np.arctan2(-r[..., 1, 2], np.hypot(r[..., 1, 0], r[..., 1, 1]), out=out[..., 1])
    np.arctan2(r[..., 1, 0], r[..., 1, 1], out=out[..., 2])
    return out


def relative_rotation(r_gi: np.ndarray, r_gj: np.ndarray, *, out: np.ndarray | None = None) -> np.ndarray:
    """Eq. 1: ``R_IJ = R_GI^T R_GJ``; both (n, 3, 3) segment-in-lab rotations -> (n, 3, 3)
    (written into ``out`` when given)."""
    return np.matmul(np.swapaxes(r_gi, -1, -2), r_gj, out=out)


def unwrap_nan(angles: np.ndarray) -> np.ndarray:
    """Unwrap (n, k) rad along frames, skipping NaN frames (continuity across gaps)."""
    a = np.asarray(angles, dtype=float)
    finite = np.isfinite(a)
    all_finite = bool(finite.all())
    if all_finite:
        out = np.array(a, copy=True)
    else:
        # Every NaN takes the last valid value before it (the first valid one before the first): the
        # steps inside a gap are 0 and add nothing, the step across a gap is the one between the valid
        # samples on either side, so unwrapping every column gives the unwrap of its valid samples.
        rows = np.arange(a.shape[0])[:, None]
        src = np.maximum.accumulate(np.where(finite, rows, np.argmax(finite, axis=0)), axis=0)
        src *= a.shape[1]
        src += np.arange(a.shape[1])  # flat indices: one take (np.take_along_axis's values)
        a = out = a.ravel().take(src)  # a new array
    # np.unwrap changes nothing in a column whose every step is below π: unwrap only the others
    jumps = ~(np.abs(np.diff(a, axis=0)) < np.pi).all(axis=0)
    if jumps.any():
        out[:, jumps] = np.unwrap(a[:, jumps], axis=0)
    if not all_finite:
        out[~finite] = np.nan
    return out


def _segment_table(poses: object) -> Mapping[str, Any]:
    """The segment -> Pose mapping of a SegmentPoses (or the mapping itself); MissingDataError
    without a pelvis pose."""
    table = getattr(poses, "poses", poses)
    if not isinstance(table, Mapping) or "pelvis" not in table:
        raise MissingDataError("segment pose 'pelvis' is not available")
    return table


def _angles(poses: object, *, tibial_torsion: bool) -> tuple[list[str], np.ndarray]:
    """(joint names, (n, 3·joints) rad): :func:`joint_angles`' triples side by side, in the order
    of the names."""
    table = _segment_table(poses)
    torsion: Mapping[str, float] = getattr(poses, "tibial_torsion_rad", {}) if tibial_torsion else {}
    # each segment's rotation read once (the pelvis and the thighs and shanks serve two joints)
    rot = {seg: np.asarray(table[seg].rotation, dtype=float) for seg in _SEGMENTS_USED if seg in table}
    pelvis = rot["pelvis"]
    names = ["upper_body"]
    pairs = []
    for joint, prox, dist in JOINTS:
        if prox in rot and dist in rot:
            r_prox = rot[prox]
            side = joint.split("_")[0]
            if joint.endswith("ankle") and torsion.get(side):
                r_prox = r_prox @ rot_yxz(np.array([0.0, 0.0, torsion[side]]))
            names.append(joint)
            pairs.append((r_prox, rot[dist]))
    # every joint's rotation written into one (n, joints, 3, 3) array: one Cardan decomposition and
    # one unwrap (both column by column)
    rotations = np.empty((pelvis.shape[0], len(names), 3, 3))
    rotations[:, 0] = pelvis
    for i, (r_prox, r_dist) in enumerate(pairs, start=1):
        relative_rotation(r_prox, r_dist, out=rotations[:, i])
    angles = cardan_yxz(rotations)  # (n, joints, 3)
    return names, unwrap_nan(angles.reshape(angles.shape[0], -1))


_SEGMENTS_USED: tuple[str, ...] = tuple(dict.fromkeys(seg for _, *segs in JOINTS for seg in segs))


def joint_angles(poses: object, *, tibial_torsion: bool = False) -> dict[str, np.ndarray]:
    """Chain-sign joint angles: joint -> (n, 3) rad [θ1, θ2, θ3], unwrapped.

    poses: a core.frames.SegmentPoses (or a mapping segment -> Pose). Joints: ``upper_body``
    (pelvis in the lab), then ``left_hip``..``right_ankle`` for the segments present.
    tibial_torsion: measure the ankle from the shank frame turned by ``Rot(z, τ)``
    (``poses.tibial_torsion_rad``, Plug-in Gait's torsioned tibia) instead of the shank frame
    itself. Off for the dynamics (the chain's ankle joint sits in the shank frame), on for the
    clinical report.
    """
    names, flat = _angles(poses, tibial_torsion=tibial_torsion)
    return {name: flat[:, 3 * i : 3 * i + 3] for i, name in enumerate(names)}


def clinical_angles(chain_angles: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Clinical joint angles, deg: joint -> (n, 3) [flexion, adduction, internal rotation].

    Ankle: [dorsiflexion, inversion (adduction of the foot), internal rotation]. Left and right
    are mirrored so that the same clinical motion has the same sign on both sides. The
    ``upper_body`` entry (pelvis in the lab, no clinical meaning here) is not returned.
    """
    out = {}
    for joint, signs in CLINICAL_SIGNS.items():
        if joint in chain_angles:
            out[joint] = np.degrees(np.asarray(chain_angles[joint]) * np.asarray(signs))
    return out


def chain_coordinates(poses: object) -> np.ndarray:
    """Generalised coordinates of the full chain: (n, 24), m for 0..2 and rad for 3..23.

    Order (the paper's J1..J15, extended to both legs): pelvis origin in the lab as prismatic
    [Ty, Tx, Tz] (m), pelvis orientation [Ry, Rx, Rz] = θ1..θ3 of the pelvis in the lab, then the
    [y, x, z] triples of left hip, left knee, left ankle, right hip, right knee, right ankle.
    """
    table = _segment_table(poses)
    names, angles = _angles(poses, tibial_torsion=False)  # (n, 21) in CHAIN_ORDER when complete
    if len(names) < len(CHAIN_ORDER):
        missing = [j for j in CHAIN_ORDER if j not in names]
        raise MissingDataError("chain coordinates need poses for joints: " + ", ".join(missing))
    origin = np.asarray(table["pelvis"].origin, dtype=float)
    return np.concatenate([origin[:, [1, 0, 2]], angles], axis=1)
