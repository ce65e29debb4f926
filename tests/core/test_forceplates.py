"""Force plates on the shared files (and synthetic statics): wrenches, COP, types, assignment, foot loads."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from core.errors import NoForcePlatesError, ParameterError, UnsupportedPlateError
from core.filtering import FilterSpec, lowpass
from core.forceplates import (
    assign_plates,
    channels_to_si,
    foot_wrenches,
    lab_wrench,
    local_wrench,
    origin_sign_rule,
    plate_axes,
    plate_wrenches,
    to_point_rate,
)
from core.io.c3d import read_c3d

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "c3d"
FILES = sorted(p.name for p in DATA.glob("*.c3d"))

# Where the checks are not met by the data, with the measured figure (see docs/c3d-reading.md).
KNOWN_COP_OUTSIDE = {("PiGKad_Motion.c3d", 2): "COP leaves FP2's outline by 5.1 mm at Fz < 92 N near toe off"}
KNOWN_PLATE_BELOW_ZERO = {("BTS.c3d", 5): "FP5's own corners lie 3.0-6.2 mm below z = 0; COP z max 5.3 mm"}


@pytest.fixture(scope="module")
def trials():
    return {name: read_c3d(DATA / name) for name in FILES}


def _plates():
    return [(name, i) for name in FILES for i in range(1, {"BTS.c3d": 6}.get(name, 2) + 1)]


@pytest.mark.parametrize(("name", "index"), _plates())
def test_cop_inside_the_plate_while_loaded(trials, name, index):
    if (name, index) in KNOWN_COP_OUTSIDE:
        pytest.xfail(KNOWN_COP_OUTSIDE[(name, index)])
    p = next(p for p in trials[name].plates if p.index == index)
    w = p.at_points
    cop = w.cop[w.loaded]
    assert np.isfinite(cop).all()
    lo, hi = p.corners[:, :2].min(axis=0), p.corners[:, :2].max(axis=0)
    assert np.all(cop[:, :2] >= lo) and np.all(cop[:, :2] <= hi)
    assert np.isnan(w.cop[~w.loaded]).all()
    assert np.all(w.force[~w.loaded] == 0.0) and np.all(w.free_moment[~w.loaded] == 0.0)


@pytest.mark.parametrize(("name", "index"), _plates())
def test_cop_on_the_floor_z_within_5_mm(trials, name, index):
    if (name, index) in KNOWN_PLATE_BELOW_ZERO:
        pytest.xfail(KNOWN_PLATE_BELOW_ZERO[(name, index)])
    p = next(p for p in trials[name].plates if p.index == index)
    for w in (p.at_points, p.at_analog):
        assert np.all(np.abs(w.cop[w.loaded, 2]) < 0.005)


@pytest.mark.parametrize("name", FILES)
def test_cop_lies_on_the_plate_surface_plane(trials, name):
    """Distance of the COP from the plane through the plate's corners, < 0.1 mm."""
    for p in trials[name].plates:
        w = p.at_points
        n = np.cross(p.corners[0] - p.corners[1], p.corners[0] - p.corners[3])
        n /= np.linalg.norm(n)
        d = (w.cop[w.loaded] - p.corners.mean(axis=0)) @ n
        assert np.all(np.abs(d) < 1e-4)


def test_free_moment_is_along_the_plate_normal(trials):
    """Exactly along the plate normal; a level plate makes that the lab z (BTS plates tilt < 1 deg)."""
    for t in trials.values():
        for p in t.plates:
            fm = p.at_points.free_moment
            n = plate_axes(p.corners)[:, 2]
            assert np.allclose(np.cross(fm, n), 0.0, atol=1e-9)
            assert np.all(np.abs(fm[:, :2]) <= 0.02 * np.abs(fm[:, 2:3]) + 1e-12)


def test_type_2a_and_type_4a_agree_within_2_newton(trials):
    a, b = trials["type-2a.c3d"], trials["type-4a.c3d"]
    assert [p.plate_type for p in a.plates] == [2, 2]
    assert [p.plate_type for p in b.plates] == [4, 4]
    for pa, pb in zip(a.plates, b.plates, strict=True):
        for wa, wb in ((pa.at_analog, pb.at_analog), (pa.at_points, pb.at_points)):
            both = wa.loaded & wb.loaded
            assert both.sum() > 10
            assert np.abs(wa.force[both] - wb.force[both]).max() < 2.0
        assert pa.at_points.force[:, 2].max() > 450  # a real stance, not two empty plates


