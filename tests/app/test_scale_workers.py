"""Distributed mode (GAITID_QUEUE=procrastinate) on the machine's PostgreSQL: 4 real `gaitid worker`
processes drain 200 real trial analyses, one worker is killed with SIGKILL mid-job; no job runs to
completion twice, none is lost, every trial gets exactly one result. Also: the embedded
procrastinate worker of `gaitid serve`, health, /metrics, refusing SQLite, masked URLs."""

from __future__ import annotations

import collections
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import func, select, text
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session

from app.db import make_engine, make_sessionmaker
from app.jobs import repository as jobs_repo
from app.jobs.mode import mask_url
from app.jobs.procrastinate_queue import QueueConfigError
from app.main import create_app
from app.models import Job, Result
from app.settings import Settings
from core.demo import make_demo_c3d_bytes
from scripts.queue_fill import copy_trial_jobs
from tests.app.conftest import PG_URL, REPO, Account, make_session, upload, wait_job

pg_only = pytest.mark.skipif(
    not PG_URL,
    reason="GAITID_TEST_POSTGRES_URL is unset (e.g. postgresql+psycopg://postgres@127.0.0.1:5432/test)",
)
on_postgres = pytest.mark.parametrize("database_url", ["postgres"], indirect=True)

SUBJECT_NAME = "Scale Testpatient Zyx"  # must never appear in a log line or in /metrics
N_TRIALS = 200
N_WORKERS = 4
PASSWORD = "pw-never-logged-42"  # trust auth ignores it; the workers' logs must not show it


def _worker_env(url: str, tmp_path: Path, **extra: str) -> dict[str, str]:
    return {
        **os.environ,
        "GAITID_DATABASE_URL": url,
        "GAITID_QUEUE": "procrastinate",
        "GAITID_LEASE_SECONDS": "3",
        "GAITID_SWEEP_INTERVAL_SECONDS": "1",
        "GAITID_POLL_INTERVAL_SECONDS": "0.05",
        "GAITID_JOB_PLUGINS": '["tests.app.test_scale_plugin"]',
        "GAITID_TEST_RUNLOG": str(tmp_path / "runs.log"),
        "PYTHONPATH": str(REPO),
        "OMP_NUM_THREADS": "1",
        "OPENBLAS_NUM_THREADS": "1",
        **extra,
    }


def _populate(settings: Settings, client: TestClient, acc: Account, n: int, kind: str) -> list[int]:
    """n real walking trials (the demo C3D uploaded once, its stored row copied) with one ``kind``
    job each, committed, then enqueued after the commit as the API does."""
    r = client.post(
        "/api/v1/subjects",
        json={"name": SUBJECT_NAME, "mass_kg": 70.0, "height_m": 1.75},
        headers=acc.headers,
    )
    assert r.status_code == 201, r.text
    r = client.post(
        f"/api/v1/subjects/{r.json()['id']}/sessions", json={"label": "scale"}, headers=acc.headers
    )
    assert r.status_code == 201, r.text
    up = upload(client, acc, r.json()["id"], make_demo_c3d_bytes(), name="scale.c3d")
    assert up.status_code == 202, up.text
    first_trial, first_job = up.json()["trial_id"], up.json()["job_id"]
    engine = make_engine(settings.resolved_database_url)
    with make_sessionmaker(engine)() as db:
        ids = copy_trial_jobs(db, first_trial=first_trial, first_job=first_job, n=n, kind=kind)
        db.commit()
    engine.dispose()
    client.app.state.queue.enqueue(ids)  # type: ignore[attr-defined]
    return ids


def _status_counts(db: Session, ids: list[int]) -> dict[str, int]:
    rows = db.execute(select(Job.status, func.count()).where(Job.id.in_(ids)).group_by(Job.status))
    return {s: int(n) for s, n in rows}


@pytest.fixture
def pg_settings(make_settings: Callable[..., Settings]) -> Settings:
    return make_settings(queue="procrastinate", workers=0, lease_seconds=3.0, sweep_interval_seconds=1.0)


