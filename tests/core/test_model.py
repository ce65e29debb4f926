"""ChainModel: the paper's tree (dof order, axes, parents, offsets), immutability, checks."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from core.errors import ParameterError
from core.model import BODIES, JOINTS, ChainData, build_model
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


def test_workspace_shapes_and_checks():
    m = build_model(params(), OFFSETS)
    d = ChainData(m, 7)
    assert d.joint_moment_lab.shape == (7, 7, 3)
    assert d.rotation.shape == (7, 7, 3, 3)
    assert d.tau.shape == (7, 24)
    with pytest.raises(ParameterError, match="n_frames"):
        ChainData(m, 0)
