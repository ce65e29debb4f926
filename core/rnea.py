"""Recursive Newton-Euler inverse dynamics of the chain (the paper's appendix; Craig 1986, Luh,
Walker & Paul 1980), vectorised over frames and over the two legs, looping over joints only.

Outward, for every dof i+1 with parent i (vectors resolved in the link's own frame):
``ω_{i+1} = Rᵀω_i + q̇ ẑ``, ``ω̇_{i+1} = Rᵀω̇_i + Rᵀω_i × q̇ ẑ + q̈ ẑ`` (revolute; prismatic: ω, ω̇
carried over), ``v̇_{i+1} = Rᵀ(ω̇_i × P + ω_i × (ω_i × P) + v̇_i)`` (+ ``2ω × ḋ ẑ + d̈ ẑ``
prismatic), ``v̇_c = ω̇ × P_c + ω × (ω × P_c) + v̇``, ``F = m v̇_c``, ``N = I_c ω̇ + ω × I_c ω``;
gravity enters as the base acceleration ``v̇_0 = -g``.
Inward: ``f_i = F_i + Σ_children R f_c - f_app``, ``n_i = N_i + P_c × F_i + Σ_children (R n_c +
P × R f_c) - n_app``, ``τ = n·ẑ`` (revolute) or ``f·ẑ`` (prismatic). Here ẑ is the joint's own
axis (Y, X or Z) and ``f_app``, ``n_app`` the applied external load on the link (the ground
reaction), so Craig's ``f_{N+1} = -f_app`` (what the foot exerts on the ground).

``f_i``, ``n_i`` are the force and moment the parent link exerts on link i at its origin: at a
joint, what the proximal segment exerts on the distal one, i.e. the INTERNAL (net muscle)
moment. The external moment is its negative. See docs/dynamics.md.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Literal

import numpy as np

from core import spatial as sp
from core.errors import ParameterError
from core.model import SIDES, ChainData, ChainModel

GRAVITY = (0.0, 0.0, -9.81)
"""Lab frame, m/s² (Z up)."""

Frame = Literal["distal", "proximal", "lab"]
Convention = Literal["internal", "external"]
Load = tuple[np.ndarray, np.ndarray]


# ------------------------------------------------------------------------------ helpers


def _frames_array(name: str, x: object, n: int, width: int) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(name, "must be a numeric array") from exc
    if a.shape != (n, width):
        raise ParameterError(name, f"must have shape ({n}, {width}), got {a.shape}")
    return a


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


def external_load_local(
    rotation: np.ndarray, origin: np.ndarray, force: np.ndarray, point: np.ndarray, moment: np.ndarray
) -> Load:
    """A lab-frame load on a body -> (force_local (n, 3) N, moment_local (n, 3) N·m about the origin).

    rotation (n, 3, 3), origin (n, 3) m: the body pose. force (n, 3) N applied at point (n, 3) m
    (e.g. the ground reaction at the COP), plus a free moment (n, 3) N·m, all lab frame. Where
    the force is exactly zero a non-finite point is ignored (no contact); elsewhere NaN stays NaN.
    """
    force = np.asarray(force, dtype=float)
    point = np.asarray(point, dtype=float)
    no_force = np.all(force == 0.0, axis=-1, keepdims=True)
    arm = np.where(no_force & ~np.isfinite(point), 0.0, point - origin)
    m_lab = np.asarray(moment, dtype=float) + np.cross(arm, force)
    return (np.einsum("nji,nj->ni", rotation, force), np.einsum("nji,nj->ni", rotation, m_lab))


# -------------------------------------------------------------------------------- RNEA


def rnea(
    model: ChainModel,
    data: ChainData,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    f_ext: Mapping[str, Load] | None = None,
    *,
    f_ext_lab: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None,
    gravity: tuple[float, float, float] | np.ndarray = GRAVITY,
    offset_motion: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None,
) -> np.ndarray:
    """Generalised forces of the chain for a motion and external loads.

    offset_motion (optional): leg joint ("left_hip", "left_knee", "left_ankle", ...) ->
    (p (n, 3) m, ṗ (n, 3) m/s, p̈ (n, 3) m/s²), a joint origin that moves in its parent frame
    (measured joint centres: the segment lengths of real data are not constant). It replaces the
    model's constant offset of that joint; the outward pass adds 2 ω × ṗ + p̈ to the transfer.

    q (n, nq): m for dofs 0-2 (pelvis origin y, x, z in the lab), rad for the rest (chain
    signs); qd (n, nq) m/s, rad/s; qdd (n, nq) m/s², rad/s². f_ext: body -> (force_local (n, 3)
    N, moment_local (n, 3) N·m about the body origin), the load the environment exerts on the
    body, resolved in the body frame. f_ext_lab: body -> (force (n, 3) N, point (n, 3) m,
    free moment (n, 3) N·m), lab frame (see :func:`external_load_local`); added to f_ext.
    gravity: (3,) m/s², lab. Returns tau (n, nq): N for dofs 0-2, N·m for the rest; ``data``
    holds the joint loads, poses and velocities (see ChainData). NaN in, NaN out (per frame).
    """
    n = data.n_frames
    if data.nq != model.nq:
        raise ParameterError("data", "workspace was built for another model")
    q = _frames_array("q", q, n, model.nq)
    qd = _frames_array("qd", qd, n, model.nq)
    qdd = _frames_array("qdd", qdd, n, model.nq)
    loads = _collect_loads(model, f_ext, n)
    g = np.asarray(gravity, dtype=float)
    if g.shape != (3,) or not np.all(np.isfinite(g)):
        raise ParameterError("gravity", "must be a finite (3,) vector in m/s²")

    lab_loads = _check_lab_loads(model, f_ext_lab, n)
    moving = _collect_offset_motion(offset_motion, n)
    tau = np.empty((n, model.nq))
    for b0 in range(0, n, BLOCK):
        sl = slice(b0, min(n, b0 + BLOCK))
        q_b, qd_b, qdd_b = (np.ascontiguousarray(x[sl].T) for x in (q, qd, qdd))  # (nq, m)
        mv = None if moving is None else {k: (p[..., sl], pd[..., sl], pdd[..., sl])
                                          for k, (p, pd, pdd) in moving.items()}
        _rnea_block(model, data, sl, q_b, qd_b, qdd_b, loads, lab_loads, g, mv)
        tau[sl] = data.tau_cm[:, sl].T
    return tau


def _collect_offset_motion(
    offset_motion: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]] | None, n: int
) -> dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] | None:
    """joint -> (p, ṗ, p̈) -> leg dof k (0 hip, 3 knee, 6 ankle) -> three (3, 2, n) arrays."""
    if not offset_motion:
        return None
    first = {"hip": 0, "knee": 3, "ankle": 6}
    out: dict[int, list[np.ndarray]] = {}
    for joint, arrays in offset_motion.items():
        side, _, name = joint.partition("_")
        if side not in SIDES or name not in first:
            raise ParameterError("offset_motion", f"unknown leg joint {joint!r}")
        k = first[name]
        slot = out.setdefault(k, [np.full((3, 2, n), np.nan) for _ in range(3)])
        for i, a in enumerate(arrays):
            slot[i][:, SIDES.index(side)] = _frames_array(f"offset_motion.{joint}", a, n, 3).T
    if any(np.isnan(a).all(axis=(0, 2)).any() for v in out.values() for a in v):
        raise ParameterError("offset_motion", "give both sides of a joint, or neither")
    return {k: (v[0], v[1], v[2]) for k, v in out.items()}


BLOCK = 4096
"""Frames per block: the working set of a block stays in the CPU cache (about 2x faster than
one pass over 100k frames); the recursion itself is vectorised over the block's frames."""


