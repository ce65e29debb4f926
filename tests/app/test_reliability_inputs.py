"""Absurd anthropometrics and parameters on every route that takes them: 422 naming the field, and
nothing stored. (Session and variant P.json used to be stored unchecked: a session took any
params, a variant was accepted with 202 and its job failed later.)"""

from __future__ import annotations

import json
from typing import Any

from fastapi.testclient import TestClient

from tests.app.conftest import Account, c3d, make_session, upload, wait_job

GOOD = {"name": "Subject A", "mass_kg": 70.0, "height_m": 1.75}
# (field, value as JSON text): NaN and Infinity are what Python's json (and so the app) parses
SUBJECT_BAD = [
    ("mass_kg", "-70"),
    ("mass_kg", "0"),
    ("mass_kg", "NaN"),
    ("mass_kg", "Infinity"),
    ("mass_kg", '"seventy"'),
    ("mass_kg", "[70]"),
    ("mass_kg", "null"),
    ("mass_kg", "1e308"),
    ("height_m", "0"),
    ("height_m", "-1.7"),
    ("height_m", "NaN"),
    ("height_m", '"tall"'),
    ("height_m", "175"),  # centimetres given for metres
    ("leg_length_left_m", "-0.9"),
    ("leg_length_left_m", "NaN"),
    ("knee_width_right_m", "3"),
    ("marker_diameter_m", '"14 mm"'),
    ("inter_asis_m", "0"),
]
# (field the answer must name, P.json)
PARAMS_BAD: list[tuple[str, Any]] = [
    ("segments.left_shank.mass_kg", {"segments": {"left_shank": {"mass_kg": -1}}}),
    ("segments.left_shank.mass_kg", {"segments": {"left_shank": {"mass_kg": "heavy"}}}),
    ("segments.left_shank.mass_scale", {"segments": {"left_shank": {"mass_scale": "NaN"}}}),
    ("segments.left_thigh.com", {"segments": {"left_thigh": {"com_m": [0.0, 0.0, -5.0]}}}),
    ("segments.left_thigh.com_m", {"segments": {"left_thigh": {"com_m": ["a", 0, 0]}}}),
    ("segments.left_thigh.com_m", {"segments": {"left_thigh": {"com_m": [0, 0]}}}),
    ("segments.right_foot.com", {"segments": {"right_foot": {"com_fraction": 40}}}),
    ("segments.right_foot.length_m", {"segments": {"right_foot": {"length_m": 0}}}),
    (
        "segments.left_shank.inertia_kgm2",
        {"segments": {"left_shank": {"inertia_kgm2": [[1, 0, 0], [0, -1, 0], [0, 0, 1]]}}},
    ),
    (
        "segments.left_shank.radii_fraction",
        {"segments": {"left_shank": {"radii_fraction": [-0.3, 0.3, 0.1]}}},
    ),
    ("segments.tail", {"segments": {"tail": {"mass_kg": 1}}}),
    ("segments", {"segments": {"left_thigh": {"mass_kg": 500}}}),
    (
        "added_masses[0].position",
        {"added_masses": [{"segment": "left_shank", "mass_kg": 2, "position_fraction": 9}]},
    ),
    ("added_masses[0].mass_kg", {"added_masses": [{"segment": "left_shank", "mass_kg": -2}]}),
    ("added_masses[0].segment", {"added_masses": [{"segment": "wing", "mass_kg": 2}]}),
    ("table", {"table": "martian"}),
    ("params", {"mass": 3}),
]


def _post_raw(client: TestClient, acc: Account, url: str, text: str, method: str = "POST") -> Any:
    return client.request(
        method, url, content=text, headers={**acc.headers, "Content-Type": "application/json"}
    )


def _subject_text(field: str, value: str) -> str:
    body = {k: json.dumps(v) for k, v in GOOD.items()}
    body[field] = value
    return "{" + ",".join(f'"{k}":{v}' for k, v in body.items()) + "}"


def _assert_names(r: Any, field: str, what: str) -> None:
    assert r.status_code == 422, f"{what}: {r.status_code} {r.text[:300]}"
    detail = r.json()["detail"]
    assert field in detail, f"{what}: the answer does not name {field}: {detail}"