def test_type2a_uses_cal_matrix_only_for_type_4(trials):
    """type-2a carries the same non-zero CAL_MATRIX as type-4a; for type 2 it must be ignored."""
    p = trials["type-2a.c3d"].plates[0]
    # with the calibration applied a second time, Fz would be ~11.7x the ~520 N stance peak
    assert 400 < p.at_analog.force[:, 2].max() < 700


def test_qualisys_plate_channels_come_from_the_table(trials):
    t = trials["Qualisys.c3d"]
    assert [p.channels for p in t.plates] == [tuple(range(58, 64)), tuple(range(64, 70))]
    labels = t.analog.labels
    assert all(labels[c - 1].startswith("Amti Gen 5") for c in t.plates[0].channels)
    fz1, fz2 = (p.at_analog.force[:, 2].max() for p in t.plates)
    assert fz1 == pytest.approx(808, abs=10)
    assert fz2 == pytest.approx(840, abs=10)


def test_gaitmotion_type3_peak_is_one_to_one_point_four_body_weights(trials):
    t = trials["GaitMotion.c3d"]
    assert [p.plate_type for p in t.plates] == [3, 3]
    weight = t.subject.mass_kg * 9.81
    for p in t.plates:
        peak = p.at_points.force[:, 2].max()
        assert 1.0 <= peak / weight <= 1.4


def test_gaitcalib_static_weight_is_the_body_weight(trials):
    """Quiet standing: the two type-3 plates together carry the body weight (60 kg)."""
    t = trials["GaitCalib.c3d"]
    total = sum(p.at_points.force[:, 2] for p in t.plates)
    assert np.mean(total) == pytest.approx(60 * 9.81, rel=0.05)


def test_plate_timing_matches_the_manifest(trials):
    cases = {
        "Qualisys.c3d": [(1, 3.59, 4.14), (2, 4.06, 4.64)],
        "BTS.c3d": [(1, 3.52, 4.07), (4, 3.99, 4.58), (5, 4.50, 5.08)],
        "GaitMotion.c3d": [(1, 2.69, 3.37), (2, 2.16, 2.80)],
        "PiGKad_Motion.c3d": [(1, 1.78, 2.42), (2, 2.30, 2.88)],
    }
    for name, rows in cases.items():
        t = trials[name]
        ta = t.first_frame / t.rate_hz + np.arange(t.analog.values.shape[0]) / t.analog.rate_hz
        for idx, on, off in rows:
            w = next(p for p in t.plates if p.index == idx).at_analog
            assert ta[w.loaded][0] == pytest.approx(on, abs=0.03)
            assert ta[w.loaded][-1] == pytest.approx(off, abs=0.03)


def test_zero_window_removes_the_baseline(trials):
    """PlugInC3D has ZERO = 1..10: a 20 N offset on every Fz sample changes nothing after removal."""
    t = trials["PlugInC3D.c3d"]
    p = t.plates[0]
    ch = t.analog.values[:, [c - 1 for c in p.channels]]
    units = [t.analog.units[c - 1] for c in p.channels]
    common = dict(
        units=units, plate_type=2, corners_m=p.corners, origin=-p.origin, n_frames=t.n_frames,
        samples_per_frame=t.analog.samples_per_frame, analog_rate_hz=t.analog.rate_hz, threshold_n=0.0,
        spec=FilterSpec(method="none"),
    )  # fmt: skip
    shifted = ch.copy()
    shifted[:, 2] -= 20.0  # plate z points into the floor: -20 N on the channel is +20 N up in the lab
    ref, _ = plate_wrenches(ch, zero_frames=(1, 10), **common)
    with_zero, _ = plate_wrenches(shifted, zero_frames=(1, 10), **common)
    without, _ = plate_wrenches(shifted, zero_frames=None, **common)
    np.testing.assert_allclose(with_zero.force, ref.force, atol=1e-9)
    n0 = 10 * t.analog.samples_per_frame
    assert np.mean(without.force[:n0, 2]) > 15.0
    assert read_c3d(DATA / "PlugInC3D.c3d").plates[0].at_analog.force[:n0, 2].max() < 20.0