def _rnea_block(
    model: ChainModel,
    data: ChainData,
    sl: slice,
    qT: np.ndarray,
    qdT: np.ndarray,
    qddT: np.ndarray,
    loads: dict,
    lab_loads: dict,
    g: np.ndarray,
    moving: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None,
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
    bl = _block_loads(loads, sl)
    if lab_loads:
        _add_lab_loads(model, data, lab_loads, bl, sl, m)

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


def _collect_loads(model: ChainModel, f_ext: Mapping[str, Load] | None, n: int) -> dict:
    """f_ext -> component-major (3, n) for the upper body, (3, 2, n) per leg segment."""
    loads: dict = {"upper_body": None, "legs": [None, None, None]}
    if not f_ext:
        return loads
    unknown = [b for b in f_ext if b not in model.body_index]
    if unknown:
        raise ParameterError("f_ext", "unknown bodies: " + ", ".join(unknown))
    for body, load in f_ext.items():
        try:
            force, moment = load
        except (TypeError, ValueError) as exc:
            raise ParameterError(f"f_ext.{body}", "must be (force_local, moment_local)") from exc
        fl = _frames_array(f"f_ext.{body}.force", force, n, 3).T
        ml = _frames_array(f"f_ext.{body}.moment", moment, n, 3).T
        _put_load(loads, model, body, fl, ml, n)
    return loads


def _put_load(loads: dict, model: ChainModel, body: str, fl: np.ndarray, ml: np.ndarray, n: int) -> None:
    if body == "upper_body":
        old = loads["upper_body"]
        loads["upper_body"] = (fl, ml) if old is None else (old[0] + fl, old[1] + ml)
        return
    side, seg = body.split("_", 1)
    k = ("thigh", "shank", "foot").index(seg)
    s = SIDES.index(side)
    if loads["legs"][k] is None:
        loads["legs"][k] = (np.zeros((3, 2, n)), np.zeros((3, 2, n)))
    loads["legs"][k][0][:, s] += fl
    loads["legs"][k][1][:, s] += ml


def _check_lab_loads(
    model: ChainModel, f_ext_lab: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]] | None, n: int
) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    out: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    for body, load in (f_ext_lab or {}).items():
        if body not in model.body_index:
            raise ParameterError("f_ext_lab", f"unknown body {body}")
        try:
            force, point, moment = load
        except (TypeError, ValueError) as exc:
            raise ParameterError(f"f_ext_lab.{body}", "must be (force, point, free_moment)") from exc
        out[body] = (
            _frames_array(f"f_ext_lab.{body}.force", force, n, 3),
            _frames_array(f"f_ext_lab.{body}.point", point, n, 3),
            _frames_array(f"f_ext_lab.{body}.moment", moment, n, 3),
        )
    return out


