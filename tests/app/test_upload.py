"""Upload: synchronous validation by the core (422 naming the problem), size limit (413), 202."""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Iterator

from fastapi.testclient import TestClient

from app.main import create_app
from app.settings import Settings
from tests.app.conftest import Account, c3d, make_session, upload


def test_upload_answers_202_with_ids_and_summary(
    make_settings: Callable[..., Settings], account: Account
) -> None:
    with TestClient(create_app(make_settings(workers=0))) as client:
        _, session_id = make_session(client, account)
        data = c3d("PiGKad_Motion.c3d")
        r = upload(client, account, session_id, data, name="PiGKad_Motion.c3d", plates="1=right,2=left")
        assert r.status_code == 202, r.text
        body = r.json()
        assert body["trial_id"] and body["job_id"]
        s = body["summary"]
        # From MANIFEST.md: 219 frames from first_frame 120 at 100 Hz, 2 plates, body mass 71 kg stored.
        assert (s["n_frames"], s["first_frame"], s["point_rate_hz"]) == (219, 120, 100.0)
        assert len(s["plates"]) == 2 and "LASI" in s["markers"]
        assert s["subject"]["mass_kg"] == 71.0
        trial = client.get(f"/api/v1/trials/{body['trial_id']}", headers=account.headers).json()
        assert trial["sha256"] == hashlib.sha256(data).hexdigest() and trial["size_bytes"] == len(data)
        assert trial["plate_override"] == {"1": "right", "2": "left"}
        assert trial["job"]["status"] == "queued"
        job = client.get(f"/api/v1/jobs/{body['job_id']}", headers=account.headers).json()
        assert job["status"] == "queued" and job["trial_id"] == body["trial_id"]
        got = client.get(f"/api/v1/trials/{body['trial_id']}/file", headers=account.headers)
        assert got.content == data
        r = client.get(f"/api/v1/trials/{body['trial_id']}/result", headers=account.headers)
        assert r.status_code == 409 and r.json()["error"] == "not_ready" and "queued" in r.json()["detail"]


def test_upload_with_static_trial(make_settings: Callable[..., Settings], account: Account) -> None:
    with TestClient(create_app(make_settings(workers=0))) as client:
        _, session_id = make_session(client, account, mass_kg=60.0, height_m=1.76)
        r = upload(client, account, session_id, c3d("GaitMotion.c3d"), static=c3d("GaitCalib.c3d"))
        assert r.status_code == 202, r.text
        static_id = r.json()["static_trial_id"]
        st = client.get(f"/api/v1/trials/{static_id}", headers=account.headers).json()
        assert st["kind"] == "static" and st["summary"]["measurement_type"] == "Static"
        walking = client.get(f"/api/v1/trials/{r.json()['trial_id']}", headers=account.headers).json()
        assert walking["static_trial_id"] == static_id
        listed = client.get(f"/api/v1/sessions/{session_id}/trials", headers=account.headers).json()
        assert sorted(t["id"] for t in listed) == sorted([static_id, walking["id"]])


def test_bad_files_are_422_naming_the_problem(client: TestClient, account: Account) -> None:
    _, session_id = make_session(client, account)
    r = upload(client, account, session_id, b"this is not a c3d file at all" * 40)
    assert r.status_code == 422 and r.json()["error"] == "invalid_c3d", r.text
    truncated = c3d("Qualisys.c3d")[:5000]
    r = upload(client, account, session_id, truncated)
    assert r.status_code == 422 and r.json()["error"] == "invalid_c3d", r.text
    r = upload(client, account, session_id, c3d("PiGKad_Motion.c3d"), plates="1=up")
    assert (
        r.status_code == 422 and r.json()["error"] == "invalid_parameter" and "plates" in r.json()["detail"]
    )
    r = upload(client, account, session_id, c3d("PiGKad_Motion.c3d"), plates="7=left")
    assert r.status_code == 422 and "no plate 7" in r.json()["detail"]
    r = upload(client, account, session_id, c3d("PiGKad_Motion.c3d"), label_map="[1, 2]")
    assert r.status_code == 422 and "label_map" in r.json()["detail"]
    r = client.post(
        f"/api/v1/sessions/{session_id}/trials", data={"plates": "1=left"}, headers=account.headers
    )
    assert r.status_code == 422
    # nothing was stored by the failed uploads
    assert client.get(f"/api/v1/sessions/{session_id}/trials", headers=account.headers).json() == []


def test_upload_limit_is_413(make_settings: Callable[..., Settings], account: Account) -> None:
    with TestClient(create_app(make_settings(upload_limit_bytes=100_000, workers=0))) as client:
        _, session_id = make_session(client, account)
        r = upload(client, account, session_id, c3d("Qualisys.c3d"))
        assert r.status_code == 413 and r.json()["error"] == "payload_too_large"
        assert "limit" in r.json()["detail"]

        # a streamed body without Content-Length is cut off while it arrives
        chunks_sent: list[int] = []

        def body() -> Iterator[bytes]:
            boundary = b'--xyz\r\nContent-Disposition: form-data; name="file"; filename="a.c3d"\r\n\r\n'
            yield boundary
            for _ in range(100):
                chunks_sent.append(1)
                yield b"\0" * 10_000
            yield b"\r\n--xyz--\r\n"

        r = client.post(
            f"/api/v1/sessions/{session_id}/trials",
            content=body(),
            headers={**account.headers, "Content-Type": "multipart/form-data; boundary=xyz"},
        )
        assert r.status_code == 413, r.text
        assert "Content-Length" not in r.request.headers
