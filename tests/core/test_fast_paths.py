"""The analysis pipeline's fast paths give the values of the code they replace, bit for bit.

Each helper below replaced a generic numpy call (np.median, np.mean, np.std, boolean masks,
per-component loops, one call per leg) by fewer or cheaper operations; these tests compare it
with the original formulation, including the edge cases (NaN, empty, ties, broadcasting, errors).
"""

from __future__ import annotations

import numpy as np
import pytest

from core import analysis as an
from core import rnea
from core.cycles import _unit_grid, cycle_grid
from core.errors import ParameterError
from core.frames import frame_from_z_y, median, norm, unit
from core.markersets import _batched, _median_norms, chord, resolve_labels
from core.model import build_model
from core.trial import Event
from tests.core.test_rnea import OFFSETS, Inertia, params

RNG = np.random.default_rng(20261213)


def _cross_loop(out, a, b, nz_a=rnea.ALL, nz_b=rnea.ALL):
    """The per-component cross product the RNEA used before (out += a × b)."""
    for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        if nz_a[j] and nz_b[k]:
            out[i] += a[j] * b[k]
        if nz_a[k] and nz_b[j]:
            out[i] -= a[k] * b[j]


@pytest.mark.parametrize("batch", [(2, 9), (7, 9), (2, 408), (7, 408), (7, 1000)])
@pytest.mark.parametrize("nz", [rnea.ALL, (True, False, True), (False, False, True), (False, False, False)])
def test_add_cross_and_dot_equal_the_component_loop(batch, nz):
    a = RNG.standard_normal((3, *batch)) * 10.0 ** RNG.integers(-4, 4, (3, *batch))
    b = RNG.standard_normal((3, batch[0], 1))  # broadcast over frames, as the segment constants
    b[[k for k in range(3) if not nz[k]]] = 0.0
    start = RNG.standard_normal((3, *batch))
    got, want = start.copy(), start.copy()
    rnea._add_cross(got, a, b, None, rnea.ALL, nz)
    _cross_loop(want, a, b, rnea.ALL, nz)
    assert np.array_equal(got, want)
    got, want = start.copy(), start.copy()
    rnea._add_cross(got, b, a, None, nz, rnea.ALL)
    _cross_loop(want, b, a, nz, rnea.ALL)
    assert np.array_equal(got, want)
    dot = rnea._dot(a, b, np.empty(batch), None, nz)
    ks = [k for k in range(3) if nz[k]]
    ref = np.zeros(batch)
    if ks:
        ref = a[ks[0]] * b[ks[0]]
        for k in ks[1:]:
            ref = ref + a[k] * b[k]
    assert np.array_equal(dot, ref)


def test_median_equals_numpy_for_odd_even_and_ties():
    for size in (1, 2, 3, 8, 9, 100, 101):
        x = RNG.standard_normal(size)
        assert median(x) == float(np.median(x))
    assert median(np.array([2.0, 1.0, 2.0, 1.0])) == 1.5


def test_mean_and_sd_of_short_lists_equal_numpy():
    for size in range(2, 14):
        for _ in range(50):
            x = (RNG.standard_normal(size) * 10.0 ** RNG.integers(-3, 3)).tolist()
            assert an._mean(x) == float(np.mean(x))
            assert an._sd(x) == float(np.std(x, ddof=1))


def test_unit_is_the_masked_division():
    """frames.unit: np.where(|v| > 0, v / |v|, NaN)'s values (zero, NaN and infinite vectors, 1-D)."""
    v = RNG.standard_normal((3, 50, 3)) * 10.0 ** RNG.integers(-8, 8, size=(3, 50, 1))
    v[0, 3] = 0.0
    v[1, 4, 1] = np.nan
    v[2, 5, 2] = np.inf
    v[2, 6] = -0.0
    for x in (v, v[0], v[1, 4], np.zeros(3), np.array([3.0, 0.0, -4.0])):
        with np.errstate(invalid="ignore", divide="ignore"):
            want = np.where(norm(x) > 0, x / norm(x), np.nan)
        got = unit(x)
        np.testing.assert_array_equal(got, want)
        assert got.shape == x.shape and np.array_equal(np.signbit(got), np.signbit(want))


def test_unit_grid_is_linspace_and_read_only():
    g = _unit_grid(101)
    assert np.array_equal(g, np.linspace(0.0, 1.0, 101))
    with pytest.raises(ValueError):
        g[0] = 1.0
    assert np.array_equal(cycle_grid(0.3, 1.4), 0.3 + (1.4 - 0.3) * np.linspace(0.0, 1.0, 101))


