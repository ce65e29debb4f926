"""Validation report: writes docs/validation.md (run: .venv/bin/python bench/validate.py).

1. The synthetic demo: recovered moments against the exactly known ones.
2. Plug-in Gait files: our moments against the PiG moments stored in them, per side, joint and
   plane, stance and swing apart, with the file's own frames and with marker frames.
3. The paper's six findings, each checked on a real trial.
"""

from __future__ import annotations

import argparse
import platform
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from core.analysis import AnalysisOptions, Result, analyze, run_state, run_variant  # noqa: E402
from core.demo import exact_state, make_demo  # noqa: E402
from core.filtering import FilterSpec  # noqa: E402
from core.io.c3d import read_c3d  # noqa: E402
from core.io.c3d_write import demo_to_c3d_bytes  # noqa: E402
from core.trial import Subject  # noqa: E402
from core.whatif import preset  # noqa: E402

DATA = ROOT.parent / "shared" / "data" / "c3d"
JOINTS = ("hip", "knee", "ankle")
PLANES = ("sagittal", "frontal", "transverse")
# PlugInC3D.c3d stores no body mass; plate Fz / PiG GRF (N/kg) gives 66.6 kg (MANIFEST).
PIG_FILES = {"PiGKad_Motion.c3d": None, "PlugInC3D.c3d": 66.6}


def _machine() -> str:
    try:
        model = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
        name = next((ln.split(":", 1)[1].strip() for ln in model.splitlines() if "Model name" in ln), "?")
    except OSError:
        name = "?"
    import os

    return f"{name}, {os.cpu_count()} cores, Python {platform.python_version()}"


def stance_mask(result: Result, side: str) -> np.ndarray:
    force = result.ground_reaction[side].get("force_n")
    if force is None:
        return np.zeros(result.state.time_s.size, bool)
    return np.asarray(force)[:, 2] > 20.0


def agreement(ours: np.ndarray, ref: np.ndarray, sel: np.ndarray) -> tuple[float, float, int]:
    """Pearson r and RMSE over the frames where both are finite and ``sel``."""
    ok = sel & np.isfinite(ours) & np.isfinite(ref)
    n = int(ok.sum())
    if n < 5:
        return float("nan"), float("nan"), n
    a, b = ours[ok], ref[ok]
    r = float(np.corrcoef(a, b)[0, 1]) if np.std(a) > 0 and np.std(b) > 0 else float("nan")
    return r, float(np.sqrt(np.mean((a - b) ** 2))), n


def pig_table(name: str, mass: float | None, frames: str, filt: FilterSpec) -> list[dict]:
    trial = read_c3d(DATA / name, plate_filter=filt)
    subject = Subject(mass_kg=mass) if mass else None
    result = analyze(trial, subject=subject, options=AnalysisOptions(frames=frames, filter=filt))
    rows = []
    ref = result.reference
    if ref is None:
        return rows
    for side in ("left", "right"):
        stance = stance_mask(result, side)
        for joint in JOINTS:
            ours = result.sides[side].moments_nm_per_kg[joint]
            theirs = ref["sides"].get(side, {}).get("moments_nm_per_kg", {}).get(joint)
            if theirs is None:
                continue
            for k, plane in enumerate(PLANES):
                for phase, sel in (("stance", stance), ("swing", ~stance)):
                    r, rmse, n = agreement(ours[:, k], np.asarray(theirs)[:, k], sel)
                    rows.append(dict(file=name, frames=result.provenance["frames_source"], side=side,
                                     joint=joint, plane=plane, phase=phase, r=r, rmse=rmse, n=n))
    return rows


