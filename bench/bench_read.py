"""Benchmark: bare ezc3d read vs gaitid's read_c3d (+ plate assignment + events), per shared file.

Usage: .venv/bin/python bench/bench_read.py [--repeat N] [--filter spline|butterworth|none]
Prints one row per file (median of N runs each, same process, interleaved: the bare read and
ours back to back, in alternating order) and the ratio.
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

from core.events import detect_events  # noqa: E402
from core.filtering import FilterSpec  # noqa: E402
from core.forceplates import assign_plates  # noqa: E402
from core.io.c3d import read_c3d  # noqa: E402

DATA = ROOT.parent / "shared" / "data" / "c3d"


def _bare(path: Path, spec: FilterSpec) -> None:
    ezc3d.c3d(str(path))


def _full(path: Path, spec: FilterSpec) -> None:
    trial = read_c3d(path, plate_filter=spec)
    assignment = assign_plates(trial) if trial.plates else None
    detect_events(trial, assignment)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--filter", default="spline", choices=["spline", "butterworth", "none"])
    args = ap.parse_args()
    spec = FilterSpec(method=args.filter)
    files = sorted(DATA.glob("*.c3d"))
    print(f"filter: {args.filter}; median of {args.repeat} runs")
    print(f"{'file':<24}{'ezc3d ms':>10}{'gaitid ms':>11}{'ratio':>8}")
    tot_bare = tot_full = 0.0
    for path in files:
        _full(path, spec)  # warm-up (imports, caches)
        bare, full = [], []
        for i in range(args.repeat):
            # back to back, in alternating order (what ran just before changes a read's time)
            for out, run in ((bare, _bare), (full, _full)) if i % 2 == 0 else ((full, _full), (bare, _bare)):
                t0 = time.perf_counter()
                run(path, spec)
                out.append(time.perf_counter() - t0)
        b, f = statistics.median(bare) * 1e3, statistics.median(full) * 1e3
        tot_bare += b
        tot_full += f
        print(f"{path.name:<24}{b:>10.1f}{f:>11.1f}{f / b:>8.2f}")
    print(f"{'total':<24}{tot_bare:>10.1f}{tot_full:>11.1f}{tot_full / tot_bare:>8.2f}")


if __name__ == "__main__":
    main()
