"""Recursive Newton-Euler inverse dynamics of the chain: the paper's RNEA (its appendix; Craig
1986, Luh, Walker & Paul 1980), vectorised over frames, the two legs and the seven segments,
looping over the joints only.

The appendix's recursion, per dof i+1 with parent i (vectors resolved in the link's own frame,
``ẑ`` the joint's own axis Y, X or Z, ``R = Rot(ẑ, q)``):
outward ``ω_{i+1} = Rᵀω_i + q̇ ẑ``, ``ω̇_{i+1} = Rᵀω̇_i + Rᵀω_i × q̇ ẑ + q̈ ẑ`` (revolute; prismatic:
ω, ω̇ carried over), ``v̇_{i+1} = Rᵀ(ω̇_i × P + ω_i × (ω_i × P) + v̇_i)`` (+ ``2ω × ḋ ẑ + d̈ ẑ``
prismatic), ``v̇_c = ω̇ × P_c + ω × (ω × P_c) + v̇``, ``F = m v̇_c``, ``N = I_c ω̇ + ω × I_c ω``;
gravity enters as the base acceleration ``v̇_0 = -g``. Inward: ``f_i = F_i + Σ_children R f_c -
f_app``, ``n_i = N_i + P_c × F_i + Σ_children (R n_c + P × R f_c) - n_app``, ``τ = n·ẑ``
(revolute) or ``f·ẑ`` (prismatic). ``f_app``, ``n_app`` are the applied external load on the link
(the ground reaction), so Craig's ``f_{N+1} = -f_app`` (what the foot exerts on the ground).

How it is evaluated here (the same sums, grouped): every revolute triple of the chain (J4..J6,
each hip, knee and ankle) is ``Rot(y, a) Rot(x, b) Rot(z, c)`` with its three joints at one
point and its first two links massless, so the appendix's three steps through it compose
exactly into one, with ``R = Rot(y, a) Rot(x, b) Rot(z, c)`` and, in the segment's frame,
``u_y = Rᵀŷ`` (the proximal Y axis) and ``u_x = Rot(z, c)ᵀx̂`` (the floating X axis):

- ``ω = Rᵀω_p + ω_r`` with ``ω_r = ȧ u_y + ḃ u_x + ċ ẑ``;
- ``ω̇ = Rᵀω̇_p + (Rᵀω_p) × ω_r + ä u_y + b̈ u_x + c̈ ẑ + ȧḃ (u_y × u_x) + ċ (ȧ u_y + ḃ u_x) × ẑ``;
- ``v̇ = Rᵀ(ω̇_p × P + ω_p × (ω_p × P) + v̇_p)``;
- inward ``f_p += R f``, ``n_p += R n + P × R f``; the triple's three τ are the segment's ``n``
  projected: ``(n·u_y, n·u_x, n·ẑ)``.

J1..J3 (the base does not rotate) give ``v̇_ub = Rᵀ(d̈ - g)`` and τ = the upper body's joint
force in the lab. The triple-local terms (``R``, ``ω_r``, the ``ω̇`` terms) are computed for all
seven triples at once, the recursion proper is three steps for both legs, and the seven segment
wrenches are one batch between the passes. ``core.rnea_appendix`` keeps the per-dof recursion
as written in the appendix; the tests check that both agree to rounding (1e-12).

``f_i``, ``n_i`` are the force and moment the parent link exerts on link i at its origin: at a
joint, what the proximal segment exerts on the distal one, i.e. the INTERNAL (net muscle)
moment. The external moment is its negative. See docs/dynamics.md.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from functools import lru_cache
from typing import Literal

import numpy as np

from core import spatial as sp
from core.errors import ParameterError
from core.model import SIDES, ChainData, ChainModel, TreeParams

GRAVITY = (0.0, 0.0, -9.81)
"""Lab frame, m/s² (Z up)."""

Frame = Literal["distal", "proximal", "lab"]
Convention = Literal["internal", "external"]
Load = tuple[np.ndarray, np.ndarray]
Arrays3 = tuple[np.ndarray, np.ndarray, np.ndarray]
LabLoad = Arrays3
Moving = dict[int, Arrays3]

BLOCK = 4000
"""Frames per block: each numpy call serves a whole block (its fixed cost is shared by many
frames) and a block's working set stays in the CPU cache."""
BUFSIZE = 1024
"""numpy ufunc buffer size (elements) during :func:`rnea`, see there."""


