"""read_c3d on every shared file: markers, lab frame, subject, model outputs, events, bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from core.errors import C3DError, CoreError, MissingDataError, ParameterError
from core.io.c3d import check_c3d_bytes, read_c3d
from core.io.c3d_check import declared_counts

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "c3d"
FILES = sorted(p.name for p in DATA.glob("*.c3d"))
EXPECTED = {
    "BTS.c3d",
    "GaitCalib.c3d",
    "GaitMotion.c3d",
    "PiGKad_Calibration.c3d",
    "PiGKad_Motion.c3d",
    "PlugInC3D.c3d",
    "Qualisys.c3d",
    "type-2a.c3d",
    "type-4a.c3d",
}


@pytest.fixture(scope="module")
def trials():
    return {name: read_c3d(DATA / name) for name in FILES}


def test_all_shared_files_are_present():
    assert EXPECTED <= set(FILES)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_every_file_reads_into_a_consistent_trial(trials, name):
    t = trials[name]
    n = t.n_frames
    assert n > 0
    assert t.markers.positions.shape == (n, len(t.markers.labels), 3)
    assert len(set(t.markers.labels)) == len(t.markers.labels)
    assert all(lbl == lbl.strip() and lbl for lbl in t.markers.labels)
    assert np.isfinite(t.markers.positions).any()
    # metres: a walking lab is a few metres, never thousands
    assert np.nanmax(np.abs(t.markers.positions)) < 20.0
    assert np.allclose(t.lab_rotation @ t.lab_rotation.T, np.eye(3))
    assert np.isclose(np.linalg.det(t.lab_rotation), 1.0)
    assert t.time_s.shape == (n,)
    assert np.allclose(np.diff(t.time_s), 1.0 / t.rate_hz)
    for p in t.plates:
        assert p.at_points.force.shape == (n, 3)
        assert p.at_analog.force.shape == (t.analog.values.shape[0], 3)
        assert p.origin[2] <= 0  # sign rule applied


def test_points_in_metres_first_frame_and_time(trials):
    t = trials["Qualisys.c3d"]
    assert t.rate_hz == 200.0
    assert t.first_frame == 704  # C3D header first frame 705, 1-based: 704 frames before this trial
    assert t.time_s[0] == pytest.approx(704 / 200)
    assert t.n_frames == 340
    # pelvis markers of a standing/walking adult are about 0.8-1.1 m above the floor
    assert 0.7 < np.nanmedian(t.markers.get("L_IAS")[:, 2]) < 1.2


def test_missing_markers_are_nan_not_zero(trials):
    t = trials["type-2a.c3d"]
    pos = t.markers.positions
    assert np.isnan(pos).any()
    assert not np.any(np.all(pos == 0.0, axis=2))


def test_duplicate_labels_made_unique(trials):
    labels = trials["type-2a.c3d"].markers.labels
    for base in ("RANK", "RKNE", "LANK", "LKNE"):
        assert base in labels and f"{base}_2" in labels


def test_bts_labels_trimmed_lower_case_with_spaces(trials):
    assert "l heel" in trials["BTS.c3d"].markers.labels


def test_bts_is_rotated_to_z_up_with_weight_down(trials):
    t = trials["BTS.c3d"]
    # file Y is up: lab z = file y; walking along file +x stays +x
    assert np.allclose(t.lab_rotation, [[1, 0, 0], [0, 0, -1], [0, 1, 0]])
    loaded = [p for p in t.plates if p.at_points.loaded.any()]
    assert sorted(p.index for p in loaded) == [1, 4, 5]
    for p in loaded:
        f = p.at_points.force[p.at_points.loaded]
        # ground reaction on the body points up, i.e. the body's weight pushes the plate down
        assert np.all(f[:, 2] > 0)
        assert np.median(np.abs(f[:, 2]) / np.linalg.norm(f, axis=1)) > 0.9
    # markers: pelvis above heels, walking along +x
    sacrum, heel = t.markers.get("sacrum"), t.markers.get("l heel")
    assert np.nanmedian(sacrum[:, 2] - heel[:, 2]) > 0.5
    ok = np.isfinite(sacrum[:, 0])
    assert sacrum[ok][-1, 0] - sacrum[ok][0, 0] > 1.0


def test_vertical_axis_override_changes_the_frame():
    t = read_c3d(DATA / "BTS.c3d", vertical_axis="z")
    assert np.allclose(t.lab_rotation[2], [0, 0, 1])
    with pytest.raises(ParameterError):
        read_c3d(DATA / "BTS.c3d", vertical_axis="up")  # type: ignore[arg-type]


def test_gaitmotion_walks_along_minus_x_and_is_turned_round(trials):
    t = trials["GaitMotion.c3d"]
    assert np.allclose(t.lab_rotation, [[-1, 0, 0], [0, -1, 0], [0, 0, 1]])
    c = np.nanmean(t.markers.positions, axis=1)
    ok = np.isfinite(c[:, 0])
    assert c[ok][-1, 0] > c[ok][0, 0]


def test_static_trial_keeps_the_file_axes(trials):
    assert np.allclose(trials["GaitCalib.c3d"].lab_rotation, np.eye(3))
    assert trials["GaitCalib.c3d"].measurement_type == "Static"


def test_subject_from_processing_vicon_mm(trials):
    s = trials["PiGKad_Motion.c3d"].subject
    assert s.mass_kg == pytest.approx(71.0)
    assert s.height_m == pytest.approx(1.756)
    assert s.leg_length_left_m == pytest.approx(0.860)
    assert s.leg_length_right_m == pytest.approx(0.865)
    assert s.knee_width_left_m == pytest.approx(0.102)
    assert s.knee_width_right_m == pytest.approx(0.1034)
    assert s.ankle_width_left_m == pytest.approx(0.0753)
    assert s.ankle_width_right_m == pytest.approx(0.0729)
    assert s.inter_asis_m == pytest.approx(0.21116, abs=1e-4)
    off = s.static_offsets_rad
    assert off["left_static_plantar_flexion"] == pytest.approx(0.08246, abs=1e-4)
    assert off["right_thigh_rotation"] == pytest.approx(-0.17538, abs=1e-4)


def test_subject_from_processing_qualisys_metres_and_zero_unknown(trials):
    s = trials["GaitMotion.c3d"].subject
    assert s.mass_kg == pytest.approx(60.0)
    assert s.height_m == pytest.approx(1.76)
    assert s.knee_width_left_m is None and s.leg_length_left_m is None


def test_no_subject_data(trials):
    s = trials["BTS.c3d"].subject
    assert s.mass_kg is None and s.height_m is None


def test_pig_segment_points_and_model_outputs_are_apart(trials):
    t = trials["PiGKad_Motion.c3d"]
    for lbl in ("PELO", "PELA", "PELL", "PELP", "LFEO", "LTIO", "LFOO", "LTOO", "RFEO", "RTOP"):
        assert lbl in t.segment_points
        assert lbl not in t.markers.labels
    assert "LHipMoment" in t.model_outputs and "LHipMoment" not in t.markers.labels
    assert set(t.markers.labels) >= {"LASI", "RASI", "LHEE", "RTOE"}
    m = t.model_outputs["LKneeMoment"]
    assert m.kind == "moment" and m.unit == "N·m/kg"
    # internal sagittal knee moment of walking: order 1 N·m/kg, not 1000
    assert 0.2 < np.nanmax(np.abs(m.values[:, 0])) < 3.0
    a = t.model_outputs["LKneeAngles"]
    assert a.kind == "angle" and a.unit == "deg"
    assert 40 < np.nanmax(a.values[:, 0]) < 80  # peak swing knee flexion, degrees
    pelo = t.segment_points["PELO"]
    assert pelo.shape == (t.n_frames, 3) and 0.7 < np.nanmedian(pelo[:, 2]) < 1.2


def test_model_output_all_zero_frames_are_nan(trials):
    t = trials["PlugInC3D.c3d"]
    for out in t.model_outputs.values():
        assert not np.any(np.all(out.values == 0.0, axis=1))


def test_pig_moments_match_plates_scale(trials):
    """PiG's GRF output (N/kg) times the derived 66.6 kg is the plate's vertical force."""
    t = trials["PlugInC3D.c3d"]
    grf = t.model_outputs["RGroundReactionForce"].values
    fz = t.plates[0].at_points.force[:, 2]
    both = np.isfinite(grf[:, 2]) & t.plates[0].at_points.loaded & (fz > 200)
    ratio = np.abs(fz[both] / grf[both, 2])
    assert np.median(ratio) == pytest.approx(66.6, rel=0.03)


def test_file_events_2xn_layout(trials):
    ev = trials["PlugInC3D.c3d"].events
    got = [(round(e.time_s, 3), e.side, e.kind, e.source) for e in ev]
    assert got == [
        (1.117, "right", "foot_strike", "file"),
        (1.3, "left", "foot_off", "file"),
        (1.8, "left", "foot_strike", "file"),
        (1.917, "right", "foot_off", "file"),
        (2.317, "right", "foot_strike", "file"),
        (2.467, "left", "foot_off", "file"),
        (3.017, "left", "foot_strike", "file"),
        (3.1, "right", "foot_off", "file"),
    ]


def test_file_events_label_only_qualisys(trials):
    ev = trials["Qualisys.c3d"].events
    got = [(round(e.time_s, 3), e.side, e.kind) for e in ev]
    assert got == [
        (3.59, "left", "foot_strike"),
        (3.685, "right", "foot_off"),
        (4.05, "right", "foot_strike"),
        (4.16, "left", "foot_off"),
        (4.535, "left", "foot_strike"),
        (4.65, "right", "foot_off"),
        (5.03, "right", "foot_strike"),
    ]


def test_file_events_flattened_layout(tmp_path):
    """Rewrite PlugInC3D's EVENT:TIMES as flattened minute/second pairs (with ezc3d) and read it."""
    import ezc3d

    c = ezc3d.c3d(str(DATA / "PlugInC3D.c3d"))
    times = np.asarray(c["parameters"]["EVENT"]["TIMES"]["value"], dtype=float)
    flat = times.T.reshape(-1)  # m0, s0, m1, s1, ...
    c["parameters"]["EVENT"]["TIMES"]["value"] = flat
    out = tmp_path / "flat.c3d"
    c.write(str(out))
    check = ezc3d.c3d(str(out))
    assert np.asarray(check["parameters"]["EVENT"]["TIMES"]["value"]).ndim == 1
    ev = read_c3d(out).events
    ref = read_c3d(DATA / "PlugInC3D.c3d").events
    assert [(round(e.time_s, 4), e.side, e.kind) for e in ev] == [
        (round(e.time_s, 4), e.side, e.kind) for e in ref
    ]


