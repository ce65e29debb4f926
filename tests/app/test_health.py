from fastapi.testclient import TestClient


def test_health_answers(client: TestClient) -> None:
    r = client.get("/api/v1/health")
    assert r.status_code == 200
    assert r.json()["status"] == "ok"


def test_openapi_lists_the_v1_routes(client: TestClient) -> None:
    paths = client.get("/openapi.json").json()["paths"]
    for p in (
        "/api/v1/auth/token",
        "/api/v1/subjects",
        "/api/v1/sessions/{session_id}/trials",
        "/api/v1/jobs/{job_id}",
        "/api/v1/trials/{trial_id}/result",
        "/api/v1/compare",
        "/api/v1/trials/{trial_id}/exports/{fmt}",
        "/api/v1/trials/{trial_id}/variants",
    ):
        assert p in paths, p
    upload = paths["/api/v1/sessions/{session_id}/trials"]["post"]
    assert "file" in upload["requestBody"]["content"]["multipart/form-data"]["schema"]["properties"]
