from fastapi.testclient import TestClient

from app.main import create_app


def test_health_answers():
    client = TestClient(create_app())
    r = client.get("/api/v1/health")
    assert r.status_code == 200
    assert r.json()["status"] == "ok"