@pg_only
@on_postgres
def test_four_worker_processes_drain_200_trials_one_killed(
    pg_settings: Settings, account: Account, tmp_path: Path
) -> None:
    """Light jobs (each reads its trial's bytes from the database and stores a result)."""
    _drain_with_a_kill(pg_settings, account, tmp_path, kind="scale_store")


@pytest.mark.slow
@pg_only
@on_postgres
def test_four_worker_processes_drain_200_real_analyses_one_killed(
    pg_settings: Settings, account: Account, tmp_path: Path
) -> None:
    """The same with the full analysis of each trial (~75-90 s on the shared 2-core machine)."""
    _drain_with_a_kill(pg_settings, account, tmp_path, kind="scale_analyze")


def _drain_with_a_kill(pg_settings: Settings, account: Account, tmp_path: Path, *, kind: str) -> None:
    url = pg_settings.resolved_database_url
    secret_url = make_url(url).set(password=PASSWORD).render_as_string(hide_password=False)
    with TestClient(create_app(pg_settings)) as client:
        ids = _populate(pg_settings, client, account, N_TRIALS, kind)
        assert client.get("/api/v1/health").json()["queue"]["depth"] == N_TRIALS
    hang_job = ids[N_TRIALS // 4]
    env = _worker_env(secret_url, tmp_path, GAITID_TEST_HANG_JOB=str(hang_job))
    logs = [tmp_path / f"worker{i}.log" for i in range(N_WORKERS)]
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "app.cli", "worker"],
            env=env,
            cwd=REPO,
            stdout=log.open("w"),
            stderr=subprocess.STDOUT,
        )
        for log in logs
    ]
    engine = make_engine(url)
    sessions = make_sessionmaker(engine)
    t0 = time.monotonic()
    killed_pid = None
    try:
        deadline = t0 + 150
        while True:
            assert time.monotonic() < deadline, "the workers did not drain the queue in time"
            with sessions() as db:
                counts = _status_counts(db, ids)
                hang = db.execute(
                    select(Job.status, Job.worker_id, Job.progress).where(Job.id == hang_job)
                ).one()
            if killed_pid is None and hang.status == "running" and hang.progress >= 0.5:
                killed_pid = int(hang.worker_id.rsplit("-", 2)[1])
                victim = next(p for p in procs if p.pid == killed_pid)
                os.kill(killed_pid, signal.SIGKILL)  # mid-job: it holds the lease of hang_job
                victim.wait(10)
            if counts.get("done", 0) + counts.get("failed", 0) == N_TRIALS:
                break
            for p in procs:
                assert p.pid == killed_pid or p.poll() is None, "a worker exited: " + "".join(
                    log.read_text()[-2000:] for log in logs
                )
            time.sleep(0.2)
        elapsed = time.monotonic() - t0
        with sessions() as db:
            span = db.execute(
                select(func.min(Job.started_at), func.max(Job.finished_at)).where(Job.id.in_(ids))
            ).one()
    finally:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in procs:
            try:
                p.wait(30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(10)
    assert killed_pid is not None, "the hanging job never started"
    survivors = [p for p in procs if p.pid != killed_pid]
    assert all(p.returncode == 0 for p in survivors), [p.returncode for p in survivors]
    print(
        f"{N_TRIALS} {kind} jobs, {N_WORKERS} worker processes, one killed: {elapsed:.1f} s from the"
        f" workers' start, {(span[1] - span[0]).total_seconds():.1f} s first claim to last result"
    )

    with sessions() as db:
        jobs = db.execute(
            select(Job.id, Job.status, Job.attempts, Job.result_id, Job.trial_id, Job.worker_id).where(
                Job.id.in_(ids)
            )
        ).all()
        n_results = db.scalar(
            select(func.count()).select_from(Result).where(Result.trial_id.in_([j.trial_id for j in jobs]))
        )
        waiting_tokens = db.scalar(text("SELECT count(*) FROM procrastinate_jobs WHERE status = 'todo'"))
    engine.dispose()
    assert {j.status for j in jobs} == {"done"}, collections.Counter(j.status for j in jobs)
    assert len({j.result_id for j in jobs}) == N_TRIALS and n_results == N_TRIALS  # one result per trial
    assert waiting_tokens == 0
    by_id = {j.id: j for j in jobs}
    assert by_id[hang_job].attempts == 2 and str(killed_pid) not in (by_id[hang_job].worker_id or "")
    assert all(j.attempts == 1 for j in jobs if j.id != hang_job)

    starts: dict[int, list[int]] = collections.defaultdict(list)
    ends: dict[int, list[int]] = collections.defaultdict(list)
    for line in (tmp_path / "runs.log").read_text().splitlines():
        what, job_id, *rest = line.split()
        (starts if what == "start" else ends)[int(job_id)].append(int(rest[-1]))
    assert sorted(ends) == sorted(ids) and all(len(v) == 1 for v in ends.values())  # each completed once
    assert all(len(starts[i]) == 1 for i in ids if i != hang_job)  # ... and started once
    assert starts[hang_job][0] == killed_pid and len(starts[hang_job]) == 2
    assert killed_pid not in ends[hang_job]
    assert {p.pid for p in survivors} <= {pid for v in ends.values() for pid in v}  # all took a share

    out = "".join(log.read_text() for log in logs)
    assert "mode procrastinate" in out and "event=job_done" in out and f"job={hang_job}" in out
    assert "event=sweep" in out  # a survivor requeued the dead worker's job
    assert SUBJECT_NAME not in out and "scale.c3d" not in out
    assert PASSWORD not in out and "postgres:***@" in out


@pg_only
@on_postgres
def test_serve_embedded_procrastinate_worker_health_and_metrics(
    make_settings: Callable[..., Settings], account: Account, caplog: pytest.LogCaptureFixture
) -> None:
    settings = make_settings(queue="procrastinate", workers=1, lease_seconds=5.0, sweep_interval_seconds=1.0)
    with caplog.at_level("INFO", logger="gaitid.jobs"), TestClient(create_app(settings)) as client:
        _, session_id = make_session(client, account)
        r = upload(client, account, session_id, make_demo_c3d_bytes(), name="demo.c3d")
        assert r.status_code == 202, r.text
        job = wait_job(client, account, r.json()["job_id"], timeout_s=60)
        assert job["status"] == "done", job
        health = client.get("/api/v1/health")
        assert health.status_code == 200
        assert health.json()["queue"] == {"mode": "procrastinate", "reachable": True, "depth": 0}
        metrics = client.get("/metrics")
    assert metrics.status_code == 200 and metrics.headers["content-type"].startswith("text/plain")
    assert 'gaitid_jobs{kind="analyze",status="done"} 1' in metrics.text
    assert "gaitid_workers 1" in metrics.text
    start = [r.getMessage() for r in caplog.records if "event=start" in r.getMessage()]
    assert start and "mode=procrastinate" in start[0] and "role=serve" in start[0]
    assert "postgresql" in start[0]


def test_metrics_and_health_in_the_default_mode(client: TestClient, account: Account) -> None:
    _, session_id = make_session(client, account)
    r = upload(client, account, session_id, make_demo_c3d_bytes(), name="demo.c3d")
    assert r.status_code == 202, r.text
    assert wait_job(client, account, r.json()["job_id"], timeout_s=60)["status"] == "done"
    body = client.get("/api/v1/health").json()
    assert body["status"] == "ok" and body["database"]["reachable"] and body["queue"]["mode"] == "database"
    text_ = client.get("/metrics").text
    samples = _parse_prometheus(text_)
    assert samples[("gaitid_queue_depth", (("kind", "analyze"),))] == 0
    assert samples[("gaitid_job_duration_seconds_count", (("kind", "analyze"),))] == 1
    buckets = sorted(
        (float(dict(lbl)["le"]), v) for (name, lbl), v in samples.items() if name.endswith("_bucket")
    )
    assert buckets[-1] == (float("inf"), 1) and [v for _, v in buckets] == sorted(v for _, v in buckets)
    assert 0 < samples[("gaitid_job_duration_seconds_sum", (("kind", "analyze"),))] < 60
    assert "Subject A" not in text_ and "demo.c3d" not in text_


def _parse_prometheus(body: str) -> dict[tuple[str, tuple[tuple[str, str], ...]], float]:
    """Samples of the text format: every line a comment or ``name{labels} value``."""
    out: dict[tuple[str, tuple[tuple[str, str], ...]], float] = {}
    for line in body.splitlines():
        if line.startswith("#") or not line:
            assert line.startswith(("# HELP ", "# TYPE ")), line
            continue
        head, value = line.rsplit(" ", 1)
        name, _, labels = head.partition("{")
        pairs = tuple(
            (k, v.strip('"')) for k, v in (p.split("=", 1) for p in labels.rstrip("}").split(",") if p)
        )
        out[(name, pairs)] = float(value.replace("+Inf", "inf"))
    return out


def test_health_is_503_when_the_database_is_unreachable(tmp_path: Path) -> None:
    settings = Settings(database_url="postgresql+psycopg://nobody:secret@127.0.0.1:1/none", workers=0)
    client = TestClient(create_app(settings))  # no lifespan: the app never reached the database
    r = client.get("/api/v1/health")
    assert r.status_code == 503 and r.json()["database"]["reachable"] is False
    assert "secret" not in r.text and "nobody" not in r.text
    assert client.get("/metrics").status_code == 503


def test_procrastinate_mode_refuses_sqlite(tmp_path: Path) -> None:
    settings = Settings(database_url=f"sqlite:///{tmp_path / 'x.sqlite3'}", queue="procrastinate")
    with pytest.raises(QueueConfigError, match="GAITID_DATABASE_URL"):
        create_app(settings)
    p = subprocess.run(
        [sys.executable, "-m", "app.cli", "worker"],
        env={
            **os.environ,
            "GAITID_DATABASE_URL": settings.resolved_database_url,
            "GAITID_QUEUE": "procrastinate",
        },
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert p.returncode == 2 and "needs a PostgreSQL database" in p.stderr, p.stderr


def test_mask_url_hides_passwords() -> None:
    assert mask_url("postgresql+psycopg://gaitid:s3cret@db.example:5432/gaitid") == (
        "postgresql+psycopg://gaitid:***@db.example:5432/gaitid"
    )
    masked = mask_url("postgresql+psycopg://u@h/d?password=hunter2&sslmode=require")
    assert "hunter2" not in masked and "sslmode=require" in masked


@pg_only
@on_postgres
def test_procrastinate_mode_keeps_bounded_retries_and_single_results(
    make_settings: Callable[..., Settings], account: Account
) -> None:
    """An internal error is retried through a new token up to max_attempts, then failed with the
    reason; three jobs storing the same result leave one result row."""
    settings = make_settings(queue="procrastinate", workers=1, lease_seconds=5.0, sweep_interval_seconds=1.0)
    with TestClient(create_app(settings)) as client:
        _, session_id = make_session(client, account)
        r = upload(client, account, session_id, make_demo_c3d_bytes(), name="demo.c3d")
        trial_id, lab_id = (
            r.json()["trial_id"],
            client.get("/api/v1/auth/me", headers=account.headers).json()["lab_id"],
        )
        engine = make_engine(settings.resolved_database_url)
        with make_sessionmaker(engine)() as db:
            flaky = jobs_repo.add(db, lab_id=lab_id, kind="test_flaky", trial_id=trial_id, max_attempts=2).id
            stores = [
                jobs_repo.add(db, lab_id=lab_id, kind="test_store", trial_id=trial_id, max_attempts=3).id
                for _ in range(3)
            ]
            db.commit()
        client.app.state.queue.enqueue([flaky, *stores])  # type: ignore[attr-defined]
        failed = wait_job(client, account, flaky, timeout_s=30)
        done = [wait_job(client, account, i, timeout_s=30) for i in stores]
        with engine.connect() as conn:
            n_results = conn.scalar(
                select(func.count())
                .select_from(Result)
                .where(Result.trial_id == trial_id, Result.params_hash == "test-store")
            )
        engine.dispose()
    assert failed["status"] == "failed" and failed["attempts"] == 2, failed
    assert "attempt 2 of 2" in failed["error_message"]
    assert [j["status"] for j in done] == ["done"] * 3 and len({j["result_id"] for j in done}) == 1
    assert n_results == 1