def test_pig_grf_output_matches_the_plates(trials):
    """PiGKad stores the body mass: its GroundReactionForce (N/kg) x 71 kg equals the plate force."""
    t = trials["PiGKad_Motion.c3d"]
    grf = t.model_outputs["RGroundReactionForce"].values * t.subject.mass_kg
    w = t.plates[0].at_points
    sel = w.loaded & np.isfinite(grf[:, 2]) & (w.force[:, 2] > 200)
    assert np.median(np.abs(w.force[sel, 2]) / np.abs(grf[sel, 2])) == pytest.approx(1.0, abs=0.02)


# --------------------------------------------------------------------------- synthetic statics


CORNERS = np.array([[0.5, 0.4, 0.0], [0.5, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.4, 0.0]])  # z into the floor


def test_plate_axes_follow_the_corner_order():
    ax = plate_axes(CORNERS)
    assert (
        np.allclose(ax[:, 0], [0, 1, 0])
        and np.allclose(ax[:, 1], [1, 0, 0])
        and np.allclose(ax[:, 2], [0, 0, -1])
    )
    with pytest.raises(UnsupportedPlateError):
        plate_axes(np.zeros((4, 3)))


def test_origin_sign_rule():
    assert np.allclose(origin_sign_rule(np.array([1.0, 2.0, 30.0])), [-1, -2, -30])
    assert np.allclose(origin_sign_rule(np.array([1.0, 2.0, -30.0])), [1, 2, -30])


def _split(fm):
    """Force and moment columns of ``local_wrench``'s (n, 6)."""
    return fm[:, 0:3], fm[:, 3:6]


def _type2_channels(force_lab, cop_lab, tz, origin):
    """Channels (N, N·m, plate axes) of a plate under a known load: force at cop_lab plus free moment tz."""
    ax = plate_axes(CORNERS)
    centre = CORNERS.mean(axis=0)
    f_loc = force_lab @ ax  # lab -> plate axes
    p_loc = (cop_lab - centre) @ ax
    t_loc = np.array([0.0, 0.0, tz]) @ ax
    m_c = np.cross(p_loc, f_loc) + t_loc  # about the surface centre
    m_o = m_c - np.cross(f_loc, origin)  # inverse of M_C = M_O + F x o
    return np.hstack([f_loc, m_o])


def test_static_load_is_recovered_by_types_1_2_3_4():
    f = np.array([[30.0, -20.0, 700.0]])
    cop = np.array([[0.31, 0.12, 0.0]])
    tz = 4.0
    o = np.array([0.002, -0.001, -0.04])
    ax = plate_axes(CORNERS)
    centre = CORNERS.mean(axis=0)
    ch2 = _type2_channels(f, cop, tz, o)
    results = {}
    f_loc, m_loc = _split(local_wrench(ch2, plate_type=2, origin_m=o))
    results[2] = lab_wrench(f_loc, m_loc, axes=ax, centre_m=centre, threshold_n=20)
    cal = np.diag([2.0, 2.0, 4.0, 100.0, 100.0, 50.0])
    ch4 = ch2 @ np.linalg.inv(cal).T
    ch4_si = channels_to_si(ch4, ["N"] * 3 + ["Nm"] * 3, 4, cal)
    f_loc, m_loc = _split(local_wrench(ch4_si, plate_type=4, origin_m=o))
    results[4] = lab_wrench(f_loc, m_loc, axes=ax, centre_m=centre, threshold_n=20)
    # type 1: Fx, Fy, Fz, COPx, COPy (plate axes, from the centre), Tz
    f_loc = f @ ax
    p_loc = (cop - centre) @ ax
    ch1 = np.hstack([f_loc, p_loc[:, :2], [[(np.array([0, 0, tz]) @ ax)[2]]]])
    ch1_si = channels_to_si(ch1, ["N"] * 3 + ["m"] * 2 + ["Nm"], 1)
    f1, m1 = _split(local_wrench(ch1_si, plate_type=1, origin_m=o))
    results[1] = lab_wrench(f1, m1, axes=ax, centre_m=centre, threshold_n=20)
    # type 3: four vertical sensors at (+-a, +-b) and two shear pairs, sensor plane az0 below
    a, b, az0 = 0.2, 0.15, -0.04
    m_c = ch2[:, 3:6] + np.cross(ch2[:, 0:3], o)  # moment about the surface centre
    m_s = m_c - np.cross(f_loc, [0, 0, az0])  # about the sensor-plane centre
    fz = f_loc[0, 2]
    # solve fz1..fz4 from Fz, Mx = b(fz1+fz2-fz3-fz4), My = a(fz2+fz3-fz1-fz4), one free: fz1+fz3 = fz2+fz4
    A = np.array([[1, 1, 1, 1], [b, b, -b, -b], [-a, a, a, -a], [1, -1, 1, -1]], dtype=float)
    fzs = np.linalg.solve(A, [fz, m_s[0, 0], m_s[0, 1], 0.0])
    # shear: Fx = fx12 + fx34, Fy = fy14 + fy23, Mz = b(fx34 - fx12) + a(fy14 - fy23)
    fx12 = (f_loc[0, 0] - m_s[0, 2] / b) / 2
    fx34 = f_loc[0, 0] - fx12
    ch3 = np.array([[fx12, fx34, f_loc[0, 1] / 2, f_loc[0, 1] / 2, *fzs]])
    f3, m3 = _split(local_wrench(ch3, plate_type=3, origin_m=np.array([a, b, az0])))
    results[3] = lab_wrench(f3, m3, axes=ax, centre_m=centre, threshold_n=20)
    for t, w in results.items():
        assert np.allclose(w.force, f, atol=1e-9), t
        assert np.allclose(w.cop, cop, atol=1e-9), t
        assert np.allclose(w.free_moment, [[0, 0, tz]], atol=1e-9), t


