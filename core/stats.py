"""Comparing two conditions along the gait cycle: mean ± SD, difference, SPM{t} clusters.

Curves are (n_cycles, 101): 0..100 % of the cycle, one variable/side/plane, any unit (the
difference has the same unit). Statistical parametric mapping (Pataky 2012) with spm1d:
``spm1d.stats.ttest2`` (two independent samples, unequal variances) or ``ttest_paired``, then
``.inference(alpha, two_tailed=True)``: random field theory gives the critical t* for the whole
curve at family-wise alpha; every stretch where |t| > t* is a supra-threshold cluster with its
own p. Assumptions and what they mean for cycles of one subject: docs/statistics.md.

Importing spm1d imports matplotlib.pyplot but resolves no backend and starts no GUI (checked
with and without DISPLAY); nothing here plots, so no MPLBACKEND setting is needed. spm1d is
imported on first use (it costs ~1 s).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from core.errors import ParameterError

MIN_CYCLES = 2  # spm1d needs a variance in each group (ttest2) or of the differences (paired)
MIN_POINTS = 11
FEW_CYCLES = 5  # below this per condition a note says the test has little power


@dataclass(frozen=True)
class Cluster:
    """A supra-threshold stretch of SPM{t}: start/end in % of the cycle (interpolated to the
    threshold crossing), p its cluster-level probability, sign +1 where a > b, -1 where a < b."""

    start_pct: float
    end_pct: float
    p: float
    sign: int

    def as_dict(self) -> dict[str, Any]:
        return {"start_pct": self.start_pct, "end_pct": self.end_pct, "p": self.p, "sign": self.sign}


@dataclass(frozen=True)
class Comparison:
    """Condition a vs condition b.

    test: "ttest2" | "ttest_paired", or None with ``reason`` saying why no test was done.
    n_a, n_b: cycles used; dropped_a, dropped_b: cycles left out for missing points.
    mean_*, sd_* (101,) in the curves' unit, point by point over the cycles used (SD NaN with
    fewer than 2); difference = mean_a - mean_b (paired: the mean of the differences, the same).
    tested_pct: (start, end) % of the stretch tested. t (101,) SPM{t} (NaN outside the tested
    stretch), threshold t*, fwhm_pct the estimated smoothness in % of the cycle; None without a
    test. clusters: empty when no stretch of the cycle differs at alpha. notes: caveats to show
    with the result (few cycles, an implausible smoothness estimate).
    """

    test: str | None
    reason: str | None
    alpha: float
    paired: bool
    n_a: int
    n_b: int
    dropped_a: int
    dropped_b: int
    mean_a: np.ndarray
    sd_a: np.ndarray
    mean_b: np.ndarray
    sd_b: np.ndarray
    difference: np.ndarray
    tested_pct: tuple[float, float] | None
    t: np.ndarray | None
    threshold: float | None
    fwhm_pct: float | None
    clusters: tuple[Cluster, ...]
    notes: tuple[str, ...] = ()

    @property
    def significant(self) -> bool | None:
        """True if any cluster, False if none, None when no test was done."""
        return None if self.test is None else bool(self.clusters)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready (NaN -> None)."""

        def arr(a: np.ndarray | None) -> list[float | None] | None:
            return None if a is None else [float(v) if math.isfinite(v) else None for v in a]

        return {
            "test": self.test,
            "reason": self.reason,
            "alpha": self.alpha,
            "paired": self.paired,
            "n_a": self.n_a,
            "n_b": self.n_b,
            "dropped_a": self.dropped_a,
            "dropped_b": self.dropped_b,
            "mean_a": arr(self.mean_a),
            "sd_a": arr(self.sd_a),
            "mean_b": arr(self.mean_b),
            "sd_b": arr(self.sd_b),
            "difference": arr(self.difference),
            "tested_pct": None if self.tested_pct is None else list(self.tested_pct),
            "t": arr(self.t),
            "threshold": _finite(self.threshold),
            "fwhm_pct": _finite(self.fwhm_pct),
            "clusters": [c.as_dict() for c in self.clusters],
            "notes": list(self.notes),
        }


def _finite(v: float | None) -> float | None:
    return v if v is not None and math.isfinite(v) else None


