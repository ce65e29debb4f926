"""Throughput of `gaitid worker` processes against their number (1, 2, 4) on the machine's PostgreSQL.

    .venv/bin/python bench/bench_workers.py [--url postgresql+psycopg://postgres@127.0.0.1:5432/test]
        [--analyses 60] [--light 400] [--workers 1 2 4] [--modes procrastinate database]

For each queue mode and worker count: a fresh schema, the demo trial (core.demo) uploaded once and
its stored row copied to N trials with one job each, then N worker processes (one job slot each)
started together. Throughput is jobs / (first claim .. last result), which leaves out the
processes' start-up; the wall time from spawn and the worker processes' CPU time (getrusage of
the children, start-up included) are printed too. Two workloads:

- "analyze": the real analysis of each trial (the "analyze" handler: read C3D, kinematics, inverse
  dynamics, result JSON, replay) -- CPU bound;
- "light": tests/app/test_scale_plugin.py's "scale_store" with no sleep (read the trial's bytes, store
  a small result) -- what the queue itself costs per job.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import time
import uuid
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from fastapi.testclient import TestClient  # noqa: E402
from sqlalchemy import create_engine, func, select, text  # noqa: E402
from sqlalchemy.engine import make_url  # noqa: E402

from app.auth import service as auth_service  # noqa: E402
from app.db import make_engine, make_sessionmaker  # noqa: E402
from app.main import create_app  # noqa: E402
from app.migrate import upgrade  # noqa: E402
from app.models import Job  # noqa: E402
from app.settings import Settings  # noqa: E402
from core.demo import make_demo_c3d_bytes  # noqa: E402
from scripts.queue_fill import copy_trial_jobs  # noqa: E402

PLUGIN = '["tests.app.test_scale_plugin"]'


def _schema_url(base: str, schema: str) -> str:
    return (
        make_url(base)
        .update_query_dict({"options": f"-csearch_path={schema}"})
        .render_as_string(hide_password=False)
    )


def _populate(url: str, mode: str, kind: str, n: int) -> list[int]:
    engine = make_engine(url)
    sessions = make_sessionmaker(engine)
    with sessions() as db:
        user = auth_service.create_user(
            db, email="bench@lab.example", lab_name="bench", password="bench pass"
        )
        token = auth_service.issue_token(db, user).secret
        db.commit()
    headers = {"Authorization": f"Bearer {token}"}
    settings = Settings(database_url=url, workers=0, queue=mode)  # type: ignore[arg-type]
    with TestClient(create_app(settings)) as client:
        sid = client.post(
            "/api/v1/subjects", json={"name": "Bench", "mass_kg": 70.0, "height_m": 1.75}, headers=headers
        ).json()["id"]
        vid = client.post(f"/api/v1/subjects/{sid}/sessions", json={"label": "b"}, headers=headers).json()[
            "id"
        ]
        r = client.post(
            f"/api/v1/sessions/{vid}/trials",
            files={"file": ("bench.c3d", make_demo_c3d_bytes(), "application/octet-stream")},
            headers=headers,
        )
        assert r.status_code == 202, r.text
        first_trial, first_job = r.json()["trial_id"], r.json()["job_id"]
        with sessions() as db:
            ids = copy_trial_jobs(db, first_trial=first_trial, first_job=first_job, n=n, kind=kind)
            db.commit()
        client.app.state.queue.enqueue(ids)  # type: ignore[attr-defined]
    engine.dispose()
    return ids


def run_one(base: str, mode: str, kind: str, n_jobs: int, n_workers: int) -> dict[str, float]:
    schema = f"bench_{uuid.uuid4().hex[:10]}"
    admin = create_engine(base, isolation_level="AUTOCOMMIT")
    with admin.connect() as conn:
        conn.execute(text(f'CREATE SCHEMA "{schema}"'))
    url = _schema_url(base, schema)
    procs: list[subprocess.Popen[bytes]] = []
    try:
        upgrade(url)
        ids = _populate(url, mode, kind, n_jobs)
        env = {
            **os.environ,
            "GAITID_DATABASE_URL": url,
            "GAITID_QUEUE": mode,
            "GAITID_JOB_PLUGINS": PLUGIN,
            "GAITID_TEST_JOB_SECONDS": "0",
            "GAITID_POLL_INTERVAL_SECONDS": "0.05",
            "GAITID_LOG_FORMAT": "text",
            "PYTHONPATH": str(REPO),
            "OMP_NUM_THREADS": "1",
            "OPENBLAS_NUM_THREADS": "1",
        }
        cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        procs = [
            subprocess.Popen(
                [sys.executable, "-m", "app.cli", "worker"],
                env=env,
                cwd=REPO,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
            for _ in range(n_workers)
        ]
        engine = make_engine(url)
        while True:
            with engine.connect() as conn:
                finished = conn.scalar(
                    select(func.count()).where(Job.id.in_(ids), Job.status.in_(("done", "failed")))
                )
            if finished == n_jobs:
                break
            if time.perf_counter() - t0 > 900:
                raise RuntimeError("timeout")
            time.sleep(0.1)
        wall = time.perf_counter() - t0
        with engine.connect() as conn:
            first, last = conn.execute(
                select(func.min(Job.started_at), func.max(Job.finished_at)).where(Job.id.in_(ids))
            ).one()
            done = conn.scalar(select(func.count()).where(Job.id.in_(ids), Job.status == "done"))
        engine.dispose()
        assert first is not None and last is not None
        span = (last - first).total_seconds()
        for p in procs:
            p.terminate()
        for p in procs:
            p.wait(60)
        cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (cpu1.ru_utime + cpu1.ru_stime) - (cpu0.ru_utime + cpu0.ru_stime)
        return {
            "jobs": n_jobs,
            "done": float(done or 0),
            "span_s": span,
            "wall_s": wall,
            "jobs_per_s": n_jobs / span,
            "cpu_s": cpu,
        }
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait(10)
        with admin.connect() as conn:
            conn.execute(text(f'DROP SCHEMA "{schema}" CASCADE'))
        admin.dispose()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument(
        "--url",
        default=os.environ.get(
            "GAITID_TEST_POSTGRES_URL", "postgresql+psycopg://postgres@127.0.0.1:5432/test"
        ),
    )
    ap.add_argument("--analyses", type=int, default=60, help="jobs of the 'analyze' workload")
    ap.add_argument("--light", type=int, default=400, help="jobs of the 'light' workload")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2, 4])
    ap.add_argument("--modes", nargs="+", default=["procrastinate", "database"])
    args = ap.parse_args()
    print(f"nproc {os.cpu_count()}, load average at start {os.getloadavg()[0]:.1f}")
    print(
        "| mode | workload | jobs | workers | first claim..last result s | jobs/s | wall from spawn s "
        "| workers' CPU s (incl. start-up) |"
    )
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    for kind, label, n in (("scale_analyze", "analyze", args.analyses), ("scale_store", "light", args.light)):
        for mode in args.modes:
            for w in args.workers:
                r = run_one(args.url, mode, kind, n, w)
                assert r["done"] == n, r
                print(
                    f"| {mode} | {label} | {n} | {w} | {r['span_s']:.1f} | {r['jobs_per_s']:.1f} | "
                    f"{r['wall_s']:.1f} | {r['cpu_s']:.1f} |",
                    flush=True,
                )
    print(f"load average at end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
