"""Rotation helpers and component-major 3-vector algebra for the dynamics.

Two layouts appear here:

- frame-major, the project-wide convention: vectors ``(n, 3)``, rotations ``(n, 3, 3)`` whose
  columns are the axes of the rotated frame (``R_ij``, ``x_parent = R @ x_child``);
- component-major, used inside the RNEA only: a vector is ``(3, *batch)`` and a rotation
  ``(3, 3, *batch)`` (``R[i, j]`` is row i, column j); each component is a contiguous row, so an
  operation on it is one fast numpy call over all frames (and both legs).

Elementary rotations are about a coordinate axis ``a`` (0 = x, 1 = y, 2 = z) and act in the
plane of the two other axes ``(i, j)`` in cyclic order (x: (y, z), y: (z, x), z: (x, y)):
``Rot(a, θ)`` maps ``e_i -> c e_i + s e_j`` and ``e_j -> -s e_i + c e_j``.
"""

from __future__ import annotations

from typing import overload

import numpy as np

PLANE = ((1, 2), (2, 0), (0, 1))
"""The two other axes (i, j) of each axis, in cyclic order."""


# --------------------------------------------------------------------- frame-major helpers


def rot_axis(axis: int, angle: np.ndarray | float) -> np.ndarray:
    """Elementary rotation ``Rot(axis, angle)``; angle (n,) rad -> (n, 3, 3), scalar -> (3, 3)."""
    a = np.asarray(angle, dtype=float)
    c, s = np.cos(a), np.sin(a)
    i, j = PLANE[axis]
    r = np.zeros((*a.shape, 3, 3))
    r[..., axis, axis] = 1.0
    r[..., i, i] = c
    r[..., j, j] = c
    r[..., j, i] = s
    r[..., i, j] = -s
    return r


def rot_yxz(angles: np.ndarray) -> np.ndarray:
    """The paper's eq. 2: ``Rot(y, θ1) Rot(x, θ2) Rot(z, θ3)``; (n, 3) rad -> (n, 3, 3), (3,) -> (3, 3)."""
    a = np.asarray(angles, dtype=float)
    return rot_axis(1, a[..., 0]) @ rot_axis(0, a[..., 1]) @ rot_axis(2, a[..., 2])


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrix: ``skew(v) @ w == cross(v, w)``; (..., 3) -> (..., 3, 3)."""
    v = np.asarray(v, dtype=float)
    out = np.zeros((*v.shape[:-1], 3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


# ----------------------------------------------------------------- component-major helpers
# ``None`` stands for an exact zero vector: the RNEA skips the work (massless links, zero
# offsets, a base that does not rotate), which keeps the result bit-identical to the full sum.

Vec = np.ndarray | None


@overload
def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray: ...
@overload
def cross(a: Vec, b: Vec) -> Vec: ...
def cross(a: Vec, b: Vec) -> Vec:
    """a × b for component-major vectors (3, *batch) (broadcasting over the batch)."""
    if a is None or b is None:
        return None
    out = np.empty((3, *np.broadcast_shapes(a.shape[1:], b.shape[1:])))
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]
    return out


def matvec(r: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``R v``: rotation (3, 3, *batch), vector (3, *batch) -> (3, *batch)."""
    return r[:, 0] * v[0] + r[:, 1] * v[1] + r[:, 2] * v[2]


def matvec_t(r: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``R^T v``: rotation (3, 3, *batch), vector (3, *batch) -> (3, *batch)."""
    return r[0] * v[0] + r[1] * v[1] + r[2] * v[2]


def inertia_times(inertia: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``I w`` for a symmetric (3, 3, *batch) tensor and a (3, *batch) vector."""
    return inertia[:, 0] * w[0] + inertia[:, 1] * w[1] + inertia[:, 2] * w[2]


def rotate_in_place(v: np.ndarray, axis: int, c: np.ndarray, s: np.ndarray, *, transpose: bool) -> None:
    """v <- Rot(axis, θ)^T v (transpose=True: parent -> child frame) or Rot(axis, θ) v, in place."""
    i, j = PLANE[axis]
    if transpose:
        t = c * v[i] + s * v[j]
        v[j] *= c
        v[j] -= s * v[i]
    else:
        t = c * v[i] - s * v[j]
        v[j] *= c
        v[j] += s * v[i]
    v[i] = t
