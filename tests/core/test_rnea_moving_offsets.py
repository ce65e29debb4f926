"""Joint origins that move in their parent frame (measured, non-constant segment lengths)."""

import numpy as np

from core.demo import make_demo
from core.model import ChainData, build_model
from core.rnea import joint_moments, rnea
from core.segments import segment_parameters


def _setup():
    demo = make_demo()
    lengths = {**demo.lengths, "left_foot": 0.17, "right_foot": 0.17}
    inertias = segment_parameters(70.0, lengths)
    model = build_model(inertias, demo.offsets)
    return demo, model


def test_constant_motion_equals_the_model_offsets():
    demo, model = _setup()
    n = demo.time_s.size
    a = ChainData(model, n)
    b = ChainData(model, n)
    tau_a = rnea(model, a, demo.q, demo.qd, demo.qdd)
    zero = np.zeros((n, 3))
    motion = {k: (np.tile(v, (n, 1)), zero, zero) for k, v in demo.offsets.items()}
    tau_b = rnea(model, b, demo.q, demo.qd, demo.qdd, offset_motion=motion)
    np.testing.assert_allclose(tau_b, tau_a, rtol=0, atol=1e-9)


def test_moving_knee_matches_the_finite_difference_acceleration():
    """A knee centre sliding along the thigh: the shank origin's acceleration from the RNEA
    equals the second difference of its position (plus the base's -g)."""
    demo, model = _setup()
    dt = 1e-4
    t = np.arange(0.3, 0.3 + 400 * dt, dt)
    from core.demo import _coordinates

    q, qd, qdd = _coordinates(t)
    n = t.size
    w = 2 * np.pi * 1.5
    amp = 0.02
    p = np.zeros((n, 3))
    pd = np.zeros((n, 3))
    pdd = np.zeros((n, 3))
    p[:, 2] = -0.42 + amp * np.sin(w * t)
    pd[:, 2] = amp * w * np.cos(w * t)
    pdd[:, 2] = -amp * w * w * np.sin(w * t)
    zero = np.zeros((n, 3))
    motion = {k: (np.tile(v, (n, 1)), zero, zero) for k, v in demo.offsets.items()}
    motion["left_knee"] = (p, pd, pdd)
    data = ChainData(model, n)
    rnea(model, data, q, qd, qdd, offset_motion=motion)
    k = model.body_index["left_shank"]
    pos = data.origin[k]
    acc_fd = (pos[2:] - 2 * pos[1:-1] + pos[:-2]) / dt**2
    acc = np.einsum("nij,nj->ni", data.rotation[k], data.accel_local[k])[1:-1] - np.array([0, 0, 9.81])
    np.testing.assert_allclose(acc, acc_fd, atol=2e-3)
    assert np.all(np.isfinite(joint_moments(model, data, "left_hip")))
    # and the rate terms matter: leaving out ṗ and p̈ misses the acceleration by ~amp·w²
    motion["left_knee"] = (p, zero, zero)
    rnea(model, data, q, qd, qdd, offset_motion=motion)
    wrong = np.einsum("nij,nj->ni", data.rotation[k], data.accel_local[k])[1:-1] - np.array([0, 0, 9.81])
    assert np.max(np.abs(wrong - acc_fd)) > 0.5
