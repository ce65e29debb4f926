"""Tests for core.filtering: transfer functions, null space, derivatives, gaps, shapes, errors."""

from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import cumulative_simpson
from scipy.interpolate import BSpline
from scipy.linalg import cholesky_banded

from core.errors import ParameterError
from core.filtering import (
    FilterSpec,
    Method,
    _band,
    _banded_factor,
    _fit_spline,
    _lam,
    _penalty_product,
    _stencils,
    clear_caches,
    lowpass,
    smooth_derivatives,
    spline_p,
    valid_mask,
)
from core.io.c3d import read_c3d

METHODS: tuple[Method, ...] = ("spline", "butterworth", "none")


def _amplitude(t: np.ndarray, y: np.ndarray, f: float) -> float:
    """Least-squares amplitude of the f-Hz component of y (phase-free)."""
    A = np.stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t)], axis=1)
    c = np.linalg.lstsq(A, y, rcond=None)[0]
    return float(np.hypot(c[0], c[1]))


def _interior(n: int, frac: float = 0.2) -> slice:
    return slice(int(n * frac), int(n * (1 - frac)))


# --- the cutoff: H = 0.5 (-6 dB) at cutoff_hz ----------------------------------------------------------


@pytest.mark.parametrize("method", ["spline", "butterworth"])
@pytest.mark.parametrize(("fs", "fc"), [(100.0, 6.0), (200.0, 6.0), (250.0, 20.0), (1000.0, 6.0)])
def test_sine_at_cutoff_is_halved(method: Method, fs: float, fc: float) -> None:
    n = int(30 * fs)
    t = np.arange(n) / fs
    x = np.sin(2 * np.pi * fc * t + 0.3)
    y = lowpass(x, fs, FilterSpec(method=method, cutoff_hz=fc))
    mid = _interior(n)
    h = _amplitude(t[mid], y[mid], fc)
    assert h == pytest.approx(0.5, rel=0.02), h
    # and the -3 dB point lies below the cutoff (it is not the -3 dB convention)
    f3 = fc * (np.sqrt(2) - 1) ** (1 / 6) if method == "spline" else fc * (np.sqrt(2) - 1) ** (1 / 8)
    h3 = _amplitude(
        t[mid], lowpass(np.sin(2 * np.pi * f3 * t), fs, FilterSpec(method=method, cutoff_hz=fc))[mid], f3
    )
    assert h3 == pytest.approx(1 / np.sqrt(2), rel=0.02), h3


def test_spline_matches_woltring_transfer_function() -> None:
    """Interior response = 1 / (1 + (f/fc)^6) across the band (Woltring 1986, m = 3)."""
    fs, fc = 100.0, 6.0
    n = 4000
    t = np.arange(n) / fs
    mid = _interior(n)
    for f in (1.0, 3.0, 4.5, 6.0, 8.0, 12.0):
        y = lowpass(np.cos(2 * np.pi * f * t), fs, FilterSpec(cutoff_hz=fc))
        assert _amplitude(t[mid], y[mid], f) == pytest.approx(1 / (1 + (f / fc) ** 6), rel=2e-3, abs=1e-6), f


def test_spline_p_is_woltrings_relation() -> None:
    fs, fc = 100.0, 6.0
    woltring = 1.0 / ((1 / fs) * (2 * np.pi * fc) ** 6)
    assert spline_p(fc, fs) == pytest.approx(woltring, rel=1e-6)
    assert spline_p(fc, fs) != woltring  # exact sampled-data calibration, not a copy of the formula


# --- null space: degree <= 2 reproduced exactly ---------------------------------------------------------


@pytest.mark.parametrize("fs", [100.0, 1000.0])
def test_quadratic_and_derivatives_reproduced(fs: float) -> None:
    n = int(8 * fs)
    t = np.arange(n) / fs
    a, b, c = 0.31, 1.2, -0.45
    x = np.stack([a + b * t + c * t**2, np.full(n, 2.5), a - b * t], axis=1)
    xd = np.stack([b + 2 * c * t, np.zeros(n), np.full(n, -b)], axis=1)
    xdd = np.stack([np.full(n, 2 * c), np.zeros(n), np.zeros(n)], axis=1)
    xs, d, dd = smooth_derivatives(x, fs, FilterSpec())
    assert np.abs(xs - x).max() <= 1e-9 * np.abs(x).max()
    assert np.abs(d - xd).max() <= 1e-9 * np.abs(xd).max()
    assert np.abs(dd - xdd).max() <= 1e-9 * np.abs(xdd).max()