def _curves(y: object, what: str) -> np.ndarray:
    try:
        arr = np.asarray(y, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(what, "curves must be numbers of equal length") from exc
    if arr.ndim == 1 and arr.size == 0:
        arr = arr.reshape(0, 101)
    if arr.ndim != 2 or arr.shape[1] < MIN_POINTS:
        raise ParameterError(what, f"expected (n_cycles, 101) curves, got shape {arr.shape}")
    return arr


def _mean_sd(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Point by point over the cycles with a value there: mean (n >= 1), sample SD (n >= 2)."""
    ok = np.isfinite(y)
    n = ok.sum(axis=0)
    filled = np.where(ok, y, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(n >= 1, filled.sum(axis=0) / n, np.nan)
        dev = np.where(ok, y - mean, 0.0)
        sd = np.where(n >= 2, np.sqrt((dev**2).sum(axis=0) / (n - 1)), np.nan)
    return mean, sd


def _longest_run(mask: np.ndarray) -> tuple[int, int] | None:
    """[i0, i1] inclusive of the longest stretch of True, or None."""
    best: tuple[int, int] | None = None
    i = 0
    while i < mask.size:
        if mask[i]:
            j = i
            while j + 1 < mask.size and mask[j + 1]:
                j += 1
            if best is None or j - i > best[1] - best[0]:
                best = (i, j)
            i = j + 1
        else:
            i += 1
    return best


def compare_conditions(
    a: np.ndarray,
    b: np.ndarray,
    *,
    paired: bool = False,
    alpha: float = 0.05,
    max_missing_pct: float = 10.0,
) -> Comparison:
    """Where along the cycle do conditions a and b differ? SPM{t}, two-tailed, at ``alpha``.

    a: (n_a, 101), b: (n_b, 101) curves, same unit, NaN = missing. paired=True pairs row i of a
    with row i of b (n_a == n_b required; e.g. one mean curve per subject and condition), else a
    two-sample test with unequal variances. Missing points: a cycle missing more than
    ``max_missing_pct`` % of its points is left out (paired: the pair); the test runs on the
    longest stretch of the cycle where every remaining curve has a value (``tested_pct``; e.g.
    0..98 % when the closing foot strike's moment is invalid). Fewer than 2 cycles per
    condition, no variance or a tested stretch under 10 % give ``test=None`` and a reason.
    """
    if not (isinstance(alpha, int | float) and 0.0 < alpha < 0.5):
        raise ParameterError("alpha", "must be between 0 and 0.5")
    if not (isinstance(max_missing_pct, int | float) and 0.0 <= max_missing_pct <= 100.0):
        raise ParameterError("max_missing_pct", "must be between 0 and 100")
    ya, yb = _curves(a, "a"), _curves(b, "b")
    if ya.shape[1] != yb.shape[1]:
        raise ParameterError("b", f"a has {ya.shape[1]} points per curve, b {yb.shape[1]}")
    if paired and ya.shape[0] != yb.shape[0]:
        raise ParameterError("paired", f"paired curves must be as many in a as in b ({len(ya)}, {len(yb)})")
    q = ya.shape[1]
    to_pct = 100.0 / (q - 1)
    limit = max_missing_pct / 100.0 * q
    ok_a, ok_b = (~np.isfinite(ya)).sum(axis=1) <= limit, (~np.isfinite(yb)).sum(axis=1) <= limit
    if paired:
        ok_a = ok_b = ok_a & ok_b
    ya, yb = ya[ok_a], yb[ok_b]
    dropped_a, dropped_b = int((~ok_a).sum()), int((~ok_b).sum())
    mean_a, sd_a = _mean_sd(ya)
    mean_b, sd_b = _mean_sd(yb)
    test = "ttest_paired" if paired else "ttest2"
    run = _longest_run(np.isfinite(ya).all(axis=0) & np.isfinite(yb).all(axis=0))

    def result(
        reason: str | None,
        t: np.ndarray | None = None,
        threshold: float | None = None,
        fwhm: float | None = None,
        clusters: tuple[Cluster, ...] = (),
        notes: tuple[str, ...] = (),
    ) -> Comparison:
        return Comparison(
            test=None if reason else test,
            reason=reason,
            alpha=float(alpha),
            paired=paired,
            n_a=len(ya),
            n_b=len(yb),
            dropped_a=dropped_a,
            dropped_b=dropped_b,
            mean_a=mean_a,
            sd_a=sd_a,
            mean_b=mean_b,
            sd_b=sd_b,
            difference=mean_a - mean_b,
            tested_pct=None if reason or run is None else (run[0] * to_pct, run[1] * to_pct),
            t=t,
            threshold=threshold,
            fwhm_pct=fwhm,
            clusters=clusters,
            notes=notes,
        )

    if len(ya) < MIN_CYCLES or len(yb) < MIN_CYCLES:
        unit = "pairs" if paired else "cycles per condition"
        return result(
            f"too few cycles for a test: {len(ya)} in a, {len(yb)} in b (cycles missing more than "
            f"{max_missing_pct:g} % of their points left out; at least {MIN_CYCLES} {unit} needed)"
        )
    if run is None or run[1] - run[0] + 1 < MIN_POINTS:
        return result(f"too little of the cycle has a value in every curve (fewer than {MIN_POINTS} points)")
    i0, i1 = run
    sa, sb = ya[:, i0 : i1 + 1], yb[:, i0 : i1 + 1]
    spread = (
        (sa - sb).std(axis=0)
        if paired
        else np.vstack([sa - sa.mean(axis=0), sb - sb.mean(axis=0)]).std(axis=0)
    )
    flat = int((spread == 0).sum())
    if flat:
        what = "the paired differences" if paired else "the curves"
        return result(f"no variance to test: {what} do not vary at {flat} of {sa.shape[1]} points")

    import spm1d  # heavy (matplotlib): only when a test is run

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            spm = spm1d.stats.ttest_paired(sa, sb) if paired else spm1d.stats.ttest2(sa, sb, equal_var=False)
            spmi = spm.inference(alpha, two_tailed=True)
        except (spm1d.stats._datachecks.SPM1DError, np.linalg.LinAlgError, ValueError) as exc:
            return result(f"spm1d could not run the test: {str(exc).strip()[:200]}")
    clusters = tuple(
        Cluster(
            start_pct=(i0 + float(c.endpoints[0])) * to_pct,
            end_pct=(i0 + float(c.endpoints[1])) * to_pct,
            p=float(c.P),
            sign=int(c.csign),
        )
        for c in spmi.clusters
    )
    t = np.full(q, np.nan)
    t[i0 : i1 + 1] = np.asarray(spm.z, dtype=float)
    fwhm = float(spm.fwhm) * to_pct
    notes = []
    if min(len(sa), len(sb)) < FEW_CYCLES:
        notes.append(
            f"few cycles ({len(sa)} and {len(sb)}): the test has little power; no cluster is not "
            "evidence of no difference"
        )
    if not math.isfinite(fwhm) or fwhm > (i1 - i0) * to_pct:
        notes.append(
            f"the smoothness estimate (FWHM {fwhm:.3g} %) exceeds the tested stretch: too few or too "
            "similar cycles to estimate it; the threshold is unreliable"
        )
    return result(None, t=t, threshold=float(spmi.zstar), fwhm=fwhm, clusters=clusters, notes=tuple(notes))


def compare_sides(left: np.ndarray, right: np.ndarray, *, alpha: float = 0.05) -> Comparison:
    """Left vs right within one session: ``compare_conditions(left, right)``, two-sample (the
    two sides' cycles are not pairs). a = left, so a cluster with sign +1 means left > right."""
    return compare_conditions(left, right, paired=False, alpha=alpha)


def symmetry_index(
    left: np.ndarray, right: np.ndarray, *, min_denominator_fraction: float = 0.05
) -> np.ndarray:
    """Robinson's symmetry index point by point, %: SI = 100 · (L - R) / |(L + R) / 2|.

    left, right: (101,) mean curves of one variable and plane, same unit. 0 = symmetric,
    positive = left larger. Where |(L + R) / 2| is below ``min_denominator_fraction`` of the
    larger of the two curves' ranges (peak to peak) the ratio is meaningless (the variable is
    crossing zero) and the SI is NaN; NaN where either curve is missing.
    (Robinson, Herzog & Nigg 1987, J Manipulative Physiol Ther 10:172-176, with L and R swapped
    in the numerator so that a left-sided effect is positive.)
    """
    lc, rc = np.asarray(left, dtype=float), np.asarray(right, dtype=float)
    if lc.shape != rc.shape or lc.ndim != 1:
        raise ParameterError("right", f"left and right must be equal 1-D curves, got {lc.shape}, {rc.shape}")
    if not (math.isfinite(min_denominator_fraction) and min_denominator_fraction >= 0):
        raise ParameterError("min_denominator_fraction", "must be >= 0")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        scale = max(float(np.nanmax(lc) - np.nanmin(lc)), float(np.nanmax(rc) - np.nanmin(rc)))
    half = np.abs(0.5 * (lc + rc))
    small = ~(half > min_denominator_fraction * scale) | ~(half > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        si = 100.0 * (lc - rc) / half
    return np.where(small | ~np.isfinite(si), np.nan, si)
