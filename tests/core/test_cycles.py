"""Gait cycles: splitting at foot strikes, foot-off %, resampling (NaN-aware), mean ± SD."""

from __future__ import annotations

import numpy as np
import pytest

from core.cycles import cycle_grid, mean_sd, resample_cycle, resample_cycles, split_cycles
from core.errors import ParameterError
from core.trial import Event


def ev(t, side, kind, source="file"):
    return Event(t, side, kind, source)


def test_split_cycles_strike_to_strike_with_foot_off():
    events = [
        ev(0.50, "left", "foot_strike"), ev(1.20, "left", "foot_off"), ev(1.60, "left", "foot_strike"),
        ev(2.26, "left", "foot_off"), ev(2.70, "left", "foot_strike"),
        ev(1.05, "right", "foot_strike"), ev(2.15, "right", "foot_strike"),
    ]
    cycles = split_cycles(reversed(events), "left")
    assert [(c.start_s, c.end_s, c.foot_off_s) for c in cycles] == [(0.5, 1.6, 1.2), (1.6, 2.7, 2.26)]
    assert cycles[0].foot_off_pct == pytest.approx(100 * 0.7 / 1.1)
    t0, t1, off = cycles[1]  # still a plain (start, end, foot_off) tuple
    assert (t0, t1, off) == (1.6, 2.7, 2.26)
    right = split_cycles(events, "right")
    assert len(right) == 1 and right[0].foot_off_s is None and right[0].foot_off_pct is None


def test_same_event_from_several_sources_counts_once():
    events = [
        ev(0.50, "left", "foot_strike", "kinematics"), ev(0.52, "left", "foot_strike", "plate"),
        ev(1.60, "left", "foot_strike", "kinematics"), ev(1.21, "left", "foot_off", "kinematics"),
        ev(1.19, "left", "foot_off", "plate"),
    ]
    (c,) = split_cycles(events, "left")
    assert c.start_s == 0.52 and c.end_s == 1.60 and c.foot_off_s == 1.19
    only = split_cycles(events, "left", source="kinematics")
    assert [(x.start_s, x.foot_off_s) for x in only] == [(0.5, 1.21)]
    assert split_cycles(events, "left", max_duration_s=1.0) == []
    with pytest.raises(ParameterError):
        split_cycles(events, "middle")


def test_resample_linear_and_cubic_are_exact_for_their_polynomials():
    t = np.linspace(0.0, 2.0, 201)
    y = np.stack([3.0 * t - 1.0, 0.5 * t**3 - t**2 + 2.0], axis=1)
    grid = cycle_grid(0.333, 1.777)
    lin = resample_cycle(t, y, 0.333, 1.777)
    assert lin.shape == (101, 2)
    np.testing.assert_allclose(lin[:, 0], 3.0 * grid - 1.0, atol=1e-12)
    cub = resample_cycle(t, y, 0.333, 1.777, method="cubic")
    np.testing.assert_allclose(cub[:, 1], 0.5 * grid**3 - grid**2 + 2.0, atol=1e-10)
    # Linear interpolation of the cubic is not exact: the check can fail.
    assert np.abs(lin[:, 1] - (0.5 * grid**3 - grid**2 + 2.0)).max() > 1e-6
    assert resample_cycle(t, y[:, 0], 0.0, 2.0, n_points=5).shape == (5,)


def test_resample_keeps_gaps_and_out_of_range_as_nan():
    t = np.arange(0.0, 1.01, 0.01)
    y = np.sin(t)
    y[40:45] = np.nan
    for method in ("linear", "cubic"):
        r = resample_cycle(t, y, 0.0, 1.0, method=method)
        grid = cycle_grid(0.0, 1.0)
        gap = (grid > 0.39 + 1e-9) & (grid < 0.45 - 1e-9)
        assert np.all(np.isnan(r[gap]))
        assert np.all(np.isfinite(r[~gap]))
        np.testing.assert_allclose(r[~gap], np.sin(grid[~gap]), atol=1e-4)
    r = resample_cycle(t, np.sin(t), 0.5, 1.5)
    assert np.isnan(r[-1]) and np.isfinite(r[50])
    with pytest.raises(ParameterError):
        resample_cycle(t, y, 1.0, 0.5)


def test_mean_sd_over_cycles_nan_aware():
    curves = np.array([[1.0, 2.0, np.nan], [3.0, 2.0, np.nan], [5.0, np.nan, 7.0]])
    mean, sd = mean_sd(curves)
    np.testing.assert_allclose(mean, [3.0, 2.0, 7.0])
    np.testing.assert_allclose(sd[:2], [2.0, 0.0])
    assert np.isnan(sd[2])  # one cycle has no SD
    mean, sd = mean_sd(np.full((2, 4, 3), np.nan))
    assert np.all(np.isnan(mean)) and np.all(np.isnan(sd))


def test_resample_cycles_equals_one_by_one():
    rng = np.random.default_rng(3)
    t = 0.2 + np.arange(300) / 100.0
    y = rng.normal(size=(300, 4, 3))
    y[40:46, 1] = np.nan
    starts, ends = np.array([0.35, 1.0, 2.1, 2.9]), np.array([1.0, 1.93, 3.2, 3.4])  # last two pass t[-1]
    many = resample_cycles(t, y, starts, ends)
    assert many.shape == (4, 101, 4, 3)
    for i, (a, b) in enumerate(zip(starts, ends, strict=True)):
        np.testing.assert_array_equal(many[i], resample_cycle(t, y, a, b))
    with pytest.raises(ParameterError):
        resample_cycles(t, y, starts, starts)


def test_a_grid_point_on_a_sample_takes_that_sample_alone():
    # grid 0, 0.25, ..., 1 on samples 0, 0.125, ..., 1: every other grid point lies on a sample
    t = np.linspace(0.0, 1.0, 9)
    y = np.stack([np.arange(9.0), np.arange(9.0)], axis=1)
    y[3, 0] = np.nan  # between grid points 0.25 (sample 2) and 0.5 (sample 4)
    y[6, 1] = -0.0  # the sample's own sign, not -0.0 + 0.0
    r = resample_cycle(t, y, 0.0, 1.0, n_points=9)
    np.testing.assert_array_equal(r[[2, 4], 0], [2.0, 4.0])  # the NaN neighbour does not spread
    assert np.isnan(r[3, 0])
    assert r[6, 1] == 0.0 and np.signbit(r[6, 1])
    assert r[8, 1] == 8.0
    half = resample_cycle(t, y, 0.0625, 1.0, n_points=2)  # between samples: the blend
    np.testing.assert_array_equal(half, [[0.5, 0.5], [8.0, 8.0]])
