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
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from core.analysis import (  # noqa: E402
    PIG_PLANE_SIGN,
    AnalysisOptions,
    Result,
    analyze,
    central_differences,
    run_state,
    run_variant,
)
from core.demo import exact_state, make_demo  # noqa: E402
from core.filtering import FilterSpec, smooth_derivatives  # noqa: E402
from core.forceplates import assign_plates, foot_wrenches  # noqa: E402
from core.frames import segment_poses  # noqa: E402
from core.io.c3d import read_c3d  # noqa: E402
from core.io.c3d_write import demo_to_c3d_bytes  # noqa: E402
from core.segments import segment_parameters  # noqa: E402
from core.trial import Subject, Trial  # noqa: E402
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


def pig_table(name: str, mass: float | None, frames: Any, filt: FilterSpec) -> list[dict]:
    trial = read_c3d(DATA / name, plate_filter=filt)
    subject = Subject(mass_kg=mass) if mass else None
    result = analyze(trial, subject=subject, options=AnalysisOptions(frames=frames, filter=filt))
    rows: list[dict] = []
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
            theirs = np.asarray(theirs) * np.asarray(PIG_PLANE_SIGN)  # onto our planes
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


# --------------------------------------------------------------------------- why the hip differed


def _run(name: str, mass: float | None, frames: Any, derivatives: Any = "auto",
         params: dict | None = None, moment_frame: Any = "distal") -> tuple[Trial, Result]:
    none = FilterSpec(method="none")
    trial = read_c3d(DATA / name, plate_filter=none)
    subject = Subject(mass_kg=mass) if mass else None
    opts = AnalysisOptions(frames=frames, filter=none, derivatives=derivatives, params=params,
                           moment_frame=moment_frame)
    return trial, analyze(trial, subject=subject, options=opts)


def _pig(result: Result, side: str, joint: str) -> np.ndarray:
    """PiG's stored moment mapped onto our planes (reference.plane_sign)."""
    ref = result.reference
    assert ref is not None
    return np.asarray(ref["sides"][side]["moments_nm_per_kg"][joint]) * np.asarray(PIG_PLANE_SIGN)


def _rr(ours: np.ndarray, ref: np.ndarray, sel: np.ndarray) -> str:
    r, rmse, _ = agreement(ours, ref, sel)
    return f"{r:.3f} / {rmse:.3f}"


def derivative_table() -> list[str]:
    lines = ["| file | frames | derivatives | side | hip stance | hip swing | knee stance | knee swing | "
             "ankle stance | ankle swing |", "|---|---|---|---|---|---|---|---|---|---|"]
    for name, mass, frames in (("PiGKad_Motion.c3d", None, "file"), ("PiGKad_Motion.c3d", None, "markers"),
                               ("PlugInC3D.c3d", 66.6, "file")):
        for deriv, label in (("filter", "interpolating quintic spline (before)"),
                             ("central", "central differences (now)")):
            _, res = _run(name, mass, frames, deriv)
            for side in ("left", "right"):
                st = stance_mask(res, side)
                cells = []
                for joint in JOINTS:
                    ours = res.sides[side].moments_nm_per_kg[joint][:, 0]
                    ref = _pig(res, side, joint)[:, 0]
                    cells += [_rr(ours, ref, st), _rr(ours, ref, ~st)]
                lines.append(f"| {name} | {frames} | {label} | {side} | " + " | ".join(cells) + " |")
    return lines


def _fd(x: np.ndarray, rate: float, method: str) -> tuple[np.ndarray, np.ndarray]:
    """method: "central", "spline" (interpolating) or "spline:<Hz>" (quintic smoothing spline)."""
    if method == "central":
        return central_differences(x, rate)
    cut = method.partition(":")[2]
    spec = FilterSpec(method="spline", cutoff_hz=float(cut)) if cut else FilterSpec(method="none")
    sh = x.shape
    _, v, a = smooth_derivatives(x.reshape(sh[0], -1), rate, spec)
    return v.reshape(sh), a.reshape(sh)


