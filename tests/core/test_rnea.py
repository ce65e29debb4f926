"""RNEA: hand-solved statics and pendulum, an independent bottom-up Newton-Euler, the root
residual, the mass matrix, frames and signs."""

from __future__ import annotations

import numpy as np
import pytest

from core import rnea as rnea_mod
from core.errors import ParameterError
from core.model import BODIES, ChainData, build_model
from core.rnea import (
    joint_moments,
    joint_powers,
    joint_reaction_forces,
    joint_torques,
    rnea,
    root_residual,
)
from core.segments import SegmentInertia
from core.spatial import rot_axis, rot_yxz, skew

G = 9.81


Inertia = SegmentInertia


def _inertia(mass, com, diag, off=(0.0, 0.0, 0.0)):
    ixy, ixz, iyz = 10.0 * min(diag) * np.asarray(off)  # small products of inertia (PD)
    i = np.array([[diag[0], ixy, ixz], [ixy, diag[1], iyz], [ixz, iyz, diag[2]]])
    return Inertia(mass, np.array(com, float), i, 0.4)


def params(scale: float = 1.0, *, asym: bool = True):
    """A plausible 70 kg subject; products of inertia and off-axis COMs so every term matters."""
    d = 0.01 if asym else 0.0
    return {
        "upper_body": _inertia(48.0 * scale, (0.01, 0.0, 0.30), (2.0, 1.8, 0.6), (d, 2 * d, -d)),
        "left_thigh": _inertia(7.0 * scale, (0.01, 0.005, -0.18), (0.11, 0.12, 0.025), (d, -d, d)),
        "right_thigh": _inertia(7.2 * scale, (0.012, -0.004, -0.17), (0.115, 0.125, 0.02), (-d, d, d)),
        "left_shank": _inertia(3.3 * scale, (0.0, 0.003, -0.17), (0.045, 0.046, 0.005), (d, d, -d)),
        "right_shank": _inertia(3.2 * scale, (0.004, 0.0, -0.18), (0.044, 0.047, 0.006), (-d, -d, d)),
        "left_foot": _inertia(1.0 * scale, (0.07, 0.01, -0.03), (0.001, 0.004, 0.0042), (0.0, d / 10, 0.0)),
        "right_foot": _inertia(1.1 * scale, (0.08, -0.01, -0.035), (0.0012, 0.0041, 0.0043),
                               (d / 10, 0.0, 0.0)),
    }


OFFSETS = {
    "left_hip": np.array([0.0, 0.09, -0.07]),
    "right_hip": np.array([0.0, -0.09, -0.07]),
    "left_knee": np.array([0.0, 0.0, -0.42]),
    "right_knee": np.array([0.01, 0.0, -0.43]),
    "left_ankle": np.array([0.0, 0.0, -0.40]),
    "right_ankle": np.array([-0.005, 0.0, -0.41]),
}


@pytest.fixture(scope="module")
def model():
    return build_model(params(), OFFSETS)


def zeros(n, nq=24):
    return np.zeros((n, nq))


# ------------------------------------------------------------------ analytic: statics


