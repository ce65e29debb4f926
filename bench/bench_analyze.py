"""Benchmark: `analyze` per shared file beside the bare ezc3d read of the same file, and a what-if
variant, in one run. Prints a table (medians of --repeat runs). Run: .venv/bin/python bench/bench_analyze.py
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import ezc3d  # noqa: E402

from core.analysis import analyze, run_variant  # noqa: E402
from core.errors import CoreError  # noqa: E402
from core.filtering import clear_caches  # noqa: E402
from core.io.c3d import read_c3d  # noqa: E402
from core.trial import Subject  # noqa: E402
from core.whatif import preset  # noqa: E402

DATA = ROOT.parent / "shared" / "data" / "c3d"
# Subjects for files that store none (MANIFEST: PlugInC3D 66.6 kg derived from PiG's GRF).
MASS = {"PlugInC3D.c3d": 66.6, "type-2a.c3d": 70.0, "type-4a.c3d": 70.0, "Qualisys.c3d": 70.0,
        "BTS.c3d": 70.0}


def median_time(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    print("| file | bare ezc3d read ms | read + analyze ms | ratio | variant (4 kg shank) ms |")
    print("|---|---|---|---|---|")
    for path in sorted(DATA.glob("*.c3d")):
        bare = median_time(lambda p=path: ezc3d.c3d(str(p)), args.repeat)
        subject = Subject(mass_kg=MASS[path.name]) if path.name in MASS else None
        try:
            result = analyze(read_c3d(path), subject=subject)
        except CoreError as exc:
            print(f"| {path.name} | {bare * 1e3:.1f} | refused: {exc.code} | | |")
            continue
        # cold: no spline factorisation cached from the previous run of the same file
        full = median_time(lambda p=path, s=subject: (clear_caches(), analyze(read_c3d(p), subject=s)),
                           args.repeat)
        params = preset("added_4kg_left_shank")
        variant = median_time(lambda r=result, pr=params: run_variant(r, pr), args.repeat)
        print(f"| {path.name} | {bare * 1e3:.1f} | {full * 1e3:.1f} | {full / bare:.2f} | "
              f"{variant * 1e3:.1f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