def _omega(rot: np.ndarray, rate: float, method: str) -> tuple[np.ndarray, np.ndarray]:
    """Lab angular velocity and acceleration of rotations (n, 3, 3): skew(ω) = Ṙ Rᵀ."""
    rd = _fd(rot.reshape(len(rot), 9), rate, method)[0].reshape(-1, 3, 3)
    w = np.einsum("nij,nkj->nik", rd, rot)
    omega = 0.5 * np.stack([w[:, 2, 1] - w[:, 1, 2], w[:, 0, 2] - w[:, 2, 0], w[:, 1, 0] - w[:, 0, 1]], 1)
    return omega, _fd(omega, rate, method)[0]


def hip_parts(trial: Trial, result: Result, side: str, method: str,
              com_method: dict[str, str] | None = None) -> dict[str, np.ndarray]:
    """Independent bottom-up Newton-Euler in the lab from the measured poses: the internal hip
    moment (N·m/kg, about the hip centre, thigh frame, sagittal = +My) split into the ground
    reaction term and each segment's gravity, linear-inertia (m r × a) and rotational terms.
    com_method: segment -> derivative method of its COM acceleration only (default ``method``)."""
    poses = segment_poses(trial, source="file")
    loads = foot_wrenches(trial, assign_plates(trial))[side]  # type: ignore[index]
    st = result.state
    toes = {f"{s}_foot": st.offsets[f"{s}_toe"] for s in ("left", "right")}
    inert = segment_parameters(st.mass_kg, st.lengths, height_m=st.height_m, distal_m=toes)
    hip = poses.joint_centres[f"{side}_hip"]
    force = np.nan_to_num(loads.force)
    arm = np.where(np.isfinite(loads.cop), loads.cop - hip, 0.0)
    parts = {"ground reaction": -(np.cross(arm, force) + np.nan_to_num(loads.free_moment))}
    g = np.array([0.0, 0.0, -9.81])
    for seg in ("foot", "shank", "thigh"):
        pose, si = poses.poses[f"{side}_{seg}"], inert[f"{side}_{seg}"]
        com = pose.origin + np.einsum("nij,j->ni", pose.rotation, si.com_m)
        acc = _fd(com, trial.rate_hz, (com_method or {}).get(seg, method))[1]
        w, dw = _omega(pose.rotation, trial.rate_hz, method)
        i_lab = np.einsum("nij,jk,nlk->nil", pose.rotation, si.inertia_kgm2, pose.rotation)
        iw = np.einsum("nij,nj->ni", i_lab, w)
        parts[f"{seg} gravity"] = si.mass_kg * np.cross(com - hip, -g)
        parts[f"{seg} m r×a"] = si.mass_kg * np.cross(com - hip, acc)
        parts[f"{seg} Iα + ω×Iω"] = np.einsum("nij,nj->ni", i_lab, dw) + np.cross(w, iw)
    parts["total"] = sum(parts.values())
    thigh = poses.poses[f"{side}_thigh"].rotation
    return {k: np.einsum("nji,nj->ni", thigh, v)[:, 1] / st.mass_kg for k, v in parts.items()}


def decomposition_table() -> list[str]:
    trial, res = _run("PiGKad_Motion.c3d", None, "file")
    lines = ["| side | derivatives | part | RMS stance | RMS swing |", "|---|---|---|---|---|"]
    for side in ("left", "right"):
        st = stance_mask(res, side)
        ref = _pig(res, side, "hip")[:, 0]
        for method in ("spline", "central"):
            parts = hip_parts(trial, res, side, method)
            for k, v in parts.items():
                lines.append(f"| {side} | {method} | {k} | {np.sqrt(np.nanmean(v[st] ** 2)):.3f} | "
                             f"{np.sqrt(np.nanmean(v[~st] ** 2)):.3f} |")
            tot = parts["total"]
            lines.append(f"| {side} | {method} | **total vs PiG r / RMSE** | {_rr(tot, ref, st)} | "
                         f"{_rr(tot, ref, ~st)} |")
        ours = res.sides[side].moments_nm_per_kg["hip"][:, 0]
        tot = hip_parts(trial, res, side, "central")["total"]
        ok = np.isfinite(ours) & np.isfinite(tot)
        lines.append(f"| {side} | central | chain (RNEA) minus bottom-up, RMS | "
                     f"{np.sqrt(np.mean((ours - tot)[ok & st] ** 2)):.3f} | "
                     f"{np.sqrt(np.mean((ours - tot)[ok & ~st] ** 2)):.3f} |")
    return lines


