"""Joint angles: eq. 1-3, clinical signs on known postures, and agreement with Plug-in Gait."""

from dataclasses import replace
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from core.errors import MissingDataError
from core.frames import Pose, segment_poses
from core.io.c3d import read_c3d
from core.kinematics import (
    cardan_yxz,
    chain_coordinates,
    clinical_angles,
    joint_angles,
    rot_yxz,
    unwrap_nan,
)
from core.trial import Subject

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "c3d"
PIG = {"left_hip": "LHipAngles", "left_knee": "LKneeAngles", "left_ankle": "LAnkleAngles",
       "right_hip": "RHipAngles", "right_knee": "RKneeAngles", "right_ankle": "RAnkleAngles"}
PLANES = ("sagittal", "frontal", "transverse")


def test_rot_yxz_and_cardan_are_inverse():
    rng = np.random.default_rng(1)
    a = rng.uniform(-3, 3, (200, 3))
    a[:, 1] = rng.uniform(-1.5, 1.5, 200)
    back = cardan_yxz(rot_yxz(a))
    assert np.allclose(back, a, atol=1e-12)
    r = rot_yxz(a)
    assert np.allclose(np.einsum("nki,nkj->nij", r, r), np.eye(3), atol=1e-12)


def test_eq3_by_hand():
    c, s = np.cos(0.3), np.sin(0.3)
    ry = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    assert np.allclose(cardan_yxz(ry), [0.3, 0, 0])
    rx = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    assert np.allclose(cardan_yxz(rx), [0, 0.3, 0])
    assert np.allclose(cardan_yxz(rz), [0, 0, 0.3])
    assert np.allclose(rot_yxz(np.array([0.3, 0.3, 0.3])), ry @ rx @ rz)


def _posture(**rel):
    """Poses with the pelvis at identity and each distal segment turned by rel[joint] (y, x, z)."""
    n = 2
    eye = np.repeat(np.eye(3)[None], n, axis=0)
    poses = {"pelvis": Pose(np.zeros((n, 3)), eye)}
    chain = (("left_thigh", "left_hip"), ("left_shank", "left_knee"), ("left_foot", "left_ankle"),
             ("right_thigh", "right_hip"), ("right_shank", "right_knee"), ("right_foot", "right_ankle"))
    for side in ("left", "right"):
        r = eye
        for seg, joint in chain:
            if seg.startswith(side):
                r = r @ rot_yxz(np.repeat(np.radians(rel.get(joint, (0, 0, 0)))[None], n, axis=0))
                poses[seg] = Pose(np.zeros((n, 3)), r)
    return poses


def _unit(v):
    return np.asarray(v, float) / np.linalg.norm(v)


