"""Marker sets of other labs, medial-marker joint centres, the tracked-heel foot and static trials,
on every shared file (figures in docs/kinematics.md)."""

import json
from dataclasses import replace
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from core.analysis import analyze
from core.errors import MissingMarkersError, ParameterError
from core.forceplates import assign_plates, foot_wrenches
from core.frames import SEGMENTS, segment_poses
from core.io.c3d import read_c3d
from core.kinematics import clinical_angles, joint_angles
from core.markersets import MARKER_SETS, detect_marker_set, resolve_labels, static_offsets_from_trial
from core.trial import Subject

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "c3d"
# type-2a/4a store no knee or ankle widths and have no medial markers: like a clinician, the test
# enters widths (typical adult values, user input, not derived from the file).
WIDTHS = Subject(knee_width_left_m=0.10, knee_width_right_m=0.10, ankle_width_left_m=0.07,
                 ankle_width_right_m=0.07)


@cache
def _trial(name):
    return read_c3d(DATA / name)


@pytest.mark.parametrize(("name", "expected"), [
    ("Qualisys.c3d", "isb_cast"), ("GaitMotion.c3d", "isb_cast"), ("GaitCalib.c3d", "isb_cast"),
    ("BTS.c3d", "bts_davis"), ("type-2a.c3d", "helen_hayes"), ("type-4a.c3d", "helen_hayes"),
    ("PiGKad_Motion.c3d", "cgm1"), ("PlugInC3D.c3d", "cgm1"), ("PiGKad_Calibration.c3d", "cgm1"),
])
def test_marker_set_is_detected(name, expected):
    assert detect_marker_set(_trial(name).markers.labels).name == expected


def test_detection_needs_most_of_a_signature():
    assert detect_marker_set(["LASI", "RASI", "C7", "X"]) is None
    name, mapping = resolve_labels(["LASI", "X"])
    assert name == "none" and mapping == {"LASI": "LASI", "X": "X"}
    # case and spacing do not matter for the built-in names
    name, mapping = resolve_labels(["R  ASIS", "L ASIS", "Sacrum"], marker_set="bts_davis")
    assert mapping == {"R  ASIS": "RASI", "L ASIS": "LASI", "Sacrum": "SACR"}
    with pytest.raises(ParameterError) as err:
        resolve_labels(["LASI"], marker_set="oxford")
    assert err.value.field == "marker_set"
    with pytest.raises(ParameterError) as err:
        resolve_labels(["LASI"], label_map=json.loads('{"LASI": 3}'))
    assert err.value.field == "label_map"


def test_isb_set_reports_marker_set_and_methods():
    p = segment_poses(_trial("Qualisys.c3d"))
    assert p.source == "markers" and p.marker_set == "isb_cast" and p.valid.all()
    for side in ("left", "right"):
        assert p.methods[f"{side}_knee"].startswith("midpoint")
        assert p.methods[f"{side}_ankle"].startswith("midpoint")
        assert p.methods[f"{side}_foot"].startswith("tracked heel")
    assert p.methods["LTOE"] == "midpoint of first and fifth metatarsal heads"
    # type-2a: wands and chords, PiG foot with no static offsets (said so)
    q = segment_poses(_trial("type-2a.c3d"), subject=WIDTHS)
    assert q.marker_set == "helen_hayes" and q.methods["left_knee"].startswith("chord")
    assert q.methods["left_foot"].endswith("nowhere (0 assumed)")
    assert q.assumed["static_offsets_rad.left_static_plantar_flexion"] == 0.0


