"""RNEA throughput: frames/s of one ``rnea`` call on the full tree (root + both legs, 24 dofs).

Usage: ``.venv/bin/python bench/bench_rnea.py [--repeats 7]``. Prints the median over the
repeats (after one warm-up) at 1,200 and 120,000 frames, with ground reactions on both feet.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from core.model import ChainData, build_model
from core.rnea import rnea
from core.segments import SegmentInertia


def _model():
    def seg(mass, com, diag):
        return SegmentInertia(mass, np.array(com, float), np.diag(diag), 0.4)

    inertias = {"upper_body": seg(48.0, (0.0, 0.0, 0.3), (2.0, 1.8, 0.6))}
    for side in ("left", "right"):
        inertias[f"{side}_thigh"] = seg(7.0, (0.0, 0.0, -0.18), (0.11, 0.12, 0.025))
        inertias[f"{side}_shank"] = seg(3.3, (0.0, 0.0, -0.17), (0.045, 0.046, 0.005))
        inertias[f"{side}_foot"] = seg(1.0, (0.07, 0.0, -0.03), (0.001, 0.004, 0.0042))
    offsets = {"left_hip": [0.0, 0.09, -0.07], "right_hip": [0.0, -0.09, -0.07]}
    for side in ("left", "right"):
        offsets[f"{side}_knee"] = [0.0, 0.0, -0.42]
        offsets[f"{side}_ankle"] = [0.0, 0.0, -0.40]
    return build_model(inertias, offsets)


def bench(n_frames: int, repeats: int) -> tuple[float, float]:
    """Median wall-clock and median process-CPU seconds of one call at n_frames."""
    model = _model()
    rng = np.random.default_rng(0)
    t = np.arange(n_frames) / 120.0
    w = rng.uniform(2, 9, 24)
    q = 0.3 * np.sin(w * t[:, None])
    qd = 0.3 * w * np.cos(w * t[:, None])
    qdd = -0.3 * w**2 * np.sin(w * t[:, None])
    f_ext = {f"{s}_foot": (rng.normal(0, 50, (n_frames, 3)) + [0, 0, 350], rng.normal(0, 20, (n_frames, 3)))
             for s in ("left", "right")}
    data = ChainData(model, n_frames)
    rnea(model, data, q, qd, qdd, f_ext)  # warm-up
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        rnea(model, data, q, qd, qdd, f_ext)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return float(np.median(wall)), float(np.median(cpu))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    cpu = platform.processor() or platform.machine()
    print(f"machine: {cpu}, {os.cpu_count()} CPUs, numpy {np.__version__}")
    print(f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print("frames/s of one call = both legs + root (24 dofs); median of", args.repeats, "runs")
    for n in (1_200, 120_000):
        wall, cpu = bench(n, args.repeats)
        print(f"{n:>8} frames: wall {wall * 1e3:8.2f} ms = {n / wall:>10,.0f} frames/s;"
              f"  CPU {cpu * 1e3:8.2f} ms = {n / cpu:>10,.0f} frames/s")


if __name__ == "__main__":
    main()