def test_clinical_signs_on_known_postures():
    # Hip flexion: the thigh's distal end (-z) swings forward (+x), i.e. thigh z tilts back.
    c, s = np.cos(np.radians(20)), np.sin(np.radians(20))
    for side in ("left", "right"):
        poses = _posture()
        # thigh z axis (proximal) pointing up and back = knee forward
        z = np.array([-s, 0, c])
        y = np.array([0, 1.0, 0])
        x = np.cross(y, z)
        r = np.repeat(np.stack([x, y, z], axis=1)[None], 2, axis=0)
        poses[f"{side}_thigh"] = Pose(np.zeros((2, 3)), r)
        assert clinical_angles(joint_angles(poses))[f"{side}_hip"][0, 0] == pytest.approx(20)
    # Right hip adduction: the right knee moves toward the left (+y): thigh z tilts to -y at the top.
    z = _unit([0, -s, c])
    x = np.array([1.0, 0, 0])
    r = np.repeat(np.stack([x, np.cross(z, x), z], axis=1)[None], 2, axis=0)
    poses = _posture()
    poses["right_thigh"] = Pose(np.zeros((2, 3)), r)
    assert clinical_angles(joint_angles(poses))["right_hip"][0, 1] == pytest.approx(20)
    # Left hip adduction: the left knee moves to the right (-y): thigh z tilts to +y.
    z = _unit([0, s, c])
    r = np.repeat(np.stack([x, np.cross(z, x), z], axis=1)[None], 2, axis=0)
    poses = _posture()
    poses["left_thigh"] = Pose(np.zeros((2, 3)), r)
    assert clinical_angles(joint_angles(poses))["left_hip"][0, 1] == pytest.approx(20)
    # Internal rotation: the thigh's anterior axis turns medially (right: toward +y, left: -y).
    for side, sy in (("right", 1), ("left", -1)):
        xa = _unit([c, sy * s, 0])
        z = np.array([0, 0, 1.0])
        r = np.repeat(np.stack([xa, np.cross(z, xa), z], axis=1)[None], 2, axis=0)
        poses = _posture()
        poses[f"{side}_thigh"] = Pose(np.zeros((2, 3)), r)
        assert clinical_angles(joint_angles(poses))[f"{side}_hip"][0, 2] == pytest.approx(20)
    # Knee flexion: the shank's distal end swings back: shank z tilts forward at the top.
    poses = _posture(left_knee=(30, 0, 0), right_knee=(30, 0, 0))
    ca = clinical_angles(joint_angles(poses))
    assert ca["left_knee"][0, 0] == pytest.approx(30) and ca["right_knee"][0, 0] == pytest.approx(30)
    # Dorsiflexion: the toe (foot +x) goes up.
    for side in ("left", "right"):
        poses = _posture()
        xa = _unit([c, 0, s])
        y = np.array([0, 1.0, 0])
        r = np.repeat(np.stack([xa, y, np.cross(xa, y)], axis=1)[None], 2, axis=0)
        poses[f"{side}_foot"] = Pose(np.zeros((2, 3)), r)
        assert clinical_angles(joint_angles(poses))[f"{side}_ankle"][0, 0] == pytest.approx(20)


def test_unwrap_across_pi_and_nan():
    a = np.array([3.0, 3.1, -3.1, np.nan, -3.0])[:, None]
    u = unwrap_nan(a)
    assert u[2, 0] == pytest.approx(-3.1 + 2 * np.pi)
    assert np.isnan(u[3, 0]) and u[4, 0] == pytest.approx(-3.0 + 2 * np.pi)


def test_unwrap_nan_equals_unwrapping_each_columns_valid_samples():
    rng = np.random.default_rng(5)
    for _ in range(50):
        n, k = rng.integers(1, 40), rng.integers(1, 6)
        a = np.angle(np.exp(1j * np.cumsum(rng.normal(scale=1.5, size=(n, k)), axis=0)))
        a[rng.random((n, k)) < 0.4] = np.nan
        a[:, 0] = np.nan if rng.random() < 0.2 else a[:, 0]
        want = a.copy()
        for j in range(k):
            ok = np.isfinite(a[:, j])
            if ok.any():
                want[ok, j] = np.unwrap(a[ok, j])
        np.testing.assert_array_equal(unwrap_nan(a), want)


def test_chain_coordinates_order_and_reconstruction():
    poses = _posture(left_hip=(10, 5, -3), left_knee=(40, 2, 1), right_ankle=(-12, 3, 4))
    poses["pelvis"] = Pose(np.array([[1.0, 2.0, 3.0]] * 2), poses["pelvis"].rotation)
    q = chain_coordinates(poses)
    assert q.shape == (2, 24)
    assert np.allclose(q[0, :3], [2.0, 1.0, 3.0])  # Ty, Tx, Tz
    assert np.allclose(np.degrees(q[0, 6:9]), [10, 5, -3])
    assert np.allclose(np.degrees(q[0, 9:12]), [40, 2, 1])
    assert np.allclose(np.degrees(q[0, 21:24]), [-12, 3, 4])
    with pytest.raises(MissingDataError):
        chain_coordinates({k: v for k, v in poses.items() if k != "left_foot"})
    with pytest.raises(MissingDataError):
        chain_coordinates({k: v for k, v in poses.items() if k != "pelvis"})


@cache
def _trial(name):
    return read_c3d(DATA / name)