def _stance_reference(events, side, time_s):
    """The boolean-mask stance mask, as before."""
    ev = sorted((e for e in events if e.side == side), key=lambda e: e.time_s)
    state = np.full(time_s.shape, -1, dtype=np.int8)
    for a, b in zip(ev, ev[1:], strict=False):
        state[(time_s >= a.time_s) & (time_s < b.time_s)] = 1 if a.kind == "foot_strike" else 0
    if ev:
        last, first = ev[-1], ev[0]
        if last.kind == "foot_off":
            state[(time_s >= last.time_s) & (time_s < last.time_s + 0.5)] = 0
        if first.kind == "foot_strike":
            state[(time_s < first.time_s) & (time_s >= first.time_s - 0.5)] = 0
    return state


def test_stance_mask_equals_the_boolean_masks():
    time_s = 0.25 + np.arange(400) / 100.0
    for trial in range(40):
        times = np.sort(RNG.uniform(0.0, 4.5, RNG.integers(0, 9)))
        if trial % 3 == 0 and times.size:
            times[0] = time_s[5]  # exactly on a sample
        if trial % 7 == 0 and times.size > 2:
            times[1] = times[2]  # two events at one time
        events = [Event(float(t), "left", "foot_strike" if i % 2 == 0 else "foot_off", "plate")
                  for i, t in enumerate(times)]
        if trial % 5 == 0:
            events.append(Event(float("nan"), "left", "foot_off", "kinematics"))
        assert np.array_equal(an._stance_mask(tuple(events), "left", time_s),
                              _stance_reference(events, "left", time_s))


def test_batched_chords_and_frames_equal_one_by_one():
    n = 50
    a, b, c = (RNG.standard_normal((2, n, 3)) for _ in range(3))
    deltas = [0.057, 0.042]
    one = [chord(a[k], b[k], c[k], deltas[k]) for k in range(2)]
    both = _batched(chord, [(a[k], b[k], c[k], deltas[k]) for k in range(2)])
    assert all(np.array_equal(x, y) for x, y in zip(one, both, strict=True))
    z, y = RNG.standard_normal((4, n, 3)), RNG.standard_normal((4, n, 3))
    z[1, 3] = 0.0  # a degenerate frame: NaN in both
    frames = _batched(frame_from_z_y, [(z[k], y[k]) for k in range(4)])
    for k in range(4):
        assert np.array_equal(frames[k], frame_from_z_y(z[k], y[k]), equal_nan=True)


def test_pair_distances_equal_one_norm_per_pair():
    n = 30
    m = {name: RNG.standard_normal((n, 3)) for name in ("A", "B", "C")}
    m["C"][4:9] = np.nan
    pairs = [("A", "B"), ("B", "C"), ("C", "A")]
    got = _median_norms(m, pairs)
    for p, q in pairs:
        d = np.linalg.norm(m[p] - m[q], axis=1)
        want = float(np.median(d[np.isfinite(d)]))
        assert got[p, q] == pytest.approx(want, rel=0, abs=0)


def test_resolved_labels_are_a_fresh_mapping_each_call():
    labels = ("LASI", "RASI", "LTHI", "RTHI", "LKNE", "RKNE", "LTIB", "RTIB", "LANK", "RANK", "LTOE", "RTOE")
    name, first = resolve_labels(labels)
    first["LASI"] = "changed"
    again = resolve_labels(labels)
    assert again == (name, {lab: lab for lab in labels})
    with pytest.raises(ParameterError, match="label_map"):
        resolve_labels(labels, label_map={"LASI": ["not", "a", "name"]})  # type: ignore[dict-item]


def test_model_errors_name_the_first_bad_segment():
    p = params()
    p["left_thigh"] = Inertia(7.0, np.array([0.0, np.nan, -0.2]), np.eye(3) * 0.1, 0.4)
    p["right_foot"] = Inertia(1.0, np.zeros(2), np.eye(3) * 0.01, 0.2)  # a later, different error
    with pytest.raises(ParameterError, match="left_thigh.com_m"):
        build_model(p, OFFSETS)
    p = params()
    p["right_shank"] = Inertia(3.0, np.zeros(3), np.eye(3)[:2], 0.4)
    with pytest.raises(ParameterError, match="right_shank.inertia_kgm2"):
        build_model(p, OFFSETS)
    p = params()
    p["upper_body"] = Inertia(float("inf"), np.zeros(3), np.eye(3), 0.5)
    with pytest.raises(ParameterError, match="upper_body.mass_kg"):
        build_model(p, OFFSETS)


def test_offset_motion_needs_both_sides_with_data():
    n = 6
    move = (np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3)))
    out = rnea._collect_offset_motion({"left_knee": move, "right_knee": move}, n)
    assert set(out) == {3} and all(a.shape == (3, 2, n) for a in out[3])
    with pytest.raises(ParameterError, match="both sides"):
        rnea._collect_offset_motion({"left_knee": move}, n)
    gone = (np.full((n, 3), np.nan),) * 3
    with pytest.raises(ParameterError, match="both sides"):
        rnea._collect_offset_motion({"left_knee": move, "right_knee": gone}, n)
    with pytest.raises(ParameterError, match="unknown leg joint"):
        rnea._collect_offset_motion({"left_elbow": move}, n)