def test_below_threshold_is_zero_and_nan():
    f = np.array([[1.0, 1.0, 15.0], [0.0, 0.0, 25.0]])
    cop = np.array([[0.2, 0.2, 0.0], [0.2, 0.2, 0.0]])
    ch = _type2_channels(f, cop, 0.0, np.array([0, 0, -0.04]))
    fl, ml = _split(local_wrench(ch, plate_type=2, origin_m=np.array([0, 0, -0.04])))
    w = lab_wrench(fl, ml, axes=plate_axes(CORNERS), centre_m=CORNERS.mean(axis=0), threshold_n=20.0)
    assert w.loaded.tolist() == [False, True]
    assert np.all(w.force[0] == 0) and np.isnan(w.cop[0]).all()
    assert np.allclose(w.cop[1], cop[1])


def test_units_are_honoured():
    ch = np.array([[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]])
    assert np.allclose(
        channels_to_si(ch, ["N", "N", "N", "Nmm", "Nmm", "Nmm"], 2), [[1, 2, 3, 0.004, 0.005, 0.006]]
    )
    assert np.allclose(channels_to_si(ch, ["N", "N", "N", "Nm", "N.m", "N-M"], 2), ch)
    assert np.allclose(channels_to_si(ch, ["kN", "N", "N", "Nm", "Nm", "Nm"], 2)[0, 0], 1000.0)


def test_unsupported_type_and_missing_cal():
    with pytest.raises(UnsupportedPlateError, match="type 5"):
        local_wrench(np.zeros((2, 6)), plate_type=5, origin_m=np.zeros(3))
    with pytest.raises(UnsupportedPlateError, match="CAL_MATRIX"):
        channels_to_si(np.zeros((2, 6)), ["N"] * 6, 4, np.zeros((6, 6)))


def _edited(tmp_path, name, edit):
    import ezc3d

    c = ezc3d.c3d(str(DATA / name))
    edit(c["parameters"]["FORCE_PLATFORM"])
    out = tmp_path / f"edited-{name}"
    c.write(str(out))
    return out


def test_unsupported_plate_type_in_a_file(tmp_path):
    def edit(fp):
        fp["TYPE"]["value"] = np.array([6, 2])

    with pytest.raises(UnsupportedPlateError, match="type 6"):
        read_c3d(_edited(tmp_path, "type-2a.c3d", edit))