def test_standing_statics_by_hand():
    """Upright, at rest, a vertical ground reaction at a COP ahead of and medial to each ankle."""
    m = build_model(params(asym=False), OFFSETS)
    n = 3
    q = zeros(n)
    q[:, 2] = 0.95  # pelvis height (root Tz)
    data = ChainData(m, n)
    fz = np.array([300.0, 350.0, 400.0])
    cop_local = {"left": np.array([0.06, -0.01, -0.08]), "right": np.array([0.05, 0.012, -0.08])}
    loads = {}
    for side in ("left", "right"):
        force = np.zeros((n, 3))
        force[:, 2] = fz
        loads[f"{side}_foot"] = (force, np.cross(cop_local[side], force))  # about the ankle
    tau = rnea(m, data, q, zeros(n), zeros(n), loads)
    p = params(asym=False)
    for side in ("left", "right"):
        foot, shank, thigh = (p[f"{side}_{s}"] for s in ("foot", "shank", "thigh"))
        d = cop_local[side]
        # Foot: n_ankle + d × F + c_f × m_f g = 0, all axes aligned with the lab at q = 0.
        n_ankle = np.stack([-d[1] * fz + foot.mass_kg * G * foot.com_m[1],
                            d[0] * fz - foot.mass_kg * G * foot.com_m[0], 0 * fz], axis=1)
        f_ankle = np.stack([0 * fz, 0 * fz, -fz + foot.mass_kg * G], axis=1)
        np.testing.assert_allclose(joint_moments(m, data, f"{side}_ankle"), n_ankle, atol=1e-10)
        np.testing.assert_allclose(joint_reaction_forces(m, data, f"{side}_ankle"), f_ankle, atol=1e-10)
        # Ahead of the ankle: an internal plantarflexor moment, +y (tau of the ankle's y joint).
        assert np.all(tau[:, m.joint_index[f"{side}_ankle"]][:, 0] > 0)
        np.testing.assert_allclose(tau[:, m.joint_index[f"{side}_ankle"]], n_ankle[:, [1, 0, 2]], atol=1e-10)
        # Shank: n_knee = n_ankle + r_ka × f_ankle - c_s × m_s g  (r_ka = ankle offset).
        g_vec = np.array([0.0, 0.0, -G])
        r_ka = OFFSETS[f"{side}_ankle"]
        n_knee = n_ankle + np.cross(r_ka, f_ankle) - np.cross(shank.com_m, shank.mass_kg * g_vec)
        f_knee = f_ankle - shank.mass_kg * g_vec
        np.testing.assert_allclose(joint_moments(m, data, f"{side}_knee"), n_knee, atol=1e-9)
        np.testing.assert_allclose(joint_reaction_forces(m, data, f"{side}_knee"), f_knee, atol=1e-9)
        r_hk = OFFSETS[f"{side}_knee"]
        n_hip = n_knee + np.cross(r_hk, f_knee) - np.cross(thigh.com_m, thigh.mass_kg * g_vec)
        np.testing.assert_allclose(joint_moments(m, data, f"{side}_hip"), n_hip, atol=1e-9)
    # Root: total weight minus the two reactions, vertical (J3 = Tz).
    total = sum(x.mass_kg for x in p.values())
    np.testing.assert_allclose(tau[:, 2], total * G - 2 * fz, rtol=1e-12)
    np.testing.assert_allclose(tau[:, [0, 1]], 0.0, atol=1e-10)


def test_body_weight_on_the_feet_leaves_no_vertical_residual(model):
    n = 2
    q = zeros(n)
    q[:, 2] = 0.95
    data = ChainData(model, n)
    w = model.total_mass_kg * G
    half = np.tile([0.0, 0.0, w / 2], (n, 1))
    tau = rnea(model, data, q, zeros(n), zeros(n), {"left_foot": (half, np.zeros((n, 3))),
                                                   "right_foot": (half, np.zeros((n, 3)))})
    f, _ = root_residual(model, data)
    np.testing.assert_allclose(f, 0.0, atol=1e-9)
    np.testing.assert_allclose(tau[:, :3], 0.0, atol=1e-9)


# ---------------------------------------------------------------- analytic: pendulum