def test_medial_markers_give_midpoints_widths_and_epicondylar_axes():
    trial = _trial("Qualisys.c3d")
    p = segment_poses(trial)
    mk = trial.markers
    for side, s, sign in (("left", "L", 1), ("right", "R", -1)):
        fle, fme = mk.get(f"{s}_FLE"), mk.get(f"{s}_FME")
        fal, tam = mk.get(f"{s}_FAL"), mk.get(f"{s}_TAM")
        assert np.allclose(p.joint_centres[f"{side}_knee"], 0.5 * (fle + fme))
        assert np.allclose(p.joint_centres[f"{side}_ankle"], 0.5 * (fal + tam))
        width = np.median(np.linalg.norm(fle - fme, axis=1)) - 0.014
        assert p.assumed[f"knee_width_{side}_m"] == pytest.approx(width)
        assert 0.07 < p.assumed[f"knee_width_{side}_m"] < 0.13
        assert 0.05 < p.assumed[f"ankle_width_{side}_m"] < 0.10
        # thigh y (left on both sides) lies along the epicondyles, no wand needed
        y = p.poses[f"{side}_thigh"].rotation[:, :, 1]
        axis = sign * (fle - fme)
        cos = np.einsum("ni,ni->n", y, axis) / np.linalg.norm(axis, axis=1)
        assert np.all(cos > 0.95)
        # the tracked-heel foot: x from the calcaneus to the mid metatarsal heads
        x = p.poses[f"{side}_foot"].rotation[:, :, 0]
        hx = 0.5 * (mk.get(f"{s}_FM1") + mk.get(f"{s}_FM5")) - mk.get(f"{s}_FCC")
        assert np.allclose(x, hx / np.linalg.norm(hx, axis=1, keepdims=True))
    # no wands in GaitMotion: the same frames come from the epicondyles and malleoli
    g = segment_poses(_trial("GaitMotion.c3d"))
    assert not any("WAND" in lab for lab in _trial("GaitMotion.c3d").markers.labels)
    assert g.valid.mean() > 0.9


def test_errors_name_missing_markers_per_segment_in_lab_names():
    # BTS (Davis protocol) has no malleolus marker at all: no ankle joint centre can be built
    with pytest.raises(MissingMarkersError) as err:
        segment_poses(_trial("BTS.c3d"))
    assert err.value.missing == {"left_shank": ["l mall (LANK)"], "right_shank": ["r mall (RANK)"]}
    trial = _trial("Qualisys.c3d")
    hide = {"L_FME": "x1", "L_WAND1": "x2", "R_FAL": "x3", "R_FM1": "x4", "R_IPS": "x5"}
    with pytest.raises(MissingMarkersError) as err:
        segment_poses(trial, label_map=hide)
    assert err.value.missing == {
        "pelvis": ["SACR (or L_IPS (LPSI) and R_IPS (RPSI))"],
        "left_thigh": ["L_WAND1 (LTHI) (or L_FME (LKNM))"],
        "right_shank": ["R_FAL (RANK)"],
        "right_foot": ["R_FM2 (RTOE) (or R_FM1 (RFMH) and R_FM5 (RVMH))"],
    }
    # without widths or medial markers: the width is named, nothing is invented
    with pytest.raises(ParameterError) as perr:
        segment_poses(_trial("type-2a.c3d"))
    assert perr.value.field == "knee_width_left_m"
    with pytest.raises(ParameterError) as perr:
        segment_poses(_trial("type-2a.c3d"), subject=replace(WIDTHS, ankle_width_right_m=None))
    assert perr.value.field == "ankle_width_right_m"


def test_user_label_map_overrides_the_built_in_set():
    trial = _trial("Qualisys.c3d")
    base = segment_poses(trial)
    # the user's toe: the first metatarsal head instead of the mid metatarsal heads
    p = segment_poses(trial, label_map={"L_FM1": "LTOE"})
    assert p.marker_set == "isb_cast+label_map" and "LTOE" not in p.methods
    assert np.allclose(p.distal_points["left_foot"], trial.markers.get("L_FM1"))
    assert not np.allclose(p.poses["left_foot"].rotation, base.poses["left_foot"].rotation)
    assert np.allclose(p.poses["right_foot"].rotation, base.poses["right_foot"].rotation)
    # forcing no built-in set: the labels are taken as they are
    with pytest.raises(MissingMarkersError):
        segment_poses(trial, marker_set="none")


def test_user_label_map_json_on_unknown_labels():
    trial = _trial("PiGKad_Motion.c3d")
    renamed_labels = tuple(f"M{i:02d}" for i in range(len(trial.markers.labels)))
    renamed = replace(trial, markers=replace(trial.markers, labels=renamed_labels), segment_points={})
    with pytest.raises(MissingMarkersError):
        segment_poses(renamed)
    text = json.dumps(dict(zip(renamed_labels, trial.markers.labels, strict=True)))
    a = segment_poses(renamed, label_map=json.loads(text))
    b = segment_poses(trial, source="markers")
    assert a.marker_set == "label_map"
    for seg in SEGMENTS:
        assert np.allclose(a.poses[seg].rotation, b.poses[seg].rotation)


