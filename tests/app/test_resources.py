"""Subjects and sessions: CRUD, units in field names, validation, delete says what it removes."""

from __future__ import annotations

from fastapi.testclient import TestClient

from tests.app.conftest import Account


def test_subject_crud_with_units(client: TestClient, account: Account) -> None:
    h = account.headers
    body = {
        "name": "P01",
        "mass_kg": 71.0,
        "height_m": 1.756,
        "leg_length_left_m": 0.86,
        "leg_length_right_m": 0.865,
        "knee_width_left_m": 0.102,
        "knee_width_right_m": 0.1034,
        "ankle_width_left_m": 0.0753,
        "ankle_width_right_m": 0.0729,
        "inter_asis_m": 0.2112,
        "marker_diameter_m": 0.014,
    }
    r = client.post("/api/v1/subjects", json=body, headers=h)
    assert r.status_code == 201, r.text
    subject = r.json()
    assert {k: subject[k] for k in body} == body
    sid = subject["id"]
    assert [s["id"] for s in client.get("/api/v1/subjects", headers=h).json()] == [sid]
    r = client.patch(f"/api/v1/subjects/{sid}", json={"mass_kg": 72.5}, headers=h)
    assert r.status_code == 200 and r.json()["mass_kg"] == 72.5 and r.json()["height_m"] == 1.756
    assert client.get(f"/api/v1/subjects/{sid}", headers=h).json()["mass_kg"] == 72.5


def test_subject_validation_names_the_field(client: TestClient, account: Account) -> None:
    r = client.post("/api/v1/subjects", json={"name": "x", "height_m": 1.7}, headers=account.headers)
    assert r.status_code == 422
    assert r.json()["error"] == "invalid_input" and "mass_kg" in r.json()["detail"]
    r = client.post(
        "/api/v1/subjects", json={"name": "x", "mass_kg": -3, "height_m": 1.7}, headers=account.headers
    )
    assert r.status_code == 422 and "mass_kg" in r.json()["detail"]
    r = client.post(
        "/api/v1/subjects",
        json={"name": "x", "mass_kg": 70, "height_m": 1.7, "weight": 3},
        headers=account.headers,
    )
    assert r.status_code == 422 and "weight" in r.json()["detail"]


def test_sessions_and_delete_counts(client: TestClient, account: Account) -> None:
    h = account.headers
    sid = client.post(
        "/api/v1/subjects", json={"name": "P", "mass_kg": 60, "height_m": 1.6}, headers=h
    ).json()["id"]
    params = {"added_masses": [{"segment": "left_shank", "mass_kg": 4.0}]}  # valid P.json (checked)
    r = client.post(
        f"/api/v1/subjects/{sid}/sessions",
        json={"label": "4 kg left shank", "date": "2024-05-01", "params": params},
        headers=h,
    )
    assert r.status_code == 201, r.text
    visit = r.json()
    assert visit["params"] == params and visit["date"] == "2024-05-01"
    r2 = client.post(f"/api/v1/subjects/{sid}/sessions", json={"label": "symmetric"}, headers=h)
    assert r2.status_code == 201
    assert client.post(f"/api/v1/subjects/{sid}/sessions", json={}, headers=h).status_code == 422
    assert len(client.get(f"/api/v1/subjects/{sid}/sessions", headers=h).json()) == 2
    r = client.patch(f"/api/v1/sessions/{visit['id']}", json={"notes": "after fitting"}, headers=h)
    assert r.json()["notes"] == "after fitting" and r.json()["label"] == "4 kg left shank"
    d = client.delete(f"/api/v1/sessions/{r2.json()['id']}", headers=h)
    assert d.status_code == 200 and d.json()["deleted"]["sessions"] == 1
    d = client.delete(f"/api/v1/subjects/{sid}", headers=h)
    assert d.status_code == 200
    assert d.json()["deleted"] == {
        "subjects": 1,
        "sessions": 1,
        "trials": 0,
        "results": 0,
        "variants": 0,
        "jobs": 0,
    }
    assert client.get(f"/api/v1/sessions/{visit['id']}", headers=h).status_code == 404
    assert client.get(f"/api/v1/subjects/{sid}", headers=h).status_code == 404