def test_swinging_leg_matches_the_pendulum_equation(model):
    """Pelvis fixed, knee and ankle locked, the left hip swings about y: one rigid pendulum."""
    t = np.linspace(0.0, 1.0, 200)
    amp, om = 0.6, 2 * np.pi * 1.3
    th, thd, thdd = amp * np.sin(om * t), amp * om * np.cos(om * t), -amp * om**2 * np.sin(om * t)
    n = t.size
    q, qd, qdd = zeros(n), zeros(n), zeros(n)
    q[:, 2] = 1.0
    k = model.joint_index["left_hip"].start
    q[:, k], qd[:, k], qdd[:, k] = th, thd, thdd
    data = ChainData(model, n)
    tau = rnea(model, data, q, qd, qdd)
    p = params()
    # COMs of the rigid leg in the thigh frame (all frames aligned below the hip).
    knee, ankle = OFFSETS["left_knee"], OFFSETS["left_ankle"]
    parts = [(p["left_thigh"], p["left_thigh"].com_m), (p["left_shank"], knee + p["left_shank"].com_m),
             (p["left_foot"], knee + ankle + p["left_foot"].com_m)]
    i_o = sum(s.inertia_kgm2[1, 1] + s.mass_kg * (c[0] ** 2 + c[2] ** 2) for s, c in parts)
    grav = sum(s.mass_kg * G * (np.cos(th) * c[0] + np.sin(th) * c[2]) for s, c in parts)
    expected = i_o * thdd - grav  # I_O θ̈ = τ + (moment of gravity about +y)
    np.testing.assert_allclose(tau[:, k], expected, rtol=1e-12, atol=1e-10)
    # The other leg hangs still: its hip y-moment only holds its own weight, constant in time.
    kr = model.joint_index["right_hip"].start
    assert np.ptp(tau[:, kr]) < 1e-9


def test_zero_masses_give_exactly_zero_without_ground_reaction():
    zero = {b: Inertia(0.0, np.array([0.1, 0.0, -0.2]), np.zeros((3, 3)), 0.4) for b in BODIES}
    m = build_model(zero, OFFSETS)
    rng = np.random.default_rng(3)
    n = 50
    q, qd, qdd = rng.normal(size=(3, n, 24))
    data = ChainData(m, n)
    tau = rnea(m, data, q, qd, qdd)
    assert np.all(tau == 0.0)
    assert np.all(joint_moments(m, data, "left_knee") == 0.0)
    # ... and the same model with the ground reaction: not zero (the check can fail).
    f = np.tile([10.0, 0.0, 500.0], (n, 1))
    tau2 = rnea(m, data, q, qd, qdd, {"left_foot": (f, np.zeros((n, 3)))})
    assert np.abs(tau2[:, m.joint_index["left_knee"]]).max() > 1.0


# ----------------------------------------------- independent bottom-up Newton-Euler (lab)


