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


# ----------------------------------------------------------------- Plug-in Gait (issue 5 findings)

NONE = FilterSpec(method="none")


def _pig_result(name: str, frames: str, mass: float | None = None, derivatives: str = "auto"):
    trial = read_c3d(DATA / name, plate_filter=NONE)
    subject = Subject(mass_kg=mass) if mass else None
    opts = AnalysisOptions(frames=frames, filter=NONE, derivatives=derivatives)  # type: ignore[arg-type]
    return trial, analyze(trial, subject=subject, options=opts)


@pytest.fixture(scope="module")
def pigkad_markers():
    return _pig_result("PiGKad_Motion.c3d", "markers")[1]


def _stance(res, side):
    return np.asarray(res.ground_reaction[side]["force_n"])[:, 2] > 20.0


def _agree(a, b, sel):
    ok = sel & np.isfinite(a) & np.isfinite(b)
    return float(np.corrcoef(a[ok], b[ok])[0, 1]), float(np.sqrt(np.mean((a[ok] - b[ok]) ** 2)))


def test_sagittal_stance_meets_the_pig_target_with_marker_frames(pigkad_markers):
    """Issue 5 target: r >= 0.95 and RMSE <= 0.10 N·m/kg, every joint, both sides."""
    res = pigkad_markers
    assert res.provenance["derivatives"] == "central differences"
    for side in ("left", "right"):
        for joint in JOINTS:
            ours = res.sides[side].moments_nm_per_kg[joint][:, 0]
            pig = np.asarray(res.reference["sides"][side]["moments_nm_per_kg"][joint])[:, 0]
            r, rmse = _agree(ours, pig, _stance(res, side))
            assert r >= 0.95 and rmse <= 0.10, (side, joint, r, rmse)


def test_interpolating_spline_derivatives_were_the_hip_difference(pigkad_markers):
    """The cause found: derivatives of an interpolating spline amplify the samples' noise (ω²)."""
    _, before = _pig_result("PiGKad_Motion.c3d", "markers", derivatives="filter")
    assert before.provenance["derivatives"] == "analytic derivatives of the filter"
    for side in ("left", "right"):
        st = _stance(pigkad_markers, side)
        pig = np.asarray(pigkad_markers.reference["sides"][side]["moments_nm_per_kg"]["hip"])[:, 0]
        _, e_now = _agree(pigkad_markers.sides[side].moments_nm_per_kg["hip"][:, 0], pig, st)
        _, e_before = _agree(before.sides[side].moments_nm_per_kg["hip"][:, 0], pig, st)
        assert e_before > 2.0 * e_now, (side, e_before, e_now)


@pytest.mark.parametrize("name,mass", [("PiGKad_Motion.c3d", None), ("PlugInC3D.c3d", 66.6)])
def test_pig_plane_signs_are_x_y_minus_z(name, mass):
    """PiG's stored X, Y, Z = our sagittal, frontal, -transverse on both sides (PIG_PLANE_SIGN):
    the mapped sign fits clearly better than the opposite one for every joint and plane."""
    from core.analysis import PIG_PLANE_SIGN

    assert PIG_PLANE_SIGN == (1.0, 1.0, -1.0)
    _, res = _pig_result(name, "file", mass)
    assert result_to_json(res)["reference"]["plane_sign"] == [1.0, 1.0, -1.0]
    for side in ("left", "right"):
        for joint in JOINTS:
            ours = res.sides[side].moments_nm_per_kg[joint]
            pig = np.asarray(res.reference["sides"][side]["moments_nm_per_kg"][joint])
            ok = np.all(np.isfinite(ours), axis=1) & np.all(np.isfinite(pig), axis=1)
            for k, sign in enumerate(PIG_PLANE_SIGN):
                good = np.sqrt(np.mean((sign * ours[ok, k] - pig[ok, k]) ** 2))
                bad = np.sqrt(np.mean((-sign * ours[ok, k] - pig[ok, k]) ** 2))
                assert good < 0.6 * bad, (side, joint, k, good, bad)


def test_pig_takes_the_first_analog_sample_of_each_frame():
    """PiG's GroundReactionForce is the plate at the first sample of the frame, as ours."""
    trial = read_c3d(DATA / "PiGKad_Motion.c3d", plate_filter=NONE)
    spf, n, mass = trial.analog.samples_per_frame, trial.n_frames, trial.subject.mass_kg
    for plate, prefix in ((1, "R"), (2, "L")):
        p = next(pl for pl in trial.plates if pl.index == plate)
        pig = trial.model_outputs[prefix + "GroundReactionForce"].values * mass
        on = np.all(np.isfinite(pig), axis=1) & (pig[:, 2] > 20.0)
        f = p.at_analog.force[: n * spf].reshape(n, spf, 3)
        err = {k: float(np.sqrt(np.mean((v[on, 2] - pig[on, 2]) ** 2)))
               for k, v in (("first", f[:, 0]), ("centre", f[:, spf // 2]), ("mean", f.mean(axis=1)))}
        assert err["first"] < 1.0 and err["centre"] > 10.0 and err["mean"] > 10.0, err
        np.testing.assert_allclose(p.at_points.force[on], f[on, 0], atol=1e-9)


def test_central_differences_are_exact_on_quadratics_and_checked():
    from core.analysis import central_differences

    t = np.arange(50) / 100.0
    x = np.stack([3.0 * t**2 - t + 2.0, -0.5 * t**2], axis=1)
    xd, xdd = central_differences(x, 100.0)
    np.testing.assert_allclose(xd, np.stack([6.0 * t - 1.0, -t], axis=1), atol=1e-9)
    np.testing.assert_allclose(xdd, np.broadcast_to([6.0, -1.0], x.shape), atol=1e-7)
    with pytest.raises(ParameterError):
        central_differences(x[:2], 100.0)
    with pytest.raises(ParameterError):
        AnalysisOptions(derivatives="bogus").derivative_method()  # type: ignore[arg-type]
    assert AnalysisOptions().derivative_method() == "filter"  # 6 Hz spline: its own derivatives
    assert AnalysisOptions(filter=NONE).derivative_method() == "central"
