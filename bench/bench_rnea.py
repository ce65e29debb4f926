"""RNEA throughput: frames/s of one ``rnea`` call on the full tree (root + both legs, 24 dofs).

Usage: ``.venv/bin/python bench/bench_rnea.py [--repeats 9] [--appendix]``. Prints the median
over the repeats (after one warm-up) at 1,200 and 120,000 frames, with ground reactions on both
feet, as tree-frames/s (one frame = the root and both legs) and leg-frames/s (= 2 x tree-frames/s:
every call computes both legs; the root's J1..J6 are in the time too, so this is what one leg
gets, conservatively). There is no single-leg model to time on its own. First it prints what the
1,200-frame figure is made of on this machine: numpy's SIMD features, one call at 9 frames (the
fixed cost per call) and np.cos + np.sin of the triples' 21 angles at 1,200 frames.
``--appendix`` also times ``core.rnea_appendix`` (the per-dof recursion), interleaved with
``rnea``, and prints the ratio.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from collections.abc import Callable

import numpy as np

from core.model import ChainData, build_model
from core.rnea import rnea
from core.rnea_appendix import rnea_appendix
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


def bench(n_frames: int, repeats: int, funcs: list[Callable]) -> list[tuple[float, float]]:
    """Per function: median wall-clock and median process-CPU seconds of one call at n_frames
    (the functions interleaved, each with its own workspace)."""
    model = _model()
    rng = np.random.default_rng(0)
    t = np.arange(n_frames) / 120.0
    w = rng.uniform(2, 9, 24)
    q = 0.3 * np.sin(w * t[:, None])
    qd = 0.3 * w * np.cos(w * t[:, None])
    qdd = -0.3 * w**2 * np.sin(w * t[:, None])
    f_ext = {f"{s}_foot": (rng.normal(0, 50, (n_frames, 3)) + [0, 0, 350], rng.normal(0, 20, (n_frames, 3)))
             for s in ("left", "right")}
    datas = [ChainData(model, n_frames) for _ in funcs]
    for f, data in zip(funcs, datas, strict=True):
        f(model, data, q, qd, qdd, f_ext)  # warm-up
    wall: list[list[float]] = [[] for _ in funcs]
    cpu: list[list[float]] = [[] for _ in funcs]
    for _ in range(repeats):
        for i, (f, data) in enumerate(zip(funcs, datas, strict=True)):
            t0, c0 = time.perf_counter(), time.process_time()
            f(model, data, q, qd, qdd, f_ext)
            wall[i].append(time.perf_counter() - t0)
            cpu[i].append(time.process_time() - c0)
    return [(float(np.median(a)), float(np.median(b))) for a, b in zip(wall, cpu, strict=True)]


def _simd() -> str:
    """numpy's enabled CPU features that decide its float64 kernels (private API: "?" if absent)."""
    try:
        from numpy._core._multiarray_umath import __cpu_features__ as features
    except ImportError:
        return "?"
    wanted = ("AVX2", "FMA3", "AVX512F", "AVX512_SKX", "AVX512_ICL")
    return " ".join(f for f in wanted if features.get(f)) or "none of " + ", ".join(wanted)


def _median_time(fn: Callable[[], object], repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--appendix", action="store_true", help="also time core.rnea_appendix (interleaved)")
    args = ap.parse_args()
    cpu_name = platform.processor() or platform.machine()
    print(f"machine: {cpu_name}, {os.cpu_count()} CPUs, numpy {np.__version__}, SIMD: {_simd()}")
    print(f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"one call = root + both legs (24 dofs); median of {args.repeats} runs; "
          "tree = frames/s, leg = 2 x frames/s (both legs per call)")
    funcs: list[tuple[str, Callable]] = [("rnea", rnea)]
    if args.appendix:
        funcs.append(("appendix", rnea_appendix))
    # What the 1,200-frame figure is made of, on this machine: the cost of a call on 9 frames (the
    # per-call fixed cost: numpy's per-call overhead) and np.cos + np.sin of the triples' 21 angles
    # at 1,200 frames (scalar libm unless numpy has vectorised float64 kernels here, e.g. AVX-512).
    fixed = bench(9, args.repeats, [rnea])[0][0]
    angles = np.random.default_rng(1).uniform(-1.0, 1.0, (21, 1_200))
    out = np.empty_like(angles)
    trig = _median_time(lambda: (np.cos(angles, out=out), np.sin(angles, out=out)), args.repeats)
    print(f"    rnea       9 frames: wall {fixed * 1e3:7.2f} ms (fixed cost per call); np.cos + np.sin of "
          f"21 x 1,200 angles {trig * 1e3:.2f} ms")
    for n in (1_200, 120_000):
        results = bench(n, args.repeats, [f for _, f in funcs])
        for (name, _), (wall, cpu) in zip(funcs, results, strict=True):
            print(f"{name:>8} {n:>7} frames: wall {wall * 1e3:7.2f} ms = {n / wall / 1e6:5.3f} M tree"
                  f"-frames/s = {2 * n / wall / 1e6:5.3f} M leg-frames/s;  CPU {cpu * 1e3:7.2f} ms ="
                  f" {n / cpu / 1e6:5.3f} M tree = {2 * n / cpu / 1e6:5.3f} M leg")
        if args.appendix:
            print(f"{'':>8} {n:>7} frames: appendix / rnea wall time = {results[1][0] / results[0][0]:.2f}")
    print(f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
