"""The paper's appendix RNEA step by step: one Craig (1986) step per dof, as written.

The reference for :func:`core.rnea.rnea`, which evaluates the same recursion with each revolute
triple collapsed into one step (see its module docstring); tests compare the two to 1e-12.
Same inputs, outputs and ``data`` contents as :func:`core.rnea.rnea`.

Outward, per dof i+1 with parent i: ``ω_{i+1} = Rᵀω_i + q̇ ẑ``, ``ω̇_{i+1} = Rᵀω̇_i + Rᵀω_i × q̇ ẑ
+ q̈ ẑ`` (revolute; prismatic: carried over), ``v̇_{i+1} = Rᵀ(ω̇_i × P + ω_i × (ω_i × P) + v̇_i)``
(+ ``d̈ ẑ`` prismatic: the base does not rotate). Inward: ``f_i = F_i + Σ R f_c - f_app``,
``n_i = N_i + P_c × F_i + Σ (R n_c + P × R f_c) - n_app``, ``τ = n·ẑ`` or ``f·ẑ``. Massless links
and zero offsets are skipped (the same sum).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from core import spatial as sp
from core.errors import ParameterError
from core.model import ChainData, ChainModel
from core.rnea import GRAVITY, Arrays3, LabLoad, Load, Moving, external_load_local, prepare, run_blocks

BLOCK = 4096
"""Frames per block (the working set of a block stays in the CPU cache)."""


def rnea_appendix(
    model: ChainModel,
    data: ChainData,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    f_ext: Mapping[str, Load] | None = None,
    *,
    f_ext_lab: Mapping[str, LabLoad] | None = None,
    gravity: tuple[float, float, float] | np.ndarray = GRAVITY,
    offset_motion: Mapping[str, Arrays3] | None = None,
) -> np.ndarray:
    """:func:`core.rnea.rnea` (same arguments and results), one appendix step per dof."""
    inputs = prepare(model, data, q, qd, qdd, f_ext, f_ext_lab, gravity, offset_motion)
    return run_blocks(model, data, inputs, _rnea_block, BLOCK)


def _body_wrench(
    m: np.ndarray | float, c: np.ndarray, inertia: np.ndarray, w: np.ndarray, dw: np.ndarray, a: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """F = m v̇_c and N + P_c × F (moment about the link origin), component-major."""
    acc_c = a + sp.cross(dw, c) + sp.cross(w, sp.cross(w, c))
    force = m * acc_c
    if inertia.ndim == dw.ndim:  # principal axes: the diagonal only
        moment = inertia * dw + sp.cross(w, inertia * w) + sp.cross(c, force)
    else:
        i_w = sp.inertia_times(inertia, w)
        moment = sp.inertia_times(inertia, dw) + sp.cross(w, i_w) + sp.cross(c, force)
    return force, moment


def _rnea_block(
    model: ChainModel,
    data: ChainData,
    sl: slice,
    qT: np.ndarray,
    qdT: np.ndarray,
    qddT: np.ndarray,
    loads: dict[int, Load],
    lab_loads: dict[int, LabLoad],
    g: np.ndarray,
    moving: Moving | None = None,
) -> None:
    """The recursion on the frames ``sl`` (component-major inputs (nq, m))."""
    m = qT.shape[1]
    axes, types, offsets = model.axes, model.joint_types, model.offsets
    cq, sq = np.cos(qT[3:]), np.sin(qT[3:])  # revolute dofs 3..23

    # ---------------------------------------------------------------- outward: root J1..J6
    # The state of a link is one stacked array X (3, 6, *batch): X[:, 0] = ω, X[:, 1] = ω̇,
    # X[:, 2] = v̇ (link frame), X[k, 3 + r] = R[r, k] (column k of the link's rotation in the
    # lab). An elementary rotation transforms all six alike, so one in-place step serves them.
    if any(t == "prismatic" for t in types[3:6]) or any(t != "prismatic" for t in types[:3]):
        raise ParameterError("model", "the root must be three translations then three rotations")
    a0 = np.broadcast_to((-g)[:, None], (3, m))
    pos = np.zeros((3, m))
    p_full: list[np.ndarray | None] = []
    x = np.zeros((3, 6, m))
    x[:, 2] = a0
    for k in range(3):
        x[k, 3 + k] = 1.0
    for j in range(6):
        ax = axes[j]
        if types[j] == "prismatic":  # J1..J3: the base does not rotate, R = I, ω = 0
            p = np.zeros((3, m))
            p += offsets[j][:, None]
            p[ax] += qT[j]
            p_full.append(p)
            x[ax, 2] += qddT[j]
            pos += p
        else:
            pr = offsets[j][:, None] if np.any(offsets[j]) else None
            p_full.append(pr)
            _out_step(x, pos, ax, cq[j - 3], sq[j - 3], qdT[j], qddT[j], pr)
    ub = model.body_index["upper_body"]
    w, dw, a = x[:, 0], x[:, 1], x[:, 2]
    data.omega[:, ub, sl], data.domega[:, ub, sl], data.accel[:, ub, sl] = w, dw, a
    data.rot[:, :, ub, sl], data.pos[:, ub, sl] = x[:, 3:6].transpose(1, 0, 2), pos

    # ---------------------------------------------------------------- outward: both legs
    # The same, batched over the sides: (3, 6, 2, m) for (left, right).
    lp = model.legs
    qdL = qdT[6:].reshape(2, 9, m).transpose(1, 0, 2)  # (9, 2, m)
    qddL = qddT[6:].reshape(2, 9, m).transpose(1, 0, 2)
    cL = cq[3:].reshape(2, 9, m).transpose(1, 0, 2)
    sL = sq[3:].reshape(2, 9, m).transpose(1, 0, 2)
    lx = np.repeat(x[:, :, None], 2, axis=2)
    lpos = np.repeat(pos[:, None], 2, axis=1)
    leg_offset = list(lp.offset)
    for k, (p_k, _, _) in (moving or {}).items():
        leg_offset[k] = p_k
    for k in range(9):
        if moving and k in moving:  # a moving joint origin: the extra transfer terms, parent frame
            _, pd_k, pdd_k = moving[k]
            lx[:, 2] += 2.0 * sp.cross(lx[:, 0], pd_k) + pdd_k
        _out_step(lx, lpos, axes[6 + k], cL[k], sL[k], qdL[k], qddL[k], leg_offset[k])
        if k % 3 == 2:
            bodies = slice(1 + k // 3, 7, 3)  # left, right of this segment (BODIES order)
            data.omega[:, bodies, sl], data.domega[:, bodies, sl] = lx[:, 0], lx[:, 1]
            data.accel[:, bodies, sl] = lx[:, 2]
            data.rot[:, :, bodies, sl], data.pos[:, bodies, sl] = lx[:, 3:6].transpose(1, 0, 2, 3), lpos
    bl = _block_loads(loads, sl, m)
    for b, (force, point, moment) in lab_loads.items():
        fl, ml = external_load_local(
            data.rotation[b, sl], data.origin[b, sl], force[sl], point[sl], moment[sl]
        )
        _put_load(bl, b, fl.T, ml.T)

    # ---------------------------------------------------------------- inward: both legs
    # y (3, 2, 2, m): y[:, 0] = f, y[:, 1] = n of the current link, per side.
    y = np.zeros((3, 2, 2, m))
    f, mom = y[:, 0], y[:, 1]
    for k in range(8, -1, -1):
        if k < 8:  # the child link k + 1: R f_{k+1}, R n_{k+1} + P_{k+1} × R f_{k+1}
            sp.rotate_in_place(y, axes[6 + k + 1], cL[k + 1], sL[k + 1], transpose=False)
            pc = leg_offset[k + 1]
            if pc is not None:
                mom += sp.cross(pc, f)
        if k % 3 == 2:
            seg = k // 3
            bodies = slice(1 + seg, 7, 3)
            mk, ck, ik = lp.mass[k], lp.com[k], lp.inertia[k]
            if mk is not None and ck is not None and ik is not None:
                fb, nb = _body_wrench(
                    mk, ck, ik,
                    data.omega[:, bodies, sl], data.domega[:, bodies, sl], data.accel[:, bodies, sl],
                )
                f += fb
                mom += nb
            app = bl["legs"][seg]
            if app is not None:
                f -= app[0]
                mom -= app[1]
            data.f_local[:, bodies, sl], data.n_local[:, bodies, sl] = f, mom
        ax = axes[6 + k]
        data.tau_cm[6 + k, sl] = mom[ax, 0]
        data.tau_cm[15 + k, sl] = mom[ax, 1]

    # ---------------------------------------------------------------- inward: root J6..J1
    sp.rotate_in_place(y, axes[6], cL[0], sL[0], transpose=False)
    p0 = leg_offset[0]
    if p0 is not None:
        mom += sp.cross(p0, f)
    yr = y.sum(axis=2)  # (3, 2, m): the two hips' loads on the upper body
    fr, nr = yr[:, 0], yr[:, 1]
    b5 = model.body_dof["upper_body"]
    if model.mass[b5] or np.any(model.inertia[b5]):
        fb, nb = _body_wrench(model.mass[b5], model.com[b5][:, None], model.inertia[b5][:, :, None], w, dw, a)
        fr += fb
        nr += nb
    if bl["upper_body"] is not None:
        fr -= bl["upper_body"][0]
        nr -= bl["upper_body"][1]
    data.f_local[:, ub, sl], data.n_local[:, ub, sl] = fr, nr
    for j in range(5, -1, -1):
        if j < 5:  # child j + 1 (the root links 0..4 are massless)
            axc = axes[j + 1]
            if types[j + 1] == "revolute":
                sp.rotate_in_place(yr, axc, cq[j - 2], sq[j - 2], transpose=False)
            pc = p_full[j + 1]
            if pc is not None:
                nr += sp.cross(pc, fr)
        data.tau_cm[j, sl] = nr[axes[j]] if types[j] == "revolute" else fr[axes[j]]

    # ---------------------------------------------------------------- lab-frame joint loads
    r = data.rot[..., sl]
    data.f_lab[..., sl] = sp.matvec(r, data.f_local[..., sl])
    data.n_lab[..., sl] = sp.matvec(r, data.n_local[..., sl])


def _out_step(
    x: np.ndarray, pos: np.ndarray, ax: int, c: np.ndarray, s: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
    p: np.ndarray | None,
) -> None:
    """One revolute dof outward, in place on the stacked state x (3, 6, *batch) and the origin
    pos (3, *batch) lab: the offset P (parent frame), then Rot(ax, θ)ᵀ, then the joint's rates."""
    w, dw, a = x[:, 0], x[:, 1], x[:, 2]
    if p is not None:
        a += sp.cross(dw, p)
        a += sp.cross(w, sp.cross(w, p))
        pos += x[0, 3:6] * p[0] + x[1, 3:6] * p[1] + x[2, 3:6] * p[2]
    sp.rotate_in_place(x, ax, c, s, transpose=True)
    i, j = sp.PLANE[ax]
    dw[i] += w[j] * qd  # + (Rᵀω) × q̇ ẑ
    dw[j] -= w[i] * qd
    dw[ax] += qdd
    w[ax] += qd


def _block_loads(loads: dict[int, Load], sl: slice, m: int) -> dict:
    """The frames ``sl`` of the loads: (3, m) for the upper body, (3, 2, m) per leg segment."""
    bl: dict = {"upper_body": None, "legs": [None, None, None]}
    for b, (fl, ml) in loads.items():
        _put_load(bl, b, fl[:, sl], ml[:, sl])
    return bl


def _put_load(bl: dict, b: int, fl: np.ndarray, ml: np.ndarray) -> None:
    if b == 0:
        old = bl["upper_body"]
        bl["upper_body"] = (fl.copy(), ml.copy()) if old is None else (old[0] + fl, old[1] + ml)
        return
    k, s = (b - 1) % 3, (b - 1) // 3
    if bl["legs"][k] is None:
        bl["legs"][k] = (np.zeros((3, 2, fl.shape[1])), np.zeros((3, 2, fl.shape[1])))
    bl["legs"][k][0][:, s] += fl
    bl["legs"][k][1][:, s] += ml


__all__ = ["rnea_appendix"]