def _motion(t, nq=24, seed=7):
    """Smooth analytic coordinates: q = a + b sin(w t + φ), with exact derivatives."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(-0.4, 0.4, nq)
    b = rng.uniform(0.1, 0.5, nq)
    w = rng.uniform(2.0, 9.0, nq)
    ph = rng.uniform(0, 2 * np.pi, nq)
    a[:3] = (0.1, 0.5, 0.95)  # pelvis y, x, z (m)
    arg = w * t[:, None] + ph
    return a + b * np.sin(arg), b * w * np.cos(arg), -b * w**2 * np.sin(arg)


def _rot_derivs(angles, rates, accels, axes):
    """R = Π Rot(axes[k], θ_k) and its first and second time derivatives, (n, 3, 3) each."""
    mats, d1, d2 = [], [], []
    for ax, th, thd, thdd in zip(axes, angles.T, rates.T, accels.T, strict=True):
        r = rot_axis(ax, th)
        e = skew(np.eye(3)[ax])
        mats.append(r)
        d1.append(r @ e * thd[:, None, None])
        d2.append(r @ e @ e * (thd**2)[:, None, None] + r @ e * thdd[:, None, None])
    n = angles.shape[0]
    k = len(axes)
    eye = np.broadcast_to(np.eye(3), (n, 3, 3))

    def prod(choice):
        out = eye
        for i in range(k):
            out = out @ (mats[i] if choice[i] == 0 else d1[i] if choice[i] == 1 else d2[i])
        return out

    r = prod([0] * k)
    rd = sum(prod([1 if i == j else 0 for i in range(k)]) for j in range(k))
    rdd = sum(prod([2 if i == j else 0 for i in range(k)]) for j in range(k))
    for i in range(k):
        for j in range(i + 1, k):
            rdd = rdd + 2 * prod([1 if x in (i, j) else 0 for x in range(k)])
    return r, rd, rdd


def _lab_kinematics(model, q, qd, qdd):
    """Poses and derivatives of every segment in the lab, from products of rotations."""
    seg = {}
    o = q[:, [1, 0, 2]]
    od, odd = qd[:, [1, 0, 2]], qdd[:, [1, 0, 2]]
    sl = model.joint_index["root_rotation"]
    r, rd, rdd = _rot_derivs(q[:, sl], qd[:, sl], qdd[:, sl], (1, 0, 2))
    seg["upper_body"] = (r, rd, rdd, o, od, odd)
    for side in ("left", "right"):
        parent = "upper_body"
        for joint, s in (("hip", "thigh"), ("knee", "shank"), ("ankle", "foot")):
            pr, prd, prdd, po, pod, podd = seg[parent]
            js = model.joint_index[f"{side}_{joint}"]
            rr, rrd, rrdd = _rot_derivs(q[:, js], qd[:, js], qdd[:, js], (1, 0, 2))
            off = OFFSETS[f"{side}_{joint}"]
            r = pr @ rr
            rd = prd @ rr + pr @ rrd
            rdd = prdd @ rr + 2 * prd @ rrd + pr @ rrdd
            seg[f"{side}_{s}"] = (r, rd, rdd, po + pr @ off, pod + prd @ off, podd + prdd @ off)
            parent = f"{side}_{s}"
    return seg


def _vee(m):
    return np.stack([m[:, 2, 1], m[:, 0, 2], m[:, 1, 0]], axis=1)


def newton_euler_bottom_up(seg, p, ground, gravity):
    """Segment by segment, foot -> shank -> thigh, in the lab frame: the force and moment the
    proximal segment exerts on the distal one at the joint centre, per side; then the root's."""
    out = {}
    for side in ("left", "right"):
        f_dist, p_dist, m_dist = ground[side]  # load on the foot from the ground: force at point + moment
        for s, joint in (("foot", "ankle"), ("shank", "knee"), ("thigh", "hip")):
            r, rd, rdd, o, od, odd = seg[f"{side}_{s}"]
            par = p[f"{side}_{s}"]
            w = _vee(rd @ np.swapaxes(r, 1, 2))
            al = _vee(rdd @ np.swapaxes(r, 1, 2) + rd @ np.swapaxes(rd, 1, 2))
            c = o + r @ par.com_m
            acc = odd + rdd @ par.com_m
            i_lab = r @ par.inertia_kgm2 @ np.swapaxes(r, 1, 2)
            hdot = np.einsum("nij,nj->ni", i_lab, al) + np.cross(w, np.einsum("nij,nj->ni", i_lab, w))
            # m a = F_joint + f_dist + m g
            # Ḣ_c = M_joint + (o - c) × F_joint + (p_dist - c) × f_dist + m_dist
            f_joint = par.mass_kg * (acc - gravity) - f_dist
            m_joint = hdot - np.cross(o - c, f_joint) - np.cross(p_dist - c, f_dist) - m_dist
            out[f"{side}_{joint}"] = (f_joint, m_joint)
            f_dist, p_dist, m_dist = -f_joint, o, -m_joint  # what this segment exerts on its parent
    r, rd, rdd, o, od, odd = seg["upper_body"]
    par = p["upper_body"]
    w = _vee(rd @ np.swapaxes(r, 1, 2))
    al = _vee(rdd @ np.swapaxes(r, 1, 2) + rd @ np.swapaxes(rd, 1, 2))
    c = o + r @ par.com_m
    acc = odd + rdd @ par.com_m
    i_lab = r @ par.inertia_kgm2 @ np.swapaxes(r, 1, 2)
    hdot = np.einsum("nij,nj->ni", i_lab, al) + np.cross(w, np.einsum("nij,nj->ni", i_lab, w))
    f_root = par.mass_kg * (acc - gravity)
    m_root = hdot.copy()
    for side in ("left", "right"):
        f_h, m_h = out[f"{side}_hip"]
        hip = seg[f"{side}_thigh"][3]
        f_root = f_root + f_h
        m_root = m_root + m_h + np.cross(hip - c, f_h)
    m_root = m_root - np.cross(o - c, f_root)
    out["root"] = (f_root, m_root)
    return out