def test_channel_out_of_range_in_a_file(tmp_path):
    def edit(fp):
        ch = np.asarray(fp["CHANNEL"]["value"]).copy()
        ch[0, 1] = 99
        fp["CHANNEL"]["value"] = ch

    with pytest.raises(UnsupportedPlateError, match="channel"):
        read_c3d(_edited(tmp_path, "type-2a.c3d", edit))


def test_type3_with_too_few_channels(tmp_path):
    def edit(fp):
        fp["TYPE"]["value"] = np.array([3, 3])  # six channels listed, type 3 needs eight

    with pytest.raises(UnsupportedPlateError, match="needs 8 channels"):
        read_c3d(_edited(tmp_path, "type-2a.c3d", edit))


def test_no_plates_is_allowed_by_read_but_refused_for_kinetics(trials):
    t = trials["PiGKad_Calibration.c3d"]
    from dataclasses import replace

    bare = replace(t, plates=())
    with pytest.raises(NoForcePlatesError):
        assign_plates(bare)
    with pytest.raises(NoForcePlatesError):
        foot_wrenches(bare, assign_plates(t))


# --------------------------------------------------------------------------- assignment


EXPECTED_SIDES = {
    "Qualisys.c3d": {1: "left", 2: "right"},
    "BTS.c3d": {1: "left", 2: "unusable", 3: "unusable", 4: "right", 5: "left", 6: "unusable"},
    "GaitMotion.c3d": {1: "left", 2: "right"},
    "GaitCalib.c3d": {1: "unusable", 2: "unusable"},
    "type-2a.c3d": {1: "left", 2: "right"},
    "type-4a.c3d": {1: "left", 2: "right"},
    "PlugInC3D.c3d": {1: "right", 2: "left"},
    "PiGKad_Motion.c3d": {1: "right", 2: "left"},
    "PiGKad_Calibration.c3d": {1: "unusable", 2: "unusable"},
}


@pytest.mark.parametrize("name", sorted(EXPECTED_SIDES))
def test_automatic_assignment_matches_the_manifest(trials, name):
    a = assign_plates(trials[name])
    assert a.sides == EXPECTED_SIDES[name]
    assert set(a.reasons) == set(a.sides)


def test_static_trial_plates_are_shared_and_partly_off(trials):
    a = assign_plates(trials["GaitCalib.c3d"])
    for k in (1, 2):
        assert "both feet" in a.reasons[k]
        assert a.involved[k] == ("left", "right")
    loads = foot_wrenches(trials["GaitCalib.c3d"], a)
    assert loads["left"].invalid.all() and loads["right"].invalid.all()
    assert not loads["left"].on_plate.any()


def test_unloaded_plate_reason(trials):
    assert assign_plates(trials["BTS.c3d"]).reasons[2] == "not loaded"


def test_override_wins(trials):
    t = trials["Qualisys.c3d"]
    a = assign_plates(t, override={1: "unusable", 2: "left"})
    assert a.sides == {1: "unusable", 2: "left"}
    assert "manual override" in a.reasons[1] and a.overridden == (1, 2)
    with pytest.raises(ParameterError):
        assign_plates(t, override={7: "left"})
    with pytest.raises(ParameterError):
        assign_plates(t, override={1: "both"})


def test_explicit_foot_markers(trials):
    t = trials["Qualisys.c3d"]
    a = assign_plates(t, foot_markers={"left": ["L_FCC", "L_FM5"], "right": ["R_FCC", "R_FM5"]})
    assert a.sides == {1: "left", 2: "right"}
    with pytest.raises(ParameterError, match="NOPE"):
        assign_plates(t, foot_markers={"left": ["NOPE"], "right": ["R_FCC"]})


def test_pig_segment_points_serve_as_foot_markers(trials):
    t = trials["PiGKad_Motion.c3d"]
    a = assign_plates(t, foot_markers={"left": ["LHEE", "LFOO"], "right": ["RHEE", "RFOO"]})
    assert a.sides == {1: "right", 2: "left"}


