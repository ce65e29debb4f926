"""End to end through HTTP with the real core: upload every shared walking C3D that has plates
(and the synthetic demo trial), wait for the job, read the result, export it; what-if variants;
compare two trials and two sessions."""

from __future__ import annotations

import csv
import io
import tempfile
import time
from typing import Any

import ezc3d
import pytest
from fastapi.testclient import TestClient

from tests.app.conftest import Account, c3d, make_session, upload, wait_job

# Walking trials with force plates (MANIFEST.md); body mass where the file does not store one is
# given as the subject's (PlugInC3D: 66.6 kg derived in MANIFEST.md; others: none stored -> 70 kg).
# Knee and ankle widths as a clinician would enter them for files that store none and have no
# medial markers (the chord construction needs them; no published regression exists).
WIDTHS = {"knee_width_left_m": 0.10, "knee_width_right_m": 0.10,
          "ankle_width_left_m": 0.07, "ankle_width_right_m": 0.07}
SHARED = [
    ("PiGKad_Motion.c3d", 71.0, 1.756, None, None),
    ("PlugInC3D.c3d", 66.6, 1.70, None, None),
    ("Qualisys.c3d", 70.0, 1.75, None, None),
    ("GaitMotion.c3d", 60.0, 1.76, "GaitCalib.c3d", None),
    ("type-2a.c3d", 70.0, 1.75, None, WIDTHS),
    ("type-4a.c3d", 70.0, 1.75, None, WIDTHS),
]


def _demo() -> bytes:
    from core.demo import make_demo_c3d_bytes

    return make_demo_c3d_bytes()