# ------------------------------------------------------------------------------ helpers


def _frames_array(name: str, x: object, n: int, width: int) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(name, "must be a numeric array") from exc
    if a.shape != (n, width):
        raise ParameterError(name, f"must have shape ({n}, {width}), got {a.shape}")
    return a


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


ALL = (True, True, True)


@lru_cache(maxsize=64)
def _cross_terms(
    nz_a: tuple[bool, bool, bool], nz_b: tuple[bool, bool, bool]
) -> tuple[list[int], np.ndarray, np.ndarray, int]:
    """The products of a × b that may be non-zero: (rows of out, of a, of b, how many are added),
    the added ones (out[i] += a[j] b[k]) before the subtracted ones (out[i] -= a[k] b[j]); the
    rows of a and b as index arrays (``take`` converts a list on every call)."""
    plus = [(i, j, k) for i, j, k in _CYCLIC if nz_a[j] and nz_b[k]]
    minus = [(i, k, j) for i, j, k in _CYCLIC if nz_a[k] and nz_b[j]]
    rows = plus + minus
    return ([r[0] for r in rows], np.array([r[1] for r in rows], dtype=np.intp),
            np.array([r[2] for r in rows], dtype=np.intp), len(plus))


_CYCLIC = ((0, 1, 2), (1, 2, 0), (2, 0, 1))
_BATCH_MAX = 1024
"""Largest row (elements of one component) for which :func:`_add_cross` and :func:`_dot` take
all products in one call (measured: beyond it the gathered copies cost more than the calls saved)."""


def _add_cross(
    out: np.ndarray, a: np.ndarray, b: np.ndarray, tmp: np.ndarray | None = None,
    nz_a: tuple[bool, bool, bool] = ALL, nz_b: tuple[bool, bool, bool] = ALL,
) -> None:
    """out += a × b, component-major (3, *batch), broadcasting; tmp: scratch of out[0]'s shape
    (or None). nz_a, nz_b: the components that may be non-zero (products with a zero one are
    skipped). Small batches: every product in one numpy call; each component still gets
    out[i] + a[j] b[k] - a[k] b[j] in that order (the same sums as one component at a time)."""
    if out[0].size > _BATCH_MAX:  # large rows: one component at a time (fewer, cheaper copies)
        t = np.empty(out.shape[1:]) if tmp is None else tmp
        for i, j, k in _CYCLIC:
            if nz_a[j] and nz_b[k]:
                out[i] += np.multiply(a[j], b[k], out=t)
            if nz_a[k] and nz_b[j]:
                out[i] -= np.multiply(a[k], b[j], out=t)
        return
    rows, ra, rb, n_plus = _cross_terms(nz_a, nz_b)
    if not rows:
        return
    prod = np.multiply(a.take(ra, axis=0), b.take(rb, axis=0))
    for sel, op in ((slice(0, n_plus), np.add), (slice(n_plus, len(rows)), np.subtract)):
        ix = rows[sel]
        if ix == [0, 1, 2]:
            op(out, prod[sel], out=out)
        else:
            for r, i in zip(range(sel.start, sel.stop), ix, strict=True):
                op(out[i], prod[r], out=out[i])


def _dot(
    a: np.ndarray, b: np.ndarray, out: np.ndarray, tmp: np.ndarray | None = None,
    nz_b: tuple[bool, bool, bool] = ALL,
) -> np.ndarray:
    """out = a · b, component-major (3, *batch) -> (*batch); nz_b as in :func:`_add_cross`; tmp:
    scratch of out's shape (or None). Small batches: the products in one call, then summed in
    component order (the same sums)."""
    ks = [k for k in range(3) if nz_b[k]]
    if not ks:
        out[...] = 0.0
        return out
    if out.size > _BATCH_MAX:  # large rows: one component at a time
        t = np.empty(out.shape) if tmp is None else tmp
        np.multiply(a[ks[0]], b[ks[0]], out=out)
        for k in ks[1:]:
            out += np.multiply(a[k], b[k], out=t)
        return out
    prod = np.multiply(a, b) if len(ks) == 3 else np.multiply(a.take(ks, axis=0), b.take(ks, axis=0))
    if len(ks) == 1:
        np.copyto(out, prod[0])
        return out
    np.add(prod[0], prod[1], out=out)
    if len(ks) == 3:
        out += prod[2]
    return out