def test_foot_wrenches_sum_the_assigned_plates(trials):
    t = trials["BTS.c3d"]
    a = assign_plates(t)
    loads = foot_wrenches(t, a)
    left = loads["left"]
    fp1, fp5 = t.plates[0].at_points, t.plates[4].at_points
    np.testing.assert_allclose(left.force, fp1.force + fp5.force)
    only1 = fp1.loaded & ~fp5.loaded
    np.testing.assert_allclose(left.cop[only1], fp1.cop[only1], atol=1e-9)
    np.testing.assert_allclose(left.free_moment[only1], fp1.free_moment[only1], atol=1e-9)
    assert np.array_equal(left.on_plate, fp1.loaded | fp5.loaded)
    assert not left.invalid.any()
    assert np.isnan(left.cop[~left.on_plate]).all()
    assert left.force.shape == (t.n_frames, 3)


def test_two_plates_loaded_at_once_under_one_foot_keep_the_total_moment(trials):
    """Where two plates carry one foot at the same frame, the foot's force, COP (at the force-weighted
    height) and vertical free moment give the plates' total moment about the lab origin; where one plate
    carries it, its own COP and free moment, exactly."""
    from dataclasses import replace

    from core.forceplates import PlateAssignment
    from core.frames import cross
    from core.trial import Wrench

    t = trials["GaitMotion.c3d"]
    p1 = t.plates[0]
    w1 = p1.at_points
    loaded = w1.loaded.copy()
    loaded[np.flatnonzero(loaded)[:10]] = False  # plate 3 is stepped on a little later
    free3 = np.zeros_like(w1.free_moment)
    free3[loaded, 2] = 0.7
    w3 = Wrench(
        force=np.where(loaded[:, None], 0.5 * w1.force, 0.0),
        cop=np.where(loaded[:, None], w1.cop + [0.3, 0.05, 0.01], np.nan),
        free_moment=free3, loaded=loaded,
    )  # fmt: skip
    trial = replace(t, plates=(*t.plates, replace(p1, index=3, at_points=w3)))
    a = PlateAssignment(sides={1: "left", 2: "right", 3: "left"}, reasons={}, involved={})
    left = foot_wrenches(trial, a)["left"]
    np.testing.assert_array_equal(left.force, w1.force + w3.force)
    both = w1.loaded & w3.loaded
    only1 = w1.loaded & ~w3.loaded
    assert both.sum() > 10 and only1.sum() == 10
    np.testing.assert_array_equal(left.cop[only1], w1.cop[only1])
    np.testing.assert_array_equal(left.free_moment[only1], w1.free_moment[only1])
    total = sum(cross(w.cop[both], w.force[both]) + w.free_moment[both] for w in (w1, w3))
    foot = cross(left.cop[both], left.force[both]) + left.free_moment[both]
    np.testing.assert_allclose(foot, total, rtol=1e-9, atol=1e-9)
    height = (w1.cop[both, 2] * w1.force[both, 2] + w3.cop[both, 2] * w3.force[both, 2]) / left.force[both, 2]
    np.testing.assert_allclose(left.cop[both, 2], height, rtol=1e-12)
    np.testing.assert_array_equal(left.free_moment[both, :2], 0.0)
    assert np.isnan(left.cop[~left.on_plate]).all() and not left.free_moment[~left.on_plate].any()


def test_foot_on_an_overridden_unusable_plate_is_invalid(trials):
    t = trials["Qualisys.c3d"]
    loads = foot_wrenches(t, assign_plates(t, override={1: "unusable"}))
    w = t.plates[0].at_points
    assert np.array_equal(loads["left"].invalid, w.loaded)
    assert not loads["left"].on_plate[w.loaded & ~t.plates[1].at_points.loaded].any()


ANALOG_RATE_FILES = ["type-2a.c3d", "GaitMotion.c3d", "BTS.c3d", "PlugInC3D.c3d", "Qualisys.c3d"]


@pytest.mark.parametrize("name", ANALOG_RATE_FILES)
def test_point_rate_wrench_equals_filtering_at_the_analog_rate(trials, name):
    """Anti-alias FIR + the spline at the point rate gives, where loaded, what the spline at the
    analog rate sampled at each frame's first sample gives (the costlier textbook route)."""
    t = trials[name]
    a = t.analog
    idx = np.arange(t.n_frames) * a.samples_per_frame
    for p in t.plates:
        ch = channels_to_si(a.values[:, [c - 1 for c in p.channels]], [a.units[c - 1] for c in p.channels],
                            p.plate_type)  # fmt: skip
        x = local_wrench(ch, plate_type=p.plate_type, origin_m=p.origin)
        reference = lowpass(x, a.rate_hz, FilterSpec())[idx]
        ours = to_point_rate(x, a.samples_per_frame, t.rate_hz, FilterSpec())
        on = p.at_points.loaded
        assert ours.shape == reference.shape
        assert np.abs(ours[on, :3] - reference[on, :3]).max(initial=0.0) < 0.5  # N, peaks 500-800 N
        assert np.abs(ours[on, 3:] - reference[on, 3:]).max(initial=0.0) < 0.05  # N·m