def test_subject_create_and_update_refuse_absurd_anthropometrics(
    client: TestClient, account: Account
) -> None:
    r = client.post("/api/v1/subjects", json=GOOD, headers=account.headers)
    assert r.status_code == 201
    sid = r.json()["id"]
    for field, value in SUBJECT_BAD:
        r = _post_raw(client, account, "/api/v1/subjects", _subject_text(field, value))
        _assert_names(r, field, f"POST subjects {field}={value}")
        r = _post_raw(client, account, f"/api/v1/subjects/{sid}", f'{{"{field}":{value}}}', method="PATCH")
        if field in ("mass_kg", "height_m") and value == "null":
            assert r.status_code == 200  # null = leave unchanged on PATCH
            continue
        _assert_names(r, field, f"PATCH subject {field}={value}")
    assert len(client.get("/api/v1/subjects", headers=account.headers).json()) == 1
    assert client.get(f"/api/v1/subjects/{sid}", headers=account.headers).json()["mass_kg"] == 70.0


def _params_text(params: Any) -> str:
    # "NaN" as a string stands for a bare NaN in the JSON text
    return json.dumps(params).replace('"NaN"', "NaN")


def test_session_params_are_checked_on_create_and_update(client: TestClient, account: Account) -> None:
    sid, session_id = make_session(client, account)
    for field, params in PARAMS_BAD:
        text = '{"label": "x", "params": ' + _params_text(params) + "}"
        r = _post_raw(client, account, f"/api/v1/subjects/{sid}/sessions", text)
        _assert_names(r, field, f"POST session params {params}")
        assert r.json()["error"] == "invalid_parameter"
        r = _post_raw(client, account, f"/api/v1/sessions/{session_id}", text, method="PATCH")
        _assert_names(r, field, f"PATCH session params {params}")
    assert len(client.get(f"/api/v1/subjects/{sid}/sessions", headers=account.headers).json()) == 1
    assert client.get(f"/api/v1/sessions/{session_id}", headers=account.headers).json()["params"] is None
    ok = {
        "segments": {"left_shank": {"mass_scale": 1.5}},
        "added_masses": [{"segment": "left_shank", "mass_kg": 2}],
    }
    r = client.post(
        f"/api/v1/subjects/{sid}/sessions", json={"label": "ok", "params": ok}, headers=account.headers
    )
    assert r.status_code == 201, r.text
    for text in ('{"label": 5}', '{"label": "x", "date": "yesterday"}', '{"label": "x", "params": [1]}'):
        r = _post_raw(client, account, f"/api/v1/subjects/{sid}/sessions", text)
        assert r.status_code == 422, text


def test_variant_params_are_checked_before_a_job_is_queued(client: TestClient, account: Account) -> None:
    _, session_id = make_session(client, account)
    up = upload(client, account, session_id, c3d("PiGKad_Motion.c3d")).json()
    assert wait_job(client, account, up["job_id"])["status"] == "done"
    url = f"/api/v1/trials/{up['trial_id']}/variants"
    for field, params in PARAMS_BAD:
        r = _post_raw(client, account, url, '{"params": ' + _params_text(params) + "}")
        _assert_names(r, field, f"POST variant params {params}")
    assert client.get(url, headers=account.headers).json() == []
    jobs = client.get(f"/api/v1/jobs?trial_id={up['trial_id']}", headers=account.headers).json()
    assert len(jobs) == 1  # only the analysis: no variant job was queued
    for text, field in (('{"params": "heavy"}', "params"), ('{"params": {}, "label": 3}', "label")):
        _assert_names(_post_raw(client, account, url, text), field, text)


def test_upload_fields_and_query_parameters_name_the_field(client: TestClient, account: Account) -> None:
    _, session_id = make_session(client, account)
    data = c3d("PiGKad_Motion.c3d")
    for fields, field in (
        ({"plates": "1=sideways"}, "plates"),
        ({"plates": "one=left"}, "plates"),
        ({"plates": "7=left"}, "plates"),
        ({"label_map": "[1, 2]"}, "label_map"),
        ({"label_map": '{"LASI": 3}'}, "label_map"),
        ({"kind": "dynamic"}, "kind"),
    ):
        _assert_names(upload(client, account, session_id, data, **fields), field, str(fields))
    for url, field in (
        ("/api/v1/jobs?limit=many", "limit"),
        ("/api/v1/jobs?trial_id=NaN", "trial_id"),
        ("/api/v1/compare?trial_a=abc&trial_b=1", "trial_a"),
        ("/api/v1/trials/abc", "trial_id"),
    ):
        _assert_names(client.get(url, headers=account.headers), field, url)
    assert client.get(f"/api/v1/sessions/{session_id}/trials", headers=account.headers).json() == []