def test_quadratic_reproduced_across_bridged_gap() -> None:
    fs = 100.0
    t = np.arange(600) / fs
    x = 0.2 - 0.7 * t + 0.9 * t**2
    xg = x.copy()
    xg[300:308] = np.nan
    xs, d, dd = smooth_derivatives(xg, fs)
    assert np.abs(xs - x).max() <= 1e-9 * np.abs(x).max()
    assert np.abs(d - (-0.7 + 1.8 * t)).max() <= 1e-9 * 1.8 * t[-1]
    assert np.abs(dd - 1.8).max() <= 1e-9 * 1.8


def test_spline_solver_null_space_without_detrend() -> None:
    """The banded solve itself (trend removal off) reproduces a quadratic: the penalty's null space."""
    fs = 100.0
    n = 500
    t = np.arange(n) / fs
    x = (0.4 + 0.3 * t - 0.2 * t**2)[:, None]
    q, c = _fit_spline(x, np.ones(n, dtype=bool), 1 / fs, 6.0 / fs, detrend=False)
    assert not np.any(q[0])
    s = BSpline(np.arange(-5.0, n + 5.0), c[:, 0], 5)  # sample units u = t * fs
    u = np.arange(n, dtype=float)
    assert np.abs(s(u) - x[:, 0]).max() <= 1e-9 * np.abs(x).max()
    assert np.abs(s(u, 1) * fs - (0.3 - 0.4 * t)).max() <= 1e-9 * 0.3
    assert np.abs(s(u, 2) * fs**2 + 0.4).max() <= 1e-7 * 0.4  # 2nd derivative: see docs/filtering.md
    assert np.abs(s(u, 3)).max() * fs**3 <= 1e-6


def test_natural_smoothing_spline_optimality() -> None:
    """Euler-Lagrange check: at each sample, p * jump(s^(5)) = -(y - s) (unit weight), and s''' = s'''' = 0
    at both ends — the defining conditions of the natural quintic smoothing spline."""
    fs, fc = 100.0, 6.0
    rng = np.random.default_rng(3)
    n = 300
    y = np.cumsum(rng.normal(size=n))[:, None] * 0.01
    T = 1 / fs
    q, c = _fit_spline(y, np.ones(n, dtype=bool), T, fc / fs)
    knots = np.arange(-5.0, n + 5.0)  # sample units u = t / T
    s = BSpline(knots, c[:, 0], 5)
    u = np.arange(n, dtype=float)
    resid = y[:, 0] - (q[0][:, 0] + s(u))
    d5 = s.derivative(5)
    jump = d5(u[1:-1] + 1e-7) - d5(u[1:-1] - 1e-7)
    lam = spline_p(fc, fs) / T**5
    np.testing.assert_allclose(lam * jump, -resid[1:-1], rtol=1e-6, atol=1e-9 * np.abs(resid).max())
    # at the end samples the whole 5th derivative is the one-sided jump
    assert lam * d5(0.0 + 1e-9) == pytest.approx(-resid[0], rel=1e-5)
    for nu in (3, 4):
        for end in (0.0, n - 1.0):
            assert abs(s.derivative(nu)(end)) < 1e-9 * np.abs(s.derivative(nu)(u)).max() + 1e-14


# --- derivatives, pass and stop bands ------------------------------------------------------------------


@pytest.mark.parametrize("method", METHODS)
def test_derivatives_of_slow_sine(method: Method) -> None:
    fs, f = 100.0, 0.8
    n = 1000
    t = np.arange(n) / fs
    w = 2 * np.pi * f
    x = 0.05 * np.sin(w * t) + 1.0
    xs, d, dd = smooth_derivatives(x, fs, FilterSpec(method=method))
    mid = _interior(n, 0.1)
    assert np.abs(xs[mid] - x[mid]).max() < 1e-4 * 0.05
    assert np.abs(d[mid] - 0.05 * w * np.cos(w * t[mid])).max() < 1e-3 * 0.05 * w
    assert np.abs(dd[mid] + 0.05 * w**2 * np.sin(w * t[mid])).max() < 1e-3 * 0.05 * w**2


@pytest.mark.parametrize("method", METHODS)
def test_q_qd_qdd_mutually_consistent(method: Method) -> None:
    """xd integrates to x_s and xdd to xd (one curve, not three separately filtered signals)."""
    fs = 100.0
    rng = np.random.default_rng(11)
    x = np.cumsum(rng.normal(size=1500)) * 1e-2
    if method == "none":
        x = lowpass(x, fs)  # "none" is consistent only if the data are smooth enough to integrate
    xs, d, dd = smooth_derivatives(x, fs, FilterSpec(method=method))
    i1 = cumulative_simpson(d, dx=1 / fs, initial=0)
    i2 = cumulative_simpson(dd, dx=1 / fs, initial=0)
    assert np.abs(i1 - (xs - xs[0])).max() < 1e-4 * np.ptp(xs)
    assert np.abs(i2 - (d - d[0])).max() < 2e-3 * np.ptp(d)