def _sub_scaled(
    out: np.ndarray, v: np.ndarray, s: np.ndarray, nz: tuple[bool, bool, bool], tmp: np.ndarray
) -> None:
    """out -= v s, v component-major (3, *batch) with non-zero components nz, s (*batch)."""
    if all(nz):
        out -= np.multiply(v, s, out=tmp)
        return
    for k in range(3):
        if nz[k]:
            out[k] -= np.multiply(v[k], s, out=tmp[k])


def _rotate(
    out: np.ndarray, r: np.ndarray, x: np.ndarray, tmp: np.ndarray, *, transpose: bool, spec: str
) -> None:
    """out = Rᵀx (``transpose``) or R x, component-major and broadcasting: r (3, 3, *batch), x (3,
    *batch) or (3, n_vectors, *batch) (then out (3, n_vectors, *batch)); tmp: scratch of out's
    shape; spec: the same product as an einsum. Summed in component order either way (the same
    values): rows of ``_ROTATE_MIN`` to ``_ROTATE_MAX`` frames in three multiplies and two adds,
    shorter and longer ones by einsum (measured: einsum takes about twice as long on rows of
    600-2,048 frames, less beyond; on short rows its one call costs half the five)."""
    if not _ROTATE_MIN < out.shape[-1] <= _ROTATE_MAX:
        np.einsum(spec, r, x, out=out)
        return
    extra = x.ndim > r.ndim - 1
    for k in range(3):
        rk = r[k] if transpose else r[:, k]
        if extra:
            rk = rk[:, None]
        if k == 0:
            np.multiply(rk, x[0][None], out=out)
        else:
            out += np.multiply(rk, x[k][None], out=tmp)


_ROTATE_MIN, _ROTATE_MAX = 256, 2048


# -------------------------------------------------------------------------------- RNEA


