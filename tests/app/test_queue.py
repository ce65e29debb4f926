"""The job queue: lease, heartbeat, bounded retries, reclaim after a worker dies (a real
`gaitid worker` process killed with SIGKILL), restart with queued jobs, results written once."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable

from fastapi.testclient import TestClient
from sqlalchemy import func, select

from app.db import make_engine, make_sessionmaker
from app.jobs import handlers
from app.jobs import repository as jobs_repo
from app.jobs.queue import DatabaseQueue
from app.jobs.worker import Worker
from app.main import create_app
from app.models import Job, Result
from app.settings import Settings
from tests.app.conftest import REPO, Account, c3d, make_session, upload, wait_job


def _trial(client: TestClient, acc: Account) -> int:
    _, session_id = make_session(client, acc)
    r = upload(client, acc, session_id, c3d("PiGKad_Calibration.c3d"), kind="static")
    assert r.status_code == 201, r.text
    return int(r.json()["trial_id"])


def _add_jobs(
    settings: Settings, lab_trial: tuple[int, int], kind: str, n: int, max_attempts: int = 3
) -> list[int]:
    engine = make_engine(settings.resolved_database_url)
    with make_sessionmaker(engine)() as db:
        ids = [
            jobs_repo.add(
                db, lab_id=lab_trial[0], kind=kind, trial_id=lab_trial[1], max_attempts=max_attempts
            ).id
            for _ in range(n)
        ]
        db.commit()
    engine.dispose()
    return ids


def _lab_id(client: TestClient, acc: Account) -> int:
    return int(client.get("/api/v1/auth/me", headers=acc.headers).json()["lab_id"])


def _results(settings: Settings, trial_id: int) -> int:
    engine = make_engine(settings.resolved_database_url)
    with engine.connect() as conn:
        n = conn.scalar(select(func.count()).select_from(Result).where(Result.trial_id == trial_id))
    engine.dispose()
    return int(n or 0)


def test_claim_is_exclusive_and_lease_is_reclaimed(
    make_settings: Callable[..., Settings], account: Account
) -> None:
    settings = make_settings(workers=0, lease_seconds=0.3)
    with TestClient(create_app(settings)) as client:
        trial_id = _trial(client, account)
        lab = _lab_id(client, account)
    [job_id] = _add_jobs(settings, (lab, trial_id), "test_store", 1)
    engine = make_engine(settings.resolved_database_url)
    queue = DatabaseQueue(engine, lease_seconds=0.3)
    claimed = queue.claim("w1")
    assert claimed is not None and claimed.id == job_id and claimed.attempts == 1
    assert queue.claim("w2") is None  # nobody else gets it
    assert queue.heartbeat(job_id, "w1", progress=0.25)
    assert not queue.heartbeat(job_id, "w2")
    assert queue.reclaim_expired() == 0
    time.sleep(0.4)  # w1 stops heartbeating: its lease expires
    assert queue.reclaim_expired() == 1
    again = queue.claim("w2")
    assert again is not None and again.id == job_id and again.attempts == 2
    assert not queue.heartbeat(job_id, "w1")  # the old owner lost it
    engine.dispose()


def test_concurrent_claims_never_share_a_job(
    make_settings: Callable[..., Settings], account: Account
) -> None:
    settings = make_settings(workers=0)
    with TestClient(create_app(settings)) as client:
        trial_id = _trial(client, account)
        lab = _lab_id(client, account)
    ids = _add_jobs(settings, (lab, trial_id), "test_store", 40)
    engine = make_engine(settings.resolved_database_url)
    queue = DatabaseQueue(engine, lease_seconds=30)
    got: list[int] = []
    lock = threading.Lock()

    def grab(name: str) -> None:
        while (job := queue.claim(name)) is not None:
            with lock:
                got.append(job.id)

    threads = [threading.Thread(target=grab, args=(f"w{i}",)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    engine.dispose()
    assert sorted(got) == sorted(ids)


def test_retries_are_bounded_then_failed_with_reason(
    client: TestClient, settings: Settings, account: Account
) -> None:
    trial_id = _trial(client, account)
    [job_id] = _add_jobs(settings, (_lab_id(client, account), trial_id), "test_flaky", 1, max_attempts=2)
    client.app.state.queue.enqueue([job_id])  # type: ignore[attr-defined]
    job = wait_job(client, account, job_id, timeout_s=20)
    assert job["status"] == "failed" and job["attempts"] == 2
    assert job["error_code"] == "internal_error" and "attempt 2 of 2" in job["error_message"]
    assert "Traceback" not in job["error_message"]


def test_result_is_written_once(client: TestClient, settings: Settings, account: Account) -> None:
    trial_id = _trial(client, account)
    ids = _add_jobs(settings, (_lab_id(client, account), trial_id), "test_store", 3)
    client.app.state.queue.enqueue(ids)  # type: ignore[attr-defined]
    jobs = [wait_job(client, account, i) for i in ids]
    assert [j["status"] for j in jobs] == ["done"] * 3
    assert len({j["result_id"] for j in jobs}) == 1
    assert _results(settings, trial_id) == 1


def test_queued_jobs_survive_a_restart(make_settings: Callable[..., Settings], account: Account) -> None:
    with TestClient(create_app(make_settings(workers=0))) as client:
        trial_id = _trial(client, account)
        lab = _lab_id(client, account)
    settings = make_settings(workers=0)
    ids = _add_jobs(settings, (lab, trial_id), "test_store", 2)
    with TestClient(create_app(settings)) as client:
        assert [client.get(f"/api/v1/jobs/{i}", headers=account.headers).json()["status"] for i in ids] == [
            "queued"
        ] * 2
    # "restart" with the embedded worker: the jobs queued before are picked up
    with TestClient(create_app(make_settings(workers=1))) as client:
        assert [wait_job(client, account, i)["status"] for i in ids] == ["done", "done"]


def test_worker_killed_mid_job_is_reclaimed(make_settings: Callable[..., Settings], account: Account) -> None:
    settings = make_settings(workers=0, lease_seconds=1.0)
    with TestClient(create_app(settings)) as client:
        trial_id = _trial(client, account)
        lab = _lab_id(client, account)
    [job_id] = _add_jobs(settings, (lab, trial_id), "test_store", 1)
    env = {
        **os.environ,
        "GAITID_DATABASE_URL": settings.resolved_database_url,
        "GAITID_LEASE_SECONDS": "1",
        "GAITID_JOB_PLUGINS": '["tests.app.plugin_handlers"]',
        "GAITID_POLL_INTERVAL_SECONDS": "0.05",
        "GAITID_TEST_HANG_FIRST": "1",
        "PYTHONPATH": str(REPO),
    }
    proc = subprocess.Popen(
        [sys.executable, "-m", "app.cli", "worker"],
        env=env,
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    engine = make_engine(settings.resolved_database_url)
    try:
        deadline = time.monotonic() + 30
        while True:
            with engine.connect() as conn:
                row = conn.execute(
                    select(Job.status, Job.worker_id, Job.progress).where(Job.id == job_id)
                ).first()
            assert row is not None
            if row.status == "running" and row.progress >= 0.5:
                break
            assert time.monotonic() < deadline, "the worker process never started the job"
            assert proc.poll() is None, proc.stdout.read() if proc.stdout else ""
            time.sleep(0.05)
        assert row.worker_id.startswith("worker-")
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
    assert _results(settings, trial_id) == 0  # nothing was written by the dead worker
    # another worker reclaims the job once the lease (1 s) has expired
    handlers.load(settings.job_plugins)
    queue = DatabaseQueue(engine, lease_seconds=1.0)
    worker = Worker(sessions=make_sessionmaker(engine), queue=queue, settings=settings, worker_id="rescuer")
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline:
        worker._last_reclaim = 0.0
        if worker.run_one():
            break
        time.sleep(0.1)
    with engine.connect() as conn:
        job = conn.execute(select(Job).where(Job.id == job_id)).first()
    engine.dispose()
    assert job is not None
    assert job.status == "done" and job.attempts == 2 and job.worker_id == "rescuer"
    assert _results(settings, trial_id) == 1
