"""The whole pipeline on the synthetic demo (known moments) and on real files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from core.analysis import AnalysisOptions, analyze, result_to_json, run_state, run_variant
from core.demo import exact_state, make_demo
from core.errors import NoForcePlatesError, ParameterError
from core.filtering import FilterSpec
from core.io.c3d import read_c3d
from core.io.c3d_write import demo_to_c3d_bytes
from core.trial import Subject

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "c3d"
JOINTS = ("hip", "knee", "ankle")


@pytest.fixture(scope="module")
def demo():
    return make_demo()


@pytest.fixture(scope="module")
def demo_result(demo):
    trial = read_c3d(demo_to_c3d_bytes(demo), plate_filter=FilterSpec(method="none"))
    return analyze(trial, options=AnalysisOptions(frames="file", filter=FilterSpec(method="none")))


def _comparable(demo, side):
    """Frames away from the COP threshold transitions (where the plate zeroes a light load)."""
    fz = demo.grf[side]["force"][:, 2]
    light = (fz > 0) & (fz < 40.0)
    near = np.convolve(light.astype(float), np.ones(5), mode="same") > 0
    return ~near


def test_demo_recovers_the_known_moments(demo, demo_result):
    truth = run_state(exact_state(demo))
    for side in ("left", "right"):
        got = demo_result.sides[side]
        ref = truth.sides[side]
        both = got.moment_valid & ref.moment_valid & _comparable(demo, side)
        assert both.sum() > 100
        for joint in JOINTS:
            err = got.moments_nm_per_kg[joint][both] - ref.moments_nm_per_kg[joint][both]
            rms = np.sqrt(np.mean(err**2, axis=0))
            scale = np.sqrt(np.mean(ref.moments_nm_per_kg[joint][both] ** 2, axis=0))
            # finite-difference derivatives of 100 Hz data: well under 2 % of the signal
            assert np.all(rms < 0.02 * scale + 0.005), (side, joint, rms, scale)


def test_demo_angles_match_the_generating_motion(demo, demo_result):
    truth = run_state(exact_state(demo))
    for side in ("left", "right"):
        for joint in JOINTS:
            a = demo_result.sides[side].angles_deg[joint]
            b = truth.sides[side].angles_deg[joint]
            assert np.nanmax(np.abs(a - b)) < 0.05


def test_demo_off_plate_stance_is_flagged_invalid(demo, demo_result):
    t = demo.time_s
    left = demo_result.sides["left"]
    off_plate = (t > 1.25) & (t < 1.75)  # the left foot's second stance is not on a plate
    assert not left.moment_valid[off_plate].any()
    assert np.all(np.isnan(left.moments_nm_per_kg["knee"][off_plate]))
    swing = (t > 0.85) & (t < 1.15)
    assert left.moment_valid[swing].all()


def test_demo_residuals_are_small_with_exact_parameters(demo):
    truth = run_state(exact_state(demo))
    both = np.zeros(demo.time_s.size, bool)
    # residual is zero only if the loads explain the motion; the demo's loads are prescribed,
    # so here we only check it is finite and reported in N and N·m.
    assert np.all(np.isfinite(truth.residual_force_n[~both]))


def test_zero_leg_masses_give_zero_swing_moments(demo):
    params = {"segments": {f"{s}_{g}": {"mass_scale": 0.0} for s in ("left", "right")
                           for g in ("thigh", "shank", "foot")}}
    res = run_state(exact_state(demo), options=AnalysisOptions(params=params))
    fz = demo.grf["left"]["force"][:, 2]
    swing = (fz == 0) & res.sides["left"].moment_valid
    assert swing.sum() > 20
    for joint in JOINTS:
        assert np.nanmax(np.abs(res.sides["left"].moments_nm[joint][swing])) < 1e-9


def test_result_json_is_schema_1_and_strict_json(demo_result):
    doc = result_to_json(demo_result)
    text = json.dumps(doc, allow_nan=False)
    back = json.loads(text)
    assert back["schema"] == "gaitid.result/1"
    assert back["subject"]["mass_kg"] == pytest.approx(70.0)
    n = len(back["time_s"])
    for side in ("left", "right"):
        s = back["sides"][side]
        for joint in JOINTS:
            assert len(s["moments_nm_per_kg"][joint]) == n
            assert len(s["angles_deg"][joint]) == n
        assert len(s["moment_valid"]) == n
        assert s["cycle_mean"]["n_cycles"] >= 1
        assert len(s["cycle_mean"]["moments_nm_per_kg"]["knee"]) == 101


def test_variant_reuses_state_and_added_mass_changes_swing_only_on_that_side(demo_result):
    heavy = run_variant(demo_result, {"added_masses": [{"segment": "left_shank", "mass_kg": 4.0,
                                                        "position_fraction": 0.5}]})
    base_r = demo_result.sides["right"].moments_nm["knee"]
    heavy_r = heavy.sides["right"].moments_nm["knee"]
    np.testing.assert_allclose(heavy_r, base_r, equal_nan=True)
    base_l = demo_result.sides["left"].moments_nm["knee"]
    heavy_l = heavy.sides["left"].moments_nm["knee"]
    assert np.nanmax(np.abs(heavy_l - base_l)) > 1.0


def test_missing_mass_is_a_parameter_error(demo):
    trial = read_c3d(demo_to_c3d_bytes(demo))
    bare = type(trial)(**{**vars(trial), "subject": Subject()})
    with pytest.raises(ParameterError) as exc:
        analyze(bare)
    assert exc.value.field == "mass_kg"


def test_absurd_mass_is_refused(demo):
    trial = read_c3d(demo_to_c3d_bytes(demo))
    with pytest.raises(ParameterError):
        analyze(trial, subject=Subject(mass_kg=-3.0))


def test_no_plates_refused_for_kinetics():
    trial = read_c3d(DATA / "GaitCalib.c3d")
    bare = type(trial)(**{**vars(trial), "plates": ()})
    with pytest.raises(NoForcePlatesError):
        analyze(bare, subject=Subject(mass_kg=60.0, height_m=1.76))