def rnea(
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
    inputs = prepare(model, data, q, qd, qdd, f_ext, f_ext_lab, gravity, offset_motion)
    # numpy's buffered ufunc loop copies operands whose rows are shorter than its buffer (8192
    # elements by default) when they are not contiguous, as the block views here are: with a
    # buffer no longer than a block's row the loops run in place (about 2x faster per call).
    old = np.setbufsize(BUFSIZE)
    try:
        return run_blocks(model, data, inputs, _tree_block, BLOCK, triple_major=True)
    finally:
        np.setbufsize(old)


Inputs = tuple[
    np.ndarray, np.ndarray, np.ndarray, dict[int, Load], dict[int, LabLoad], np.ndarray, Moving | None
]
Block = Callable[
    [ChainModel, ChainData, slice, np.ndarray, np.ndarray, np.ndarray, dict[int, Load], dict[int, LabLoad],
     np.ndarray, Moving | None],
    None,
]


def prepare(
    model: ChainModel,
    data: ChainData,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    f_ext: Mapping[str, Load] | None,
    f_ext_lab: Mapping[str, LabLoad] | None,
    gravity: tuple[float, float, float] | np.ndarray,
    offset_motion: Mapping[str, Arrays3] | None,
) -> Inputs:
    """Checked inputs of :func:`rnea`: q, qd, qdd (n, nq); loads: body index -> component-major
    (force (3, n), moment (3, n)); lab loads: body index -> frame-major (force, point, moment);
    gravity (3,); moving joint origins: leg dof k (0, 3, 6) -> three (3, 2, n) arrays."""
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
    return q, qd, qdd, loads, lab_loads, g, moving


def run_blocks(
    model: ChainModel, data: ChainData, inputs: Inputs, block: Block, size: int, *,
    triple_major: bool = False,
) -> np.ndarray:
    """Run ``block`` on consecutive blocks of ``size`` frames, the inputs component-major (nq, m),
    their rows in dof order or ``triple_major`` (see :func:`_triples`); returns tau (n, nq)."""
    q, qd, qdd, loads, lab_loads, g, moving = inputs
    n = data.n_frames
    for b0 in range(0, n, size):
        sl = slice(b0, min(n, b0 + size))
        m = sl.stop - sl.start
        q_b, qd_b, qdd_b = (_buf(data, f"in{i}", (model.nq, m)) for i in range(3))  # (nq, m)
        for x, xb in ((q, q_b), (qd, qd_b), (qdd, qdd_b)):
            if triple_major:  # the translations, then a, b, c of the seven triples
                np.copyto(xb[:3], x[sl, :3].T)
                np.copyto(xb[3:].reshape(3, 7, m), x[sl, 3:].reshape(m, 7, 3).transpose(2, 1, 0))
            else:
                np.copyto(xb, x[sl].T)
        mv = moving if moving is None or m == n else {  # one block: the arrays as they are
            k: (p[..., sl], pd[..., sl], pdd[..., sl]) for k, (p, pd, pdd) in moving.items()}
        block(model, data, sl, q_b, qd_b, qdd_b, loads, lab_loads, g, mv)
    return data.tau_cm.T.copy()


def _collect_offset_motion(offset_motion: Mapping[str, Arrays3] | None, n: int) -> Moving | None:
    """joint -> (p, ṗ, p̈) -> leg dof k (0 hip, 3 knee, 6 ankle) -> three (3, 2, n) arrays."""
    if not offset_motion:
        return None
    first = {"hip": 0, "knee": 3, "ankle": 6}
    buf = np.empty((3, 3, 3, 2, n))  # [hip, knee, ankle][p, ṗ, p̈] (3, 2, n), one block for one NaN check
    given: dict[int, set[int]] = {}  # joint (0 hip, 1 knee, 2 ankle) -> the sides filled in
    for joint, arrays in offset_motion.items():
        side, _, name = joint.partition("_")
        if side not in SIDES or name not in first:
            raise ParameterError("offset_motion", f"unknown leg joint {joint!r}")
        j, s = first[name] // 3, SIDES.index(side)
        for i, a in enumerate(arrays):
            buf[j, i, :, s] = _frames_array(f"offset_motion.{joint}", a, n, 3).T
        given.setdefault(j, set()).add(s)
    used = sorted(given)
    if any(len(given[j]) < len(SIDES) for j in used) or np.isnan(
        buf[used] if len(used) < 3 else buf
    ).all(axis=(2, 4)).any():
        raise ParameterError("offset_motion", "give both sides of a joint, or neither")
    return {3 * j: (buf[j, 0], buf[j, 1], buf[j, 2]) for j in used}


def _collect_loads(model: ChainModel, f_ext: Mapping[str, Load] | None, n: int) -> dict[int, Load]:
    """f_ext -> body index -> component-major (force (3, n), moment (3, n)), summed per body."""
    loads: dict[int, Load] = {}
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
        b = model.body_index[body]
        old = loads.get(b)
        loads[b] = (fl, ml) if old is None else (old[0] + fl, old[1] + ml)
    return loads


def _check_lab_loads(
    model: ChainModel, f_ext_lab: Mapping[str, LabLoad] | None, n: int
) -> dict[int, LabLoad]:
    out: dict[int, LabLoad] = {}
    for body, load in (f_ext_lab or {}).items():
        if body not in model.body_index:
            raise ParameterError("f_ext_lab", f"unknown body {body}")
        try:
            force, point, moment = load
        except (TypeError, ValueError) as exc:
            raise ParameterError(f"f_ext_lab.{body}", "must be (force, point, free_moment)") from exc
        out[model.body_index[body]] = (
            _frames_array(f"f_ext_lab.{body}.force", force, n, 3),
            _frames_array(f"f_ext_lab.{body}.point", point, n, 3),
            _frames_array(f"f_ext_lab.{body}.moment", moment, n, 3),
        )
    return out


# ------------------------------------------------------------------- the collapsed recursion


def _buf(data: ChainData, name: str, shape: tuple[int, ...]) -> np.ndarray:
    """A named scratch array kept in ``data`` between calls: the per-block temporaries are not
    reallocated (fresh memory costs a page fault per 4 KiB on first touch)."""
    key = (name, shape)
    a = data.scratch.get(key)
    if a is None:
        a = data.scratch[key] = np.empty(shape)
    return a


def _triples(
    data: ChainData, qT: np.ndarray, qdT: np.ndarray, qddT: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The seven Y-X-Z triples at once (t = 0 root J4..J6, 1..3 left hip/knee/ankle, 4..6 right;
    triple t ends in body t). Inputs (24, m) triple-major: rows 0-2 the translations, 3-9 the
    first angle a of the seven triples, 10-16 b, 17-23 c (each a contiguous (7, m) array).
    Returns R (3, 3, 7, m), ω_r (3, 7, m) rad/s and the ω̇ terms of the triple's own rates
    (3, 7, m) rad/s², both in the segment frame, and cos c, sin c (7, m)."""
    m = qT.shape[1]
    cq = np.cos(qT[3:], out=_buf(data, "cos", (21, m)))
    sq = np.sin(qT[3:], out=_buf(data, "sin", (21, m)))
    ca, cb, cc = cq[0:7], cq[7:14], cq[14:21]
    sa, sb, sc = sq[0:7], sq[7:14], sq[14:21]
    da, db, dc = qdT[3:10], qdT[10:17], qdT[17:24]
    dda, ddb, ddc = qddT[3:10], qddT[10:17], qddT[17:24]
    t = _buf(data, "t7", (7, m))
    sasb = np.multiply(sa, sb, out=_buf(data, "t7b", (7, m)))
    casb = np.multiply(ca, sb, out=_buf(data, "t7c", (7, m)))
    r = _buf(data, "rel", (3, 3, 7, m))
    np.multiply(ca, cc, out=r[0, 0])
    r[0, 0] += np.multiply(sasb, sc, out=t)
    np.multiply(sasb, cc, out=r[0, 1])
    r[0, 1] -= np.multiply(ca, sc, out=t)
    np.multiply(sa, cb, out=r[0, 2])
    np.multiply(cb, sc, out=r[1, 0])
    np.multiply(cb, cc, out=r[1, 1])
    np.negative(sb, out=r[1, 2])
    np.multiply(casb, sc, out=r[2, 0])
    r[2, 0] -= np.multiply(sa, cc, out=t)
    np.multiply(sa, sc, out=r[2, 1])
    r[2, 1] += np.multiply(casb, cc, out=t)
    np.multiply(ca, cb, out=r[2, 2])
    # u_y = R[1, :] (row 1), u_x = (cos c, -sin c, 0)
    w = _buf(data, "w_rel", (3, 7, m))
    np.multiply(da, r[1, 0], out=w[0])
    w[0] += np.multiply(db, cc, out=t)
    np.multiply(da, r[1, 1], out=w[1])
    w[1] -= np.multiply(db, sc, out=t)
    np.multiply(da, r[1, 2], out=w[2])
    w[2] += dc
    # ä u_y + b̈ u_x + c̈ ẑ + ȧḃ (u_y × u_x) + ċ (ω_r[0], ω_r[1], ·) × ẑ, u_y × u_x = (-sb sc, -sb cc, -cb)
    dw = _buf(data, "dw_rel", (3, 7, m))
    ab = np.multiply(da, db, out=sasb)
    absb = np.multiply(ab, sb, out=casb)
    np.multiply(dda, r[1, 0], out=dw[0])
    dw[0] += np.multiply(ddb, cc, out=t)
    dw[0] -= np.multiply(absb, sc, out=t)
    dw[0] += np.multiply(dc, w[1], out=t)
    np.multiply(dda, r[1, 1], out=dw[1])
    dw[1] -= np.multiply(ddb, sc, out=t)
    dw[1] -= np.multiply(absb, cc, out=t)
    dw[1] -= np.multiply(dc, w[0], out=t)
    np.multiply(dda, r[1, 2], out=dw[2])
    dw[2] += ddc
    dw[2] -= np.multiply(ab, cb, out=t)
    return r, w, dw, cc, sc


def _leg_offset(
    model: ChainModel, moving: Moving | None, k: int
) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None, tuple[bool, bool, bool]]:
    """Leg joint k (0 hip, 1 knee, 2 ankle): P (3, 2, 1 or m) m or None (zero), ṗ, p̈ (None:
    constant) and which components of P may be non-zero."""
    if moving and 3 * k in moving:
        return (*moving[3 * k], ALL)
    return model.tree.offset[k], None, None, model.tree.offset_nz[k]


def _tree_block(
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
    """The recursion on the frames ``sl`` (component-major inputs (nq, m)), straight into data."""
    m = qT.shape[1]
    st = data.state[..., sl]  # (3, 6, 7, m): ω, ω̇, the rows of the lab rotation, v̇
    wr = data.wrench[..., sl]  # (3, 2, 7, m): f, n
    pos = data.pos[..., sl]  # (3, 7, m)
    tc = data.tau_cm[:, sl]  # (24, m)
    rel, w_r, dw_r, cc, sc = _triples(data, qT, qdT, qddT)
    t2, t2b = _buf(data, "t2", (2, m)), _buf(data, "t2b", (2, m))
    t32, t352 = _buf(data, "t32", (3, 2, m)), _buf(data, "t352", (3, 5, 2, m))

    # ------------------------------------------------ outward: J1..J3 (R = I, ω = 0), J4..J6
    st[:, 0, 0] = w_r[:, 0]
    st[:, 1, 0] = dw_r[:, 0]
    st[:, 2:5, 0] = rel[:, :, 0].swapaxes(0, 1)
    base = _buf(data, "base", (3, m))  # d̈ - g, lab
    for ax, dof in ((0, 1), (1, 0), (2, 2)):
        np.subtract(qddT[dof], g[ax], out=base[ax])
        pos[ax, 0] = qT[dof]
    np.einsum("ikm,im->km", rel[:, :, 0], base, out=st[:, 5, 0])  # one body: einsum at any length

    # ------------------------------------------------ outward: hip, knee, ankle of both legs
    a = _buf(data, "a_o", (3, 2, m))  # the parent's v̇, then its joint origin's (the transfer)
    for k in range(3):
        child = slice(1 + k, 7, 3)
        parent = slice(0, 1) if k == 0 else slice(k, 7, 3)
        x = st[:, :, parent]  # the parent's state, read in place (for the hips: broadcast)
        w, dw = x[:, 0], x[:, 1]
        np.copyto(a, x[:, 5])
        p, pd, pdd, nz = _leg_offset(model, moving, k)
        pc = pos[:, child]
        if p is not None:  # v̇ += ω̇ × P + ω (ω·P) - P (ω·ω); origin += R_lab P
            _add_cross(a, dw, p, t2, ALL, nz)
            a += np.multiply(w, _dot(w, p, t2b, t2, nz), out=t32)
            _sub_scaled(a, p, _dot(w, w, t2b, t2), nz, t32)
            np.copyto(pc, pos[:, parent])
            for j in range(3):
                if nz[j]:
                    pc += np.multiply(x[j, 2:5], p[j], out=t32)
        else:
            pc[...] = pos[:, parent]
        if pd is not None and pdd is not None:  # a moving origin: + 2 ω × ṗ + p̈
            _add_cross(a, w, np.multiply(pd, 2.0, out=_buf(data, "pd2", (3, 2, m))), t2)
            a += pdd
        y = st[:, :, child]
        _rotate(y[:, :5], rel[:, :, child], x[:, :5], t352, transpose=True, spec="kjsm,kvsm->jvsm")
        _rotate(y[:, 5], rel[:, :, child], a, t32, transpose=True, spec="kjsm,ksm->jsm")
        _add_cross(y[:, 1], y[:, 0], w_r[:, child], t2)
        y[:, 1] += dw_r[:, child]
        y[:, 0] += w_r[:, child]

    # ------------------------------------------------ the seven segment wrenches, less the loads
    _wrenches(data, model.tree, st, wr, m)
    for b, (fl, ml) in loads.items():
        wr[:, 0, b] -= fl[:, sl]
        wr[:, 1, b] -= ml[:, sl]
    for b, (force, point, moment) in lab_loads.items():
        fl, ml = _lab_load(st[:, :, b], pos[:, b], force[sl].T, point[sl].T, moment[sl].T)
        wr[:, 0, b] -= fl
        wr[:, 1, b] -= ml

    # ------------------------------------------------ inward: ankle, knee, hip, then the root
    u, t322 = _buf(data, "u", (3, 2, 2, m)), _buf(data, "t322", (3, 2, 2, m))
    for k in (2, 1, 0):
        child = slice(1 + k, 7, 3)
        _rotate(u, rel[:, :, child], wr[:, :, child], t322, transpose=False, spec="ijsm,jvsm->ivsm")
        p, _, _, nz = _leg_offset(model, moving, k)
        if p is not None:
            _add_cross(u[:, 1], p, u[:, 0], t2, nz, ALL)
        if k:
            wr[:, :, slice(k, 7, 3)] += u
        else:
            wr[:, :, 0] += u[:, :, 0]
            wr[:, :, 0] += u[:, :, 1]

    # ------------------------------------------------ τ and the lab-frame joint loads
    nm = wr[:, 1]
    np.einsum("ibm,ibm->bm", rel[1], nm, out=tc[3::3])  # n · u_y
    np.multiply(cc, nm[0], out=tc[4::3])  # n · u_x
    tc[4::3] -= np.multiply(sc, nm[1], out=_buf(data, "t7", (7, m)))
    tc[5::3] = nm[2]
    wl = data.wrench_lab[..., sl]
    np.einsum("kibm,kvbm->ivbm", st[:, 2:5], wr, out=wl)
    for ax, dof in ((0, 1), (1, 0), (2, 2)):
        tc[dof] = wl[ax, 0, 0]


def _wrenches(data: ChainData, tp: TreeParams, st: np.ndarray, wr: np.ndarray, m: int) -> None:
    """wr[:, 0] = F = m v̇_c, wr[:, 1] = N + P_c × F (about the origin) for all seven segments."""
    w, dw, a = st[:, 0], st[:, 1], st[:, 5]
    f, nm = wr[:, 0], wr[:, 1]
    c, nz = tp.com, tp.com_nz
    t, tb = _buf(data, "t7", (7, m)), _buf(data, "t7b", (7, m))
    t37 = _buf(data, "t37", (3, 7, m))
    np.copyto(f, a)  # v̇_c = v̇ + ω̇ × c + ω (ω·c) - c (ω·ω)
    _add_cross(f, dw, c, t, ALL, nz)
    f += np.multiply(w, _dot(w, c, tb, t, nz), out=t37)
    _sub_scaled(f, c, _dot(w, w, tb, t), nz, t37)
    f *= tp.mass
    if tp.inertia.ndim == 3:  # principal axes: the diagonal only
        np.multiply(tp.inertia, dw, out=nm)
        iw = np.multiply(tp.inertia, w, out=t37)
    else:
        ins = tp.inertia[..., 0]
        np.einsum("ijb,jbm->ibm", ins, dw, out=nm)
        iw = np.einsum("ijb,jbm->ibm", ins, w, out=t37)
    _add_cross(nm, w, iw, t)
    _add_cross(nm, c, f, t, nz, ALL)


def _lab_load(
    state: np.ndarray, origin: np.ndarray, force: np.ndarray, point: np.ndarray, moment: np.ndarray
) -> Load:
    """:func:`external_load_local` component-major: state (3, 6, m) of the body (state[k, 2 + i] =
    R[i, k]), origin (3, m), force, point, moment (3, m) lab -> (force, moment) (3, m) local."""
    no_contact = np.all(force == 0.0, axis=0) & ~np.isfinite(point)
    arm = np.subtract(point, origin)
    arm[no_contact] = 0.0
    m_lab = moment + sp.cross(arm, force)
    rows = state[:, 2:5]
    return np.einsum("kim,im->km", rows, force), np.einsum("kim,im->km", rows, m_lab)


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