def _on_plate(trial):
    loads = foot_wrenches(trial, assign_plates(trial))
    return {side: np.asarray(loads[side].on_plate, bool) if side in loads else np.zeros(trial.n_frames, bool)
            for side in ("left", "right")}


WALKING = {
    "Qualisys.c3d": (Subject(mass_kg=70.0), None),
    "GaitMotion.c3d": (None, None),
    "GaitMotion.c3d+GaitCalib.c3d": (None, "GaitCalib.c3d"),
    "type-2a.c3d": (replace(WIDTHS, mass_kg=70.0), None),
    "type-4a.c3d": (replace(WIDTHS, mass_kg=70.0), None),
    "PiGKad_Motion.c3d": (None, None),
}


@pytest.mark.parametrize("case", list(WALKING))
def test_walking_files_give_plausible_gait_angles_and_analyze_runs(case):
    """Normal gait (Perry; Winter 2009): knee flexion peaks near 60° in swing (bounds 40-75°),
    the knee nearly extends in stance (< 20°), hip sagittal range ~40-45° (25-60°), ankle ~30°
    (15-45°). Measured figures: docs/kinematics.md."""
    name = case.split("+")[0]
    subject, static = WALKING[case]
    trial = _trial(name)
    poses = segment_poses(trial, source="markers", subject=subject,
                          static=_trial(static) if static else None)
    assert poses.valid.sum() >= 100
    angles = clinical_angles(joint_angles(poses, tibial_torsion=True))
    on = _on_plate(trial)
    for side in ("left", "right"):
        knee = angles[f"{side}_knee"][:, 0]
        peak = int(np.nanargmax(knee))
        assert 40.0 <= knee[peak] <= 75.0, (side, knee[peak])
        assert not on[side][peak]  # the peak is in swing, off the plates
        assert np.nanmin(knee) < 20.0
        hip = angles[f"{side}_hip"][:, 0]
        assert 25.0 <= np.nanmax(hip) - np.nanmin(hip) <= 60.0
        ankle = angles[f"{side}_ankle"][:, 0]
        assert 15.0 <= np.nanmax(ankle) - np.nanmin(ankle) <= 45.0
    result = analyze(trial, subject=subject, static=_trial(static) if static else None)
    for side in ("left", "right"):
        sr = result.sides[side]
        loaded = sr.moment_valid & on[side]
        assert loaded.sum() >= 20
        # an internal plantarflexor moment in stance, N·m/kg (normal peak ~1.5)
        plantar = np.nanmax(sr.moments_nm_per_kg["ankle"][loaded, 0])
        assert 0.4 < plantar < 2.5, (side, plantar)


def test_plugin_c3d_ranges_are_plugin_gaits_own():
    """PlugInC3D's subject walks with a flexed right knee (PiG's own angles: 38-82°); our ranges
    from its frames equal PiG's stored ones rather than normal gait."""
    trial = _trial("PlugInC3D.c3d")
    angles = clinical_angles(joint_angles(segment_poses(trial), tibial_torsion=True))
    for side, s in (("left", "L"), ("right", "R")):
        ours = angles[f"{side}_knee"][:, 0]
        pig = np.asarray(trial.model_outputs[f"{s}KneeAngles"].values[:, 0], float)
        ok = np.isfinite(ours) & np.isfinite(pig)
        assert abs(ours[ok].max() - pig[ok].max()) < 0.5 and abs(ours[ok].min() - pig[ok].min()) < 0.5
    analyze(trial, subject=Subject(mass_kg=66.6))  # MANIFEST: 66.6 kg derived from PiG's GRF


