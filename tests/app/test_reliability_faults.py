"""Faults (the CI part of scripts/reliability/kill_worker.py): jobs while `gaitid worker` and
`gaitid serve` are SIGKILLed at random points; afterwards every trial has exactly one result. And
SQLite under a concurrent writer: the busy timeout waits, the API answers 201, not 500."""

from __future__ import annotations

import sqlite3
import threading
import time

from fastapi.testclient import TestClient

from scripts.reliability.kill_worker import run
from tests.app.conftest import Account


def test_jobs_survive_random_sigkills_of_worker_and_server() -> None:
    # 6 jobs cannot all finish inside the first victim's 1.5-3.5 s (process start alone takes 1-2
    # s here), so at least one SIGKILL lands whatever the machine's speed; often several do.
    s = run(6, 5, kill_after=(1.5, 3.5), budget_s=90)
    assert s["job_status"] == {"done": 6}, s
    assert s["trials_with_exactly_one_result"] == 6 and s["trials_with_several_results"] == 0, s
    assert sum(s["victims_killed"].values()) >= 1, s


def test_sqlite_writer_holding_the_lock_is_waited_for_not_a_500(
    client: TestClient, account: Account, database_url: str
) -> None:
    if not database_url.startswith("sqlite"):
        return
    mode = sqlite3.connect(database_url.removeprefix("sqlite:///")).execute("PRAGMA journal_mode").fetchone()
    assert mode == ("wal",)
    other = sqlite3.connect(database_url.removeprefix("sqlite:///"), timeout=1, check_same_thread=False)
    other.execute("BEGIN IMMEDIATE")  # another process's long write transaction
    other.execute("INSERT INTO labs (name, created_at) VALUES ('other', '2026-01-01 00:00:00')")
    release = threading.Timer(1.5, other.commit)
    release.start()
    t0 = time.perf_counter()
    r = client.post(
        "/api/v1/subjects", json={"name": "S", "mass_kg": 70, "height_m": 1.7}, headers=account.headers
    )
    waited = time.perf_counter() - t0
    release.join()
    other.close()
    assert r.status_code == 201, r.text
    assert waited >= 1.0  # it did wait for the lock instead of failing


def test_concurrent_writers_through_the_api(client: TestClient, account: Account) -> None:
    errors: list[str] = []

    def writer(k: int) -> None:
        for i in range(15):
            r = client.post(
                "/api/v1/subjects",
                json={"name": f"w{k}-{i}", "mass_kg": 70, "height_m": 1.7},
                headers=account.headers,
            )
            if r.status_code != 201:
                errors.append(f"{r.status_code} {r.text[:100]}")

    threads = [threading.Thread(target=writer, args=(k,)) for k in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors[:5]
    assert len(client.get("/api/v1/subjects", headers=account.headers).json()) == 90


def test_sqlite_lock_held_past_the_busy_timeout_is_a_503_not_a_500(
    settings, account: Account, database_url: str
) -> None:
    if not database_url.startswith("sqlite"):
        return
    from app.main import create_app

    short = settings.model_copy(update={"sqlite_busy_timeout_seconds": 0.3, "workers": 0})
    with TestClient(create_app(short), raise_server_exceptions=False) as client:
        other = sqlite3.connect(database_url.removeprefix("sqlite:///"), timeout=1, check_same_thread=False)
        other.execute("BEGIN IMMEDIATE")
        other.execute("INSERT INTO labs (name, created_at) VALUES ('other2', '2026-01-01 00:00:00')")
        try:
            body = {"name": "S", "mass_kg": 70, "height_m": 1.7}
            r = client.post("/api/v1/subjects", json=body, headers=account.headers)
        finally:
            other.rollback()
            other.close()
    assert r.status_code == 503, r.text
    assert r.json()["error"] == "busy" and "locked" in r.json()["detail"]
    assert r.headers["retry-after"] == "5"