def test_read_from_bytes_equals_read_from_path(trials):
    data = (DATA / "type-2a.c3d").read_bytes()
    t = read_c3d(data)
    ref = trials["type-2a.c3d"]
    assert t.markers.labels == ref.markers.labels
    np.testing.assert_array_equal(t.markers.positions, ref.markers.positions)
    np.testing.assert_array_equal(t.plates[0].at_points.force, ref.plates[0].at_points.force)


# --------------------------------------------------------------------------- bad input


def test_not_a_c3d_raises_c3derror():
    with pytest.raises(C3DError, match="not a C3D"):
        read_c3d(b"hello, this is not a motion capture file" * 40)
    with pytest.raises(C3DError):
        read_c3d(b"")


def test_missing_path_raises_c3derror(tmp_path):
    with pytest.raises(C3DError, match="cannot read"):
        read_c3d(tmp_path / "nope.c3d")


@pytest.mark.parametrize("keep", [0.3, 0.6, 0.9, 0.999])
def test_truncated_copies_raise_c3derror(keep):
    data = (DATA / "Qualisys.c3d").read_bytes()
    cut = data[: int(len(data) * keep)]
    with pytest.raises(C3DError, match="truncated"):
        check_c3d_bytes(cut)
    with pytest.raises(C3DError):
        read_c3d(cut)


