"""The paper's chain as a tree: an immutable ``ChainModel`` and its ``ChainData`` workspace.

Degrees of freedom (nq = 24), in this order (the paper's J1..J15, extended to both legs):

====  ================  ==========  ====  =======================================
dof   name              type        axis  joint origin in the parent body frame
====  ================  ==========  ====  =======================================
0-2   root_ty/tx/tz     prismatic   Y,X,Z lab origin (q = pelvis origin y, x, z, m)
3-5   root_ry/rx/rz     revolute    Y,X,Z 0 (upper-body orientation in the lab)
6-8   left_hip_y/x/z    revolute    Y,X,Z ``offsets["left_hip"]``, upper-body frame
9-11  left_knee_y/x/z   revolute    Y,X,Z ``offsets["left_knee"]``, left-thigh frame
12-14 left_ankle_y/x/z  revolute    Y,X,Z ``offsets["left_ankle"]``, left-shank frame
15-23 right_...         as left
====  ================  ==========  ====  =======================================

Each revolute triple is the Cardan sequence ``R_IJ = Rot(y, q1) Rot(x, q2) Rot(z, q3)`` with
its three joints at one point; only the last link of a triple carries a mass (the segment):
dof 5 = ``upper_body``, 8 = ``left_thigh``, 11 = ``left_shank``, 14 = ``left_foot`` and so on.
Segment frames: x anterior, y left, z proximal/up (the foot: x heel->toe, z up).

"Joints" (the anatomical ones, whose loads are reported): ``root`` (lab -> upper body through
J1..J6: the residual), ``left_hip``, ``left_knee``, ``left_ankle``, ``right_...``; joint k has
the distal body ``BODIES[k]`` and ``model.joint_index[joint]`` is the slice of its dofs.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from types import MappingProxyType

import numpy as np

from core.errors import ParameterError
from core.segments import SegmentInertia

SIDES = ("left", "right")
LEG_JOINTS = ("hip", "knee", "ankle")
LEG_SEGMENTS = ("thigh", "shank", "foot")
BODIES = ("upper_body", "left_thigh", "left_shank", "left_foot", "right_thigh", "right_shank", "right_foot")
JOINTS = ("root", "left_hip", "left_knee", "left_ankle", "right_hip", "right_knee", "right_ankle")
PROXIMAL = {
    "root": "lab",
    **{f"{s}_hip": "upper_body" for s in SIDES},
    **{f"{s}_knee": f"{s}_thigh" for s in SIDES},
    **{f"{s}_ankle": f"{s}_shank" for s in SIDES},
}
_PROXIMAL: Mapping[str, str] = MappingProxyType(dict(PROXIMAL))  # read-only: shared by every model
OFFSET_KEYS = tuple(f"{s}_{j}" for s in SIDES for j in LEG_JOINTS)
TRIPLE_AXES = (1, 0, 2)  # y, x, z


@dataclass(frozen=True)
class LegParams:
    """The two legs' link parameters stacked side by side (component-major, for the RNEA).

    Per leg dof k (0..8): offset[k] (3, 2, 1) m or None when zero on both sides; per leg dof
    that carries a segment: mass (2, 1) kg, com (3, 2, 1) m, inertia (3, 3, 2, 1) kg·m², or
    its diagonal (3, 2, 1) when both sides' tensors are diagonal (None when massless).
    """

    offset: tuple[np.ndarray | None, ...]
    mass: tuple[np.ndarray | None, ...]
    com: tuple[np.ndarray | None, ...]
    inertia: tuple[np.ndarray | None, ...]


def _leg_params(offsets: np.ndarray, mass: np.ndarray, com: np.ndarray, inertia: np.ndarray) -> LegParams:
    off: list[np.ndarray | None] = []
    ms: list[np.ndarray | None] = []
    cs: list[np.ndarray | None] = []
    ins: list[np.ndarray | None] = []
    for k in range(9):
        dofs = [6 + k, 15 + k]
        o = offsets[dofs].T[:, :, None].copy()
        off.append(None if not np.any(o) else o)
        if np.any(mass[dofs]) or np.any(inertia[dofs]):
            ms.append(mass[dofs][:, None].copy())
            cs.append(com[dofs].T[:, :, None].copy())
            full = np.moveaxis(inertia[dofs], 0, -1)[:, :, :, None]
            diagonal = not np.any(full[~np.eye(3, dtype=bool)])
            # A principal-axis tensor (the usual table) is kept as its diagonal (3, 2, 1).
            ins.append(np.einsum("ii...->i...", full).copy() if diagonal else full.copy())
        else:
            ms.append(None)
            cs.append(None)
            ins.append(None)
    return LegParams(tuple(off), tuple(ms), tuple(cs), tuple(ins))


@dataclass(frozen=True)
class TreeParams:
    """The seven segments and the six leg joints stacked for the RNEA's batched steps
    (component-major, body order ``BODIES``).

    mass (7, 1) kg; com (3, 7, 1) m; inertia (3, 7, 1) kg·m², the diagonals, when every tensor
    is diagonal, else (3, 3, 7, 1); offset[k] for k = 0 hip, 1 knee, 2 ankle: (3, 2, 1) m
    (left, right), None when zero on both sides. com_nz, offset_nz[k]: which components are
    not zero (the products with a zero component are skipped: the same sum).
    """

    mass: np.ndarray
    com: np.ndarray
    inertia: np.ndarray
    offset: tuple[np.ndarray | None, ...]
    com_nz: tuple[bool, bool, bool]
    offset_nz: tuple[tuple[bool, bool, bool], ...]


def _nonzero3(v: np.ndarray | None) -> tuple[bool, bool, bool]:
    """Which of the three components (first axis) of v hold a non-zero value (v None: none)."""
    if v is None:
        return False, False, False
    rows = v.reshape(3, -1).tolist()
    return any(rows[0]), any(rows[1]), any(rows[2])


def _tree_params(
    mass: np.ndarray, com: np.ndarray, inertia: np.ndarray, offsets: np.ndarray, *,
    diagonal: bool | None = None,
) -> TreeParams:
    """The RNEA's stacks from the seven segments' mass (7,) kg, com (7, 3) m, inertia (7, 3, 3)
    kg·m² (body order ``BODIES``) and the six leg joint offsets (6, 3) m (order ``OFFSET_KEYS``).
    diagonal: every inertia tensor is diagonal (computed when None)."""
    if diagonal is None:
        diagonal = not np.any(inertia[:, _OFF_DIAGONAL])
    # (3 joints, 3 components, 2 sides, 1): offset[k] is the contiguous block of joint k
    legs = offsets.reshape(2, 3, 3).transpose(1, 2, 0)[..., None].copy()
    rows = legs.reshape(3, 6).tolist()
    off = tuple(legs[k] if any(rows[k]) else None for k in range(3))
    c = com.T[:, :, None].copy()
    return TreeParams(
        mass=mass[:, None].copy(),
        com=c,
        inertia=inertia.reshape(-1, 9)[:, ::4].T[:, :, None].copy() if diagonal
        else inertia.transpose(1, 2, 0)[..., None].copy(),
        offset=off,
        com_nz=_nonzero3(c),
        offset_nz=tuple(_nonzero3(o) for o in off),
    )


_OFF_DIAGONAL = ~np.eye(3, dtype=bool)


@dataclass(frozen=True)
class ChainModel:
    """The fixed description of the tree; build it with :func:`build_model`.

    dof_names, parents (-1 = the lab), joint_types ("prismatic"|"revolute"), axes (0 = x,
    1 = y, 2 = z, in the joint's own frame) and offsets ((nq, 3) m, the joint origin in the
    parent link's frame at q = 0) describe the dofs; mass (nq,) kg, com ((nq, 3) m, link frame,
    from its origin) and inertia ((nq, 3, 3) kg·m², about the COM, link frame) the links
    (zero for the massless ones). inertias: the segment parameters the model was built from.
    joint_index: joint (or "root_translation", "root_rotation") -> slice of dofs.
    body_index: body -> index into the per-joint/per-body arrays of :class:`ChainData`.
    body_dof: body -> the dof of its link (last of its triple).
    """

    dof_names: tuple[str, ...]
    parents: tuple[int, ...]
    joint_types: tuple[str, ...]
    axes: tuple[int, ...]
    offsets: np.ndarray
    mass: np.ndarray
    com: np.ndarray
    inertia: np.ndarray
    inertias: Mapping[str, SegmentInertia]
    joint_index: Mapping[str, slice]
    body_index: Mapping[str, int]
    body_dof: Mapping[str, int]
    tree: TreeParams = field(repr=False, compare=False)
    joints: tuple[str, ...] = JOINTS
    bodies: tuple[str, ...] = BODIES
    proximal: Mapping[str, str] = field(default_factory=lambda: _PROXIMAL)

    @property
    def nq(self) -> int:
        return len(self.dof_names)

    @cached_property
    def legs(self) -> LegParams:
        """The legs' parameters per leg dof (only the per-dof appendix recursion uses them; built on
        first use)."""
        return _leg_params(self.offsets, self.mass, self.com, self.inertia)

    @property
    def total_mass_kg(self) -> float:
        return float(self.mass.sum())

    def leg_dof(self, side: str, k: int) -> int:
        """Dof index of the k-th (0..8) leg dof of ``side``."""
        return 6 + 9 * SIDES.index(side) + k


def _vector3(value: object, name: str) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(name, "must be a 3-vector of numbers") from exc
    if v.shape != (3,) or not all(math.isfinite(x) for x in v.tolist()):
        raise ParameterError(name, f"must be a finite 3-vector in m, got shape {v.shape}")
    return v


def _check_inertia(seg: str, p: SegmentInertia) -> tuple[float, np.ndarray, np.ndarray]:
    """(mass kg, com (3,) m, inertia (3, 3) kg·m² as given, not yet symmetrised), checked; the
    checks on Python floats (a few numbers: cheaper than numpy calls)."""
    try:
        mass = float(p.mass_kg)
        com = np.asarray(p.com_m, dtype=float)
        inertia = np.asarray(p.inertia_kgm2, dtype=float)
    except (AttributeError, TypeError, ValueError) as exc:
        raise ParameterError(f"segments.{seg}", "needs mass_kg, com_m (3,) and inertia_kgm2 (3, 3)") from exc
    if not math.isfinite(mass) or mass < 0:
        raise ParameterError(f"segments.{seg}.mass_kg", f"must be finite and >= 0 kg, got {mass}")
    if com.shape != (3,) or not all(map(math.isfinite, com.tolist())):
        raise ParameterError(f"segments.{seg}.com_m", "must be a finite 3-vector in m")
    flat = inertia.ravel().tolist() if inertia.shape == (3, 3) else []
    if not flat or not all(map(math.isfinite, flat)):
        raise ParameterError(f"segments.{seg}.inertia_kgm2", "must be a finite 3x3 matrix in kg·m²")
    scale = max(1.0, *map(abs, flat))
    # |I_ij - I_ji| over the three pairs i < j (the diagonal and the mirrored pairs add nothing)
    asym = max(abs(flat[1] - flat[3]), abs(flat[2] - flat[6]), abs(flat[5] - flat[7]))
    if asym > 1e-9 * scale:
        raise ParameterError(f"segments.{seg}.inertia_kgm2", "must be symmetric")
    return mass, com, inertia


def _check_psd(bodies: tuple[str, ...], inertia: np.ndarray, *, diagonal: bool | None = None) -> None:
    """Every (3, 3) tensor of ``inertia`` (n_bodies, 3, 3) kg·m² (symmetric) positive semi-definite:
    one batched eigenvalue call (none when every tensor is diagonal: its eigenvalues are the
    diagonal; ``diagonal`` says so when already known); the first failing body is named."""
    if diagonal is None:
        diagonal = not np.any(inertia[:, _OFF_DIAGONAL])
    low = inertia.reshape(-1, 9)[:, ::4].min(axis=1) if diagonal else np.linalg.eigvalsh(inertia).min(axis=1)
    if low.min() >= 0.0:  # no negative eigenvalue: nothing to compare with the tolerance
        return
    bad = low < -1e-12 * np.maximum(1.0, np.abs(inertia).max(axis=(1, 2)))
    if bad.any():
        seg = bodies[int(np.argmax(bad))]
        raise ParameterError(f"segments.{seg}.inertia_kgm2", "must be positive semi-definite")


def _structure() -> tuple[tuple[str, ...], tuple[int, ...], tuple[str, ...], tuple[int, ...],
                          dict[str, slice], dict[str, int]]:
    """The tree's fixed layout: dof names, parents, joint types, axes, joint -> dof slice and
    body -> dof of its link (the same for every model; built once)."""
    names: list[str] = ["root_ty", "root_tx", "root_tz", "root_ry", "root_rx", "root_rz"]
    parents: list[int] = [-1, 0, 1, 2, 3, 4]
    types: list[str] = ["prismatic"] * 3 + ["revolute"] * 3
    axes: list[int] = [1, 0, 2, 1, 0, 2]
    body_dof = {"upper_body": 5}
    joint_index = {"root": slice(0, 6), "root_translation": slice(0, 3), "root_rotation": slice(3, 6)}
    for side in SIDES:
        for k, (joint, seg) in enumerate(zip(LEG_JOINTS, LEG_SEGMENTS, strict=True)):
            first = len(names)
            parent = body_dof["upper_body"] if k == 0 else first - 1
            for m, ax in enumerate(TRIPLE_AXES):
                names.append(f"{side}_{joint}_{'xyz'[ax]}")
                parents.append(parent if m == 0 else first + m - 1)
                types.append("revolute")
                axes.append(ax)
            joint_index[f"{side}_{joint}"] = slice(first, first + 3)
            body_dof[f"{side}_{seg}"] = first + 2
    return tuple(names), tuple(parents), tuple(types), tuple(axes), joint_index, body_dof


_STRUCTURE = _structure()
_JOINT_INDEX = MappingProxyType(dict(_STRUCTURE[4]))  # read-only: one instance serves every model
_BODY_DOF = MappingProxyType(dict(_STRUCTURE[5]))
_BODY_INDEX = MappingProxyType({b: i for i, b in enumerate(BODIES)})
# the bodies' links (the last dof of each triple, order BODIES) and the leg joints' first dofs
# (order OFFSET_KEYS) as slices of the dofs
_LINKS = slice(5, 24, 3)
_LEG_JOINTS = slice(6, 24, 3)


def build_model(
    inertias: Mapping[str, SegmentInertia], offsets: Mapping[str, object]
) -> ChainModel:
    """The tree from segment parameters and joint offsets.

    inertias: segment -> SegmentInertia for every name in ``BODIES`` (mass kg >= 0, COM (3,) m
    in the segment frame from its origin, inertia (3, 3) kg·m² about the COM, segment frame).
    offsets: "left_hip"/"right_hip" (3,) m in the upper-body frame, "left_knee" (3,) m in the
    thigh frame, "left_ankle" (3,) m in the shank frame, and the same for the right.
    Raises ParameterError when a segment or an offset is missing or not physical.
    """
    missing = [b for b in BODIES if b not in inertias]
    if missing:
        raise ParameterError("segments", "missing segment parameters for " + ", ".join(missing))
    missing = [k for k in OFFSET_KEYS if k not in offsets]
    if missing:
        raise ParameterError("offsets", "missing joint offsets for " + ", ".join(missing))

    names, parents, types, axes, _, _ = _STRUCTURE
    nq = len(names)
    legs = np.array([_vector3(offsets[key], f"offsets.{key}") for key in OFFSET_KEYS])  # (6, 3) m
    checked = [_check_inertia(body, inertias[body]) for body in BODIES]
    masses = np.array([c[0] for c in checked])  # (7,) kg
    coms = np.array([c[1] for c in checked])  # (7, 3) m
    given = np.array([c[2] for c in checked])  # (7, 3, 3) kg·m²
    sym = 0.5 * (given + given.swapaxes(1, 2))
    diagonal = not np.any(sym[:, _OFF_DIAGONAL])
    _check_psd(BODIES, sym, diagonal=diagonal)
    offsets_arr = np.zeros((nq, 3))
    offsets_arr[_LEG_JOINTS] = legs
    mass = np.zeros(nq)
    mass[_LINKS] = masses
    com = np.zeros((nq, 3))
    com[_LINKS] = coms
    inertia = np.zeros((nq, 3, 3))
    inertia[_LINKS] = sym
    for arr in (offsets_arr, mass, com, inertia):
        arr.setflags(write=False)
    return ChainModel(
        dof_names=names,
        parents=parents,
        joint_types=types,
        axes=axes,
        offsets=offsets_arr,
        mass=mass,
        com=com,
        inertia=inertia,
        inertias=MappingProxyType({b: inertias[b] for b in BODIES}),
        joint_index=_JOINT_INDEX,
        body_index=_BODY_INDEX,
        body_dof=_BODY_DOF,
        tree=_tree_params(masses, coms, sym, legs, diagonal=diagonal),
    )


class ChainData:
    """Preallocated float64 workspace for one model and a number of frames; reused across calls.

    After :func:`core.rnea.rnea`, per joint k (order ``model.joints``; its distal body is
    ``model.bodies[k]``, index ``model.body_index[body]``), frame-major views:

    - ``joint_force_local[k]``, ``joint_moment_local[k]``: (n, 3) N, N·m, the force and moment
      the proximal body exerts on the distal one at the joint origin (for the root: the lab on
      the upper body through J1..J6, at the pelvis origin), resolved in the distal body frame;
    - ``joint_force_lab[k]``, ``joint_moment_lab[k]``: the same resolved in the lab frame;
    - per body k: ``rotation[k]`` (n, 3, 3) (columns = body axes in the lab), ``origin[k]``
      (n, 3) m lab, ``omega_local[k]`` / ``omega_lab[k]`` (n, 3) rad/s angular velocity,
      ``domega_local[k]`` (n, 3) rad/s², ``accel_local[k]`` (n, 3) m/s² acceleration of the
      body origin (gravity included as the base acceleration, i.e. a - g);
    - ``tau`` (n, nq): the last generalised forces (N for dofs 0-2, N·m for the rest).
    """

    def __init__(self, model: ChainModel, n_frames: int) -> None:
        n = int(n_frames)
        if n < 1:
            raise ParameterError("n_frames", f"must be >= 1, got {n_frames}")
        self.n_frames = n
        self.nq = model.nq
        nb = len(model.bodies)
        # Component-major stores: (3, n_bodies, n) vectors, (3, 3, n_bodies, n) rotations, as
        # views of stacks that the RNEA fills in one operation per step: state[:, v] is ω, ω̇
        # (v = 0, 1), state[k, 2 + i] = rot[i, k] (the rows of the rotation), state[:, 5] v̇;
        # wrench[:, 0] / wrench[:, 1] the joint force / moment (local), wrench_lab the same, lab.
        self.state = np.zeros((3, 6, nb, n))
        self.wrench = np.zeros((3, 2, nb, n))
        self.wrench_lab = np.zeros((3, 2, nb, n))
        self.f_local, self.n_local = self.wrench[:, 0], self.wrench[:, 1]
        self.f_lab, self.n_lab = self.wrench_lab[:, 0], self.wrench_lab[:, 1]
        self.omega, self.domega, self.accel = self.state[:, 0], self.state[:, 1], self.state[:, 5]
        self.rot = self.state[:, 2:5].swapaxes(0, 1)
        self.pos = np.zeros((3, nb, n))
        self.tau_cm = np.zeros((model.nq, n))
        self.scratch: dict[tuple[str, tuple[int, ...]], np.ndarray] = {}  # the RNEA's temporaries

    @staticmethod
    def _fm(a: np.ndarray) -> np.ndarray:
        return np.moveaxis(a, 0, -1)

    @property
    def joint_force_local(self) -> np.ndarray:
        """(n_joints, n, 3) N, view."""
        return self._fm(self.f_local)

    @property
    def joint_moment_local(self) -> np.ndarray:
        """(n_joints, n, 3) N·m, view."""
        return self._fm(self.n_local)

    @property
    def joint_force_lab(self) -> np.ndarray:
        return self._fm(self.f_lab)

    @property
    def joint_moment_lab(self) -> np.ndarray:
        return self._fm(self.n_lab)

    @property
    def omega_local(self) -> np.ndarray:
        """(n_bodies, n, 3) rad/s, body frame, view."""
        return self._fm(self.omega)

    @property
    def omega_lab(self) -> np.ndarray:
        """(n_bodies, n, 3) rad/s, lab frame (computed)."""
        w = self.rot[:, 0] * self.omega[0] + self.rot[:, 1] * self.omega[1] + self.rot[:, 2] * self.omega[2]
        return self._fm(w)

    @property
    def domega_local(self) -> np.ndarray:
        return self._fm(self.domega)

    @property
    def accel_local(self) -> np.ndarray:
        return self._fm(self.accel)

    @property
    def rotation(self) -> np.ndarray:
        """(n_bodies, n, 3, 3), view; ``rotation[k][t] @ x_body = x_lab``."""
        return np.moveaxis(self.rot, (0, 1), (2, 3))

    @property
    def origin(self) -> np.ndarray:
        """(n_bodies, n, 3) m, lab frame, view."""
        return self._fm(self.pos)

    @property
    def tau(self) -> np.ndarray:
        """(n, nq), view of the last result."""
        return self.tau_cm.T