def derived_widths(trial):
    """PlugInC3D has no subject data: knee/ankle widths derived from PiG's own frames (MANIFEST:
    the knee marker sits at knee width/2 + marker radius from the knee centre), like its 66.6 kg."""
    def w(marker, centre):
        d = np.linalg.norm(trial.markers.get(marker) - trial.segment_points[centre], axis=1)
        return 2 * float(np.nanmedian(d)) - 0.014
    return Subject(knee_width_left_m=w("LKNE", "LFEO"), knee_width_right_m=w("RKNE", "RFEO"),
                   ankle_width_left_m=w("LANK", "LTIO"), ankle_width_right_m=w("RANK", "RTIO"))


@cache
def rms_vs_pig(name, source):
    """joint -> (3,) deg RMS of our clinical angles minus PiG's stored angles (ankle Y negated)."""
    trial = _trial(name)
    subject = derived_widths(trial) if (name == "PlugInC3D.c3d" and source == "markers") else None
    poses = segment_poses(trial, source=source, subject=subject)
    ours = clinical_angles(joint_angles(poses, tibial_torsion=True))
    out = {}
    for joint, label in PIG.items():
        ref = np.array(trial.model_outputs[label].values, dtype=float)
        if joint.endswith("ankle"):
            ref[:, 1] *= -1.0  # PiG's ankle Y is the opposite sign of our inversion (+)
        d = ours[joint] - ref
        ok = np.all(np.isfinite(d), axis=1)
        assert ok.sum() > 100
        out[joint] = np.sqrt(np.mean(d[ok] ** 2, axis=0))
    return out


# Measured misses (reported in docs/kinematics.md); strict, so an improvement is noticed.
FILE_MISSES = {("PlugInC3D.c3d", "left_ankle", "sagittal"), ("PlugInC3D.c3d", "left_ankle", "frontal"),
               ("PlugInC3D.c3d", "left_ankle", "transverse"), ("PlugInC3D.c3d", "right_ankle", "transverse")}
MISS = pytest.mark.xfail(strict=True, reason="measured miss, see docs/kinematics.md")
MARKER_MISSES = {("PlugInC3D.c3d", "left_knee"), ("PlugInC3D.c3d", "right_ankle")}


def _file_cases():
    for name in ("PiGKad_Motion.c3d", "PlugInC3D.c3d"):
        for joint in PIG:
            for k, plane in enumerate(PLANES):
                marks = []
                if (name, joint, plane) in FILE_MISSES:
                    marks.append(MISS)
                yield pytest.param(name, joint, k, id=f"{name}-{joint}-{plane}", marks=marks)


@pytest.mark.parametrize(("name", "joint", "k"), list(_file_cases()))
def test_file_frames_match_plugin_gait(name, joint, k):
    limit = 1.0 if k == 0 else 2.0
    assert rms_vs_pig(name, "file")[joint][k] <= limit


def _marker_cases():
    for name in ("PiGKad_Motion.c3d", "PlugInC3D.c3d"):
        for joint in PIG:
            marks = []
            if (name, joint) in MARKER_MISSES:
                marks.append(MISS)
            yield pytest.param(name, joint, id=f"{name}-{joint}", marks=marks)


@pytest.mark.parametrize(("name", "joint"), list(_marker_cases()))
def test_marker_frames_sagittal_match_plugin_gait(name, joint):
    assert rms_vs_pig(name, "markers")[joint][0] <= 3.0


def test_chain_coordinates_rebuild_the_foot_orientation():
    trial = _trial("PiGKad_Motion.c3d")
    poses = segment_poses(trial, source="file")
    q = chain_coordinates(poses)
    r = rot_yxz(q[:, 3:6])
    for k in (6, 9, 12):
        r = r @ rot_yxz(q[:, k:k + 3])
    assert np.allclose(r, poses.poses["left_foot"].rotation, atol=1e-9)
    # the torsion option changes only the ankle
    plain = joint_angles(replace(poses, tibial_torsion_rad={"left": 0.3, "right": -0.2}), tibial_torsion=True)
    base = joint_angles(poses)
    assert np.allclose(plain["left_knee"], base["left_knee"])
    assert not np.allclose(plain["left_ankle"], base["left_ankle"])