@pytest.mark.parametrize("method", ["spline", "butterworth"])
def test_low_passes_high_removed(method: Method) -> None:
    fs = 100.0
    n = 2000
    t = np.arange(n) / fs
    low = np.sin(2 * np.pi * 1.5 * t)
    high = 0.5 * np.sin(2 * np.pi * 25.0 * t)
    y = lowpass(low + high, fs, FilterSpec(method=method))
    mid = _interior(n)
    assert np.abs(y[mid] - low[mid]).max() < 5e-3
    assert _amplitude(t[mid], y[mid], 25.0) < 1e-3 * 0.5


def test_none_returns_data() -> None:
    x = np.random.default_rng(1).normal(size=(50, 2))
    np.testing.assert_array_equal(lowpass(x, 100.0, FilterSpec(method="none")), x)


def test_none_derivatives_exact_for_quartic_interior() -> None:
    fs = 50.0
    t = np.arange(200) / fs
    x = 0.1 * t**4 - t**3
    _, d, dd = smooth_derivatives(x, fs, FilterSpec(method="none"))
    mid = slice(40, 160)
    np.testing.assert_allclose(d[mid], (0.4 * t**3 - 3 * t**2)[mid], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(dd[mid], (1.2 * t**2 - 6 * t)[mid], rtol=1e-4, atol=1e-4)


# --- gaps ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("method", METHODS)
def test_short_gap_bridged_long_gap_nan(method: Method) -> None:
    fs = 100.0
    n = 800
    t = np.arange(n) / fs
    truth = 0.3 * np.sin(2 * np.pi * 0.7 * t)
    x = truth.copy()
    x[:4] = np.nan  # leading
    x[200:210] = np.nan  # 10 = max_gap_frames: bridged
    x[400:411] = np.nan  # 11: too long
    x[-3:] = np.nan  # trailing
    spec = FilterSpec(method=method)
    xs, d, dd = smooth_derivatives(x, fs, spec)
    assert np.isfinite(xs[200:210]).all() and np.isfinite(d[200:210]).all() and np.isfinite(dd[200:210]).all()
    assert np.abs(xs[200:210] - truth[200:210]).max() < 1e-3 * 0.3
    for arr in (xs, d, dd):
        assert np.isnan(arr[:4]).all() and np.isnan(arr[400:411]).all() and np.isnan(arr[-3:]).all()
    expected = np.ones(n, dtype=bool)
    expected[:4] = expected[400:411] = expected[-3:] = False
    np.testing.assert_array_equal(valid_mask(x, spec), expected)
    np.testing.assert_array_equal(np.isfinite(xs), expected)


@pytest.mark.parametrize("method", METHODS)
def test_no_influence_across_long_gap(method: Method) -> None:
    fs = 100.0
    rng = np.random.default_rng(7)
    x = np.cumsum(rng.normal(size=600)) * 1e-3
    xg = x.copy()
    xg[300:330] = np.nan
    spec = FilterSpec(method=method)
    np.testing.assert_allclose(lowpass(xg, fs, spec)[:300], lowpass(x[:300], fs, spec), rtol=0, atol=1e-12)
    np.testing.assert_allclose(lowpass(xg, fs, spec)[330:], lowpass(x[330:], fs, spec), rtol=0, atol=1e-12)


def test_max_gap_frames_zero_and_tiny_segments() -> None:
    x = np.arange(30.0)
    x[10] = np.nan
    x[12:14] = np.nan  # leaves an island of one sample (11): too few to fit -> NaN
    spec = FilterSpec(max_gap_frames=0)
    y = lowpass(x, 100.0, spec)
    assert np.isnan(y[10:14]).all() and np.isfinite(y[:10]).all() and np.isfinite(y[14:]).all()
    np.testing.assert_array_equal(valid_mask(x, spec), np.isfinite(y))
    assert np.isnan(lowpass(np.full(5, np.nan), 100.0)).all()
    assert lowpass(np.zeros((0, 3)), 100.0).shape == (0, 3)


# --- shapes --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("method", METHODS)
def test_multicolumn_equals_per_column(method: Method) -> None:
    fs = 120.0
    rng = np.random.default_rng(5)
    x = np.cumsum(rng.normal(size=(400, 4, 3)), axis=0) * 1e-3
    x[50:55, 1, :] = np.nan  # one marker with a short gap
    x[200:260, 2, 0] = np.nan  # one channel with a long gap
    spec = FilterSpec(method=method, cutoff_hz=8.0)
    xs, d, dd = smooth_derivatives(x, fs, spec)
    assert xs.shape == d.shape == dd.shape == x.shape
    for i in range(4):
        for j in range(3):
            s1, d1, dd1 = smooth_derivatives(x[:, i, j], fs, spec)
            np.testing.assert_allclose(xs[:, i, j], s1, rtol=0, atol=1e-12)
            np.testing.assert_allclose(d[:, i, j], d1, rtol=0, atol=1e-9)
            np.testing.assert_allclose(dd[:, i, j], dd1, rtol=0, atol=1e-7)
    expected = np.ones(400, dtype=bool)
    expected[200:260] = False
    np.testing.assert_array_equal(valid_mask(x, spec), expected)


def test_six_column_signal_and_a_large_input() -> None:
    """Shapes and finiteness on a 6-channel plate-like signal and on 10,000 x 36 (the size whose
    speed bench/bench_filter.py measures; docs/performance.md has the figures, not this test)."""
    fs = 1000.0
    x = np.random.default_rng(2).normal(size=(3000, 6))
    assert lowpass(x, fs).shape == (3000, 6)
    big = np.random.default_rng(0).normal(size=(10_000, 36))
    for out in smooth_derivatives(big, 100.0):
        assert out.shape == big.shape and np.isfinite(out).all()


# --- bad input -----------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"method": "gcvspl"}, "method"),
        ({"cutoff_hz": 0.0}, "cutoff_hz"),
        ({"cutoff_hz": -6.0}, "cutoff_hz"),
        ({"cutoff_hz": float("nan")}, "cutoff_hz"),
        ({"cutoff_hz": float("inf")}, "cutoff_hz"),
        ({"cutoff_hz": "6"}, "cutoff_hz"),
        ({"butterworth_order": 0}, "butterworth_order"),
        ({"butterworth_order": 2.5}, "butterworth_order"),
        ({"butterworth_order": True}, "butterworth_order"),
        ({"max_gap_frames": -1}, "max_gap_frames"),
        ({"max_gap_frames": 1.5}, "max_gap_frames"),
    ],
)
def test_bad_spec_raises(kwargs: dict, field: str) -> None:
    with pytest.raises(ParameterError) as e:
        FilterSpec(**kwargs)
    assert e.value.field == field


