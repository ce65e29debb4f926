"""Gait cycles: foot strike to the next foot strike of the same foot, resampled to 0..100 %.

Times are capture times in s (``core.trial.Markers.time_s``); a cycle's grid has ``n_points``
(101) samples at 0, 1, ..., 100 % of [t_strike, t_next_strike].
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from functools import lru_cache
from typing import Literal, NamedTuple

import numpy as np
from scipy.interpolate import CubicSpline

from core.errors import ParameterError
from core.trial import Event

SOURCE_PRIORITY = {"file": 0, "plate": 1, "kinematics": 2}


class Cycle(NamedTuple):
    """One gait cycle of one side: (start_s, end_s, foot_off_s | None); s."""

    start_s: float
    end_s: float
    foot_off_s: float | None

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s

    @property
    def foot_off_pct(self) -> float | None:
        """Foot off as % of the cycle (stance = 0..foot_off_pct), None when not seen."""
        if self.foot_off_s is None:
            return None
        return 100.0 * (self.foot_off_s - self.start_s) / self.duration_s


def _dedupe(times: list[tuple[float, int]], tol_s: float) -> list[float]:
    """Events of one kind closer than tol_s are one event: keep the best source's time."""
    out: list[tuple[float, int]] = []
    for t, prio in sorted(times):
        if out and t - out[-1][0] < tol_s:
            if prio < out[-1][1]:
                out[-1] = (t, prio)
            continue
        out.append((t, prio))
    return [t for t, _ in out]


def split_cycles(
    events: Iterable[Event],
    side: str,
    *,
    source: str | None = None,
    merge_tol_s: float = 0.1,
    max_duration_s: float | None = None,
) -> list[Cycle]:
    """The side's cycles in time order: consecutive foot strikes, with the first foot off between.

    events: core.trial.Event (any order; other sides ignored). source: use only events of that
    source ("file", "plate", "kinematics"); otherwise events of one kind closer than
    merge_tol_s s (the same event seen by several sources) count once, the file's time first,
    then the plate's, then the kinematic one. max_duration_s: drop longer cycles (a strike missed).
    """
    if side not in ("left", "right"):
        raise ParameterError("side", f"must be 'left' or 'right', got {side!r}")
    if merge_tol_s < 0:
        raise ParameterError("merge_tol_s", "must be >= 0 s")
    strikes: list[tuple[float, int]] = []
    offs: list[tuple[float, int]] = []
    for e in events:
        if e.side != side or (source is not None and e.source != source):
            continue
        if not math.isfinite(e.time_s):
            continue
        item = (float(e.time_s), SOURCE_PRIORITY.get(e.source, 9))
        (strikes if e.kind == "foot_strike" else offs).append(item)
    fs = _dedupe(strikes, merge_tol_s)
    fo = _dedupe(offs, merge_tol_s)
    cycles = []
    for t0, t1 in zip(fs[:-1], fs[1:], strict=True):
        if max_duration_s is not None and t1 - t0 > max_duration_s:
            continue
        inside = [t for t in fo if t0 < t < t1]
        cycles.append(Cycle(t0, t1, inside[0] if inside else None))
    return cycles


@lru_cache(maxsize=8)
def _unit_grid(n_points: int) -> np.ndarray:
    """np.linspace(0, 1, n_points), read-only (built once per size)."""
    g = np.linspace(0.0, 1.0, n_points)
    g.setflags(write=False)
    return g


def cycle_grid(t0: float, t1: float, n_points: int = 101) -> np.ndarray:
    """(n_points,) s: the times of 0..100 % of [t0, t1]."""
    return t0 + (t1 - t0) * _unit_grid(n_points)


def resample_cycle(
    t: np.ndarray,
    y: np.ndarray,
    t0: float,
    t1: float,
    n_points: int = 101,
    *,
    method: Literal["linear", "cubic"] = "linear",
) -> np.ndarray:
    """A signal on the 0..100 % grid of [t0, t1].

    t (n,) s increasing; y (n, ...) any unit. Returns (n_points, ...). linear: piecewise linear
    between samples; cubic: a not-a-knot cubic spline through the finite samples. NaN-aware: a
    grid point is NaN when a sample bracketing it is NaN (a gap in the cycle stays a gap), or
    when it lies outside [t[0], t[-1]].
    """
    t, y = _check_signal(t, y, n_points)
    _check_cycle(t0, t1)
    grid = cycle_grid(t0, t1, n_points)
    flat = y.reshape(t.size, -1)
    lin, g, lo, hi = _linear(t, flat, grid)
    if method == "linear":
        out = lin
    elif method == "cubic":
        out = np.full_like(lin, np.nan)
        k0 = max(0, int(lo.min()) - 2)
        k1 = min(t.size, int(hi.max()) + 3)
        for col in range(flat.shape[1]):
            yy = flat[k0:k1, col]
            ok = np.isfinite(yy)
            if ok.sum() >= 4:
                out[:, col] = CubicSpline(t[k0:k1][ok], yy[ok])(g)
            elif ok.sum() >= 2:
                out[:, col] = np.interp(g, t[k0:k1][ok], yy[ok])
        out[np.isnan(lin)] = np.nan
    else:
        raise ParameterError("method", f"must be 'linear' or 'cubic', got {method!r}")
    out[(grid < t[0]) | (grid > t[-1])] = np.nan
    return out.reshape((n_points, *y.shape[1:]))