def demo_check() -> list[str]:
    demo = make_demo()
    trial = read_c3d(demo_to_c3d_bytes(demo), plate_filter=FilterSpec(method="none"))
    got = analyze(trial, options=AnalysisOptions(frames="file", filter=FilterSpec(method="none")))
    truth = run_state(exact_state(demo))
    lines = ["| side | joint | RMS error sagittal / frontal / transverse (N·m/kg) | peak |truth| |",
             "|---|---|---|---|"]
    for side in ("left", "right"):
        fz = demo.grf[side]["force"][:, 2]
        light = np.convolve(((fz > 0) & (fz < 40)).astype(float), np.ones(5), mode="same") > 0
        both = got.sides[side].moment_valid & truth.sides[side].moment_valid & ~light
        for joint in JOINTS:
            ref = truth.sides[side].moments_nm_per_kg[joint][both]
            e = got.sides[side].moments_nm_per_kg[joint][both] - ref
            rms = np.sqrt(np.mean(e**2, axis=0))
            peak = np.nanmax(np.abs(truth.sides[side].moments_nm_per_kg[joint][both]), axis=0)
            lines.append(f"| {side} | {joint} | {' / '.join(f'{v:.4f}' for v in rms)} | "
                         f"{' / '.join(f'{v:.2f}' for v in peak)} |")
    return lines


