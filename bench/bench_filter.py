"""Benchmark: core.filtering's lowpass and smooth_derivatives on the shapes of docs/performance.md.

Usage: .venv/bin/python bench/bench_filter.py [--repeat N]
Prints min / median ms of N single calls per (shape, rate, method), default FilterSpec apart from
the method. The spline's factor cache is cleared before every call (cold, as one new trial).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from core.filtering import FilterSpec, Method, clear_caches, lowpass, smooth_derivatives  # noqa: E402

METHODS: tuple[Method, ...] = ("spline", "butterworth", "none")


def _cases() -> list[tuple[str, np.ndarray, float]]:
    rng = np.random.default_rng(0)
    t = np.arange(10000) / 100.0
    wide = np.sin(2 * np.pi * 1.1 * t)[:, None] + 0.01 * rng.normal(size=(10000, 36))
    markers = np.cumsum(rng.normal(size=(1000, 40, 3)), axis=0) * 1e-3
    markers[200:205, :5, :] = np.nan  # 5 markers with a 5-frame gap
    plate = 700 + 50 * rng.normal(size=(20000, 6))
    return [
        ("(10000, 36) @ 100 Hz", wide, 100.0),
        ("(1000, 40, 3) @ 100 Hz, 5 markers with a 5-frame gap", markers, 100.0),
        ("(20000, 6) @ 2000 Hz (one plate, 10 s)", plate, 2000.0),
        ("(10000, 36) @ 1000 Hz", wide, 1000.0),
    ]


def _time(fn: Callable[[], object], repeat: int) -> tuple[float, float]:
    times = []
    for _ in range(repeat):
        clear_caches()
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times) * 1e3, statistics.median(times) * 1e3


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=15)
    args = ap.parse_args()
    print(f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())}; min / median of {args.repeat} ms")
    print("| data | method | `lowpass` | `smooth_derivatives` |")
    print("|---|---|---|---|")
    for label, x, rate in _cases():
        for method in METHODS:
            spec = FilterSpec(method=method)
            lo = _time(partial(lowpass, x, rate, spec), args.repeat)
            de = _time(partial(smooth_derivatives, x, rate, spec), args.repeat)
            print(f"| {label} | {method} | {lo[0]:.0f} / {lo[1]:.0f} | {de[0]:.0f} / {de[1]:.0f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