@pytest.mark.parametrize("asym", [True, False], ids=["full-inertia", "principal-inertia"])
def test_chain_equals_independent_bottom_up_newton_euler(asym):
    model = build_model(params(asym=asym), OFFSETS)
    n = rnea_mod.BLOCK + 137  # crosses a block boundary
    t = np.linspace(0.0, 3.0, n)
    q, qd, qdd = _motion(t)
    seg = _lab_kinematics(model, q, qd, qdd)
    rng = np.random.default_rng(11)
    ground, f_ext_lab = {}, {}
    for side in ("left", "right"):
        force = rng.normal(0, 100, (n, 3)) + [0, 0, 400]
        point = seg[f"{side}_foot"][3] + rng.normal(0, 0.05, (n, 3))
        free = rng.normal(0, 5, (n, 3))
        ground[side] = (force, point, free)
        f_ext_lab[f"{side}_foot"] = (force, point, free)
    gravity = np.array([0.0, 0.0, -G])
    ref = newton_euler_bottom_up(seg, params(asym=asym), ground, gravity)
    data = ChainData(model, n)
    tau = rnea(model, data, q, qd, qdd, f_ext_lab=f_ext_lab)
    # Poses of the forward kinematics.
    for b in BODIES:
        np.testing.assert_allclose(data.rotation[model.body_index[b]], seg[b][0], atol=1e-12)
        np.testing.assert_allclose(data.origin[model.body_index[b]], seg[b][3], atol=1e-12)
    for joint, (f_ref, m_ref) in ref.items():
        np.testing.assert_allclose(joint_reaction_forces(model, data, joint, frame="lab"), f_ref, atol=1e-9)
        np.testing.assert_allclose(joint_moments(model, data, joint, frame="lab"), m_ref, atol=1e-9)
    # The paper's τ: projections on the proximal Y, floating X and distal Z axes.
    for side in ("left", "right"):
        for joint, prox, dist in (("hip", "upper_body", "thigh"), ("knee", "thigh", "shank"),
                                  ("ankle", "shank", "foot")):
            r_p = seg[prox if prox == "upper_body" else f"{side}_{prox}"][0]
            r_d = seg[f"{side}_{dist}"][0]
            js = model.joint_index[f"{side}_{joint}"]
            x_axis = (r_p @ rot_axis(1, q[:, js.start]))[:, :, 0]
            m_ref = ref[f"{side}_{joint}"][1]
            expected = np.stack([np.einsum("ni,ni->n", m_ref, r_p[:, :, 1]),
                                 np.einsum("ni,ni->n", m_ref, x_axis),
                                 np.einsum("ni,ni->n", m_ref, r_d[:, :, 2])], axis=1)
            np.testing.assert_allclose(joint_torques(model, tau, f"{side}_{joint}"), expected, atol=1e-9)
    # Root: J1..J3 are the lab force components along Y, X, Z.
    np.testing.assert_allclose(tau[:, :3], ref["root"][0][:, [1, 0, 2]], atol=1e-9)