@pytest.mark.parametrize("method", ["spline", "butterworth"])
def test_cutoff_at_or_above_nyquist_raises(method: Method) -> None:
    x = np.zeros(100)
    for fs in (12.0, 10.0):
        with pytest.raises(ParameterError) as e:
            lowpass(x, fs, FilterSpec(method=method, cutoff_hz=6.0))
        assert e.value.field == "cutoff_hz"


def test_bad_rate_and_data_raise() -> None:
    for fs in (0.0, -100.0, float("nan"), float("inf")):
        with pytest.raises(ParameterError) as e:
            lowpass(np.zeros(10), fs)
        assert e.value.field == "rate_hz"
    with pytest.raises(ParameterError) as e:
        lowpass(np.array([0.0, np.inf, 1.0]), 100.0)
    assert e.value.field == "x"
    with pytest.raises(ParameterError) as e:
        lowpass(np.float64(1.0), 100.0)
    assert e.value.field == "x"
    with pytest.raises(ParameterError) as e:
        lowpass(np.zeros(10), 100.0, {"method": "spline"})  # type: ignore[arg-type]
    assert e.value.field == "spec"


def test_as_dict_provenance() -> None:
    d = FilterSpec(method="butterworth", cutoff_hz=10, butterworth_order=2).as_dict()
    assert d["method"] == "butterworth" and d["cutoff_hz"] == 10.0 and d["butterworth_order"] == 2
    assert d["max_gap_frames"] == 10 and d["cutoff_point"] == "H=0.5 (-6 dB)"
    assert FilterSpec().as_dict()["method"] == "spline"


