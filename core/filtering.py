"""Low-pass smoothing and differentiation of sampled signals.

Three methods, chosen by :class:`FilterSpec`:

``"spline"`` (default)
    Quintic natural smoothing spline with Woltring's GCVSPL behaviour (half-order m = 3, the
    penalty on the 3rd derivative). It minimises, per channel, over a segment of samples t_i,

        sum_i w_i (y_i - s(t_i))^2 + p * integral (s'''(t))^2 dt,    w_i = 1 (0 for a bridged NaN)

    and its 1st/2nd derivatives are the spline's own (analytic). Woltring (1986): for equally
    spaced, unit-weight data with sampling interval T the smoother's transfer function is

        H(omega) = 1 / (1 + (omega/omega0)^(2m)),   omega0 = (p*T)^(-1/(2m)),   m = 3,

    so omega0 is the point where H = 0.5 (-6 dB), and -3 dB (H = 1/sqrt(2)) lies at
    omega0 * (sqrt(2) - 1)^(1/6) = 0.863 omega0. **cutoff_hz names the H = 0.5 (-6 dB) point.**
    Woltring's relation is the continuous-time limit; for sampled data the exact response is
    H(theta) = 1 / (1 + lam * (2 sin(theta/2))^6 / B5(theta)), theta = omega*T, lam = p / T^5,
    B5 the sampled quintic B-spline symbol. p is chosen from this exact form so that H = 0.5
    exactly at the cutoff for any rate; it equals Woltring's p = 1 / (T (2 pi f_c)^6) to a
    relative 1e-7 at f_c/f_s = 0.06 (6 Hz at 100 Hz), 2.5e-6 at 0.1, 2.7e-4 at 0.2
    (see :func:`spline_p`). Polynomials of degree <= 2 (the penalty's null space) pass unchanged.

``"butterworth"``
    Zero-lag Butterworth: ``scipy.signal.butter(butterworth_order, cutoff_hz)`` run forward and
    backward (``sosfiltfilt``). The double pass squares the magnitude: |H| = 1 / (1 + (w/w_c)^(2n))
    with w the pre-warped frequency, i.e. effective order 2n, H = 0.5 (-6 dB) at cutoff_hz — the same
    point the spline's cutoff names — and -3 dB at cutoff_hz * (sqrt(2) - 1)^(1/(2n)) (0.896 cutoff for
    n = 4). Derivatives: the interpolating natural quintic spline through the filtered samples.

``"none"``
    The data unchanged; derivatives from the interpolating natural quintic spline through them
    (consistent with x by construction; exact for degree <= 2, for higher degrees the natural end
    conditions cost accuracy only within a few samples of the ends).

Gaps (all methods): x is cut into segments at leading/trailing NaN and at interior NaN runs longer
than ``max_gap_frames``; each segment is processed on its own, so no output depends on data across a
long gap. Interior runs of <= max_gap_frames NaN are bridged by the spline (zero weight; for
"butterworth" the smoothing spline at the same cutoff fills them before filtering; for "none" the
interpolating spline). Samples in long gaps, outside the first/last valid sample, in segments with
fewer than 3 valid samples and (Butterworth) in segments no longer than the filter's edge padding stay
NaN. :func:`valid_mask` gives the frames with a value in every channel.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from functools import lru_cache
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import BSpline, make_interp_spline
from scipy.linalg import LinAlgError
from scipy.linalg.lapack import dpbtrf, dpbtrs
from scipy.signal import butter, sosfiltfilt

from core.errors import ParameterError

Method = Literal["spline", "butterworth", "none"]
FloatArray = NDArray[np.float64]
ArrayLike = Any  # numpy array-like: lists and arrays both accepted

_METHODS = ("spline", "butterworth", "none")
_M = 3  # half-order: quintic spline (degree 2m-1), penalty on the m-th derivative
# quadratic uniform B-spline Gram over one knot interval (exact rationals)
_E2 = np.array([[6, 13, 1], [13, 54, 13], [1, 13, 6]], dtype=np.float64) / 120
_REFINE_LAM = 1e4  # lam = p/T^5 above which the solve is refined (cutoff below ~3.4 % of the rate)
_MIN_VALID = _M  # fewest valid samples a segment needs (the penalty's null space has dimension m)
# Above this many coefficients the three collocations run one after the other: stacked, their
# temporaries leave the cache (2-3x slower measured at 30,000); below, per-call overhead dominates.
_STACKED_MAX = 20_000


@dataclass(frozen=True)
class FilterSpec:
    """How to smooth: method, cutoff (Hz, the H = 0.5 / -6 dB point), Butterworth order, gap rule.

    ``butterworth_order`` is the order of the designed filter (each pass); ``max_gap_frames`` is the
    longest interior NaN run (samples) that is bridged.
    """

    method: Method = "spline"
    cutoff_hz: float = 6.0
    butterworth_order: int = 4
    max_gap_frames: int = 10

    def __post_init__(self) -> None:
        if self.method not in _METHODS:
            raise ParameterError("method", f"must be one of {', '.join(_METHODS)}, got {self.method!r}")
        c = self.cutoff_hz
        if (
            isinstance(c, bool)
            or not isinstance(c, int | float | np.integer | np.floating)
            or not np.isfinite(c)
            or c <= 0
        ):
            raise ParameterError("cutoff_hz", f"must be a finite frequency > 0 Hz, got {c!r}")
        o = self.butterworth_order
        if isinstance(o, bool) or not isinstance(o, int | np.integer) or not 1 <= o <= 10:
            raise ParameterError("butterworth_order", f"must be an integer from 1 to 10, got {o!r}")
        g = self.max_gap_frames
        if isinstance(g, bool) or not isinstance(g, int | np.integer) or g < 0:
            raise ParameterError("max_gap_frames", f"must be an integer >= 0, got {g!r}")

    def as_dict(self) -> dict[str, Any]:
        """Provenance record: the spec's fields plus the conventions needed to reproduce the result."""
        d: dict[str, Any] = asdict(self)
        d["cutoff_hz"] = float(self.cutoff_hz)
        d["butterworth_order"] = int(self.butterworth_order)
        d["max_gap_frames"] = int(self.max_gap_frames)
        d["cutoff_point"] = "H=0.5 (-6 dB)"
        d["derivatives"] = {
            "spline": "analytic, quintic smoothing spline (m=3)",
            "butterworth": "interpolating natural quintic spline of the filtered samples",
            "none": "interpolating natural quintic spline of the samples",
        }[self.method]
        return d