def test_bottom_up_reference_detects_a_wrong_sign(model):
    """The reference is sensitive: the ground reaction with Craig's sign (f_{N+1}) is not equal."""
    n = 40
    t = np.linspace(0.0, 1.0, n)
    q, qd, qdd = _motion(t)
    seg = _lab_kinematics(model, q, qd, qdd)
    force = np.tile([20.0, 5.0, 600.0], (n, 1))
    point = seg["left_foot"][3] + [0.1, 0.0, -0.05]
    z = np.zeros((n, 3))
    ref = newton_euler_bottom_up(seg, params(), {"left": (force, point, z), "right": (z, point, z)},
                                 np.array([0.0, 0.0, -G]))
    data = ChainData(model, n)
    rnea(model, data, q, qd, qdd, f_ext_lab={"left_foot": (-force, point, z)})
    assert np.abs(joint_moments(model, data, "left_ankle", frame="lab") - ref["left_ankle"][1]).max() > 10.0


# ------------------------------------------------------------------ root residual


def test_root_residual_vanishes_for_self_consistent_loads(model):
    n = 300
    t = np.linspace(0.0, 1.0, n)
    q, qd, qdd = _motion(t, seed=21)
    data = ChainData(model, n)
    tau_free = rnea(model, data, q, qd, qdd)
    f_need, m_need = (x.copy() for x in root_residual(model, data))  # about the pelvis origin
    assert np.abs(tau_free[:, :6]).max() > 100.0
    pelvis = data.origin[model.body_index["upper_body"]].copy()
    feet = {s: data.origin[model.body_index[f"{s}_foot"]].copy() for s in ("left", "right")}
    # Supply that wrench through the feet instead: split it, each half at a point on its foot.
    loads = {}
    for s, share in (("left", 0.3), ("right", 0.7)):
        point = feet[s] + [0.08, 0.0, -0.06]
        f = share * f_need
        free = share * m_need - np.cross(point - pelvis, f)
        loads[f"{s}_foot"] = (f, point, free)
    tau = rnea(model, data, q, qd, qdd, f_ext_lab=loads)
    np.testing.assert_allclose(tau[:, :6], 0.0, atol=1e-8)
    f_res, m_res = root_residual(model, data)
    np.testing.assert_allclose(f_res, 0.0, atol=1e-8)
    np.testing.assert_allclose(m_res, 0.0, atol=1e-8)
    # Local loads equal lab loads converted with the body pose.
    local = {}
    for k, v in loads.items():
        b = model.body_index[k]
        local[k] = rnea_mod.external_load_local(data.rotation[b], data.origin[b], *v)
    tau_local = rnea(model, data, q, qd, qdd, local)
    np.testing.assert_allclose(tau_local, tau, atol=1e-9)


# ------------------------------------------------------------------ mass matrix


def test_mass_matrix_is_symmetric_positive_definite(model):
    rng = np.random.default_rng(5)
    n = 6
    q = rng.normal(0, 0.6, (n, 24))
    data = ChainData(model, n)
    z = zeros(n)
    bias = rnea(model, data, q, z, z)
    mass = np.empty((n, 24, 24))
    for i in range(24):
        e = z.copy()
        e[:, i] = 1.0
        mass[:, :, i] = rnea(model, data, q, z, e) - bias
    np.testing.assert_allclose(mass, np.swapaxes(mass, 1, 2), atol=1e-10)
    assert np.linalg.eigvalsh(mass).min() > 0
    # Translations carry the whole body's mass.
    np.testing.assert_allclose(mass[:, 0, 0], model.total_mass_kg, rtol=1e-12)