def test_static_trial_offsets_match_plugin_gait_on_pigkad_calibration():
    """PiGKad_Calibration (KAD): its LKNE/RKNE and PiG's KAD ThighRotation/ShankRotation (PROCESSING)
    are used as stored; the foot offsets we compute agree with PiG's StaticPlantFlex/StaticRotOff."""
    cal = _trial("PiGKad_Calibration.c3d")
    ours = static_offsets_from_trial(cal)
    stored = cal.subject.static_offsets_rad
    for side in ("left", "right"):
        assert ours[f"{side}_static_plantar_flexion"] == pytest.approx(
            stored[f"{side}_static_plantar_flexion"], abs=np.radians(0.1))
        assert ours[f"{side}_static_rotation_offset"] == pytest.approx(
            stored[f"{side}_static_rotation_offset"], abs=np.radians(0.3))
    # without PiG's KAD wand rotations the ankle centre moves and the offsets are off
    plain = static_offsets_from_trial(replace(cal, subject=replace(cal.subject, static_offsets_rad={})))
    assert abs(plain["right_static_rotation_offset"] - stored["right_static_rotation_offset"]) > np.radians(1)
    # the walking trial with offsets from the static trial instead of its PROCESSING values
    walk = _trial("PiGKad_Motion.c3d")
    keep = {k: v for k, v in walk.subject.static_offsets_rad.items() if "static" not in k}
    bare = replace(walk, subject=replace(walk.subject, static_offsets_rad=keep))
    p = segment_poses(bare, source="markers", static=cal)
    assert p.methods["left_foot"].endswith("from static trial")
    assert "static_offsets_rad.left_static_plantar_flexion" in p.assumed
    angles = clinical_angles(joint_angles(p, tibial_torsion=True))
    for side, s in (("left", "L"), ("right", "R")):
        ref = np.asarray(walk.model_outputs[f"{s}AnkleAngles"].values[:, 0], float)
        d = angles[f"{side}_ankle"][:, 0] - ref
        assert np.sqrt(np.nanmean(d**2)) < 1.0


def test_static_trial_on_gaitcalib_and_gaitmotion():
    """GaitCalib (static) + GaitMotion (walking): PiG's offsets from the static trial; the
    static-calibrated foot then agrees with the foot rebuilt from the tracked heel every frame."""
    walk, cal = _trial("GaitMotion.c3d"), _trial("GaitCalib.c3d")
    assert cal.measurement_type == "Static"
    off = static_offsets_from_trial(cal)
    for side in ("left", "right"):
        # the calcaneus marker sits higher than the metatarsal heads: a plantarflexed toe line
        assert np.radians(5) < off[f"{side}_static_plantar_flexion"] < np.radians(25)
        assert abs(off[f"{side}_static_rotation_offset"]) < np.radians(5)
    heel = segment_poses(walk)
    calibrated = segment_poses(walk, static=cal)
    assert calibrated.methods["right_foot"].endswith("from static trial")
    a = clinical_angles(joint_angles(heel, tibial_torsion=True))
    b = clinical_angles(joint_angles(calibrated, tibial_torsion=True))
    for side in ("left", "right"):
        rms = np.sqrt(np.nanmean((a[f"{side}_ankle"] - b[f"{side}_ankle"]) ** 2, axis=0))
        assert rms[0] < 1.5 and rms[1] < 2.5, (side, rms)
        assert np.allclose(a[f"{side}_knee"], b[f"{side}_knee"], equal_nan=True)
    # the static trial itself: with its own offsets the standing foot is the heel-toe foot
    standing = clinical_angles(joint_angles(segment_poses(cal, static=cal), tibial_torsion=True))
    flat = clinical_angles(joint_angles(segment_poses(cal), tibial_torsion=True))
    for side in ("left", "right"):
        assert np.nanmedian(standing[f"{side}_ankle"][:, 0]) == pytest.approx(
            np.nanmedian(flat[f"{side}_ankle"][:, 0]), abs=0.5)


def test_static_trial_missing_heel_is_named():
    cal = _trial("GaitCalib.c3d")
    with pytest.raises(MissingMarkersError) as err:
        static_offsets_from_trial(cal, label_map={"L_FCC": "unused"})
    assert err.value.missing == {"left_foot": ["L_FCC (LHEE)"]}


def test_builtin_sets_are_consistent():
    for ms in MARKER_SETS.values():
        targets = list(ms.labels.values())
        assert len(set(ms.labels)) == len(ms.labels)
        assert all(t[0] in "LR" or t == "SACR" for t in targets)
        assert set(ms.signature) <= set(ms.labels)
