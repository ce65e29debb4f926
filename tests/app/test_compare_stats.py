"""GET /api/v1/compare statistics and GET /api/v1/sessions/{id}/asymmetry, through HTTP on a real
database: SPM clusters where a known difference is, none where there is none, "too few cycles"."""

from __future__ import annotations

import dataclasses
from functools import cache
from typing import Any

import numpy as np
from fastapi.testclient import TestClient

from tests.app.conftest import Account, c3d, make_session, upload, wait_job

# The seed paper's condition: 4 kg strapped to the middle of the left shank (a session's P.json).
LEFT_SHANK_4KG = {"added_masses": [{"segment": "left_shank", "mass_kg": 4.0, "position_fraction": 0.5}]}
JOINTS, PLANES = ("hip", "knee", "ankle"), ("sagittal", "frontal", "transverse")


@cache
def demo_trial_c3d(seed: int) -> bytes:
    """The demo walk (core.demo) with a different smooth marker wobble per seed (three sines per
    marker and axis, 0.5-3 Hz, SD 4 mm, like skin movement), without its Plug-in Gait segment
    points so that the frames come from the markers: every trial differs a little from the others,
    which gives the cycle-to-cycle variance an SPM test needs. The ground reactions are untouched."""
    from core.demo import make_demo
    from core.io.c3d_write import demo_to_c3d_bytes

    demo = make_demo()
    rng = np.random.default_rng(seed)
    t = demo.time_s
    points = {}
    for label, xyz in demo.points.items():
        if label in demo.segment_point_labels:
            continue
        amp, freq, phase = (
            rng.normal(0, 0.004, (3, 3)),
            rng.uniform(0.5, 3.0, 3),
            rng.uniform(0, 2 * np.pi, 3),
        )
        wobble = sum(amp[i][None, :] * np.sin(2 * np.pi * freq[i] * t + phase[i])[:, None] for i in range(3))
        points[label] = xyz + wobble
    return demo_to_c3d_bytes(dataclasses.replace(demo, points=points, segment_point_labels=()))


def analysed_session(
    client: TestClient, acc: Account, seeds: range, *, label: str, params: dict[str, Any] | None = None
) -> tuple[int, list[int]]:
    """A session with one analysed demo-derived trial per seed: (session id, trial ids)."""
    _, session_id = make_session(client, acc, label=label, params=params)
    trial_ids, job_ids = [], []
    for seed in seeds:
        r = upload(client, acc, session_id, demo_trial_c3d(seed), name=f"walk-{seed}.c3d")
        assert r.status_code == 202, r.text
        trial_ids.append(r.json()["trial_id"])
        job_ids.append(r.json()["job_id"])
    for job_id in job_ids:
        assert wait_job(client, acc, job_id)["status"] == "done"
    return session_id, trial_ids


def _compare(client: TestClient, acc: Account, **query: Any) -> dict[str, Any]:
    r = client.get("/api/v1/compare", params=query, headers=acc.headers)
    assert r.status_code == 200, r.text
    return r.json()


def _clusters(cmp: dict[str, Any], side: str) -> dict[tuple[str, str], list[dict[str, Any]]]:
    return {
        (j, p): e["spm"]["clusters"] for j, planes in cmp["sides"][side].items() for p, e in planes.items()
    }