@pytest.mark.parametrize("method", ["spline", "butterworth"])
def test_plate_signal_does_not_alias_into_the_point_rate(method):
    """A 97 Hz vibration at 1000 Hz sampled at 100 Hz would fold onto 3 Hz at full amplitude;
    the anti-alias stage leaves less than 1e-3 of it, and a 2 Hz load passes unchanged."""
    rate_a, spf = 1000.0, 10
    t = np.arange(4000) / rate_a
    slow = 700.0 + 100.0 * np.sin(2 * np.pi * 2.0 * t)
    x = np.column_stack([slow + 50.0 * np.sin(2 * np.pi * 97.0 * t), slow])
    out = to_point_rate(x, spf, rate_a / spf, FilterSpec(method=method))
    assert out.shape == (400, 2)
    inner = slice(50, 350)  # away from the record's ends
    assert np.abs(out[inner, 0] - out[inner, 1]).max() < 0.05  # N: < 1e-3 of the 50 N vibration
    naive = x[::spf, 0] - x[::spf, 1]
    assert np.abs(naive[inner]).max() > 40.0  # plain sampling would keep it (the test can fail)


def test_no_plate_filter_takes_each_frame_s_first_sample():
    """``method="none"``: what Plug-in Gait reports, the raw first analog sample of each frame."""
    x = np.random.default_rng(0).normal(size=(400, 6))
    np.testing.assert_array_equal(to_point_rate(x, 10, 100.0, FilterSpec(method="none")), x[::10])


def test_low_percentile_of_a_landmark_equals_numpy():
    """The foot's ground level (5th percentile by partition) is numpy's linear percentile."""
    from core.forceplates import _percentile

    rng = np.random.default_rng(3)
    for n in (1, 2, 3, 20, 1001):
        v = rng.normal(size=n)
        assert _percentile(v, 5.0) == pytest.approx(np.percentile(v, 5.0), abs=1e-12)
    assert np.isnan(_percentile(np.array([]), 5.0))


def test_low_percentile_of_every_landmark_at_once_equals_numpy_column_by_column():
    """Column-wise (one partition for all landmarks) it is each column's own percentile of its finite
    values, bit for bit, and NaN for a column with none."""
    from core.forceplates import _percentile

    rng = np.random.default_rng(4)
    for n in (1, 2, 9, 408):
        z = rng.normal(size=(n, 6))
        z[rng.random(z.shape) < 0.3] = np.nan
        z[:, 4] = np.nan
        got = _percentile(z, 5.0)
        assert got.shape == (6,) and np.isnan(got[4])
        for k in (0, 1, 2, 3, 5):
            v = z[np.isfinite(z[:, k]), k]
            if v.size:
                assert got[k] == _percentile(v, 5.0)
                assert got[k] == pytest.approx(np.percentile(v, 5.0), abs=1e-12)
            else:
                assert np.isnan(got[k])


@pytest.mark.parametrize(("spf", "n"), [(2, 400), (5, 400), (10, 403), (16, 360), (20, 281)])
def test_antialias_fir_at_frames_equals_scipy_resample_poly(spf, n):
    """The strided-window FIR is resample_poly(padtype="line") with the same taps, to rounding."""
    from scipy.signal import resample_poly

    from core.forceplates import _fir_at_frames, antialias_taps

    x = np.random.default_rng(spf).normal(size=(n * spf - spf // 2, 6)).cumsum(axis=0)
    h = antialias_taps(spf, 100.0, 12.0)
    ours = _fir_at_frames(x, h, spf)
    ref = resample_poly(x, 1, spf, axis=0, window=h, padtype="line")
    assert ours.shape == ref.shape
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-9 * np.abs(x).max())