def _check_result(client: TestClient, acc: Account, trial_id: int, n_frames: int, data: bytes) -> None:
    h = acc.headers
    r = client.get(f"/api/v1/trials/{trial_id}/result", headers=h)
    assert r.status_code == 200, r.text
    doc = r.json()
    assert doc["schema"] == "gaitid.result/1"
    assert len(doc["time_s"]) == n_frames
    assert set(doc["sides"]) == {"left", "right"}
    for side in doc["sides"].values():
        assert len(side["moments_nm_per_kg"]["knee"]) == n_frames

    r = client.get(f"/api/v1/trials/{trial_id}/exports/csv", headers=h)
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    rows = list(csv.reader(io.StringIO(r.text)))
    assert rows[0][:2] == ["frame", "time_s"] and "left_knee_moment_sagittal_nm_per_kg" in rows[0]
    assert len(rows) == n_frames + 1
    col = rows[0].index("left_knee_moment_sagittal_nm_per_kg")
    expected = doc["sides"]["left"]["moments_nm_per_kg"]["knee"]
    for i in (0, n_frames // 2, n_frames - 1):
        v = expected[i][0] if expected[i] is not None else None
        assert (rows[i + 1][col] == "") == (v is None)
        if v is not None:
            assert float(rows[i + 1][col]) == pytest.approx(v)

    for fmt, unit_line in (("mot", "inDegrees=yes"), ("sto", "inDegrees=no")):
        r = client.get(f"/api/v1/trials/{trial_id}/exports/{fmt}", headers=h)
        assert r.status_code == 200
        lines = r.text.splitlines()
        assert unit_line in lines and "endheader" in lines
        header = lines[lines.index("endheader") + 1].split("\t")
        assert header[0] == "time" and (
            "knee_angle_r" in header if fmt == "mot" else "knee_angle_r_moment" in header
        )
        assert len(lines) == lines.index("endheader") + 2 + n_frames

    r = client.get(f"/api/v1/trials/{trial_id}/exports/c3d", headers=h)
    assert r.status_code == 200
    with tempfile.NamedTemporaryFile(suffix=".c3d") as fh:
        fh.write(r.content)
        fh.flush()
        out = ezc3d.c3d(fh.name)
    labels = list(out["parameters"]["POINT"]["LABELS"]["value"])
    assert "LKneeMoment_gaitid" in labels and "RHipAngles_gaitid" in labels
    assert "LKneeMoment_gaitid" in out["parameters"]["POINT"]["MOMENTS"]["value"]
    i = labels.index("LKneeMoment_gaitid")
    frame = next(k for k, row in enumerate(expected) if row is not None and row[0] is not None)
    # N·m/kg -> N·mm/kg as Plug-in Gait stores moments
    assert out["data"]["points"][0, i, frame] == pytest.approx(1000 * expected[frame][0], rel=1e-4, abs=1e-3)
    assert out["data"]["points"].shape[2] == n_frames


def test_every_shared_trial_end_to_end(client: TestClient, account: Account) -> None:
    h = account.headers
    submitted: list[tuple[str, int, int, int, bytes]] = []
    for name, mass, height, static, subject in SHARED:
        _, session_id = make_session(client, account, mass_kg=mass, height_m=height, label=name,
                                     subject=subject)
        data = c3d(name)
        extra: dict[str, Any] = {"static": c3d(static)} if static else {}
        r = upload(client, account, session_id, data, name=name, **extra)
        assert r.status_code == 202, f"{name}: {r.text}"
        submitted.append(
            (name, r.json()["trial_id"], r.json()["job_id"], r.json()["summary"]["n_frames"], data)
        )
    failures = []
    for name, trial_id, job_id, n_frames, data in submitted:
        job = wait_job(client, account, job_id, timeout_s=120)
        if job["status"] != "done":
            failures.append(f"{name}: job {job['status']}: {job['error_code']}: {job['error_message']}")
            continue
        _check_result(client, account, trial_id, n_frames, data)
    assert client.get("/api/v1/jobs?status=running", headers=h).json() == []
    assert not failures, "\n".join(failures)


def test_a_trial_without_malleolus_markers_fails_with_the_markers_named(
    client: TestClient, account: Account
) -> None:
    """BTS.c3d has no ankle (malleolus) markers: the job fails and says which, in the lab's names."""
    _, session_id = make_session(client, account, label="BTS")
    r = upload(client, account, session_id, c3d("BTS.c3d"), name="BTS.c3d")
    assert r.status_code == 202, r.text
    job = wait_job(client, account, r.json()["job_id"], timeout_s=120)
    assert job["status"] == "failed"
    assert job["error_code"] == "missing_markers"
    assert "mall" in job["error_message"] and "left_shank" in job["error_message"]
    assert job["attempts"] == 1  # bad input is not retried


def test_demo_trial_variant_and_compare(client: TestClient, account: Account) -> None:
    h = account.headers
    subject_id, sym = make_session(client, account, label="symmetric")
    r = client.post(
        f"/api/v1/subjects/{subject_id}/sessions",
        json={
            "label": "4 kg left shank",
            "params": {"added_masses": [{"segment": "left_shank", "mass_kg": 4.0}]},
        },
        headers=h,
    )
    assert r.status_code == 201
    loaded = r.json()["id"]
    data = _demo()
    t0 = time.perf_counter()
    up_a = upload(client, account, sym, data, name="demo.c3d").json()
    up_b = upload(client, account, loaded, data, name="demo.c3d").json()
    job_a, job_b = wait_job(client, account, up_a["job_id"]), wait_job(client, account, up_b["job_id"])
    assert job_a["status"] == "done", job_a
    assert job_b["status"] in ("done", "failed"), job_b
    n = up_a["summary"]["n_frames"]
    _check_result(client, account, up_a["trial_id"], n, data)
    assert time.perf_counter() - t0 < 60

    # what-if: 202 + job, reusing the stored kinematics
    r = client.post(
        f"/api/v1/trials/{up_a['trial_id']}/variants",
        json={"params": {"segments": {"left_shank": {"mass_scale": 1.5}}}, "label": "shank x1.5"},
        headers=h,
    )
    assert r.status_code == 202, r.text
    variant = r.json()
    vjob = wait_job(client, account, variant["job_id"])
    assert vjob["status"] == "done", vjob
    v = client.get(f"/api/v1/variants/{variant['variant_id']}", headers=h).json()
    assert v["job"]["status"] == "done" and v["result_id"] is not None
    vdoc = client.get(f"/api/v1/variants/{variant['variant_id']}/result", headers=h).json()
    base = client.get(f"/api/v1/trials/{up_a['trial_id']}/result", headers=h).json()
    assert vdoc["schema"] == "gaitid.result/1" and vdoc["time_s"] == base["time_s"]
    assert vdoc["sides"]["left"]["moments_nm"] != base["sides"]["left"]["moments_nm"]
    assert [x["id"] for x in client.get(f"/api/v1/trials/{up_a['trial_id']}/variants", headers=h).json()] == [
        variant["variant_id"]
    ]

    # compare two trials: curves side by side and b - a
    r = client.get(f"/api/v1/compare?trial_a={up_a['trial_id']}&trial_b={up_a['trial_id']}", headers=h)
    assert r.status_code == 200, r.text
    cmp = r.json()
    knee = cmp["sides"]["left"]["knee"]["sagittal"]
    assert len(knee["a_mean"]) == 101 and cmp["planes"] == ["sagittal", "frontal", "transverse"]
    assert all(d in (0.0, None) for d in knee["difference"])
    if job_b["status"] == "done":
        r = client.get(f"/api/v1/compare?session_a={sym}&session_b={loaded}", headers=h)
        assert r.status_code == 200, r.text
        assert r.json()["a"]["kind"] == "session" and r.json()["b"]["label"] == "4 kg left shank"
    r = client.get(f"/api/v1/compare?trial_a={up_a['trial_id']}", headers=h)
    assert r.status_code == 422
    r = client.get(
        f"/api/v1/compare?trial_a={up_a['trial_id']}&trial_b={up_a['trial_id']}&quantity=x", headers=h
    )
    assert r.status_code == 422
    r = client.get(f"/api/v1/trials/{up_a['trial_id']}/exports/xls", headers=h)
    assert r.status_code == 404

    d = client.delete(f"/api/v1/trials/{up_a['trial_id']}", headers=h).json()["deleted"]
    assert d["trials"] == 1 and d["results"] == 2 and d["variants"] == 1 and d["jobs"] == 2