def test_compare_sessions_finds_the_added_mass_and_no_cluster_elsewhere(
    client: TestClient, account: Account
) -> None:
    seeds = range(5)
    plain, _ = analysed_session(client, account, seeds, label="no mass")
    loaded, _ = analysed_session(client, account, seeds, label="4 kg left shank", params=LEFT_SHANK_4KG)

    cmp = _compare(client, account, session_a=plain, session_b=loaded)
    assert cmp["a"]["n_cycles"] == {"left": 5, "right": 5} and cmp["b"]["n_cycles"] == {"left": 5, "right": 5}
    hip = cmp["sides"]["left"]["hip"]["sagittal"]
    assert hip["spm"]["test"] == "ttest2" and hip["spm"]["n_a"] == 5 and hip["spm"]["n_b"] == 5
    assert hip["spm"]["threshold"] > 2
    # The added shank mass must be held by the hip in swing (foot off ~60 % of the demo's cycle):
    foot_off = cmp["a"]["foot_off_pct"]["left"]
    assert 55 < foot_off < 65
    swing = [c for c in hip["spm"]["clusters"] if c["start_pct"] >= foot_off - 5 and c["p"] < 0.05]
    assert swing, hip["spm"]
    # The cluster is where |t| exceeds the threshold, and its sign says which way B differs.
    for c in swing:
        i0, i1 = int(np.ceil(c["start_pct"])), int(np.floor(c["end_pct"]))
        t = np.array(hip["spm"]["t"][i0 : i1 + 1], float)
        assert np.all(np.abs(t) > hip["spm"]["threshold"] * 0.999)
        diff = np.array(hip["difference"][i0 : i1 + 1], float)
        assert np.all(np.sign(diff) == c["sign"])
    # The right leg sees the same files and no added mass: identical conditions, no cluster anywhere.
    assert all(not cl for cl in _clusters(cmp, "right").values()), _clusters(cmp, "right")
    # Nor do the kinematics differ (same marker files).
    angles = _compare(client, account, session_a=plain, session_b=loaded, quantity="angles_deg")
    for side in ("left", "right"):
        assert all(not cl for cl in _clusters(angles, side).values())
    # A session against itself: tests run, nothing differs.
    same = _compare(client, account, session_a=loaded, session_b=loaded)
    for side in ("left", "right"):
        for (joint, plane), cl in _clusters(same, side).items():
            assert same["sides"][side][joint][plane]["spm"]["test"] == "ttest2" and cl == []

    # Left vs right within the loaded session: the 4 kg is on the left, so the hip differs in swing.
    r = client.get(f"/api/v1/sessions/{loaded}/asymmetry", headers=account.headers)
    assert r.status_code == 200, r.text
    asym = r.json()
    assert asym["session"]["n_cycles"] == {"left": 5, "right": 5}
    hip_lr = asym["joints"]["hip"]["sagittal"]
    assert any(c["start_pct"] >= foot_off - 5 for c in hip_lr["spm"]["clusters"]), hip_lr["spm"]
    left, right = np.array(hip_lr["left_mean"], float), np.array(hip_lr["right_mean"], float)
    si = np.array([np.nan if v is None else v for v in hip_lr["symmetry_index_pct"]])
    ok = np.isfinite(si)
    assert ok.sum() > 50
    # (the means in the JSON are rounded to 1e-6 N·m/kg, hence the tolerance)
    expected = 100 * (left - right)[ok] / np.abs((left + right)[ok] / 2)
    np.testing.assert_allclose(si[ok], expected, rtol=1e-4, atol=1e-3)


def test_a_shared_trial_against_itself_and_too_few_cycles(client: TestClient, account: Account) -> None:
    _, session_id = make_session(client, account, mass_kg=75.0, height_m=1.80)
    r = upload(client, account, session_id, c3d("GaitMotion.c3d"), name="gm.c3d")
    assert r.status_code == 202, r.text
    trial_id = r.json()["trial_id"]
    assert wait_job(client, account, r.json()["job_id"])["status"] == "done"

    # GaitMotion: 2 complete cycles per side (angles), of which 1 per side has valid moments.
    angles = _compare(client, account, trial_a=trial_id, trial_b=trial_id, quantity="angles_deg")
    for side in ("left", "right"):
        assert angles["a"]["n_cycles"][side] == 2
        for joint in JOINTS:
            for plane in ("flexion", "adduction", "rotation"):
                spm = angles["sides"][side][joint][plane]["spm"]
                assert spm["test"] == "ttest2" and spm["clusters"] == [], (side, joint, plane, spm)
                assert any("few cycles" in n for n in spm["notes"])  # 2 + 2 cycles: little power
    moments = _compare(client, account, trial_a=trial_id, trial_b=trial_id)
    for side in ("left", "right"):
        for joint in JOINTS:
            for plane in PLANES:
                spm = moments["sides"][side][joint][plane]["spm"]
                assert spm["test"] is None and spm["clusters"] == [] and spm["t"] is None
                assert spm["reason"].startswith("too few cycles for a test: 1 in a, 1 in b"), spm["reason"]


def test_compare_and_asymmetry_refuse_bad_input(
    client: TestClient, account: Account, make_account: Any
) -> None:
    _, session_id = make_session(client, account)
    other = make_account("lab-b")
    _, foreign = make_session(client, other)
    h = account.headers
    cases = [
        ("/api/v1/compare", {"session_a": session_id, "session_b": session_id, "alpha": 0.7}, 422, "alpha"),
        (
            "/api/v1/compare",
            {"session_a": session_id, "session_b": session_id, "quantity": "x"},
            422,
            "quantity",
        ),
        ("/api/v1/compare", {"session_a": session_id, "session_b": session_id, "norms": "abc"}, 422, "norms"),
        ("/api/v1/compare", {"session_a": foreign, "session_b": session_id}, 404, "session"),
        (f"/api/v1/sessions/{foreign}/asymmetry", {}, 404, "session"),
        (f"/api/v1/sessions/{session_id}/asymmetry", {"alpha": 0}, 422, "alpha"),
        (f"/api/v1/sessions/{session_id}/asymmetry", {}, 409, "no analysed trial"),
    ]
    for path, query, status, word in cases:
        r = client.get(path, params=query, headers=h)
        assert r.status_code == status, (path, query, r.text)
        assert word in r.json()["detail"], (path, query, r.text)
