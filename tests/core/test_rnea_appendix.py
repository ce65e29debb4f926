"""The collapsed-triple RNEA (core.rnea) equals the appendix's per-dof recursion (core.rnea_appendix)
on random models and states: every output to rounding."""

from __future__ import annotations

import numpy as np
import pytest

from core import rnea as rnea_mod
from core.model import BODIES, OFFSET_KEYS, ChainData, build_model
from core.rnea import rnea
from core.rnea_appendix import rnea_appendix
from core.segments import SegmentInertia

OUTPUTS = ("joint_force_local", "joint_moment_local", "joint_force_lab", "joint_moment_lab", "rotation",
           "origin", "omega_local", "domega_local", "accel_local")


def _random_inertia(rng, kind):
    """kind: "full" (products of inertia), "diagonal", "off" (point mass), "massless"."""
    mass = 0.0 if kind == "massless" else float(rng.uniform(0.5, 50.0))
    com = rng.normal(0.0, 0.2, 3)
    if kind in ("off", "massless"):
        inertia = np.zeros((3, 3))
    elif kind == "diagonal":
        inertia = np.diag(rng.uniform(0.001, 2.0, 3))
    else:
        a = rng.normal(0.0, 0.5, (3, 3))
        inertia = a @ a.T + 0.01 * np.eye(3)
    return SegmentInertia(mass, com, inertia, 0.4)


def _random_model(rng, kinds):
    inertias = {b: _random_inertia(rng, k) for b, k in zip(BODIES, kinds, strict=True)}
    offsets = {}
    for key in OFFSET_KEYS:
        o = rng.normal(0.0, 0.3, 3)
        o[rng.random(3) < 0.3] = 0.0  # some components exactly zero
        offsets[key] = o
    if rng.random() < 0.5:  # a joint with no offset on either side
        joint = rng.choice(["hip", "knee", "ankle"])
        offsets[f"left_{joint}"] = offsets[f"right_{joint}"] = np.zeros(3)
    return build_model(inertias, offsets)


def _random_inputs(rng, model, n):
    q = rng.uniform(-np.pi, np.pi, (n, model.nq))
    q[:, :3] = rng.normal(0.0, 1.0, (n, 3))
    qd, qdd = rng.normal(0.0, 3.0, (2, n, model.nq))
    f_ext = {}
    for body in rng.choice(BODIES, size=3, replace=False):
        f_ext[str(body)] = (rng.normal(0.0, 100.0, (n, 3)), rng.normal(0.0, 10.0, (n, 3)))
    f_ext_lab = {}
    for side in ("left", "right"):
        force = rng.normal(0.0, 300.0, (n, 3))
        point = rng.normal(0.0, 1.0, (n, 3))
        off = rng.random(n) < 0.2  # no contact: zero force, no COP
        force[off] = 0.0
        point[off] = np.nan
        f_ext_lab[f"{side}_foot"] = (force, point, rng.normal(0.0, 5.0, (n, 3)))
    motion = {}
    for joint in rng.choice(["hip", "knee", "ankle"], size=2, replace=False):
        for side in ("left", "right"):
            motion[f"{side}_{joint}"] = tuple(rng.normal(0.0, s, (n, 3)) for s in (0.3, 0.5, 2.0))
    gravity = rng.normal(0.0, 5.0, 3)
    return q, qd, qdd, f_ext, f_ext_lab, motion, gravity


def _assert_same(model, n, *args, **kwargs):
    fast, ref = ChainData(model, n), ChainData(model, n)
    tau = rnea(model, fast, *args, **kwargs)
    tau_ref = rnea_appendix(model, ref, *args, **kwargs)

    def close(a, b):
        scale = max(1.0, float(np.nanmax(np.abs(b))))
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * scale)

    close(tau, tau_ref)
    for name in OUTPUTS:
        close(getattr(fast, name), getattr(ref, name))


KINDS = [
    ("full",) * 7,
    ("diagonal",) * 7,
    ("off",) * 7,  # inertia tensors off: point masses
    ("diagonal", "full", "off", "massless", "full", "diagonal", "massless"),
]


@pytest.mark.parametrize("kinds", KINDS, ids=["full", "diagonal", "inertia-off", "mixed"])
@pytest.mark.parametrize("seed", [1, 2])
def test_collapsed_triples_equal_the_per_dof_recursion(kinds, seed):
    rng = np.random.default_rng(seed)
    model = _random_model(rng, kinds)
    n = 257
    q, qd, qdd, f_ext, f_ext_lab, motion, gravity = _random_inputs(rng, model, n)
    _assert_same(model, n, q, qd, qdd)
    _assert_same(model, n, q, qd, qdd, f_ext, f_ext_lab=f_ext_lab, gravity=gravity)
    _assert_same(model, n, q, qd, qdd, f_ext, f_ext_lab=f_ext_lab, gravity=gravity, offset_motion=motion)


def test_added_mass_and_block_boundaries():
    """An added mass on one shank (mass and COM moved), over more than one block of frames."""
    rng = np.random.default_rng(5)
    base = {b: _random_inertia(rng, "full") for b in BODIES}
    shank = base["left_shank"]
    added = 4.0
    com = (shank.mass_kg * shank.com_m + added * np.array([0.0, 0.0, -0.1])) / (shank.mass_kg + added)
    base["left_shank"] = SegmentInertia(shank.mass_kg + added, com, shank.inertia_kgm2, 0.4)
    offsets = {k: rng.normal(0.0, 0.3, 3) for k in OFFSET_KEYS}
    model = build_model(base, offsets)
    n = rnea_mod.BLOCK + 37
    q, qd, qdd, f_ext, f_ext_lab, motion, gravity = _random_inputs(rng, model, n)
    _assert_same(model, n, q, qd, qdd, f_ext, f_ext_lab=f_ext_lab, offset_motion=motion)