@pytest.mark.parametrize("fs", [1000.0, 2000.0])
def test_spline_accurate_at_high_rate(fs: float) -> None:
    """At analog rates lam = p/T^5 ~ 1e8-1e10; the refined solve still gives the exact sampled response."""
    fc, f = 6.0, 3.0
    n = int(10 * fs)
    t = np.arange(n) / fs
    xs, d, _ = smooth_derivatives(0.4 + np.sin(2 * np.pi * f * t), fs, FilterSpec(cutoff_hz=fc))
    th, thc = 2 * np.pi * f / fs, 2 * np.pi * fc / fs

    def ratio(a: float) -> float:  # (2 sin(a/2))^6 / B5(a)
        return (2 * np.sin(a / 2)) ** 6 / ((66 + 52 * np.cos(a) + 2 * np.cos(2 * a)) / 120)

    h = 1 / (1 + ratio(th) / ratio(thc))
    mid = _interior(n)
    assert _amplitude(t[mid], xs[mid] - 0.4, f) == pytest.approx(h, rel=1e-9)
    assert _amplitude(t[mid], d[mid], f) == pytest.approx(h * 2 * np.pi * f, rel=1e-6)


def test_penalty_product_equals_assembled_gram() -> None:
    """G c from third differences (used to refine) equals the element-assembled penalty matrix."""
    L = 40
    c = np.random.default_rng(9).normal(size=(L + 4, 2))
    _, _, _, E = _stencils()
    G = np.zeros((L + 4, L + 4))
    for k in range(L - 1):
        G[k : k + 6, k : k + 6] += E
    np.testing.assert_allclose(_penalty_product(c), G @ c, rtol=0, atol=1e-13)
    assert np.abs(G @ (np.arange(L + 4.0) ** 2)).max() < 1e-10  # quadratics: the null space


# --- real data: BTS.c3d has 30 marker gaps of 1-8 frames ----------------------------------------------

C3D = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "c3d"


def _spans(finite: np.ndarray) -> np.ndarray:
    """True from each channel's first to its last finite sample."""
    out = np.zeros_like(finite)
    flat, fo = finite.reshape(finite.shape[0], -1), out.reshape(finite.shape[0], -1)
    for j in range(flat.shape[1]):
        idx = np.flatnonzero(flat[:, j])
        if idx.size:
            fo[idx[0] : idx[-1] + 1, j] = True
    return out


def test_real_marker_gaps_bts() -> None:
    trial = read_c3d(C3D / "BTS.c3d", plate_filter=FilterSpec(method="none"))
    pos, fs = trial.markers.positions, trial.markers.rate_hz
    finite = np.isfinite(pos)
    assert (_spans(finite) & ~finite).sum() > 100  # the file really has interior gaps
    xs, d, dd = smooth_derivatives(pos, fs)
    # every interior gap is <= 8 frames: all bridged, nothing outside a marker's span invented
    np.testing.assert_array_equal(np.isfinite(xs), _spans(finite))
    np.testing.assert_array_equal(np.isfinite(dd), _spans(finite))
    # bridged walking markers stay physical (a bad fill shows up as a jump)
    assert np.nanmax(np.linalg.norm(d, axis=-1)) < 10.0  # m/s
    assert np.nanmax(np.linalg.norm(dd, axis=-1)) < 200.0  # m/s^2
    # a stricter gap rule leaves the 5-, 6- and 8-frame gaps empty and flags those frames
    strict = FilterSpec(max_gap_frames=4)
    y = lowpass(pos, fs, strict)
    assert (_spans(finite) & ~np.isfinite(y)).sum() >= 5 + 5 + 6 + 8
    np.testing.assert_array_equal(valid_mask(pos, strict), np.isfinite(y).all(axis=(1, 2)))


def test_butterworth_drops_segments_shorter_than_its_padding() -> None:
    """A 4th-order Butterworth pads 15 samples per end: a 12-sample island would be all transient."""
    x = np.full(200, np.nan)
    x[10:22] = np.linspace(0.0, 1.0, 12)  # island, then a long gap
    x[60:190] = np.sin(np.linspace(0.0, 3.0, 130))
    bw = FilterSpec(method="butterworth")
    y = lowpass(x, 100.0, bw)
    assert np.isnan(y[10:22]).all() and np.isfinite(y[60:190]).all()
    assert not valid_mask(x, bw)[10:22].any() and valid_mask(x, bw)[60:190].all()
    assert np.isfinite(lowpass(x, 100.0, FilterSpec())[10:22]).all()  # the spline keeps it


def test_unit_weight_band_from_its_ends_equals_the_assembled_one() -> None:
    """The unit-weight band built from a short band's end and middle columns is the assembled one, bit
    for bit (the same sums in the same order), and so is its factor."""
    for fc_over_fs in (0.03, 0.06, 0.2):
        lam = _lam(fc_over_fs)
        for n in (17, 18, 40, 219, 1001):
            clear_caches()
            ab = _banded_factor(n, lam, np.packbits(np.ones(n, dtype=bool)).tobytes())
            np.testing.assert_array_equal(ab, cholesky_banded(_band(n, lam, np.ones(n)), check_finite=False))