@pytest.mark.parametrize("keep", [0.0005, 0.01, 0.3, 0.9, 0.999])
def test_truncated_files_on_disk_raise_c3derror(tmp_path, keep):
    """A path is checked from its header and parameters plus the file's size (the data stay on disk)."""
    data = (DATA / "Qualisys.c3d").read_bytes()
    cut = tmp_path / "cut.c3d"
    cut.write_bytes(data[: int(len(data) * keep)])
    with pytest.raises(C3DError):
        read_c3d(cut)


def test_header_and_parameters_stop_before_the_data():
    from core.io.c3d_check import header_and_parameters

    for name in FILES:
        data = (DATA / name).read_bytes()
        with (DATA / name).open("rb") as fh:
            head = header_and_parameters(fh)
        assert data.startswith(head)
        assert len(head) == (data[0] - 1 + data[(data[0] - 1) * 512 + 2]) * 512
        assert declared_counts(head, size=len(data)) == declared_counts(data)


def test_all_shared_files_pass_the_structural_check():
    for name in FILES:
        check_c3d_bytes((DATA / name).read_bytes())


def test_absurd_frame_count_is_refused_before_ezc3d():
    data = bytearray((DATA / "type-2a.c3d").read_bytes())
    data[8:10] = (65000).to_bytes(2, "little")  # header word 5: last frame
    with pytest.raises(C3DError, match="truncated or its counts are corrupt"):
        check_c3d_bytes(bytes(data))


