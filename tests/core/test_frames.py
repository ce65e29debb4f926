"""Segment frames from the file's PiG points and from markers (CGM1), on real files."""

from dataclasses import replace
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from core.errors import MissingMarkersError, ParameterError
from core.frames import SEGMENTS, file_points_missing, orthonormalise, poses_from_file, segment_poses
from core.io.c3d import read_c3d
from core.markersets import QUALISYS_CAST_MAP, chord
from core.trial import Subject

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "c3d"


@cache
def _trial(name):
    return read_c3d(DATA / name)


@pytest.mark.parametrize("source", ["file", "markers"])
def test_frames_are_right_handed_orthonormal(source):
    poses = segment_poses(_trial("PiGKad_Motion.c3d"), source=source)
    assert poses.source == source and set(poses.poses) == set(SEGMENTS)
    assert poses.valid.all()
    for p in poses.poses.values():
        r = p.rotation
        assert np.allclose(np.einsum("nki,nkj->nij", r, r), np.eye(3), atol=1e-9)
        assert np.allclose(np.linalg.det(r), 1.0)


def test_file_frames_conventions():
    trial = _trial("PiGKad_Motion.c3d")
    poses = segment_poses(trial, source="file")
    jc = poses.joint_centres
    assert np.allclose(poses.poses["pelvis"].origin, 0.5 * (jc["left_hip"] + jc["right_hip"]), atol=1e-4)
    # y points left on both sides: the left hip lies at +y of the pelvis, the right at -y
    pel = poses.poses["pelvis"]
    for side, sign in (("left", 1), ("right", -1)):
        local = np.einsum("nji,nj->ni", pel.rotation, jc[f"{side}_hip"] - pel.origin)
        assert np.all(sign * local[:, 1] > 0.05)
        # foot x points from the heel to the toe, z up
        foot = poses.poses[f"{side}_foot"].rotation
        toe = trial.markers.get(("L" if side == "left" else "R") + "TOE")
        heel = trial.markers.get(("L" if side == "left" else "R") + "HEE")
        assert np.all(np.einsum("ni,ni->n", foot[:, :, 0], toe - heel) > 0)
        assert np.median(foot[:, 2, 2]) > 0.8
    # walking along +x: the pelvis x axis is anterior
    assert np.median(pel.rotation[:, 0, 0]) > 0.9
    assert poses.lengths_m()["left_shank"] == pytest.approx(0.406, abs=0.01)


def test_marker_joint_centres_match_plugin_gait():
    trial = _trial("PiGKad_Motion.c3d")
    f = segment_poses(trial, source="file")
    m = segment_poses(trial, source="markers")
    err = {k: np.nanmax(np.linalg.norm(m.joint_centres[k] - v, axis=1)) for k, v in f.joint_centres.items()}
    assert err["left_hip"] < 1e-3 and err["right_hip"] < 1e-3  # Davis regression as PiG: exact
    for k in ("left_knee", "right_knee", "left_ankle", "right_ankle"):
        assert err[k] < 0.005, (k, err[k])
    # PiGKad stores every other value in PROCESSING; its tibial torsion is 0 (not passed on)
    assert set(m.assumed) <= {"marker_diameter_m", "static_offsets_rad.left_tibial_torsion",
                              "static_offsets_rad.right_tibial_torsion"}
    assert m.assumed["marker_diameter_m"] == 0.014


def test_auto_source():
    trial = _trial("PiGKad_Motion.c3d")
    assert segment_poses(trial).source == "file"
    bare = replace(trial, segment_points={})
    assert segment_poses(bare).source == "markers"
    with pytest.raises(MissingMarkersError) as err:
        segment_poses(bare, source="file")
    assert err.value.missing["pelvis"] == ["PELO", "PELA", "PELL", "PELP"]
    with pytest.raises(ParameterError):
        segment_poses(trial, source="vicon")


def test_file_points_count_when_ever_finite():
    """A PiG point is present iff some coordinate of it is finite (np.isfinite(x).any(); the cases
    of the per-label check the batched one replaced: never finite, one late value, finite first
    frame, no frames)."""
    trial = _trial("PiGKad_Calibration.c3d")
    sp = dict(trial.segment_points)
    x = np.full_like(sp["LTIA"], np.nan)
    assert file_points_missing(replace(trial, segment_points={**sp, "LTIA": x})) == {"left_shank": ["LTIA"]}
    x[3, 1] = 1.0
    assert file_points_missing(replace(trial, segment_points={**sp, "LTIA": x})) == {}
    x[0] = 0.0
    assert file_points_missing(replace(trial, segment_points={**sp, "LTIA": x})) == {}
    # a point used twice (FEO: the thigh's distal end and the shank's origin) is listed for both
    gone = {k: v for k, v in sp.items() if k != "RFEO"}
    assert file_points_missing(replace(trial, segment_points=gone)) == {
        "right_thigh": ["RFEO", "RFEO"], "right_shank": ["RFEO"]}
    empty = replace(trial, segment_points={k: v[:0] for k, v in sp.items()})
    missing = file_points_missing(empty)
    assert set(missing) == set(SEGMENTS) and missing["pelvis"] == ["PELO", "PELA", "PELL", "PELP"]
    with pytest.raises(MissingMarkersError):
        poses_from_file(empty)


