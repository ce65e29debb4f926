"""ChainModel: the paper's tree (dof order, axes, parents, offsets), immutability, checks."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from core.errors import ParameterError
from core.model import _LEG_JOINTS, _LINKS, BODIES, JOINTS, OFFSET_KEYS, ChainData, build_model
from tests.core.test_rnea import OFFSETS, Inertia, params


def test_tree_layout_follows_the_paper():
    m = build_model(params(), OFFSETS)
    assert m.nq == 24
    assert m.joint_types[:3] == ("prismatic",) * 3 and set(m.joint_types[3:]) == {"revolute"}
    assert m.axes[:6] == (1, 0, 2, 1, 0, 2)  # Ty Tx Tz, Ry Rx Rz
    assert m.dof_names[6:9] == ("left_hip_y", "left_hip_x", "left_hip_z")
    assert m.dof_names[15] == "right_hip_y"
    assert m.joint_index["left_knee"] == slice(9, 12)
    assert m.joint_index["right_ankle"] == slice(21, 24)
    assert m.joint_index["root"] == slice(0, 6)
    # Both hips branch from the upper body (dof 5); the triples chain.
    assert m.parents[6] == 5 and m.parents[15] == 5
    assert m.parents[9] == 8 and m.parents[12] == 11 and m.parents[7] == 6
    np.testing.assert_array_equal(m.offsets[6], OFFSETS["left_hip"])
    np.testing.assert_array_equal(m.offsets[18], OFFSETS["right_knee"])
    np.testing.assert_array_equal(m.offsets[[7, 8, 10, 11]], 0.0)
    # Masses only on the last dof of each triple.
    assert {i for i in range(24) if m.mass[i] > 0} == {5, 8, 11, 14, 17, 20, 23}
    assert m.body_dof["left_foot"] == 14 and m.body_dof["right_thigh"] == 17
    assert m.total_mass_kg == pytest.approx(sum(p.mass_kg for p in params().values()))
    assert m.joints == JOINTS and m.bodies == BODIES
    assert m.proximal["left_knee"] == "left_thigh" and m.proximal["root"] == "lab"


def test_model_is_immutable():
    m = build_model(params(), OFFSETS)
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.parents = ()  # type: ignore[misc]
    with pytest.raises(ValueError):
        m.offsets[6, 0] = 1.0
    with pytest.raises(ValueError):
        m.mass[5] = 1.0
    with pytest.raises(TypeError):
        m.joint_index["left_knee"] = slice(0, 3)  # type: ignore[index]


def test_missing_or_bad_parameters_raise():
    p = params()
    del p["left_foot"]
    with pytest.raises(ParameterError, match="left_foot"):
        build_model(p, OFFSETS)
    off = dict(OFFSETS)
    del off["right_ankle"]
    with pytest.raises(ParameterError, match="right_ankle"):
        build_model(params(), off)
    with pytest.raises(ParameterError, match="offsets.left_knee"):
        build_model(params(), {**OFFSETS, "left_knee": [0.0, np.nan, -0.4]})
    bad = params()
    bad["left_shank"] = Inertia(-1.0, np.zeros(3), np.eye(3) * 0.01, 0.4)
    with pytest.raises(ParameterError, match="mass_kg"):
        build_model(bad, OFFSETS)
    bad["left_shank"] = Inertia(1.0, np.zeros(3), np.diag([0.01, -0.02, 0.01]), 0.4)
    with pytest.raises(ParameterError, match="positive semi-definite"):
        build_model(bad, OFFSETS)
    skewed = np.array([[0.01, 0.002, 0], [0, 0.01, 0], [0, 0, 0.01]])
    bad["left_shank"] = Inertia(1.0, np.zeros(3), skewed, 0.4)
    with pytest.raises(ParameterError, match="symmetric"):
        build_model(bad, OFFSETS)


def test_link_and_joint_slices_follow_the_layout():
    m = build_model(params(asym=False), OFFSETS)  # principal axes: the stacks keep the diagonals
    dofs = list(range(m.nq))
    assert dofs[_LINKS] == [m.body_dof[b] for b in BODIES]
    assert dofs[_LEG_JOINTS] == [m.joint_index[k].start for k in OFFSET_KEYS]
    # the RNEA's stacks hold the same numbers as the per-dof arrays
    tree = m.tree
    np.testing.assert_array_equal(tree.mass[:, 0], m.mass[_LINKS])
    np.testing.assert_array_equal(tree.com[..., 0], m.com[_LINKS].T)
    np.testing.assert_array_equal(tree.inertia[..., 0], np.diagonal(m.inertia[_LINKS], axis1=1, axis2=2).T)
    for k in range(3):
        offset = tree.offset[k]
        assert offset is not None
        np.testing.assert_array_equal(offset[..., 0], m.offsets[[6 + 3 * k, 15 + 3 * k]].T)


def test_full_tensors_are_kept_whole_and_checked_by_their_eigenvalues():
    p = params(asym=True)
    m = build_model(p, OFFSETS)
    np.testing.assert_array_equal(m.tree.inertia[..., 0], m.inertia[_LINKS].transpose(1, 2, 0))
    # a non-negative diagonal, a negative eigenvalue
    p["left_shank"] = Inertia(1.0, np.zeros(3), np.array([[0.01, 0.02, 0.0], [0.02, 0.01, 0.0],
                                                           [0.0, 0.0, 0.01]]), 0.4)
    with pytest.raises(ParameterError, match="left_shank.inertia_kgm2.*positive semi-definite"):
        build_model(p, OFFSETS)


def test_workspace_shapes_and_checks():
    m = build_model(params(), OFFSETS)
    d = ChainData(m, 7)
    assert d.joint_moment_lab.shape == (7, 7, 3)
    assert d.rotation.shape == (7, 7, 3, 3)
    assert d.tau.shape == (7, 24)
    with pytest.raises(ParameterError, match="n_frames"):
        ChainData(m, 0)