def test_parameter_block_count_past_the_end_is_refused():
    data = bytearray((DATA / "type-2a.c3d").read_bytes())
    data[512 + 2] = 255  # parameter blocks
    data = data[: 512 * 100]
    with pytest.raises(C3DError):
        check_c3d_bytes(bytes(data))


def test_zero_frames_raise_missing_data(tmp_path):
    """A one-frame file written by ezc3d, patched to declare zero frames and cut after its parameters."""
    import struct

    import ezc3d

    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [100]
    c["parameters"]["POINT"]["LABELS"]["value"] = ["A"]
    c["data"]["points"] = np.ones((4, 1, 1))
    one = tmp_path / "one.c3d"
    c.write(str(one))
    b = bytearray(one.read_bytes())
    b[6:10] = struct.pack("<HH", 1, 0)  # header first frame 1, last frame 0
    i = b.index(b"FRAMES", 512)  # POINT:FRAMES: name, int16 offset, type, ndims(0), value
    b[i + 10 : i + 12] = struct.pack("<h", 0)
    data_start = struct.unpack("<H", b[16:18])[0]
    b = b[: (data_start - 1) * 512]
    with pytest.raises(MissingDataError, match="zero frames"):
        read_c3d(bytes(b))


def test_nan_everywhere_raises_missing_data(tmp_path):
    import ezc3d

    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [100]
    c["parameters"]["POINT"]["LABELS"]["value"] = ["A", "B"]
    pts = np.zeros((4, 2, 20))
    pts[3] = 1.0
    c["data"]["points"] = pts  # all-zero positions = missing
    out = tmp_path / "allnan.c3d"
    c.write(str(out))
    with pytest.raises(MissingDataError, match="missing"):
        read_c3d(out)


def test_only_segment_points_means_no_markers(tmp_path):
    import ezc3d

    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [100]
    c["parameters"]["POINT"]["LABELS"]["value"] = ["PELO", "PELA"]
    pts = np.ones((4, 2, 10))
    c["data"]["points"] = pts
    out = tmp_path / "nomarkers.c3d"
    c.write(str(out))
    with pytest.raises(MissingDataError, match="no markers"):
        read_c3d(out)


def test_errors_are_core_errors():
    for exc in (C3DError, MissingDataError, ParameterError):
        assert issubclass(exc, CoreError)


def _record(data: bytes, name: bytes) -> int:
    """Byte position just after a parameter record's name and offset (its type byte)."""
    i = data.index(name, 512)
    return i + len(name) + 2


def test_fuzz_found_dimension_count_is_refused():
    """Found by fuzzing: Y_SCREEN's number of dimensions flipped to 68 made ezc3d spin > 20 s."""
    data = bytearray((DATA / "type-2a.c3d").read_bytes())
    pos = _record(data, b"Y_SCREEN")
    data[pos + 1] = 68
    with pytest.raises(C3DError, match="68 dimensions"):
        read_c3d(bytes(data))


def test_fuzz_found_description_overrun_is_refused():
    """Found by fuzzing: PRED_ERROR's description length 23 -> 218 made ezc3d allocate until bad_alloc."""
    data = bytearray((DATA / "GaitCalib.c3d").read_bytes())
    pos = _record(data, b"PRED_ERROR")
    assert data[pos] == 4 and data[pos + 1] == 0  # float scalar
    data[pos + 2 + 4] = 218
    with pytest.raises(C3DError, match="description past its record"):
        read_c3d(bytes(data))


def test_fuzz_found_missing_analog_offset_is_refused():
    """Found by fuzzing: a flipped letter in ANALOG:OFFSET's name made ezc3d segfault."""
    data = bytearray((DATA / "GaitCalib.c3d").read_bytes())
    i = data.index(b"OFFSET", 512)
    data[i] = ord("Q")
    with pytest.raises(C3DError, match="ANALOG:OFFSET is missing"):
        read_c3d(bytes(data))