def test_file_poses_are_the_orthonormalised_pig_axes():
    """The batched file source: each segment's rotation is orthonormalise of its PiG axes (x = A-O,
    y = L-O, z = P-O; the foot x = -(P-O), y = L-O, z = A-O), its origin the PiG point named."""
    trial = _trial("PiGKad_Motion.c3d")
    poses = poses_from_file(trial)
    sp = trial.segment_points
    for seg, code, origin in (("pelvis", "PEL", "PELO"), ("left_thigh", "LFE", "LFEP"),
                              ("right_shank", "RTI", "RFEO"), ("left_foot", "LFO", "LTIO")):
        o = sp[code + "O"]
        cols = ("P", "L", "A") if seg.endswith("foot") else ("A", "L", "P")
        axes = np.stack([sp[code + c] - o for c in cols], axis=-1)
        if seg.endswith("foot"):
            axes[:, :, 0] *= -1.0
        np.testing.assert_array_equal(poses.poses[seg].rotation, orthonormalise(axes))
        np.testing.assert_array_equal(poses.poses[seg].origin, sp[origin])
    np.testing.assert_array_equal(poses.distal_points["right_foot"], sp["RFOO"])
    assert poses.valid.all()


def test_missing_markers_are_listed_per_segment():
    trial = _trial("PiGKad_Motion.c3d")
    hide = {"LTIB": "X1", "RTOE": "X2", "LPSI": "X3"}
    with pytest.raises(MissingMarkersError) as err:
        segment_poses(trial, source="markers", label_map=hide)
    assert err.value.missing == {"pelvis": ["SACR (or LPSI and RPSI)"], "left_shank": ["LTIB"],
                                 "right_foot": ["RTOE"]}
    assert "left_shank: LTIB" in str(err.value)


def test_label_map_renames_lab_markers():
    trial = _trial("PiGKad_Motion.c3d")
    to_cast = {v: k for k, v in QUALISYS_CAST_MAP.items()}
    labels = tuple(to_cast.get(lab, lab) for lab in trial.markers.labels)
    renamed = replace(trial, markers=replace(trial.markers, labels=labels), segment_points={})
    with pytest.raises(MissingMarkersError):
        segment_poses(renamed)
    a = segment_poses(renamed, label_map=QUALISYS_CAST_MAP)
    b = segment_poses(trial, source="markers")
    for seg in SEGMENTS:
        assert np.allclose(a.poses[seg].rotation, b.poses[seg].rotation)


def test_missing_anthropometrics():
    trial = _trial("PlugInC3D.c3d")
    with pytest.raises(ParameterError) as err:
        segment_poses(trial, source="markers")
    assert err.value.field == "knee_width_left_m"
    widths = Subject(knee_width_left_m=0.11, knee_width_right_m=0.11, ankle_width_left_m=0.08,
                     ankle_width_right_m=0.08)
    poses = segment_poses(trial, source="markers", subject=widths)
    # no height: leg length measured from the markers; no static data: offsets 0
    expected = {"marker_diameter_m", "inter_asis_m", "leg_length_left_m", "leg_length_right_m"}
    assert expected <= set(poses.assumed)
    assert poses.assumed["static_offsets_rad.left_static_plantar_flexion"] == 0.0
    assert 0.7 < poses.assumed["leg_length_left_m"] < 1.2
    with pytest.raises(ParameterError):
        segment_poses(trial, source="markers", subject=replace(widths, knee_width_left_m=-0.1))
    # with a height, leg length comes from Winter's proportions
    tall = segment_poses(trial, source="markers", subject=replace(widths, height_m=1.80))
    assert tall.assumed["leg_length_left_m"] == pytest.approx(0.491 * 1.80)
    # the PiG processing values of PiGKad are used, not assumed
    kad = segment_poses(_trial("PiGKad_Motion.c3d"), source="markers")
    assert "leg_length_left_m" not in kad.assumed


def test_chord_geometry():
    rng = np.random.default_rng(3)
    b = rng.normal(size=(50, 3))
    c = b + rng.normal(size=(50, 3)) * 0.05 + np.array([0, 0, -0.4])
    a = c + rng.normal(size=(50, 3)) * 0.1
    d = chord(a, b, c, 0.06)
    assert np.allclose(np.linalg.norm(d - c, axis=1), 0.06)
    assert np.allclose(np.einsum("ni,ni->n", b - d, c - d), 0, atol=1e-12)
    normal = np.cross(a - c, b - c)
    assert np.allclose(np.einsum("ni,ni->n", d - c, normal), 0, atol=1e-12)


def test_orthonormalise_rejects_left_handed_and_nan():
    a = np.stack([np.eye(3), np.diag([1.0, 1.0, -1.0]), np.full((3, 3), np.nan)])
    r = orthonormalise(a)
    assert np.allclose(r[0], np.eye(3))
    assert np.all(np.isnan(r[1])) and np.all(np.isnan(r[2]))


def test_orthonormalise_is_the_svd_polar_factor():
    rng = np.random.default_rng(7)
    q = np.linalg.qr(rng.normal(size=(400, 3, 3)))[0]
    q *= np.sign(np.linalg.det(q))[:, None, None]
    for noise in (1e-6, 0.05, 1.0):  # near-orthonormal to far from it, columns of unequal length
        a = q * rng.uniform(0.02, 2.0, size=(400, 1, 3)) + noise * rng.normal(size=(400, 3, 3))
        r = orthonormalise(a)
        good = np.linalg.det(a) > 0
        u, _, vt = np.linalg.svd(a[good])
        np.testing.assert_allclose(r[good], u @ vt, rtol=0, atol=1e-12)
        rtr = np.einsum("nki,nkj->nij", r[good], r[good])
        np.testing.assert_allclose(rtr, np.broadcast_to(np.eye(3), rtr.shape), rtol=0, atol=1e-14)
        assert np.all(np.isnan(r[~good]))
