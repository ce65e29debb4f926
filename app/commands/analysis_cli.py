"""`gaitid analyze` and `gaitid demo`: the core pipeline from the command line (docs/cli.md)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from core.errors import CoreError, ParameterError

PLATE_SIDES = ("left", "right", "unusable")


def parse_plates(text: str) -> dict[int, str]:
    """"1=right,2=left,3=unusable" -> {1: "right", 2: "left", 3: "unusable"}."""
    out: dict[int, str] = {}
    for item in filter(None, (s.strip() for s in text.split(","))):
        key, sep, value = item.partition("=")
        if not sep or not key.strip().isdigit() or value.strip() not in PLATE_SIDES:
            raise ParameterError("plates", f"expected e.g. '1=right,2=left,3=unusable', got {item!r}")
        out[int(key)] = value.strip()
    return out


def _load_json(path: str | None, field: str) -> dict[str, Any] | None:
    if not path:
        return None
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ParameterError(field, f"cannot read JSON from {path}: {exc}") from None
    if not isinstance(data, dict):
        raise ParameterError(field, "must be a JSON object")
    return data


def _analyze(args: argparse.Namespace) -> int:
    from core.analysis import AnalysisOptions, analyze, result_to_json
    from core.filtering import FilterSpec
    from core.io.c3d import read_c3d
    from core.trial import Subject

    try:
        spec = FilterSpec(method=args.filter, cutoff_hz=args.cutoff)
        options = AnalysisOptions(
            frames=args.frames,
            filter=spec,
            params=_load_json(args.params, "params"),
            plates=parse_plates(args.plates) if args.plates else None,
            label_map=_load_json(args.labels, "labels"),
        )
        trial = read_c3d(Path(args.trial), plate_filter=spec)
        static = read_c3d(Path(args.static)) if args.static else None
        subject = Subject(mass_kg=args.mass, height_m=args.height)
        result = analyze(trial, subject=subject, static=static, options=options)
    except CoreError as exc:
        print(f"gaitid analyze: {exc.code}: {exc.message}", file=sys.stderr)
        return 2
    doc = result_to_json(result)
    Path(args.out).write_text(json.dumps(doc, allow_nan=False))
    if args.csv:
        write_csv(doc, Path(args.csv))
    n_cycles = {s: doc["sides"][s]["cycle_mean"]["n_cycles"] for s in doc["sides"]}
    print(f"wrote {args.out}: {len(doc['time_s'])} frames, cycles {n_cycles}")
    return 0


def write_csv(doc: dict[str, Any], folder: Path) -> None:
    """result.csv (both sides, per frame) and the OpenSim angles/moments, as the service exports them."""
    from core.io.export import opensim_angles_mot, opensim_moments_sto, result_csv

    folder.mkdir(parents=True, exist_ok=True)
    (folder / "result.csv").write_text(result_csv(doc))
    (folder / "angles.mot").write_text(opensim_angles_mot(doc))
    (folder / "moments.sto").write_text(opensim_moments_sto(doc))


def _demo(args: argparse.Namespace) -> int:
    from core.demo import make_demo_c3d_bytes

    Path(args.out).write_bytes(make_demo_c3d_bytes())
    print(f"wrote {args.out}: synthetic walking trial (70 kg, 1.75 m, two plates)")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add the analysis subcommands to the `gaitid` parser."""
    a = sub.add_parser("analyze", help="analyse one C3D trial and write RESULT.json")
    a.add_argument("trial", help="walking trial (.c3d)")
    a.add_argument("--static", help="static standing trial of the same subject (.c3d)")
    a.add_argument("--mass", type=float, help="body mass, kg (overrides the file)")
    a.add_argument("--height", type=float, help="height, m (overrides the file)")
    a.add_argument("--frames", choices=("auto", "file", "markers"), default="auto")
    a.add_argument("--filter", choices=("spline", "butterworth", "none"), default="spline")
    a.add_argument("--cutoff", type=float, default=6.0, help="low-pass cutoff, Hz (default 6)")
    a.add_argument("--params", help="segment parameters, P.json")
    a.add_argument("--labels", help="marker label mapping, JSON {lab name: gaitid name}")
    a.add_argument("--plates", help="plate assignment, e.g. 1=right,2=left,3=unusable")
    a.add_argument("--out", required=True, help="RESULT.json")
    a.add_argument("--csv", help="also write left.csv and right.csv into this folder")
    a.set_defaults(func=_analyze)

    d = sub.add_parser("demo", help="write the synthetic demo trial (known moments) as C3D")
    d.add_argument("--out", required=True)
    d.set_defaults(func=_demo)