def test_too_few_analog_scales_are_refused():
    """ANALOG:SCALE with fewer values than channels (ezc3d reads past it and segfaults)."""
    data = bytearray((DATA / "type-2a.c3d").read_bytes())
    hits = [i for i in range(512, 512 * 12) if data[i : i + 5] == b"SCALE" and data[i - 2] in (5, 0xFB)]
    pos = next(i + 7 for i in hits if data[i + 7 : i + 10] == bytes([4, 1, 20]))  # ANALOG:SCALE, 20 floats
    size = 4 * 20
    desc = data[pos + 3 + size]
    data[pos + 2] = 5  # five values; move the description so the record stays consistent
    data[pos + 3 + 4 * 5] = desc
    data[pos + 4 + 4 * 5 : pos + 4 + 4 * 5 + desc] = data[pos + 4 + size : pos + 4 + size + desc]
    with pytest.raises(C3DError, match="ANALOG:SCALE has 5 values for 20"):
        read_c3d(bytes(data))


def test_isolated_reader_survives_an_ezc3d_segfault():
    """GaitMotion with one parameter record turned into a group passes the structural check but
    segfaults ezc3d (found by fuzzing): the isolated reader turns that into a C3DError."""
    from core.io.c3d import read_c3d_isolated

    data = bytearray((DATA / "GaitMotion.c3d").read_bytes())
    i = data.index(b"Comments", 512)  # PROCESSING:Comments: name length, group id, name
    assert data[i - 1] == 7
    data[i - 1] = 256 - 3  # id -3: a group record
    check_c3d_bytes(bytes(data))
    with pytest.raises(C3DError, match="crashed"):
        read_c3d_isolated(bytes(data), timeout_s=20)
    good = read_c3d_isolated(DATA / "type-2a.c3d")
    assert good.markers.labels == read_c3d(DATA / "type-2a.c3d").markers.labels
    with pytest.raises(C3DError, match="not a C3D"):
        read_c3d_isolated(b"nothing" * 200)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_parameters_converted_on_look_up_equal_ezc3d(name):
    """The reader's lazily converted parameters hold, for every group and parameter of the file,
    the value ``ezc3d.c3d`` gives; the first-number shortcut agrees with the converted value."""
    import ezc3d

    from core.io.c3d import _first_finite, _lean_c3d

    reference = ezc3d.c3d(str(DATA / name))["parameters"]
    lean = _lean_c3d(ezc3d, str(DATA / name))["parameters"]
    by_name = _lean_c3d(ezc3d, str(DATA / name))["parameters"]  # looked up by name, never listed
    listed = _lean_c3d(ezc3d, str(DATA / name))["parameters"]  # listed first, then looked up
    for group, entries in reference.items():
        if group == "__METADATA__":
            continue
        ours = lean[group]
        assert set(ours) == {k for k in entries if k != "__METADATA__"}, group
        assert list(listed[group]) == list(ours)
        for key in ours:
            mine, theirs = ours[key]["value"], entries[key]["value"]
            if isinstance(theirs, np.ndarray):
                assert isinstance(mine, np.ndarray) and mine.shape == theirs.shape, (group, key)
                assert np.array_equal(mine, theirs, equal_nan=mine.dtype.kind == "f"), (group, key)
            else:
                assert list(mine) == list(theirs), (group, key)
            first = _first_finite(mine)
            assert ours.first_number(key) == first, (group, key)  # from the converted value
            assert by_name[group].first_number(key) == first, (group, key)
            assert listed[group].first_number(key) == first, (group, key)
    with pytest.raises(KeyError):
        lean["NO_SUCH_GROUP"]
    with pytest.raises(KeyError):
        lean["POINT"]["NO_SUCH_PARAMETER"]
    assert lean["POINT"].first_number("NO_SUCH_PARAMETER") is None


def test_a_parameter_group_keeps_the_file_it_reads_alive():
    """A group looked up lazily must not outlive the ezc3d object behind it (that segfaulted)."""
    import gc

    import ezc3d

    from core.io.c3d import _lean_c3d

    group = _lean_c3d(ezc3d, str(DATA / "PiGKad_Motion.c3d"))["parameters"]["POINT"]
    gc.collect()
    assert len(group["LABELS"]["value"]) > 0
    assert group.first_number("RATE") == 100.0


def test_a_read_trial_leaves_no_reference_cycle():
    """Dropping a trial frees ezc3d's C++ copy of the file at once: nothing of a read (nor of an
    analysis of it) waits for the garbage collector (a cycle through the lazily converted
    parameters once kept the whole file in memory until the next collection)."""
    import gc

    from core.analysis import analyze

    gc.collect()
    gc.disable()
    try:
        trial = read_c3d(DATA / "PiGKad_Motion.c3d")
        del trial
        assert gc.collect() == 0
        result = analyze(read_c3d(DATA / "PiGKad_Motion.c3d"))
        del result
        assert gc.collect() == 0
    finally:
        gc.enable()
