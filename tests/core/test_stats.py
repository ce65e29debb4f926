"""SPM comparisons of two conditions, left vs right, and the symmetry index."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter1d

from core.analysis import analyze
from core.errors import ParameterError
from core.io.c3d import read_c3d
from core.stats import compare_conditions, compare_sides, symmetry_index
from core.trial import Subject

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "c3d"
PCT = np.arange(101.0)
BASE = 20.0 * np.sin(2 * np.pi * PCT / 100)  # a knee-angle-like curve, deg


def _group(rng: np.random.Generator, n: int, shift: float = 0.0) -> np.ndarray:
    """n cycles: BASE + smooth unit-SD noise (Gaussian kernel sigma 5 %) + a bump on 60-80 %."""
    noise = gaussian_filter1d(rng.standard_normal((n, 101)), 5.0, axis=1, mode="nearest")
    noise /= noise.std()
    bump = np.where((PCT >= 60) & (PCT <= 80), np.sin(np.pi * (PCT - 60) / 20), 0.0)
    return BASE + noise + shift * bump


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_difference_confined_to_60_80_pct_is_found_there_and_nowhere_else(seed):
    rng = np.random.default_rng(seed)
    a, b = _group(rng, 10, shift=3.0), _group(rng, 12)
    cmp = compare_conditions(a, b)
    assert cmp.test == "ttest2" and cmp.reason is None
    assert (cmp.n_a, cmp.n_b) == (10, 12)
    assert len(cmp.clusters) == 1, cmp.clusters
    (c,) = cmp.clusters
    assert 60 <= c.start_pct < 70 and 70 < c.end_pct <= 80, c
    assert c.p < 0.05 and c.sign == 1
    assert cmp.significant is True
    # |t| stays below the threshold outside 60-80 %.
    outside = (PCT < 60) | (PCT > 80)
    assert np.all(np.abs(cmp.t[outside]) < cmp.threshold)
    assert cmp.threshold > 2.0 and 0 < cmp.fwhm_pct < 100
    assert cmp.notes == ()


def test_sign_of_a_cluster_follows_a_minus_b():
    rng = np.random.default_rng(7)
    cmp = compare_conditions(_group(rng, 10), _group(rng, 10, shift=3.0))
    assert [c.sign for c in cmp.clusters] == [-1]


def test_means_sds_and_difference_are_the_groups():
    rng = np.random.default_rng(4)
    a, b = _group(rng, 6, shift=2.0), _group(rng, 9)
    cmp = compare_conditions(a, b)
    assert np.allclose(cmp.mean_a, a.mean(axis=0)) and np.allclose(cmp.sd_a, a.std(axis=0, ddof=1))
    assert np.allclose(cmp.mean_b, b.mean(axis=0)) and np.allclose(cmp.sd_b, b.std(axis=0, ddof=1))
    assert np.allclose(cmp.difference, a.mean(axis=0) - b.mean(axis=0))


def test_a_group_compared_with_itself_has_no_cluster():
    a = _group(np.random.default_rng(5), 8, shift=3.0)
    cmp = compare_conditions(a, a.copy())
    assert cmp.test == "ttest2"
    assert cmp.clusters == () and cmp.significant is False
    assert np.allclose(cmp.difference, 0.0)


def test_no_difference_gives_no_cluster_at_alpha():
    rng = np.random.default_rng(11)
    cmp = compare_conditions(_group(rng, 10), _group(rng, 10))
    assert cmp.clusters == ()


def test_paired_design():
    rng = np.random.default_rng(6)
    subjects = _group(rng, 8)  # one mean curve per subject
    effect = np.where((PCT >= 60) & (PCT <= 80), 2.0 * np.sin(np.pi * (PCT - 60) / 20), 0.0)
    after = subjects + effect + 0.3 * gaussian_filter1d(rng.standard_normal((8, 101)), 5.0, axis=1)
    cmp = compare_conditions(after, subjects, paired=True)
    assert cmp.test == "ttest_paired"
    assert len(cmp.clusters) == 1 and 60 <= cmp.clusters[0].start_pct and cmp.clusters[0].end_pct <= 80
    with pytest.raises(ParameterError) as err:
        compare_conditions(after, subjects[:7], paired=True)
    assert err.value.field == "paired"
    same = compare_conditions(subjects, subjects, paired=True)
    assert same.test is None and "no variance" in same.reason


def test_too_few_cycles_says_so_instead_of_a_number():
    rng = np.random.default_rng(8)
    a, b = _group(rng, 1), _group(rng, 5)
    cmp = compare_conditions(a, b)
    assert cmp.test is None and cmp.significant is None
    assert cmp.reason.startswith("too few cycles") and "1 in a, 5 in b" in cmp.reason
    assert cmp.t is None and cmp.threshold is None and cmp.clusters == ()
    assert np.allclose(cmp.mean_a, a[0]) and np.all(np.isnan(cmp.sd_a))
    # Cycles missing more than 10 % of their points are left out, which may leave too few.
    b[1:, 30:42] = np.nan
    cmp = compare_conditions(_group(rng, 4), b)
    assert cmp.test is None and (cmp.n_b, cmp.dropped_b) == (1, 4)
    assert "too few cycles" in cmp.reason
    empty = compare_conditions(np.empty((0, 101)), b)
    assert empty.test is None and empty.n_a == 0


def test_missing_end_points_shorten_the_tested_stretch_and_keep_the_cycles():
    # Valid kinetic cycles of the shared files lack 99-100 % (the closing strike's moment).
    rng = np.random.default_rng(12)
    a, b = _group(rng, 10, shift=3.0), _group(rng, 10)
    a[:, 99:] = np.nan
    b[3, 100] = np.nan
    b[4, 0] = np.nan
    cmp = compare_conditions(a, b)
    assert cmp.test == "ttest2" and (cmp.n_a, cmp.n_b, cmp.dropped_a, cmp.dropped_b) == (10, 10, 0, 0)
    assert cmp.tested_pct == (1.0, 98.0)
    assert np.all(np.isnan(cmp.t[[0, 99, 100]])) and np.all(np.isfinite(cmp.t[1:99]))
    assert len(cmp.clusters) == 1 and 60 <= cmp.clusters[0].start_pct and cmp.clusters[0].end_pct <= 80
    assert np.isnan(cmp.mean_a[100]) and cmp.mean_b[100] == pytest.approx(np.delete(b[:, 100], 3).mean())
    # A missing point in the middle: the longest complete stretch is tested (here 0..49 %).
    b[:, 50] = np.nan
    assert compare_conditions(a, b).tested_pct == (1.0, 49.0)


def test_result_is_json_ready():
    rng = np.random.default_rng(9)
    tested = compare_conditions(_group(rng, 5, 3.0), _group(rng, 5))
    for cmp in (tested, compare_conditions(_group(rng, 1), _group(rng, 3))):
        d = json.loads(json.dumps(cmp.as_dict(), allow_nan=False))
        assert set(d) >= {"test", "reason", "mean_a", "sd_a", "difference", "clusters", "alpha"}


@pytest.mark.parametrize(
    ("a", "b", "kwargs"),
    [
        (np.zeros(101), np.zeros((3, 101)), {}),
        (np.zeros((3, 5)), np.zeros((3, 5)), {}),
        (np.zeros((3, 101)), np.zeros((3, 51)), {}),
        (np.zeros((3, 101)), np.zeros((3, 101)), {"alpha": 0.0}),
        (np.zeros((3, 101)), np.zeros((3, 101)), {"alpha": 0.7}),
        ([["x"] * 101] * 3, np.zeros((3, 101)), {}),
    ],
)
def test_bad_input_is_refused(a, b, kwargs):
    with pytest.raises(ParameterError):
        compare_conditions(a, b, **kwargs)


def test_symmetry_index_formula():
    right = 10.0 + 5.0 * np.sin(2 * np.pi * PCT / 100)  # always positive
    # Robinson: 100 (L - R) / ((L + R) / 2); L = 2R -> 100 R / 1.5 R = 66.67 %.
    assert np.allclose(symmetry_index(2 * right, right), 100 / 1.5)
    assert np.allclose(symmetry_index(right, 2 * right), -100 / 1.5)
    assert np.allclose(symmetry_index(right, right), 0.0)
    # A curve crossing zero: the SI is undefined there (NaN), defined where the mean is large.
    crossing = 10.0 * np.sin(2 * np.pi * PCT / 100)
    si = symmetry_index(1.1 * crossing, crossing)
    assert np.isnan(si[0]) and np.isnan(si[50]) and np.isnan(si[100])
    assert si[25] == pytest.approx(100 * 0.1 / 1.05)
    # Both negative (L = -11, R = -10): the sign follows L - R algebraically, |denominator|.
    assert si[75] == pytest.approx(-100 * 0.1 / 1.05)
    left = right.copy()
    left[3] = np.nan
    assert np.isnan(symmetry_index(left, right)[3])
    with pytest.raises(ParameterError):
        symmetry_index(right[:50], right)


def test_left_vs_right_uses_the_same_machinery():
    rng = np.random.default_rng(10)
    left, right = _group(rng, 10, shift=3.0), _group(rng, 9)
    cmp = compare_sides(left, right)
    assert cmp.test == "ttest2" and not cmp.paired
    assert len(cmp.clusters) == 1 and cmp.clusters[0].sign == 1


@pytest.fixture(scope="module")
def gait_motion():
    # Two cycles per side with complete angles. No body mass in the file; only angles are used,
    # which do not depend on it.
    return analyze(read_c3d(DATA / "GaitMotion.c3d"), subject=Subject(mass_kg=70.0))


def _cycles(result, side, group, joint, plane):
    out = []
    for c in result.sides[side].cycles:
        y = np.asarray(c[group][joint], dtype=float)
        out.append(y if plane is None else y[:, plane])
    return np.array(out)


def test_a_shared_trial_compared_with_itself_has_no_cluster(gait_motion):
    for side in ("left", "right"):
        for joint in ("hip", "knee", "ankle"):
            for plane in range(3):
                cycles = _cycles(gait_motion, side, "angles_deg", joint, plane)
                assert cycles.shape == (2, 101)
                cmp = compare_conditions(cycles, cycles.copy())
                assert cmp.test == "ttest2" and cmp.clusters == (), (side, joint, plane)
                assert cmp.tested_pct == (0.0, 100.0) and np.allclose(cmp.difference, 0.0)


def test_left_against_right_on_a_shared_trial_runs(gait_motion):
    left = _cycles(gait_motion, "left", "angles_deg", "knee", 0)
    right = _cycles(gait_motion, "right", "angles_deg", "knee", 0)
    cmp = compare_sides(left, right)
    assert cmp.test == "ttest2" and np.all(np.isfinite(cmp.t))
    assert any(n.startswith("few cycles (2 and 2)") for n in cmp.notes)
    assert all(0 <= c.start_pct <= c.end_pct <= 100 and 0 <= c.p <= 1 for c in cmp.clusters)


def test_a_shared_trial_with_one_cycle_per_side_is_too_few():
    res = analyze(read_c3d(DATA / "PiGKad_Motion.c3d"))
    left = _cycles(res, "left", "angles_deg", "knee", 0)
    right = _cycles(res, "right", "angles_deg", "knee", 0)
    assert (len(left), len(right)) == (1, 1)
    cmp = compare_sides(left, right)
    assert cmp.test is None and "too few cycles" in cmp.reason
    si = symmetry_index(left[0], right[0])
    assert si.shape == (101,) and np.isfinite(si).sum() > 50
    assert math.isfinite(float(np.nanmean(np.abs(si))))