def spline_p(cutoff_hz: float, rate_hz: float) -> float:
    """Smoothing parameter p (s^5) of the quintic spline whose sampled response is 0.5 at ``cutoff_hz``.

    Woltring's continuous-time value is ``1 / (T * (2 pi cutoff_hz)^6)``, T = 1/rate_hz.
    """
    _check_rate(rate_hz, cutoff_hz)
    T = 1.0 / rate_hz
    return _lam(cutoff_hz / rate_hz) * T**5


def lowpass(x: ArrayLike, rate_hz: float, spec: FilterSpec | None = None) -> FloatArray:
    """Low-pass ``x`` along axis 0.

    x: ``(n, ...)`` any unit (e.g. ``(n_frames, n_markers, 3) m``), sampled at ``rate_hz`` (Hz).
    Returns the same shape and unit; NaN as described in the module docstring.
    """
    return _run(x, rate_hz, spec or FilterSpec(), derivatives=False)[0]


def smooth_derivatives(
    x: ArrayLike, rate_hz: float, spec: FilterSpec | None = None
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Smoothed ``x`` and its 1st and 2nd time derivatives.

    x: ``(n, ...)`` unit u, sampled at ``rate_hz`` (Hz). Returns ``(x_s, xd, xdd)``, each ``(n, ...)``,
    in u, u/s and u/s^2; NaN wherever x_s is NaN.
    """
    x_s, xd, xdd = _run(x, rate_hz, spec or FilterSpec(), derivatives=True)
    assert xd is not None and xdd is not None
    return x_s, xd, xdd


def valid_mask(x: ArrayLike, spec: FilterSpec | None = None) -> NDArray[np.bool_]:
    """``(n,)`` bool: True where every channel of ``x`` (``(n, ...)``) is measured or bridgeable.

    False on frames in a gap longer than ``max_gap_frames``, before the first / after the last valid
    sample, or in a segment too short to filter (< 3 valid samples; Butterworth: not longer than its
    edge padding) — exactly the frames where :func:`lowpass` returns NaN in some channel.
    """
    spec = spec or FilterSpec()
    if not isinstance(spec, FilterSpec):
        raise ParameterError("spec", f"must be a FilterSpec, got {type(spec).__name__}")
    a = _as_array(x)
    n = a.shape[0]
    finite = np.isfinite(a.reshape(n, math.prod(a.shape[1:])))
    out = np.ones(n, dtype=bool)
    for pattern in _unique_patterns(finite):
        covered = np.zeros(n, dtype=bool)
        for lo, hi in _segments(pattern, spec):
            covered[lo:hi] = True
        out &= covered
    return out


# --- internals -----------------------------------------------------------------------------------------


def _as_array(x: ArrayLike) -> FloatArray:
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ParameterError("x", f"must be a numeric array: {e}") from None
    if a.ndim == 0:
        raise ParameterError("x", "must have at least one axis (samples along axis 0)")
    if np.isinf(a).any():
        raise ParameterError("x", "contains infinite values (use NaN for missing samples)")
    return a


def _check_rate(rate_hz: float, cutoff_hz: float) -> None:
    if isinstance(rate_hz, bool) or not isinstance(rate_hz, int | float | np.floating | np.integer):
        raise ParameterError("rate_hz", f"must be a number, got {rate_hz!r}")
    if not np.isfinite(rate_hz) or rate_hz <= 0:
        raise ParameterError("rate_hz", f"must be a finite rate > 0 Hz, got {rate_hz!r}")
    if cutoff_hz >= rate_hz / 2:
        raise ParameterError(
            "cutoff_hz", f"{cutoff_hz} Hz is not below the Nyquist frequency {rate_hz / 2} Hz"
        )


def _segments(finite: NDArray[np.bool_], spec: FilterSpec) -> list[tuple[int, int]]:
    """[lo, hi) index ranges that start and end on a valid sample, cut at NaN runs > max_gap_frames.

    Kept only with >= 3 valid samples and, for the Butterworth, more samples than its edge padding
    (shorter pieces would be all transient).
    """
    min_len = _butterworth_padlen(spec.butterworth_order) + 1 if spec.method == "butterworth" else 0
    n = finite.shape[0]
    if n >= max(min_len, _MIN_VALID) and finite.all():
        return [(0, n)]
    idx = np.flatnonzero(finite)
    if idx.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(idx) - 1 > spec.max_gap_frames)
    starts = np.concatenate((idx[:1], idx[breaks + 1]))
    stops = np.concatenate((idx[breaks], idx[-1:])) + 1
    out = []
    for lo, hi in zip(starts.tolist(), stops.tolist(), strict=True):
        if hi - lo >= min_len and np.count_nonzero(finite[lo:hi]) >= _MIN_VALID:
            out.append((lo, hi))
    return out


def _butterworth_padlen(order: int) -> int:
    """sosfiltfilt's default odd-extension length for a lowpass of this order."""
    return 3 * (2 * ((order + 1) // 2) + 1)


def _unique_patterns(finite: NDArray[np.bool_]) -> list[NDArray[np.bool_]]:
    return [finite[:, cols[0]] for cols in _group_columns(finite).values()]


def _group_columns(finite: NDArray[np.bool_]) -> dict[bytes, list[int]]:
    """Columns sharing one NaN pattern share one factorisation."""
    if finite.all():
        return {b"": list(range(finite.shape[1]))}
    groups: dict[bytes, list[int]] = {}
    packed = np.packbits(np.ascontiguousarray(finite.T), axis=1)  # (k, ceil(n / 8)), one row per column
    m = packed.shape[1]
    rows = packed.tobytes()  # column j's pattern: rows[j * m : (j + 1) * m]
    for j in range(finite.shape[1]):
        groups.setdefault(rows[j * m : (j + 1) * m], []).append(j)
    return groups


def _run(
    x: ArrayLike, rate_hz: float, spec: FilterSpec, *, derivatives: bool
) -> tuple[FloatArray, FloatArray | None, FloatArray | None]:
    if not isinstance(spec, FilterSpec):
        raise ParameterError("spec", f"must be a FilterSpec, got {type(spec).__name__}")
    a = _as_array(x)
    _check_rate(rate_hz, spec.cutoff_hz if spec.method != "none" else 0.0)
    shape = a.shape
    n = shape[0]
    y = a.reshape(n, math.prod(shape[1:]))
    finite = np.isfinite(y)
    T = 1.0 / float(rate_hz)
    groups = list(_group_columns(finite).values())
    pieces = []
    for cols in groups:
        pattern = finite[:, cols[0]]
        sel: slice | list[int] = slice(None) if len(cols) == y.shape[1] else cols  # views when possible
        for lo, hi in _segments(pattern, spec):
            pieces.append((lo, hi, sel, _process(y[lo:hi, sel], pattern[lo:hi], T, spec, derivatives)))
    if len(pieces) == 1 and pieces[0][:2] == (0, n) and pieces[0][2] == slice(None):
        out = pieces[0][3]  # one NaN pattern, one segment over every sample: the results as they are
    else:
        out = [np.full(y.shape, np.nan) for _ in range(3 if derivatives else 1)]
        for lo, hi, sel, res in pieces:
            for o, r in zip(out, res, strict=True):
                o[lo:hi, sel] = r
    full = [o.reshape(shape) for o in out]
    if derivatives:
        return full[0], full[1], full[2]
    return full[0], None, None


def _process(
    y: FloatArray, w: NDArray[np.bool_], T: float, spec: FilterSpec, derivatives: bool
) -> list[FloatArray]:
    """One segment (L, k) with validity w (L,): returns [x_s] or [x_s, xd, xdd]."""
    if spec.method == "spline":
        return _smoothing_spline(y, w, T, spec.cutoff_hz * T, derivatives)
    if spec.method == "none":
        t = np.arange(y.shape[0], dtype=np.float64) * T
        if w.all():
            xs = y.copy()
        else:
            q, r = _detrend(y, w, T)
            xs = make_interp_spline(t[w], r[w], k=5, bc_type=_natural_bc(y.shape[1]), axis=0)(t) + q[0]
            xs[w] = y[w]
        return _interp_derivatives(xs, t) if derivatives else [xs]
    # butterworth
    if w.all():
        filled = y
    else:
        filled = _smoothing_spline(y, w, T, spec.cutoff_hz * T, False)[0]
        filled[w] = y[w]
    xs = _butterworth(filled, spec.cutoff_hz * T, spec.butterworth_order)
    if not derivatives:
        return [xs]
    return _interp_derivatives(xs, np.arange(y.shape[0], dtype=np.float64) * T)


def _interp_derivatives(xs: FloatArray, t: FloatArray) -> list[FloatArray]:
    q, r = _detrend(xs, np.ones(xs.shape[0], dtype=bool), t[1] - t[0] if t.size > 1 else 1.0)
    s = make_interp_spline(t, r, k=5, bc_type=_natural_bc(r.shape[1]), axis=0)
    return [xs, s(t, 1) + q[1], s(t, 2) + q[2]]


def _natural_bc(k: int) -> tuple[list[tuple[int, FloatArray]], list[tuple[int, FloatArray]]]:
    z = np.zeros(k)
    return [(3, z), (4, z)], [(3, z), (4, z)]


def _detrend(y: FloatArray, w: NDArray[np.bool_], T: float) -> tuple[list[FloatArray], FloatArray]:
    """Least-squares quadratic q through the valid samples, and y - q.

    Both splines reproduce quadratics exactly (the smoothing penalty's null space), so
    S(y) = q + S(y - q); working on the residual keeps the solve and the 2nd-derivative stencil
    (which divides by T^2) from losing digits to a large offset or trend.
    Returns ([q, q', q''], y - q with NaN where w is False); q and q' are (L, k), q'' (constant) is
    (k,), which broadcasts against them.
    """
    L = y.shape[0]
    h = max((L - 1) / 2.0, 1.0)
    if w.all():
        V, fit = _quadratic_basis(L)
        # einsum, not BLAS matmul: these skinny products are tiny, and threaded BLAS contends on small hosts
        coef = np.einsum("il,lk->ik", fit, y)  # (3, k)
    else:
        V = _quadratic_basis(L)[0]
        Vw = V[w]
        rhs = np.einsum("li,lk->ik", Vw, y[w])
        coef = np.linalg.solve(np.einsum("li,lj->ij", Vw, Vw), rhs)  # u in [-1, 1]: well conditioned
    q = np.einsum("li,ik->lk", V, coef)
    qd = np.multiply(2.0 * coef[2], V[:, 1:2])
    qd += coef[1]
    qd /= h * T  # (coef[1] + 2 coef[2] u) / (h T), in place
    qdd = 2.0 * coef[2] / (h * T) ** 2
    return [q, qd, qdd], y - q


@lru_cache(maxsize=16)
def _quadratic_basis(L: int) -> tuple[FloatArray, FloatArray]:
    """V (L, 3) = [1, u, u^2] on u = (i - (L-1)/2) / h in [-1, 1], and its least-squares operator
    (V^T V)^-1 V^T (3, L); both read-only (shared by the cache)."""
    h = max((L - 1) / 2.0, 1.0)
    u = (np.arange(L, dtype=np.float64) - (L - 1) / 2.0) / h
    V = np.empty((L, 3))
    V[:, 0], V[:, 1] = 1.0, u
    np.multiply(u, u, out=V[:, 2])
    # u is symmetric about 0, so the odd moments vanish and the normal equations split into
    # c1 = sum(u y) / S2 and a 2x2 system for (c0, c2): the inverse in closed form.
    s2, s4 = float(V[:, 2].sum()), float((V[:, 2] * V[:, 2]).sum())
    det = L * s4 - s2 * s2
    fit = np.empty((3, L))
    if L >= 3:
        np.multiply(V[:, 2], -s2 / det, out=fit[0])
        fit[0] += s4 / det
        np.divide(u, s2, out=fit[1])
        np.multiply(V[:, 2], L / det, out=fit[2])
        fit[2] -= s2 / det
    else:  # fewer samples than coefficients: the least-squares solution of least norm
        fit[:] = np.linalg.pinv(V)
    V.setflags(write=False)
    fit.setflags(write=False)
    return V, fit


def _butterworth(y: FloatArray, fc_over_fs: float, order: int) -> FloatArray:
    sos = butter(order, 2.0 * fc_over_fs, btype="low", output="sos")
    return np.asarray(sosfiltfilt(sos, y, axis=0, padlen=_butterworth_padlen(order)), dtype=np.float64)


# --- quintic smoothing spline --------------------------------------------------------------------------
#
# s(u) = sum_i c_i B_i(u) in sample units u = t/T, uniform knots at every sample (also those in bridged
# gaps) plus five on each side: L + 4 B-splines cover [0, L-1]. The normal equations
# (B^T W B + lam G) c = B^T W y, G_ij = integral_0^{L-1} B_i''' B_j''' du, lam = p / T^5, form a banded
# SPD system (half-bandwidth 5) that is positive definite when >= 3 samples have weight. Because the
# minimiser over all functions is a natural spline with knots at the samples, and that spline lies in
# this space, the finite problem gives it exactly (natural end conditions come out by themselves).


def _lam(theta_c_cycles: float) -> float:
    """lam = p/T^5 such that the sampled response is 0.5 at theta_c = 2 pi f_c T."""
    th = 2.0 * np.pi * theta_c_cycles
    b5 = (66.0 + 52.0 * np.cos(th) + 2.0 * np.cos(2.0 * th)) / 120.0
    return float(b5 / (2.0 * np.sin(th / 2.0)) ** 6)


@lru_cache(maxsize=1)
def _stencils() -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Values, 1st, 2nd derivatives of the 5 B-splines non-zero at a knot; the 6x6 element Gram."""
    b = BSpline.basis_element(np.arange(7.0), extrapolate=False)  # support [0, 6], centre 3
    pts = np.arange(1.0, 6.0)[::-1]  # B_{k+a}(k) = b(k - (k+a) + 5) = b(5 - a), a = 0..4
    v0, v1, v2 = (np.asarray(b(pts, nu), dtype=np.float64) for nu in (0, 1, 2))
    # element Gram over one knot interval [0, 1]: B_{a}, a = 0..5, i.e. b(u + 5 - a); 3rd derivative is
    # quadratic, so a 3-point Gauss rule integrates the product exactly
    g, gw = np.polynomial.legendre.leggauss(3)
    u = 0.5 * (g + 1.0)
    d3 = np.stack([np.asarray(b(u + 5.0 - a, 3), dtype=np.float64) for a in range(6)])  # (6, 3)
    E = (d3 * (0.5 * gw)) @ d3.T
    return v0, v1, v2, E


def _smoothing_spline(
    y: FloatArray, w: NDArray[np.bool_], T: float, fc_over_fs: float, derivatives: bool
) -> list[FloatArray]:
    q, c = _fit_spline(y, w, T, fc_over_fs)
    if not derivatives or c.size > _STACKED_MAX:
        v0, v1, v2, _ = _stencils()
        out = []
        for k, v in enumerate((v0, v1 / T, v2 / T**2) if derivatives else (v0,)):
            s = _collocate(c, v)
            s += q[k]  # = q[k] + s, in place (fewer large temporaries)
            out.append(s)
        return out
    # small: value and both derivatives in one pass over the taps (_collocate's sums, in its order)
    L = c.shape[0] - 4
    stencils = _value_derivative_stencils(T)  # (3, 5)
    both = np.multiply(stencils[:, 0, None, None], c[None, 0:L])
    tmp = np.empty_like(both)
    for a in range(1, 5):
        both += np.multiply(stencils[:, a, None, None], c[None, a : a + L], out=tmp)
    for k in range(3):
        both[k] += q[k]
    return [both[0], both[1], both[2]]


@lru_cache(maxsize=8)
def _value_derivative_stencils(T: float) -> FloatArray:
    """(3, 5): the value, 1st and 2nd derivative stencils at sampling interval T (s); read-only."""
    v0, v1, v2, _ = _stencils()
    out = np.stack([v0, v1 / T, v2 / T**2])
    out.setflags(write=False)
    return out


def _fit_spline(
    y: FloatArray, w: NDArray[np.bool_], T: float, fc_over_fs: float, *, detrend: bool = True
) -> tuple[list[FloatArray], FloatArray]:
    """Quadratic trend [q, q', q''] and B-spline coefficients c (L + 4, k) on knots arange(-5, L + 5)."""
    v0, _, _, _ = _stencils()
    lam = _lam(fc_over_fs)
    all_valid = bool(w.all())
    if detrend:
        q, r = _detrend(y, w, T)
    else:  # only for tests of the raw solve
        q, r = [np.zeros_like(y)] * 3, y
    yw = r if all_valid else np.where(w[:, None], r, 0.0)
    rhs = _collocate_t(yw, v0)
    factor = _banded_factor(y.shape[0], lam, np.packbits(w).tobytes())
    c = _solve(factor, rhs)
    if lam > _REFINE_LAM:
        # lam*G has entries ~lam while the solution lives near G's null space: rounding in the factor
        # costs ~lam*eps relative. Refine with residuals whose penalty part keeps its digits (see
        # _penalty_product); each step gains the factor's lam*eps again.
        wf = w.astype(np.float64)[:, None]
        for _ in range(1 if lam < 1e9 else 2):  # error after k steps ~ (lam * 1e-15)^(k+1)
            bc = _collocate(c, v0) if all_valid else wf * _collocate(c, v0)  # W B c (W = 1: B c)
            res = rhs - _collocate_t(bc, v0) - lam * _penalty_product(c)
            c = c + _solve(factor, res)
    return q, c


def _solve(factor: FloatArray, rhs: FloatArray) -> FloatArray:
    """Solve U^T U c = rhs, U the upper banded Cholesky factor (LAPACK dpbtrs, what
    ``scipy.linalg.cho_solve_banded`` calls, without its argument checks); rhs (m, k) is not modified."""
    c, info = dpbtrs(factor, rhs, lower=0)
    if info != 0:
        raise LinAlgError(f"dpbtrs: illegal value in argument {-info}")
    return np.asarray(c, dtype=np.float64)


def _collocate(c: FloatArray, v: FloatArray) -> FloatArray:
    """B c: the spline (or, with a derivative stencil, its derivative) at the L samples, (L, k),
    from the L + 4 coefficients c (L + 4, k); row k is sum_a v[a] c[k + a] (5-tap stencil v)."""
    L = c.shape[0] - 4
    out = v[0] * c[0:L]
    tmp = np.empty_like(out)
    for a in range(1, 5):
        out += np.multiply(v[a], c[a : a + L], out=tmp)
    return out


def _collocate_t(y: FloatArray, v: FloatArray) -> FloatArray:
    """B^T y, (L + 4, k), for samples y (L, k): the transpose of :func:`_collocate`."""
    L = y.shape[0]
    out = np.zeros((L + 4, *y.shape[1:]))
    tmp = np.empty_like(y)
    for a in range(4, -1, -1):
        out[a : a + L] += np.multiply(v[a], y, out=tmp)
    return out


def _penalty_product(c: FloatArray) -> FloatArray:
    """G @ c, G = D3^T M2 D3 (D3: third differences, M2: quadratic B-spline Gram).

    For smooth c the third differences are tiny next to c. Formed as three successive differences of
    neighbours (nearly equal, so each subtraction is exact by Sterbenz' lemma) they keep full
    relative accuracy, unlike c3 - 3 c2 + 3 c1 - c0 or a product with the assembled G.
    """
    z = np.diff(c, n=3, axis=0)  # (L + 1, k): B-spline coefficients of the (quadratic) 3rd derivative
    nz = z.shape[0]
    n_int = nz - 2  # knot intervals [k, k+1], k = 0..L-2
    m = np.zeros_like(z)
    tmp = np.empty_like(z[:n_int])
    for j in range(3):
        for i in range(3):
            m[j : j + n_int] += np.multiply(_E2[j, i], z[i : i + n_int], out=tmp)
    # D3^T m = -(third differences of m zero-padded by 3 on both ends), successive again
    return -np.diff(np.pad(m, ((3, 3), (0, 0))), n=3, axis=0)


@lru_cache(maxsize=32)
def _banded_factor(L: int, lam: float, w_bits: bytes) -> FloatArray:
    """Cholesky factor (upper banded) of B^T W B + lam G; cached: every column, every call of one
    analysis with the same length, weights and cutoff shares it. Read-only."""
    w = np.unpackbits(np.frombuffer(w_bits, dtype=np.uint8), count=L).astype(np.float64)
    if L >= _EDGE + 7 and w.all():
        # unit weights: the band is constant away from the ends; its columns are those of a short one
        start, middle, end = _unit_band(lam)
        ab = np.empty((6, L + 4), order="F")  # LAPACK's layout: no copy on the way in
        ab[:, :_EDGE], ab[:, _EDGE : L + 4 - _EDGE], ab[:, L + 4 - _EDGE :] = start, middle[:, None], end
    else:
        ab = _band(L, lam, w)
    # LAPACK dpbtrf, what ``scipy.linalg.cholesky_banded`` calls, without its argument checks and
    # batching wrapper; ab is ours, so it is factored in place
    factor, info = dpbtrf(ab, lower=0, overwrite_ab=1)
    if info > 0:
        raise LinAlgError(f"{info}-th leading minor not positive definite")
    if info < 0:
        raise LinAlgError(f"dpbtrf: illegal value in argument {-info}")
    factor = np.asarray(factor, dtype=np.float64)
    factor.setflags(write=False)
    return factor


_EDGE = 10  # columns at either end of the band that see the end of the data (5 coefficients + 5 taps)


def _band(L: int, lam: float, w: FloatArray) -> FloatArray:
    """B^T W B + lam G (L + 4 coefficients) in upper banded storage: ab[5 + i - j, j] = Q[i, j], i <= j."""
    v0, _, _, E = _stencils()
    ab = np.zeros((6, L + 4), order="F")
    for a in range(6):
        for b_ in range(a, 6):
            ab[5 - (b_ - a), b_ : b_ + L - 1] += lam * E[a, b_]
    for a in range(5):
        for b_ in range(a, 5):
            ab[5 - (b_ - a), b_ : b_ + L] += v0[a] * v0[b_] * w
    return ab


@lru_cache(maxsize=8)
def _unit_band(lam: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The unit-weight band's first and last _EDGE columns and its constant middle column, taken from
    the shortest band that has one (the same sums in the same order as in any longer band)."""
    L = _EDGE + 7
    ab = _band(L, lam, np.ones(L))
    return ab[:, :_EDGE].copy(), ab[:, _EDGE].copy(), ab[:, L + 4 - _EDGE :].copy()


def clear_caches() -> None:
    """Forget cached spline factorisations (benchmarks measure cold runs with it)."""
    _banded_factor.cache_clear()
    _unit_band.cache_clear()
    _quadratic_basis.cache_clear()
