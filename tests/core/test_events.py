"""Gait events: file, plate, kinematic (Zeni), merged with sources, on the shared files."""

from __future__ import annotations

from pathlib import Path

import pytest

from core.errors import ParameterError
from core.events import detect_events, kinematic_events, merge_events, plate_events
from core.forceplates import assign_plates
from core.io.c3d import read_c3d
from core.trial import Event

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "c3d"


@pytest.fixture(scope="module")
def trials():
    names = ["PlugInC3D.c3d", "Qualisys.c3d", "BTS.c3d", "GaitMotion.c3d", "type-2a.c3d", "PiGKad_Motion.c3d"]
    return {n: read_c3d(DATA / n) for n in names}


def _near(events, side, kind, t, tol):
    return [e for e in events if e.side == side and e.kind == kind and abs(e.time_s - t) <= tol]


def test_plate_events_match_the_manifest_contacts(trials):
    cases = {
        "Qualisys.c3d": [("left", 3.59, 4.14), ("right", 4.06, 4.64)],
        "BTS.c3d": [("left", 3.52, 4.07), ("right", 3.99, 4.58), ("left", 4.50, 5.08)],
        "GaitMotion.c3d": [("right", 2.16, 2.80), ("left", 2.69, 3.37)],
        "PiGKad_Motion.c3d": [("right", 1.78, 2.42), ("left", 2.30, 2.88)],
    }
    for name, rows in cases.items():
        t = trials[name]
        ev = plate_events(t, assign_plates(t))
        assert len(ev) == 2 * len(rows)
        for side, on, off in rows:
            assert len(_near(ev, side, "foot_strike", on, 0.03)) == 1
            assert len(_near(ev, side, "foot_off", off, 0.03)) == 1
        assert all(e.source == "plate" for e in ev)


def test_plate_and_file_events_agree_on_plugin_gait(trials):
    t = trials["PlugInC3D.c3d"]
    ev = plate_events(t, assign_plates(t))
    for e in ev:
        match = _near(t.events, e.side, e.kind, e.time_s, 0.05)
        assert len(match) == 1, e


def test_zeni_events_agree_with_plate_events(trials):
    """Zeni (2008) reports errors of a few frames; here within 60 ms of the plate contacts."""
    for name in ("Qualisys.c3d", "BTS.c3d", "GaitMotion.c3d", "type-2a.c3d", "PlugInC3D.c3d"):
        t = trials[name]
        kin = kinematic_events(t)
        plate = plate_events(t, assign_plates(t))
        inner = [
            e for e in plate if t.time_s[0] + 0.2 < e.time_s < t.time_s[-1] - 0.2
        ]  # a peak needs both sides
        assert inner
        for e in inner:
            assert len(_near(kin, e.side, e.kind, e.time_s, 0.06)) == 1, (name, e)


def test_merged_events_are_sorted_unique_and_prefer_plates(trials):
    t = trials["PlugInC3D.c3d"]
    ev = detect_events(t, assign_plates(t))
    times = [e.time_s for e in ev]
    assert times == sorted(times)
    for i, a in enumerate(ev):
        for b in ev[i + 1 :]:
            assert not (a.side == b.side and a.kind == b.kind and abs(a.time_s - b.time_s) < 0.15)
    # the file's right strike at 1.117 s is on FP1: the plate's event is kept in its place
    strike = _near(ev, "right", "foot_strike", 1.11, 0.05)
    assert len(strike) == 1 and strike[0].source == "plate"
    # the file's events off the plates stay
    assert _near(ev, "left", "foot_strike", 3.017, 0.001)[0].source == "file"
    # and kinematic ones fill steps neither the file nor the plates cover
    assert any(e.source == "kinematics" for e in ev)
    assert {e.source for e in ev} == {"file", "plate", "kinematics"}


def test_bts_has_no_file_events_but_gets_plate_and_kinematic_ones(trials):
    t = trials["BTS.c3d"]
    assert t.events == ()
    ev = detect_events(t, assign_plates(t))
    assert {e.source for e in ev} == {"plate", "kinematics"}
    assert len([e for e in ev if e.source == "plate"]) == 6


def test_sources_can_be_chosen(trials):
    t = trials["Qualisys.c3d"]
    a = assign_plates(t)
    only_file = detect_events(t, a, sources=("file",))
    assert [e.source for e in only_file] == ["file"] * 7
    no_assignment = detect_events(t, None, sources=("file", "plate"))
    assert all(e.source == "file" for e in no_assignment)


def test_merge_priority_and_window():
    a = Event(1.00, "left", "foot_strike", "kinematics")
    b = Event(1.03, "left", "foot_strike", "file")
    c = Event(1.05, "left", "foot_strike", "plate")
    d = Event(1.05, "right", "foot_strike", "file")
    e = Event(1.40, "left", "foot_strike", "kinematics")
    out = merge_events([a, b, c, d, e], merge_window_s=0.15)
    assert out == (c, d, e)
    assert merge_events([a, b], merge_window_s=0.01) == (a, b)


def test_bad_thresholds(trials):
    t = trials["Qualisys.c3d"]
    with pytest.raises(ParameterError):
        detect_events(t, None, threshold_n=-1)
    with pytest.raises(ParameterError):
        detect_events(t, None, merge_window_s=float("nan"))