def test_energy_balance_power_equals_tau_dot_qd(model):
    """d/dt (kinetic + potential energy) = Σ τ q̇ without external loads (numerically, on a fine grid)."""
    n = 2001
    t = np.linspace(0.0, 0.5, n)
    q, qd, qdd = _motion(t, seed=9)
    seg = _lab_kinematics(model, q, qd, qdd)
    p = params()
    energy = np.zeros(n)
    for b in BODIES:
        r, rd, _, o, od, _ = seg[b]
        w = _vee(rd @ np.swapaxes(r, 1, 2))
        v = od + rd @ p[b].com_m
        i_lab = r @ p[b].inertia_kgm2 @ np.swapaxes(r, 1, 2)
        energy += 0.5 * p[b].mass_kg * (v**2).sum(1) + 0.5 * np.einsum("ni,nij,nj->n", w, i_lab, w)
        energy += p[b].mass_kg * G * (o + r @ p[b].com_m)[:, 2]
    data = ChainData(model, n)
    tau = rnea(model, data, q, qd, qdd)
    power = (tau * qd).sum(axis=1)
    de = np.gradient(energy, t, edge_order=2)
    np.testing.assert_allclose(power[5:-5], de[5:-5], atol=1e-3 * np.abs(power).max())


# ------------------------------------------------------------------ frames and signs


def test_frames_and_sign_conventions(model):
    n = 30
    t = np.linspace(0.0, 1.0, n)
    q, qd, qdd = _motion(t, seed=4)
    data = ChainData(model, n)
    f = np.tile([30.0, -10.0, 700.0], (n, 1))
    tau = rnea(model, data, q, qd, qdd, {"right_foot": (f, np.tile([0.0, 40.0, 5.0], (n, 1)))})
    for side in ("left", "right"):
        for joint, prox in (("hip", "upper_body"), ("knee", f"{side}_thigh"), ("ankle", f"{side}_shank")):
            name = f"{side}_{joint}"
            distal = joint_moments(model, data, name)
            r_d = data.rotation[model.body_index[model.bodies[model.joints.index(name)]]]
            r_p = data.rotation[model.body_index[prox]]
            lab = joint_moments(model, data, name, frame="lab")
            np.testing.assert_allclose(lab, np.einsum("nij,nj->ni", r_d, distal), atol=1e-10)
            proximal = joint_moments(model, data, name, frame="proximal")
            rel = rot_yxz(q[:, model.joint_index[name]])
            np.testing.assert_allclose(proximal, np.einsum("nij,nj->ni", rel, distal), atol=1e-10)
            np.testing.assert_allclose(np.einsum("nji,nj->ni", r_p, lab), proximal, atol=1e-10)
            for frame in ("distal", "proximal", "lab"):
                np.testing.assert_array_equal(
                    joint_moments(model, data, name, frame=frame, convention="external"),
                    -joint_moments(model, data, name, frame=frame))
                np.testing.assert_array_equal(
                    joint_reaction_forces(model, data, name, frame=frame, convention="external"),
                    -joint_reaction_forces(model, data, name, frame=frame))
            np.testing.assert_array_equal(joint_torques(model, tau, name, convention="external"),
                                          -joint_torques(model, tau, name))
            # τ_z is the distal-frame z component; τ_y the proximal-frame y component.
            np.testing.assert_allclose(joint_torques(model, tau, name)[:, 2], distal[:, 2], atol=1e-10)
            np.testing.assert_allclose(joint_torques(model, tau, name)[:, 0], proximal[:, 1], atol=1e-10)
            # Power: moment · relative angular velocity = Σ τ_k q̇_k over the triple.
            js = model.joint_index[name]
            np.testing.assert_allclose(joint_powers(model, data, name), (tau[:, js] * qd[:, js]).sum(1),
                                       atol=1e-9)


def test_nan_frames_stay_local(model):
    n = 10
    t = np.linspace(0.0, 1.0, n)
    q, qd, qdd = _motion(t)
    q[4, 10] = np.nan
    data = ChainData(model, n)
    tau = rnea(model, data, q, qd, qdd)
    assert np.isnan(tau[4]).any()
    assert np.all(np.isfinite(np.delete(tau, 4, axis=0)))


