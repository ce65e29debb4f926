"""Body segment parameters: tables, overrides, added masses (hand calculations), every error."""

import numpy as np
import pytest

from core.errors import ParameterError
from core.segments import TABLES, combine, parallel_axis, segment_parameters

LENGTHS = {"left_thigh": 0.40, "left_shank": 0.40, "left_foot": 0.20,
           "right_thigh": 0.41, "right_shank": 0.39, "right_foot": 0.21}


def test_winter_defaults_by_hand():
    p = segment_parameters(70.0, LENGTHS, height_m=1.75)
    sh = p["left_shank"]
    assert sh.mass_kg == pytest.approx(0.0465 * 70)
    assert np.allclose(sh.com_m, [0, 0, -0.433 * 0.40])
    assert sh.inertia_kgm2[1, 1] == pytest.approx(0.0465 * 70 * (0.302 * 0.40) ** 2)
    assert sh.inertia_kgm2[2, 2] == pytest.approx(0.0465 * 70 * (0.103 * 0.40) ** 2)
    foot = p["right_foot"]
    assert np.allclose(foot.com_m, [0.5 * 0.21, 0, 0])
    ub = p["upper_body"]
    assert ub.length_m == pytest.approx(0.288 * 1.75)
    assert np.allclose(ub.com_m, [0, 0, 0.626 * 0.288 * 1.75])
    assert sum(s.mass_kg for s in p.values()) == pytest.approx(70.0)


@pytest.mark.parametrize("table", sorted(TABLES))
def test_every_table_sums_to_body_mass(table):
    p = segment_parameters(60.0, LENGTHS, table=table)
    assert sum(s.mass_kg for s in p.values()) == pytest.approx(60.0, rel=1e-3)
    assert all(np.all(np.linalg.eigvalsh(s.inertia_kgm2) > 0) for s in p.values())


def test_de_leva_values():
    p = segment_parameters(80.0, LENGTHS, params={"table": "de_leva_female"})
    assert p["left_thigh"].mass_kg == pytest.approx(0.1478 * 80)
    assert p["left_thigh"].com_m[2] == pytest.approx(-0.3612 * 0.40)


def test_parallel_axis_by_hand():
    i = parallel_axis(2.0, np.array([0.0, 0.0, 0.3]))
    assert np.allclose(i, np.diag([2 * 0.09, 2 * 0.09, 0.0]))
    parts = [(1.0, np.zeros(3), np.eye(3) * 0.01), (3.0, np.array([0.4, 0, 0]), np.zeros((3, 3)))]
    m, c, inertia = combine(parts)
    assert m == 4.0 and np.allclose(c, [0.3, 0, 0])
    # about x: only own inertia; about y and z: 0.01 + 1*0.3² + 3*0.1²
    assert np.allclose(np.diag(inertia), [0.01, 0.01 + 0.09 + 0.03, 0.01 + 0.09 + 0.03])


def test_added_mass_on_left_shank_by_hand():
    base = segment_parameters(50.7, LENGTHS)["left_shank"]
    p = segment_parameters(50.7, LENGTHS, params={"added_masses": [
        {"segment": "left_shank", "mass_kg": 4.0, "position_fraction": 0.5, "offset_m": [0.05, 0, 0]}]})
    s = p["left_shank"]
    m0, c0 = base.mass_kg, base.com_m
    pos = np.array([0.05, 0, -0.2])
    assert s.mass_kg == pytest.approx(m0 + 4.0)
    com = (m0 * c0 + 4.0 * pos) / (m0 + 4.0)
    assert np.allclose(s.com_m, com)
    d0, d1 = c0 - com, pos - com
    hand = base.inertia_kgm2 + m0 * (d0 @ d0 * np.eye(3) - np.outer(d0, d0)) + 4.0 * (
        d1 @ d1 * np.eye(3) - np.outer(d1, d1))
    assert np.allclose(s.inertia_kgm2, hand)
    assert s.inertia_kgm2[0, 2] != 0  # the offset couples x and z
    assert p["right_shank"].mass_kg == pytest.approx(base.mass_kg)
    own = segment_parameters(50.7, LENGTHS, params={"added_masses": [
        {"segment": "left_shank", "mass_kg": 4.0, "inertia_kgm2": np.diag([0.01, 0.02, 0.03]).tolist()}]})
    plain = {"added_masses": [{"segment": "left_shank", "mass_kg": 4}]}
    nop = segment_parameters(50.7, LENGTHS, params=plain)
    diff = own["left_shank"].inertia_kgm2 - nop["left_shank"].inertia_kgm2
    assert np.allclose(diff, np.diag([0.01, 0.02, 0.03]))


