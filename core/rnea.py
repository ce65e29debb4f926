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


def _rot_cm(axis: int, c: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Component-major ``Rot(axis, θ)`` (3, 3, *batch)."""
    i, j = sp.PLANE[axis]
    r = np.zeros((3, 3, *c.shape))
    r[axis, axis] = 1.0
    r[i, i] = c
    r[j, j] = c
    r[j, i] = s
    r[i, j] = -s
    return r


def _body_wrench(
    m: np.ndarray | float, c: np.ndarray, inertia: np.ndarray, w: np.ndarray, dw: np.ndarray, a: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """F = m v̇_c and N + P_c × F (moment about the link origin), component-major."""
    acc_c = a + sp.cross(dw, c) + sp.cross(w, sp.cross(w, c))
    force = m * acc_c
    moment = sp.inertia_times(inertia, dw) + sp.cross(w, sp.inertia_times(inertia, w)) + sp.cross(c, force)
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
) -> np.ndarray:
    """Generalised forces of the chain for a motion and external loads.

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
    qT = np.ascontiguousarray(_frames_array("q", q, n, model.nq).T)
    qdT = np.ascontiguousarray(_frames_array("qd", qd, n, model.nq).T)
    qddT = np.ascontiguousarray(_frames_array("qdd", qdd, n, model.nq).T)
    loads = _collect_loads(model, f_ext, n)
    g = np.asarray(gravity, dtype=float)
    if g.shape != (3,) or not np.all(np.isfinite(g)):
        raise ParameterError("gravity", "must be a finite (3,) vector in m/s²")

    lab_loads = _check_lab_loads(model, f_ext_lab, n)
    for b0 in range(0, n, BLOCK):
        sl = slice(b0, min(n, b0 + BLOCK))
        _rnea_block(model, data, sl, qT[:, sl], qdT[:, sl], qddT[:, sl], loads, lab_loads, g)
    return data.tau_cm.T.copy()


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
) -> None:
    """The recursion on the frames ``sl`` (component-major inputs (nq, m))."""
    m = qT.shape[1]
    axes, types, offsets = model.axes, model.joint_types, model.offsets
    cq, sq = np.cos(qT[3:]), np.sin(qT[3:])  # revolute dofs 3..23

    # ---------------------------------------------------------------- outward: root J1..J6
    w: sp.Vec = None
    dw: sp.Vec = None
    a: np.ndarray = np.broadcast_to((-g)[:, None], (3, m))
    rot: np.ndarray | None = None  # columns: link axes in the lab; None = identity
    pos = np.zeros((3, m))
    p_full: list[np.ndarray | None] = []
    for j in range(6):
        ax = axes[j]
        off = offsets[j]
        if types[j] == "prismatic":
            p = np.zeros((3, m))
            p += off[:, None]
            p[ax] += qT[j]
            p_full.append(p)
            extra = sp.add(sp.cross(dw, p), sp.cross(w, sp.cross(w, p)))
            extra = sp.add(extra, sp.cross_axis(w, ax, 2.0 * qdT[j]))
            a = a + extra if extra is not None else a.copy()
            a[ax] += qddT[j]
            pos += p if rot is None else sp.matvec(rot, p)
        else:
            pr = off[:, None] if np.any(off) else None
            p_full.append(pr)
            if pr is not None:
                extra = sp.add(sp.cross(dw, pr), sp.cross(w, sp.cross(w, pr)))
                a = a if extra is None else a + extra
                pos += pr if rot is None else sp.matvec(rot, pr)
            c, s = cq[j - 3], sq[j - 3]
            w, dw, a = _revolute_out(ax, c, s, qdT[j], qddT[j], w, dw, a)
            rot = _rot_cm(ax, c, s) if rot is None else sp.rotate_columns(rot, ax, c, s)
    assert w is not None and dw is not None and rot is not None
    ub = model.body_index["upper_body"]
    data.omega[:, ub, sl], data.domega[:, ub, sl], data.accel[:, ub, sl] = w, dw, a
    data.rot[:, :, ub, sl], data.pos[:, ub, sl] = rot, pos

    # ---------------------------------------------------------------- outward: both legs
    # Working vectors (3, 2, m) for (left, right), rotated in place dof after dof.
    lp = model.legs
    qdL = qdT[6:].reshape(2, 9, m).transpose(1, 0, 2)  # (9, 2, m)
    qddL = qddT[6:].reshape(2, 9, m).transpose(1, 0, 2)
    cL = cq[3:].reshape(2, 9, m).transpose(1, 0, 2)
    sL = sq[3:].reshape(2, 9, m).transpose(1, 0, 2)
    lw = np.repeat(w[:, None], 2, axis=1)
    ldw = np.repeat(dw[:, None], 2, axis=1)
    la = np.repeat(a[:, None], 2, axis=1)
    lrot = np.repeat(rot[:, :, None], 2, axis=2)
    lpos = np.repeat(pos[:, None], 2, axis=1)
    for k in range(9):
        ax = axes[6 + k]
        i, j = sp.PLANE[ax]
        c, s, qd, qdd = cL[k], sL[k], qdL[k], qddL[k]
        pk = lp.offset[k]
        if pk is not None:
            la += sp.cross(ldw, pk)
            la += sp.cross(lw, sp.cross(lw, pk))
            lpos += sp.matvec(lrot, pk)
        sp.rotate_in_place(lw, ax, c, s, transpose=True)
        sp.rotate_in_place(ldw, ax, c, s, transpose=True)
        ldw[i] += lw[j] * qd  # + (Rᵀω) × q̇ ẑ
        ldw[j] -= lw[i] * qd
        ldw[ax] += qdd
        lw[ax] += qd
        sp.rotate_in_place(la, ax, c, s, transpose=True)
        sp.rotate_columns_in_place(lrot, ax, c, s)
        if k % 3 == 2:
            bodies = slice(1 + k // 3, 7, 3)  # left, right of this segment (BODIES order)
            data.omega[:, bodies, sl], data.domega[:, bodies, sl], data.accel[:, bodies, sl] = lw, ldw, la
            data.rot[:, :, bodies, sl], data.pos[:, bodies, sl] = lrot, lpos
    bl = _block_loads(loads, sl)
    if lab_loads:
        _add_lab_loads(model, data, lab_loads, bl, sl, m)

    # ---------------------------------------------------------------- inward: both legs
    f = np.zeros((3, 2, m))
    mom = np.zeros((3, 2, m))
    for k in range(8, -1, -1):
        if k < 8:  # the child link k + 1: R f_{k+1}, R n_{k+1} + P_{k+1} × R f_{k+1}
            axc = axes[6 + k + 1]
            sp.rotate_in_place(f, axc, cL[k + 1], sL[k + 1], transpose=False)
            sp.rotate_in_place(mom, axc, cL[k + 1], sL[k + 1], transpose=False)
            pc = lp.offset[k + 1]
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
    sp.rotate_in_place(f, axes[6], cL[0], sL[0], transpose=False)
    sp.rotate_in_place(mom, axes[6], cL[0], sL[0], transpose=False)
    p0 = lp.offset[0]
    if p0 is not None:
        mom += sp.cross(p0, f)
    fr: np.ndarray = f.sum(axis=1)
    nr: np.ndarray = mom.sum(axis=1)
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
                sp.rotate_in_place(fr, axc, cq[j - 2], sq[j - 2], transpose=False)
                sp.rotate_in_place(nr, axc, cq[j - 2], sq[j - 2], transpose=False)
            pc = p_full[j + 1]
            if pc is not None:
                nr += sp.cross(pc, fr)
        data.tau_cm[j, sl] = nr[axes[j]] if types[j] == "revolute" else fr[axes[j]]

    # ---------------------------------------------------------------- lab-frame joint loads
    r = data.rot[..., sl]
    data.f_lab[..., sl] = sp.matvec(r, data.f_local[..., sl])
    data.n_lab[..., sl] = sp.matvec(r, data.n_local[..., sl])


def _revolute_out(
    ax: int, c: np.ndarray, s: np.ndarray, qd: np.ndarray, qdd: np.ndarray, w: sp.Vec, dw: sp.Vec,
    a: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One revolute step outward (the offset terms already added to ``a``)."""
    wr = sp.to_child(ax, c, s, w)
    dwn = sp.add(sp.to_child(ax, c, s, dw), sp.cross_axis(wr, ax, qd))
    shape = np.broadcast_shapes(c.shape, a.shape[1:])
    if wr is None:
        wr = np.zeros((3, *shape))
    if dwn is None:
        dwn = np.zeros((3, *shape))
    wr[ax] += qd
    dwn[ax] += qdd
    an = sp.to_child(ax, c, s, a)
    assert an is not None
    return wr, dwn, an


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