def findings(name: str = "PiGKad_Motion.c3d") -> list[str]:
    """The paper's findings as checks on a real trial (text lines with the figures)."""
    trial = read_c3d(DATA / name)
    base = analyze(trial)
    out = []

    def swing_stance(res: Result, side: str, joint: str) -> tuple[float, float]:
        stance = stance_mask(base, side)
        m = res.sides[side].moments_nm_per_kg[joint][:, 0]
        valid = res.sides[side].moment_valid
        sw = np.nanmax(np.abs(m[valid & ~stance])) if np.any(valid & ~stance) else float("nan")
        st = np.nanmax(np.abs(m[valid & stance])) if np.any(valid & stance) else float("nan")
        return float(sw), float(st)

    heavy = run_variant(base, preset("added_4kg_left_shank"))
    for joint in JOINTS:
        b_sw, b_st = swing_stance(base, "left", joint)
        h_sw, h_st = swing_stance(heavy, "left", joint)
        r_sw, _ = swing_stance(heavy, "right", joint)
        rb_sw, _ = swing_stance(base, "right", joint)
        out.append(f"- 4 kg on the left shank, left {joint}: peak |swing| {b_sw:.3f} -> {h_sw:.3f} "
                   f"N·m/kg, peak |stance| {b_st:.3f} -> {h_st:.3f}; right {joint} swing "
                   f"{rb_sw:.3f} -> {r_sw:.3f}")
    off = run_variant(base, preset("inertia_off"))
    d = max(np.nanmax(np.abs(off.sides[s].moments_nm_per_kg[j][:, 0]
                             - base.sides[s].moments_nm_per_kg[j][:, 0]))
            for s in ("left", "right") for j in JOINTS)
    out.append(f"- inertia off (point masses): largest sagittal change {d:.4f} N·m/kg")
    for scale in ("mass_x0", "mass_x1", "mass_x2"):
        res = run_variant(base, preset(scale))
        sw, st = swing_stance(res, "left", "knee")
        out.append(f"- {scale}: left knee peak |swing| {sw:.4f}, peak |stance| {st:.3f} N·m/kg")
    for com in ("com_proximal", "com_distal"):
        res = run_variant(base, preset(com))
        sw, _ = swing_stance(res, "left", "hip")
        out.append(f"- {com}: left hip peak |swing| {sw:.3f} N·m/kg")
    for length in ("length_minus_10pct", "length_plus_10pct"):
        res = run_variant(base, preset(length))
        d = np.nanmax(np.abs(res.sides["left"].moments_nm_per_kg["hip"][:, 0]
                             - base.sides["left"].moments_nm_per_kg["hip"][:, 0]))
        out.append(f"- {length}: left hip sagittal largest change {d:.3f} N·m/kg")
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default=str(ROOT / "docs" / "validation.md"))
    args = parser.parse_args()
    lines = ["# Validation", "",
             "Generated by `.venv/bin/python bench/validate.py` on " + _machine() + ".", "",
             "## 1. Synthetic demo (moments known exactly)", "",
             "`core.demo`: analytic motion, exact geometry, prescribed ground reactions, written to C3D "
             "and read back; analysed with the file's frames and no extra smoothing. Frames within "
             "two samples of a load below 40 N are left out (the 20 N COP threshold zeroes a light "
             "load there, by design).", ""]
    lines += demo_check()
    lines += ["", "## 2. Against the Plug-in Gait moments stored in the files", "",
              "Our internal moments (N·m/kg, distal frame; sagittal extensor/plantarflexor +) against "
              "PiG's stored X/Y/Z components (N·mm/kg / 1000). Stance = the foot's plate load > 20 N. "
              "`none` = no extra smoothing (the data are already smoothed by Nexus), `spline` = "
              "the paper's 6 Hz quintic spline.", "",
              "| file | frames | filter | side | joint | plane | phase | r | RMSE N·m/kg | n |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    summary = []
    for name, mass in PIG_FILES.items():
        for frames in ("file", "markers"):
            for filt in (FilterSpec(method="none"), FilterSpec()):
                try:
                    rows = pig_table(name, mass, frames, filt)
                except Exception as exc:  # report, don't hide
                    lines.append(f"| {name} | {frames} | {filt.method} | error: {exc} | | | | | | |")
                    continue
                for r in rows:
                    lines.append(f"| {r['file']} | {r['frames']} | {filt.method} | {r['side']} | "
                                 f"{r['joint']} | {r['plane']} | {r['phase']} | {r['r']:.3f} | "
                                 f"{r['rmse']:.3f} | {r['n']} |")
                    if r["plane"] == "sagittal" and r["phase"] == "stance":
                        summary.append((name, frames, filt.method, r["side"], r["joint"], r["r"], r["rmse"]))
    lines += ["", "### Sagittal stance summary (target with marker frames: r >= 0.95, RMSE <= 0.10 N·m/kg)",
              "", "| file | frames | filter | side | joint | r | RMSE | target met |",
              "|---|---|---|---|---|---|---|---|"]
    for name, frames, method, side, joint, r, rmse in summary:
        met = "yes" if (r >= 0.95 and rmse <= 0.10) else "no"
        lines.append(f"| {name} | {frames} | {method} | {side} | {joint} | {r:.3f} | {rmse:.3f} | {met} |")
    lines += ["", "### Reading the tables", "",
              "- Ankle moments agree with Plug-in Gait to r ~ 1 in stance; knee moments meet the target "
              "on PiGKad_Motion with no extra smoothing; hip moments do not (r ~ 0.90-0.94, RMSE ~ "
              "0.23-0.26 N·m/kg). The joint chain follows the measured joint centres (moving joint "
              "origins), so segment-length variation is not the cause; the remaining hip difference is "
              "still open (candidates: PiG's handling of the plate samples within a frame, its "
              "thigh/pelvis inertial model, the hip-centre velocity it differentiates).",
              "- PlugInC3D.c3d (Workstation 4.4) stores no anthropometrics; its marker frames are refused "
              "(no knee/ankle widths and no medial markers: no published regression exists), and its "
              "file frames' ankle angles differ from PiG's (docs/kinematics.md).",
              "- Smoothing again at 6 Hz lowers agreement with PiG, as MANIFEST predicts: PiG itself "
              "applies no filter before its dynamics.", ""]
    lines += ["", "## 3. The paper's findings on PiGKad_Motion.c3d", "",
              "Default processing (6 Hz spline). Automated checks: tests/core/test_findings.py. "
              "Measured deviations from the paper: with point masses hip and knee sagittal moments "
              "change by ~10-12 % RMS (the paper: practically identical); ±10 % thigh and shank "
              "lengths move the hip by ~20-23 % RMS.", ""]
    lines += findings()
    Path(args.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
