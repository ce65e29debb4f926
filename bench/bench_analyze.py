"""Benchmark: `analyze` per shared file beside the bare ezc3d read of the same file, and a what-if
variant, in one run. Prints a table (medians of --repeat runs, interleaved: every repeat times the
bare read, read_c3d, analyze of the trial read before, read + analyze, plate assignment + events).
Every analysis is cold: the spline caches are cleared first, so no run reuses a previous one's
factorisation. Run: .venv/bin/python bench/bench_analyze.py [--repeat N]

Columns: bare = ezc3d.c3d(path); read = core.io.read_c3d; analyze = analyze(trial) on a trial read
before; read + analyze = both, as the worker runs them; plates + events = assign_plates and
detect_events (inside analyze; the lead's part), so analyze minus that column is what follows the
read in core.analysis; ratios are to the bare read of the same repeat's medians.
"""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import ezc3d  # noqa: E402

from core.analysis import analyze, run_variant  # noqa: E402
from core.errors import CoreError  # noqa: E402
from core.events import detect_events  # noqa: E402
from core.filtering import clear_caches  # noqa: E402
from core.forceplates import assign_plates  # noqa: E402
from core.io.c3d import read_c3d  # noqa: E402
from core.trial import Subject  # noqa: E402
from core.whatif import preset  # noqa: E402

DATA = ROOT.parent / "shared" / "data" / "c3d"
# Subjects for files that store none (MANIFEST: PlugInC3D 66.6 kg derived from PiG's GRF).
MASS = {"PlugInC3D.c3d": 66.6, "type-2a.c3d": 70.0, "type-4a.c3d": 70.0, "Qualisys.c3d": 70.0,
        "BTS.c3d": 70.0}
# Knee/ankle widths as a clinician enters them for files with none stored and no medial markers
# (as tests/app/test_pipeline.py does); without them these files are refused.
_W = {"knee_width_left_m": 0.10, "knee_width_right_m": 0.10, "ankle_width_left_m": 0.07,
      "ankle_width_right_m": 0.07}
WIDTHS = {"type-2a.c3d": _W, "type-4a.c3d": _W}


def _timed(fn: Callable[[], object]) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def _clear_every_cache() -> None:
    """clear_caches() plus every functools cache in core (label look-ups, filter taps, grids): the
    first trial a fresh worker process sees."""
    import core

    clear_caches()
    for info in pkgutil.walk_packages(core.__path__, "core."):
        module = importlib.import_module(info.name)
        for obj in vars(module).values():
            if callable(getattr(obj, "cache_clear", None)) and getattr(obj, "__module__", "") == info.name:
                obj.cache_clear()


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--every-cache", action="store_true",
                    help="clear every functools cache in core before each analysis, not only the spline's")
    args = ap.parse_args()
    cold_start = _clear_every_cache if args.every_cache else clear_caches
    print("load average (1, 5, 15 min) at start: " + ", ".join(f"{x:.2f}" for x in os.getloadavg()))
    cold = "every cache in core cleared" if args.every_cache else "clear_caches()"
    print(f"medians of {args.repeat} interleaved runs, cold ({cold} before every analysis); "
          "bare read and read + analyze back to back in alternating order")
    print("| file | bare ezc3d read ms | read_c3d ms | analyze ms | read + analyze ms | ratio | "
          "plates + events ms | analyze / bare | variant (4 kg shank) ms |")
    print("|---|---|---|---|---|---|---|---|---|")
    for path in sorted(DATA.glob("*.c3d")):
        subject = (
            Subject(mass_kg=MASS[path.name], **WIDTHS.get(path.name, {})) if path.name in MASS else None
        )
        trial = read_c3d(path)
        try:
            result = analyze(trial, subject=subject)
        except CoreError as exc:
            bare = statistics.median(_timed(lambda p=path: ezc3d.c3d(str(p))) for _ in range(args.repeat))
            print(f"| {path.name} | {bare * 1e3:.1f} | refused: {exc.code} | | | | | | |")
            continue
        params = preset("added_4kg_left_shank")
        cols: dict[str, list[float]] = {k: [] for k in ("bare", "read", "an", "full", "pe", "var")}
        pair: dict[str, Callable[[], object]] = {
            "bare": lambda p=path: ezc3d.c3d(str(p)),
            "full": lambda p=path, s=subject: analyze(read_c3d(p), subject=s),
        }
        for i in range(args.repeat):
            # the ratio's two terms back to back, in alternating order (what ran just before a read
            # changes its time by up to ~15 % on this machine: caches, allocator)
            for key in ("bare", "full") if i % 2 == 0 else ("full", "bare"):
                cold_start()
                cols[key].append(_timed(pair[key]))
            cols["read"].append(_timed(lambda p=path: read_c3d(p)))
            cold_start()
            cols["an"].append(_timed(lambda t=trial, s=subject: analyze(t, subject=s)))
            cols["pe"].append(_timed(lambda t=trial: detect_events(t, assign_plates(t))))
            cols["var"].append(_timed(lambda r=result, pr=params: run_variant(r, pr)))
        m = {k: statistics.median(v) * 1e3 for k, v in cols.items()}
        print(f"| {path.name} | {m['bare']:.1f} | {m['read']:.1f} | {m['an']:.1f} | {m['full']:.1f} | "
              f"{m['full'] / m['bare']:.2f} | {m['pe']:.1f} | {m['an'] / m['bare']:.2f} | {m['var']:.1f} |")
    print("load average (1, 5, 15 min) at end: " + ", ".join(f"{x:.2f}" for x in os.getloadavg()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