def sample_instant_table() -> list[str]:
    """PiG's GroundReactionForce (N/kg × mass) against the plate at a given analog sample of each frame."""
    lines = ["| file | plate | first sample | centre sample | mean of the frame | last sample |",
             "|---|---|---|---|---|---|"]
    for name, mass in PIG_FILES.items():
        trial = read_c3d(DATA / name, plate_filter=FilterSpec(method="none"))
        m = mass or float(trial.subject.mass_kg or 0.0)
        spf, n = trial.analog.samples_per_frame if trial.analog else 1, trial.n_frames
        plate_side = {1: "R", 2: "L"}
        for plate in trial.plates:
            pig = trial.model_outputs[plate_side[plate.index] + "GroundReactionForce"].values * m
            on = np.all(np.isfinite(pig), axis=1) & (pig[:, 2] > 20.0)
            f = plate.at_analog.force[: n * spf].reshape(n, spf, 3)
            cells = []
            for fc in (f[:, 0], f[:, spf // 2], f.mean(axis=1), f[:, -1]):
                e = np.sqrt(np.mean((fc[on] - pig[on]) ** 2, axis=0))
                cells.append(" / ".join(f"{v:.1f}" for v in e))
            lines.append(f"| {name} | {plate.index} | " + " | ".join(cells) + " |")
    return lines


def frame_table() -> list[str]:
    lines = ["| moment resolved in | left stance | left swing | right stance | right swing |",
             "|---|---|---|---|---|"]
    for frame in ("distal", "proximal", "lab"):
        _, res = _run("PiGKad_Motion.c3d", None, "file", moment_frame=frame)
        cells = []
        for side in ("left", "right"):
            st = stance_mask(res, side)
            v = res.sides[side].moments_nm_per_kg["hip"]
            ours = v[:, 0] if frame == "distal" else v[:, 1]  # distal: clinical planes; else raw (x, y, z)
            ref = _pig(res, side, "hip")[:, 0]
            cells += [_rr(ours, ref, st), _rr(ours, ref, ~st)]
        lines.append(f"| {'thigh (distal)' if frame == 'distal' else frame} | " + " | ".join(cells) + " |")
    return lines


def inertia_table() -> list[str]:
    def doubled(kind: str, radii: tuple[float, float, float]) -> dict:
        return {"radii_fraction": [2 ** 0.5 * radii[0], 2 ** 0.5 * radii[1], radii[2]]}

    cases = [
        ("Winter/Dempster (ours, default)", None),
        ("point masses", {"inertia": False}),
        ("de Leva (1996) male", {"table": "de_leva_male"}),
        ("thigh and shank transverse inertia x2 (not adopted)", {"segments": {
            f"{s}_{g}": doubled(g, r) for s in ("left", "right")
            for g, r in (("thigh", (0.323, 0.323, 0.149)), ("shank", (0.302, 0.302, 0.103)))}}),
    ]
    lines = ["| segment parameters | hip stance | hip swing | knee stance | knee swing | "
             "(left / right, r / RMSE) |",
             "|---|---|---|---|---|---|"]
    for label, params in cases:
        _, res = _run("PiGKad_Motion.c3d", None, "file", params=params)
        cells = []
        for joint in ("hip", "knee"):
            for phase in ("stance", "swing"):
                parts = []
                for side in ("left", "right"):
                    st = stance_mask(res, side)
                    sel = st if phase == "stance" else ~st
                    parts.append(_rr(res.sides[side].moments_nm_per_kg[joint][:, 0],
                                     _pig(res, side, joint)[:, 0], sel))
                cells.append(" ; ".join(parts))
        lines.append(f"| {label} | " + " | ".join(cells) + " | |")
    return lines


# ----------------------------------------------------------------- PlugInC3D.c3d, left vs right


def _longest_run(ok: np.ndarray) -> np.ndarray:
    """Indices of the longest run of True in ``ok`` (n,)."""
    edges = np.flatnonzero(np.diff(np.r_[0, ok.astype(np.int8), 0]))
    starts, ends = edges[::2], edges[1::2]
    k = int(np.argmax(ends - starts))
    return np.arange(starts[k], ends[k])


def plugin_band_table() -> list[str]:
    """Ours (central differences) vs PiG on PlugInC3D: the difference below and above 6 Hz
    (4th-order Butterworth, zero lag) and the transfer function PiG/ours by band."""
    from scipy.signal import butter, filtfilt

    _, res = _run("PlugInC3D.c3d", 66.6, "file")
    b, a = butter(4, 6.0 / (res.state.rate_hz / 2))
    bands = ((0, 6), (6, 12), (12, 18), (18, 24))
    lines = ["| side | joint | stance RMSE all | < 6 Hz: r / RMSE | > 6 Hz RMSE | > 6 Hz RMS ours / PiG | "
             + " | ".join(f"PiG/ours {lo}-{hi} Hz (coh.)" for lo, hi in bands) + " |",
             "|---|---|---|---|---|---|" + "---|" * len(bands)]
    for side in ("left", "right"):
        st = stance_mask(res, side)
        for joint in ("hip", "knee"):
            ours = res.sides[side].moments_nm_per_kg[joint][:, 0]
            ref = _pig(res, side, joint)[:, 0]
            idx = _longest_run(np.isfinite(ours) & np.isfinite(ref))
            o, p, s = ours[idx], ref[idx], st[idx]
            ol, pl = filtfilt(b, a, o), filtfilt(b, a, p)
            hf = (o - ol) - (p - pl)

            def rms(v: np.ndarray, s: np.ndarray = s) -> float:
                return float(np.sqrt(np.mean(v[s] ** 2)))

            w = np.hanning(idx.size)
            fo, fp = np.fft.rfft((o - o.mean()) * w), np.fft.rfft((p - p.mean()) * w)
            f = np.fft.rfftfreq(idx.size, 1.0 / res.state.rate_hz)
            cells = []
            for lo, hi in bands:
                sel = (f >= lo) & (f < hi)
                cross = np.sum(fp[sel] * np.conj(fo[sel]))
                po, pp = np.sum(abs(fo[sel]) ** 2), np.sum(abs(fp[sel]) ** 2)
                cells.append(f"{(cross / po).real:.2f} ({abs(cross) ** 2 / (po * pp):.2f})")
            lines.append(f"| {side} | {joint} | {rms(o - p):.3f} | {np.corrcoef(ol[s], pl[s])[0, 1]:.3f} / "
                         f"{rms(ol - pl):.3f} | {rms(hf):.3f} | {rms(o - ol):.3f} / {rms(p - pl):.3f} | "
                         + " | ".join(cells) + " |")
    return lines


PLUGIN_CUTOFFS = (14.0, 16.0, 18.0, 20.0, 22.0)


def plugin_cutoff_table() -> list[str]:
    """PlugInC3D sagittal stance r / RMSE with central differences and with quintic smoothing
    splines of several cut-offs (positions and their analytic derivatives), both legs."""
    none = FilterSpec(method="none")
    trial = read_c3d(DATA / "PlugInC3D.c3d", plate_filter=none)
    lines = ["| derivatives | left hip | left knee | left ankle | right hip | right knee | right ankle |",
             "|---|---|---|---|---|---|---|"]
    for cut in (None, *PLUGIN_CUTOFFS):
        filt = none if cut is None else FilterSpec(method="spline", cutoff_hz=cut)
        opts = AnalysisOptions(frames="file", filter=filt)
        res = analyze(trial, subject=Subject(mass_kg=66.6), options=opts)
        cells = []
        for side in ("left", "right"):
            st = stance_mask(res, side)
            for joint in JOINTS:
                ours = res.sides[side].moments_nm_per_kg[joint][:, 0]
                cells.append(_rr(ours, _pig(res, side, joint)[:, 0], st))
        label = "central differences (default)" if cut is None else f"quintic spline {cut:.0f} Hz"
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return lines


def plugin_segment_lines() -> list[str]:
    """Bottom-up hip on PlugInC3D with only some segments' COM accelerations from a 20 Hz spline."""
    trial, res = _run("PlugInC3D.c3d", 66.6, "file")
    cases = (("all central differences", None),
             ("foot and shank COM: 20 Hz spline; thigh central", {"foot": "spline:20", "shank": "spline:20"}),
             ("thigh COM: 20 Hz spline; foot, shank central", {"thigh": "spline:20"}))
    lines = ["| COM accelerations | left hip stance | left hip swing | right hip stance | right hip swing |",
             "|---|---|---|---|---|"]
    for label, methods in cases:
        cells = []
        for side in ("left", "right"):
            st = stance_mask(res, side)
            tot = hip_parts(trial, res, side, "central", methods)["total"]
            ref = _pig(res, side, "hip")[:, 0]
            cells += [_rr(tot, ref, st), _rr(tot, ref, ~st)]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return lines


def plugin_checks_line() -> str:
    """What the PlugInC3D left difference is not: the inputs (PiG's stored angles against the
    angles of the stored frames) and the left leg's segment parameters (a grid of scales)."""
    trial, _ = _run("PlugInC3D.c3d", 66.6, "file")
    poses = segment_poses(trial, source="file").poses
    worst = {}
    for side, s in (("left", "L"), ("right", "R")):
        for joint, (prox, dist) in {"Hip": ("pelvis", "thigh"), "Knee": ("thigh", "shank")}.items():
            rp = poses["pelvis" if prox == "pelvis" else f"{side}_{prox}"].rotation
            rel = np.einsum("nji,njk->nik", rp, poses[f"{side}_{dist}"].rotation)
            flex = np.degrees(np.arctan2(rel[:, 0, 2], rel[:, 2, 2]))
            pig = trial.model_outputs[s + joint + "Angles"].values[:, 0]
            ok = np.isfinite(flex) & np.isfinite(pig)
            sign = np.sign(np.corrcoef(flex[ok], pig[ok])[0, 1])
            d = sign * flex[ok] - pig[ok]
            worst[side] = max(worst.get(side, 0.0), float(np.sqrt(np.mean((d - d.mean()) ** 2))))
    best = (np.inf, np.inf, 1.0, 1.0)
    for ls in (0.8, 1.0, 1.2, 1.4):
        for ms in (0.8, 1.0, 1.5, 2.0):
            segs = {f"left_{g}": {"length_scale": ls, "mass_scale": ms} for g in ("thigh", "shank", "foot")}
            _, res = _run("PlugInC3D.c3d", 66.6, "file", params={"segments": segs})
            st = stance_mask(res, "left")
            e = [agreement(res.sides["left"].moments_nm_per_kg[j][:, 0], _pig(res, "left", j)[:, 0], st)[1]
                 for j in ("hip", "knee")]
            best = min(best, (e[0], e[1], ls, ms))
    return (f"Not the inputs: PiG's stored hip and knee flexion equal the flexion of the stored segment "
            f"frames within {worst['left']:.3f}° RMS on the left and {worst['right']:.3f}° on the right "
            f"(the points' 0.1 mm storage step), so PiG's kinematics used these very frames. Not the segment "
            f"parameters: over left-leg length scales 0.8-1.4 × mass scales 0.8-2 the best left hip stance "
            f"RMSE is {best[0]:.3f} N·m/kg (knee {best[1]:.3f}; length ×{best[2]:g}, mass ×{best[3]:g}).")


def plugin_figure(path: Path) -> str | None:
    """PNG: PlugInC3D left hip and knee, PiG vs ours (central differences, 20 Hz spline)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:  # pragma: no cover - optional
        return None
    none = FilterSpec(method="none")
    trial = read_c3d(DATA / "PlugInC3D.c3d", plate_filter=none)
    subject = Subject(mass_kg=66.6)
    now = analyze(trial, subject=subject, options=AnalysisOptions(frames="file", filter=none))
    wide = analyze(trial, subject=subject,
                   options=AnalysisOptions(frames="file", filter=FilterSpec(method="spline", cutoff_hz=20.0)))
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.6))
    t = now.state.time_s
    st = stance_mask(now, "left")
    for ax, joint in zip(axes, ("hip", "knee"), strict=True):
        ref = _pig(now, "left", joint)[:, 0]
        lo, hi = np.nanmin(ref) - 0.1, np.nanmax(ref) + 0.1
        ax.fill_between(t, lo, hi, where=st, color="0.92", label="left stance (plate)")
        ax.plot(t, ref, "k", lw=2, label="Plug-in Gait (stored)")
        ax.plot(t, now.sides["left"].moments_nm_per_kg[joint][:, 0], "C0", lw=1.2,
                label="ours, central differences (default)")
        ax.plot(t, wide.sides["left"].moments_nm_per_kg[joint][:, 0], "C3", lw=1, ls="--",
                label="ours, quintic spline 20 Hz")
        ax.set_xlim(1.25, 3.05)
        ax.set_ylim(lo, hi)
        ax.set_title(f"PlugInC3D left {joint}, sagittal (extensor +), file frames")
        ax.set_xlabel("time (s)")
    axes[0].set_ylabel("N·m/kg")
    axes[0].legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path.name


def sign_table() -> list[str]:
    """Per side, joint and plane: RMSE of PiG's stored component against ours with sign +1 and -1."""
    lines = ["| file | side | joint | plane | r (as stored) | RMSE sign +1 | RMSE sign -1 | PiG = |",
             "|---|---|---|---|---|---|---|---|"]
    for name, mass in PIG_FILES.items():
        _, res = _run(name, mass, "file")
        ref = res.reference
        assert ref is not None
        for side in ("left", "right"):
            for joint in JOINTS:
                ours = res.sides[side].moments_nm_per_kg[joint]
                pig = np.asarray(ref["sides"][side]["moments_nm_per_kg"][joint])
                ok = np.all(np.isfinite(ours), axis=1) & np.all(np.isfinite(pig), axis=1)
                for k, plane in enumerate(PLANES):
                    r = np.corrcoef(ours[ok, k], pig[ok, k])[0, 1]
                    e = [np.sqrt(np.mean((s * ours[ok, k] - pig[ok, k]) ** 2)) for s in (1.0, -1.0)]
                    sign = "+ ours" if e[0] < e[1] else "− ours"
                    lines.append(f"| {name} | {side} | {joint} | {plane} | {r:+.3f} | {e[0]:.3f} | "
                                 f"{e[1]:.3f} | {sign} |")
    return lines


def hip_figure(path: Path) -> str | None:
    """PNG: PiG's hip sagittal moment against ours with both derivative estimators."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:  # pragma: no cover - optional
        return None
    _, before = _run("PiGKad_Motion.c3d", None, "markers", "filter")
    _, now = _run("PiGKad_Motion.c3d", None, "markers", "central")
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.6), sharey=True)
    t = now.state.time_s
    for ax, side in zip(axes, ("left", "right"), strict=True):
        st = stance_mask(now, side)
        ax.fill_between(t, -2.2, 1.6, where=st, color="0.92", label="stance (plate)")
        ax.plot(t, _pig(now, side, "hip")[:, 0], "k", lw=2, label="Plug-in Gait (stored)")
        ax.plot(t, before.sides[side].moments_nm_per_kg["hip"][:, 0], "C3", lw=1,
                label="ours, interpolating-spline derivatives (before)")
        ax.plot(t, now.sides[side].moments_nm_per_kg["hip"][:, 0], "C0", lw=1.5,
                label="ours, central differences (now)")
        ax.set_title(f"{side} hip, sagittal (extensor +), marker frames")
        ax.set_xlabel("time (s)")
        ax.set_ylim(-2.2, 1.6)
    axes[0].set_ylabel("N·m/kg")
    axes[0].legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path.name


def noise_line() -> str:
    trial, res = _run("PiGKad_Motion.c3d", None, "file")
    pel = segment_poses(trial, source="file").poses["pelvis"].origin
    a_s = _fd(pel, trial.rate_hz, "spline")[1]
    a_c = _fd(pel, trial.rate_hz, "central")[1]
    return (f"Pelvis-origin acceleration RMS (x / y / z, m/s²) on PiGKad_Motion: interpolating spline "
            f"{' / '.join(f'{v:.1f}' for v in np.sqrt(np.mean(a_s ** 2, axis=0)))}, central differences "
            f"{' / '.join(f'{v:.1f}' for v in np.sqrt(np.mean(a_c ** 2, axis=0)))}.")


def offset_motion_line() -> str:
    _, res = _run("PiGKad_Motion.c3d", None, "file")
    sd = {j: 1000 * float(np.nanmax(np.nanstd(p[0], axis=0))) for j, p in res.state.offset_motion.items()}
    hips = max(v for j, v in sd.items() if j.endswith("hip"))
    others = ", ".join(f"{j} {v:.1f}" for j, v in sd.items() if not j.endswith("hip"))
    return (f"**Hip-centre accelerations.** PiG's hip centre is fixed in its pelvis: with the file's frames "
            f"the hip centre's offset in the pelvis frame varies by at most {hips:.2f} mm (std over the "
            f"trial), so the chain moves the hip exactly with PiG's pelvis; the knee and ankle centres move "
            f"in their parent frames (largest std per axis, mm: {others}) and the chain follows them "
            f"(rnea `offset_motion`), differentiated like q.")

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
              "PiG's stored X/Y/Z components (N·mm/kg / 1000) mapped onto our planes: X = sagittal, "
              "Y = frontal, −Z = transverse (PiG's Z is + for an external rotator moment; section 2.1 "
              "establishes the signs). Stance = the foot's plate load > 20 N. `none` = no extra "
              "smoothing (the data are already smoothed by Nexus) with central-difference derivatives, "
              "as Plug-in Gait; `spline` = the paper's 6 Hz quintic spline and its analytic derivatives.",
              "",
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
              "- With no extra smoothing and central-difference derivatives, hip, knee and ankle sagittal "
              "moments meet the target on PiGKad_Motion with marker frames and with the file's frames "
              "(section 2.1 explains the hip, which did not before). Frontal moments agree with the same "
              "sign as ours; transverse moments agree once PiG's Z is negated.",
              "- PlugInC3D.c3d (Workstation 4.4) stores no anthropometrics; its marker frames are refused "
              "(no knee/ankle widths and no medial markers: no published regression exists), and its "
              "file frames' ankle angles differ from PiG's (docs/kinematics.md). Its right leg meets the "
              "target; its left hip and knee do not with central differences: PiG differentiated that "
              "leg with a wider band than its right leg (section 2.2).",
              "- Smoothing again at 6 Hz lowers agreement with PiG, as MANIFEST predicts: PiG itself "
              "applies no filter before its dynamics.", ""]
    lines += ["", "## 2.1 Why the hip differed, and what PiG does (issue 5)", "",
              "**Cause.** Before this change, `filter none` took q̇ and q̈ as the analytic derivatives "
              "of an *interpolating* quintic spline through the samples. Such a spline differentiates "
              "like an ideal differentiator up to the Nyquist frequency: it multiplies the trajectories' "
              "residual noise by ω². Plug-in Gait differentiates by central differences (pyCGM2's "
              "re-implementation of PiG's BodyBuilder code: angular velocity from the axes of the "
              "previous and next frames over 2h; the acceleration as the central difference of the "
              "velocity), whose response (sin ωh / h)² "
              "equals ω² at gait frequencies and falls to 0 at Nyquist. " + noise_line(),
              "", "Sagittal r / RMSE (N·m/kg) against PiG, `filter none`, before and after:", ""]
    lines += derivative_table()
    fig = hip_figure(ROOT / "docs" / "img" / "validation_hip_pig.png")
    if fig:
        lines += ["", f"![hip sagittal moment: PiG vs ours before and after](img/{fig})"]
    lines += ["", "**Decomposition** (PiGKad_Motion, file frames; independent bottom-up Newton-Euler in the "
              "lab from the measured poses, hip moment about the hip centre in the thigh frame, sagittal "
              "+My, N·m/kg). The ground-reaction and gravity terms are identical for both estimators; only "
              "the linear-inertia terms m·r×a of foot, shank and thigh (and slightly the rotational ones) "
              "change. The bottom-up total with central differences matches PiG as well as our chain does, "
              "and equals the chain's result (last row per side): the chain itself was right.", ""]
    lines += decomposition_table()
    lines += ["", "**Which analog sample PiG takes for a frame.** RMS difference (N, x / y / z) between "
              "PiG's stored GroundReactionForce × body mass and the plate force at a given sample of each "
              "frame's analog block, stance frames. PiG takes the **first** sample of the frame (ours "
              "too); the frame mean or centre is 5-30 N off vertically. On PlugInC3D 2-4 N remain with the "
              "first sample (the body mass there is derived, 66.6 kg), still several times less than with "
              "any other sample.", ""]
    lines += sample_instant_table()
    lines += ["", "**Frame the hip moment is resolved in** (sagittal component, r / RMSE, file frames). "
              "The thigh (distal) frame fits best, as MANIFEST states; pelvis and lab are within 0.01 "
              "N·m/kg in the sagittal plane, so this is not a cause.", ""]
    lines += frame_table()
    lines += ["", offset_motion_line(),
              "", "**Segment parameters** (r / RMSE, left ; right). Larger thigh/shank transverse inertia "
              "lowers the swing RMSE (MANIFEST's remark), but no published PiG parameter says so: not "
              "adopted. The Winter/Dempster table (PiG's) stays the default.", ""]
    lines += inertia_table()
    lines += ["", "**PlugInC3D.c3d left hip and knee**: explained in section 2.2.",
              "", "### Signs of PiG's frontal and transverse components", "",
              "RMSE (N·m/kg, all valid frames) of PiG's stored component against ours with either sign. "
              "Sagittal and frontal: PiG = ours; transverse: PiG = −ours (strongly negative r with "
              "matching shapes), on both sides and both files. The mapping is `reference.plane_sign = "
              "[1, 1, -1]` in the result JSON; tests/core/test_analysis.py checks it.", ""]
    lines += sign_table()
    lines += ["", "## 2.2 PlugInC3D.c3d: why the left hip and knee differ", "",
              "**Cause: Plug-in Gait's own processing of this Workstation 4.4 file differentiated the left "
              "leg with a wider band than the right leg.** With the file's frames, no extra smoothing and "
              "central differences, our left hip and knee (stance r 0.93 / 0.90) differ from PiG's only "
              "above 6 Hz: below 6 Hz they agree to < 0.01 N·m/kg. Above 6 Hz PiG's left moments carry the "
              "same noise as ours (coherence 0.95-0.98), amplified about 2× at 12-18 Hz and 2.6-2.8× at "
              "18-24 Hz; PiG's right moments carry it slightly attenuated (0.5-0.9×). Table: stance "
              "figures in N·m/kg; transfer PiG/ours = Re(cross-spectrum)/power of ours per band, over the "
              "longest valid run (Hann window), coherence in brackets.", ""]
    lines += plugin_band_table()
    lines += ["", "No single derivative setting fits both legs: a quintic smoothing spline of about 20 Hz "
              "(positions and analytic derivatives) brings the left hip and knee to the target and pushes "
              "the right hip off it; central differences (as on PiGKad_Motion, which meets the target with "
              "them on both legs) do the reverse. Sagittal stance r / RMSE (N·m/kg), file frames, "
              "66.6 kg:", ""]
    lines += plugin_cutoff_table()
    lines += ["", "It is the linear accelerations of the left foot and shank centres of mass. In the "
              "independent bottom-up decomposition of section 2.1, taking only those two from a 20 Hz "
              "spline (thigh and every rotational term by central differences) reproduces PiG's left hip; "
              "the same change spoils the right hip:", ""]
    lines += plugin_segment_lines()
    lines += ["", plugin_checks_line() + " Also excluded earlier: a bias, marker gaps, the plate sample, "
              "the formulation (chain = bottom-up). Why PiG smoothed the two legs differently (a smoothing "
              "chosen per trajectory or per frame range: the left shank and foot points exist only in "
              "frames 41-187, the left thigh and all right-leg points from frame 17) cannot be read from "
              "the file. Not a gaitid defect: our default (central differences, PiG's Nexus method) stays; "
              "tests/core/test_pig_plugin_left.py pins both halves of the explanation."]
    fig2 = plugin_figure(ROOT / "docs" / "img" / "validation_plugin_left.png")
    if fig2:
        lines += ["", f"![PlugInC3D left hip and knee: PiG vs ours](img/{fig2})"]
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