def test_bad_inputs_raise_parameter_errors(model):
    data = ChainData(model, 5)
    z = zeros(5)
    with pytest.raises(ParameterError, match="q"):
        rnea(model, data, zeros(4), z, z)
    with pytest.raises(ParameterError, match="f_ext"):
        rnea(model, data, z, z, z, {"left_hand": (np.zeros((5, 3)), np.zeros((5, 3)))})
    with pytest.raises(ParameterError, match="f_ext.left_foot"):
        rnea(model, data, z, z, z, {"left_foot": (np.zeros((5, 2)), np.zeros((5, 3)))})
    rnea(model, data, z, z, z)
    with pytest.raises(ParameterError, match="frame"):
        joint_moments(model, data, "left_knee", frame="global")  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="convention"):
        joint_moments(model, data, "left_knee", convention="clinical")  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="joint"):
        joint_moments(model, data, "left_elbow")


def test_workspace_reuse_gives_the_same_result_as_a_fresh_one(model):
    n = 25
    t = np.linspace(0.0, 1.0, n)
    q1, qd1, qdd1 = _motion(t, seed=1)
    q2, qd2, qdd2 = _motion(t, seed=2)
    f = {"left_foot": (np.tile([1.0, 2.0, 300.0], (n, 1)), np.tile([0.0, 3.0, 0.0], (n, 1)))}
    data = ChainData(model, n)
    rnea(model, data, q1, qd1, qdd1, f)
    tau_reused = rnea(model, data, q2, qd2, qdd2)
    fresh = ChainData(model, n)
    tau_fresh = rnea(model, fresh, q2, qd2, qdd2)
    np.testing.assert_array_equal(tau_reused, tau_fresh)
    np.testing.assert_array_equal(data.joint_moment_lab, fresh.joint_moment_lab)
    np.testing.assert_array_equal(data.rotation, fresh.rotation)


def test_lab_load_without_contact_ignores_an_undefined_cop(model):
    n = 4
    data = ChainData(model, n)
    q = zeros(n)
    q[:, 2] = 1.0
    force = np.zeros((n, 3))
    force[2] = [0.0, 0.0, 500.0]
    cop = np.full((n, 3), np.nan)
    cop[2] = [0.1, 0.1, 0.0]
    tau = rnea(model, data, q, zeros(n), zeros(n), f_ext_lab={"left_foot": (force, cop, np.zeros((n, 3)))})
    assert np.all(np.isfinite(tau))
    free = rnea(model, data, q, zeros(n), zeros(n))
    np.testing.assert_array_equal(tau[[0, 1, 3]], free[[0, 1, 3]])
    assert np.abs(tau[2] - free[2]).max() > 10.0
    cop[1] = np.nan
    force[1] = [0.0, 0.0, 100.0]  # loaded but no COP: no number
    tau = rnea(model, data, q, zeros(n), zeros(n), f_ext_lab={"left_foot": (force, cop, np.zeros((n, 3)))})
    assert np.isnan(tau[1, model.joint_index["left_ankle"]]).all()


@pytest.mark.parametrize("n", [9, 300, 2100])
def test_rotation_paths_give_the_same_values(model, monkeypatch, n):
    """The batched rotations take einsum on short and long rows and multiply-adds between; both
    sum in component order, so every output is the same to the bit whichever path a length takes."""
    t = np.linspace(0.0, 1.0, n)
    q, qd, qdd = _motion(t, seed=3)
    f = {"left_foot": (np.tile([1.0, 2.0, 300.0], (n, 1)), np.tile([0.0, 3.0, 0.0], (n, 1)))}
    runs = []
    for lo, hi in ((0, 10**9), (10**9, 10**9)):  # every row by multiply-adds, then every row by einsum
        monkeypatch.setattr(rnea_mod, "_ROTATE_MIN", lo)
        monkeypatch.setattr(rnea_mod, "_ROTATE_MAX", hi)
        data = ChainData(model, n)
        runs.append((rnea(model, data, q, qd, qdd, f), data.state.copy(), data.wrench.copy()))
    for a, b in zip(*runs, strict=True):
        np.testing.assert_array_equal(a, b)