def test_overrides():
    p = segment_parameters(70.0, LENGTHS, params={"segments": {
        "left_shank": {"mass_scale": 2.0, "com_fraction": 1.0, "length_scale": 1.1},
        "right_thigh": {"mass_kg": 6.0, "com_m": [0.01, 0.0, -0.2], "radii_fraction": [0.3, 0.3, 0.1]},
        "right_foot": {"inertia_kgm2": [[0.01, 0, 0], [0, 0.02, 0], [0, 0, 0.03]], "length_m": 0.25}}})
    s = p["left_shank"]
    assert s.mass_kg == pytest.approx(2 * 0.0465 * 70) and s.length_m == pytest.approx(0.44)
    assert np.allclose(s.com_m, [0, 0, -0.44])
    t = p["right_thigh"]
    assert t.mass_kg == 6.0 and np.allclose(t.com_m, [0.01, 0, -0.2])
    assert np.allclose(np.diag(t.inertia_kgm2), 6.0 * (np.array([0.3, 0.3, 0.1]) * 0.41) ** 2)
    f = p["right_foot"]
    assert np.allclose(np.diag(f.inertia_kgm2), [0.01, 0.02, 0.03]) and f.length_m == 0.25
    pm = segment_parameters(70.0, LENGTHS, params={"inertia": False})
    assert all(np.all(s.inertia_kgm2 == 0) for s in pm.values())
    zero = segment_parameters(70.0, LENGTHS, params={"segments": {"left_shank": {"mass_scale": 0.0}}})
    assert zero["left_shank"].mass_kg == 0.0


def test_distal_direction_moves_the_com():
    p = segment_parameters(70.0, LENGTHS, distal_m={"left_foot": np.array([0.15, 0.0, -0.08])})
    d = np.array([0.15, 0.0, -0.08]) / np.linalg.norm([0.15, 0.0, -0.08])
    assert np.allclose(p["left_foot"].com_m, 0.5 * 0.20 * d)


BAD = [
    ({"body_mass_kg": 0.0}, "body_mass_kg"),
    ({"body_mass_kg": -3.0}, "body_mass_kg"),
    ({"body_mass_kg": 600.0}, "body_mass_kg"),
    ({"body_mass_kg": float("nan")}, "body_mass_kg"),
    ({"params": {"tabel": "winter"}}, "params"),
    ({"params": {"table": "nope"}}, "table"),
    ({"params": {"inertia": "yes"}}, "inertia"),
    ({"params": {"segments": {"left_arm": {}}}}, "segments.left_arm"),
    ({"params": {"segments": {"left_shank": {"mass": 3}}}}, "segments.left_shank"),
    ({"params": {"segments": {"left_shank": {"mass_kg": -1}}}}, "segments.left_shank.mass_kg"),
    ({"params": {"segments": {"left_shank": {"mass_kg": float("nan")}}}}, "segments.left_shank.mass_kg"),
    ({"params": {"segments": {"left_thigh": {"mass_kg": 80.0}}}}, "segments"),
    ({"params": {"segments": {"left_thigh": {"com_fraction": 3.0}}}}, "segments.left_thigh.com"),
    ({"params": {"segments": {"left_thigh": {"com_m": [0, 0, 2.0]}}}}, "segments.left_thigh.com"),
    ({"params": {"segments": {"left_thigh": {"com_m": [0, 0]}}}}, "segments.left_thigh.com_m"),
    ({"params": {"segments": {"left_thigh": {"inertia_kgm2": [[1, 0, 0], [0, -1, 0], [0, 0, 1]]}}}},
     "segments.left_thigh.inertia_kgm2"),
    ({"params": {"segments": {"left_thigh": {"inertia_kgm2": [[1, 0.5, 0], [0, 1, 0], [0, 0, 1]]}}}},
     "segments.left_thigh.inertia_kgm2"),
    ({"params": {"segments": {"left_thigh": {"radii_fraction": [0.3, -0.3, 0.1]}}}},
     "segments.left_thigh.radii_fraction"),
    ({"params": {"segments": {"left_thigh": {"length_m": 0}}}}, "segments.left_thigh.length_m"),
    ({"params": {"added_masses": [{"segment": "left_arm", "mass_kg": 4}]}}, "added_masses[0].segment"),
    ({"params": {"added_masses": [{"segment": "left_shank"}]}}, "added_masses[0].mass_kg"),
    ({"params": {"added_masses": [{"segment": "left_shank", "mass_kg": 4, "where": 1}]}}, "added_masses[0]"),
    ({"params": {"added_masses": [{"segment": "left_shank", "mass_kg": 4, "position_fraction": 9}]}},
     "added_masses[0].position"),
    ({"params": {"added_masses": [{"segment": "left_shank", "mass_kg": 4,
                                   "inertia_kgm2": [[0, 0, 0], [0, 0, 0], [0, 0, 0]]}]}},
     "added_masses[0].inertia_kgm2"),
    ({"params": {"added_masses": {"segment": "left_shank"}}}, "added_masses"),
    ({"lengths_m": {"left_thigh": 0.4}}, "lengths_m.left_shank"),
    ({"lengths_m": {**LENGTHS, "left_foot": -0.2}}, "lengths_m.left_foot"),
]


@pytest.mark.parametrize(("kwargs", "field"), BAD, ids=[b[1] + str(i) for i, b in enumerate(BAD)])
def test_nonsense_is_refused(kwargs, field):
    args = {"body_mass_kg": 70.0, "lengths_m": LENGTHS, **kwargs}
    body, lengths = args.pop("body_mass_kg"), args.pop("lengths_m")
    with pytest.raises(ParameterError) as err:
        segment_parameters(body, lengths, **args)
    assert err.value.field == field