def resample_cycles(
    t: np.ndarray, y: np.ndarray, starts: np.ndarray, ends: np.ndarray, n_points: int = 101
) -> np.ndarray:
    """Several cycles at once, linear: ``resample_cycle(t, y, starts[i], ends[i])`` for every i.

    t (n,) s increasing; y (n, ...) any unit; starts, ends (n_cycles,) s. Returns
    (n_cycles, n_points, ...), the same values as the cycles one by one.
    """
    t, y = _check_signal(t, y, n_points)
    t0 = np.asarray(starts, dtype=float).reshape(-1)
    t1 = np.asarray(ends, dtype=float).reshape(-1)
    if t0.shape != t1.shape:
        raise ParameterError("ends", f"starts and ends differ in length: {t0.size} and {t1.size}")
    for a, b in zip(t0.tolist(), t1.tolist(), strict=True):
        _check_cycle(a, b)
    grid = (t0[:, None] + (t1 - t0)[:, None] * _unit_grid(n_points)).reshape(-1)  # cycle_grid's
    out = _linear(t, y.reshape(t.size, -1), grid)[0]
    out[(grid < t[0]) | (grid > t[-1])] = np.nan
    return out.reshape((t0.size, n_points, *y.shape[1:]))


def _check_signal(t: np.ndarray, y: np.ndarray, n_points: int) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.ndim != 1 or y.shape[:1] != t.shape or t.size < 2:
        raise ParameterError("t", f"t must be (n,) with n >= 2 and y (n, ...); got {t.shape} and {y.shape}")
    if n_points < 2:
        raise ParameterError("n_points", "must be >= 2")
    if (t[1:] <= t[:-1]).any():
        raise ParameterError("t", "sample times must increase")
    return t, y


def _check_cycle(t0: float, t1: float) -> None:
    if not (math.isfinite(t0) and math.isfinite(t1) and t1 > t0):
        raise ParameterError("t1", f"the cycle must end after it starts, got [{t0}, {t1}]")


def _linear(
    t: np.ndarray, flat: np.ndarray, grid: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Piecewise-linear values (m, k) of flat (n, k) at grid (m,) s clipped to [t[0], t[-1]], with
    the clipped grid and the bracketing sample indices (lo, hi)."""
    g = np.minimum(np.maximum(grid, t[0]), t[-1])  # np.clip's values, without its overhead
    hi = np.minimum(np.maximum(np.searchsorted(t, g, side="left"), 1), t.size - 1)
    lo = hi - 1
    w = ((g - t[lo]) / (t[hi] - t[lo]))[:, None]
    # (1 - w) y_lo + w y_hi in the gathered rows' own memory (the products commute bit for bit)
    lin, part = flat[lo], flat[hi]
    lin *= 1.0 - w
    part *= w
    # On a sample (w = 0 or 1) only that sample counts, so a NaN neighbour does not spread: there
    # the products are y_lo (w = 0) and y_hi (w = 1) themselves, kept before the sum.
    on_lo, on_hi = np.flatnonzero(w == 0.0), np.flatnonzero(w == 1.0)
    keep_lo, keep_hi = lin[on_lo], part[on_hi]
    lin += part
    lin[on_lo] = keep_lo
    lin[on_hi] = keep_hi
    return lin, g, lo, hi


def mean_sd(curves: np.ndarray, *, ddof: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Mean and SD over cycles, NaN-aware: curves (n_cycles, n_points, ...) -> two (n_points, ...).

    Per point, NaN cycles are left out; the mean is NaN with no finite value, the SD with fewer
    than ddof + 1 finite values (one cycle has no SD).
    """
    c = np.asarray(curves, dtype=float)
    if c.ndim < 2:
        raise ParameterError("curves", f"must be (n_cycles, n_points, ...), got shape {c.shape}")
    ok = np.isfinite(c)
    n = c.shape[0]
    if n and ok.all():  # every value finite: the same sums without the masks
        mean = c.sum(axis=0) / n
        var = ((c - mean) ** 2).sum(axis=0) / max(n - ddof, 1)
        return mean, np.sqrt(var) if n > ddof else np.full(mean.shape, np.nan)
    count = ok.sum(axis=0)
    total = np.where(ok, c, 0.0).sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(count > 0, total / np.maximum(count, 1), np.nan)
        dev = np.where(ok, c - mean, 0.0)
        var = (dev**2).sum(axis=0) / np.maximum(count - ddof, 1)
    sd = np.where(count > ddof, np.sqrt(var), np.nan)
    return mean, sd