def _block_loads(loads: dict, sl: slice) -> dict:
    """The frames ``sl`` of the collected loads (copies: lab loads may be added)."""
    ub = loads["upper_body"]
    return {
        "upper_body": None if ub is None else (ub[0][:, sl].copy(), ub[1][:, sl].copy()),
        "legs": [None if x is None else (x[0][..., sl].copy(), x[1][..., sl].copy()) for x in loads["legs"]],
    }


def _add_lab_loads(
    model: ChainModel, data: ChainData, lab_loads: dict, bl: dict, sl: slice, m: int
) -> None:
    for body, (force, point, moment) in lab_loads.items():
        b = model.body_index[body]
        fl, ml = external_load_local(
            data.rotation[b, sl], data.origin[b, sl], force[sl], point[sl], moment[sl]
        )
        _put_load(bl, model, body, fl.T, ml.T, m)


# ------------------------------------------------------------------------------ outputs


def _joint(model: ChainModel, joint: str) -> int:
    if joint not in model.joints:
        raise ParameterError("joint", f"unknown joint {joint!r}; expected one of {', '.join(model.joints)}")
    return model.joints.index(joint)


def _sign(convention: str) -> float:
    if convention == "internal":
        return 1.0
    if convention == "external":
        return -1.0
    raise ParameterError("convention", f"must be 'internal' or 'external', got {convention!r}")


def _resolve(model: ChainModel, data: ChainData, joint: str, local: np.ndarray, lab: np.ndarray,
             frame: str) -> np.ndarray:
    k = _joint(model, joint)
    if frame == "distal":
        return local[:, k].T
    if frame == "lab":
        return lab[:, k].T
    if frame == "proximal":
        prox = model.proximal[joint]
        if prox == "lab":
            return lab[:, k].T
        r = data.rot[:, :, model.body_index[prox]]
        return sp.matvec_t(r, lab[:, k]).T
    raise ParameterError("frame", f"must be 'distal', 'proximal' or 'lab', got {frame!r}")


def joint_moments(
    model: ChainModel, data: ChainData, joint: str, *, frame: Frame = "distal",
    convention: Convention = "internal",
) -> np.ndarray:
    """(n, 3) N·m moment at a joint after :func:`rnea`.

    internal (default): the moment the proximal segment exerts on the distal one (net muscle
    moment); external: its negative. frame: resolved in the distal segment's frame (default),
    the proximal one's, or the lab's. For "root" the proximal body is the lab.
    """
    s = _sign(convention)
    return s * _resolve(model, data, joint, data.n_local, data.n_lab, frame)


def joint_reaction_forces(
    model: ChainModel, data: ChainData, joint: str, *, frame: Frame = "lab",
    convention: Convention = "internal",
) -> np.ndarray:
    """(n, 3) N force at a joint after :func:`rnea`: the proximal segment on the distal one
    (internal, default) or its negative (external); lab frame by default."""
    s = _sign(convention)
    return s * _resolve(model, data, joint, data.f_local, data.f_lab, frame)


def joint_torques(
    model: ChainModel, tau: np.ndarray, joint: str, *, convention: Convention = "internal"
) -> np.ndarray:
    """The paper's τ of a joint: (n, 3) N·m, the internal moment projected on the joint's own
    axes [proximal Y, floating X, distal Z] (non-orthogonal components), from ``rnea``'s tau."""
    _joint(model, joint)
    sl = model.joint_index[joint] if joint != "root" else model.joint_index["root_rotation"]
    return _sign(convention) * np.asarray(tau)[:, sl]


def joint_powers(model: ChainModel, data: ChainData, joint: str) -> np.ndarray:
    """(n,) W: internal moment · (ω_distal - ω_proximal); > 0 generation, < 0 absorption."""
    k = _joint(model, joint)
    prox = model.proximal[joint]
    w_lab = sp.matvec(data.rot[:, :, k], data.omega[:, k])
    if prox != "lab":
        pb = model.body_index[prox]
        w_lab = w_lab - sp.matvec(data.rot[:, :, pb], data.omega[:, pb])
    return np.einsum("in,in->n", data.n_lab[:, k], w_lab)


def root_residual(model: ChainModel, data: ChainData) -> tuple[np.ndarray, np.ndarray]:
    """(force (n, 3) N, moment (n, 3) N·m about the pelvis origin), lab frame: the load the
    root J1..J6 must supply to the upper body, i.e. what the measured external loads fail to
    explain (zero for consistent data)."""
    k = _joint(model, "root")
    return data.f_lab[:, k].T, data.n_lab[:, k].T
