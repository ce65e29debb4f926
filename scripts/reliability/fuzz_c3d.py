"""Malformed-C3D campaign through the core reader and the upload route.

    .venv/bin/python scripts/reliability/fuzz_c3d.py core   --cases 10000 --seed 1
    .venv/bin/python scripts/reliability/fuzz_c3d.py upload --cases 10000 --seed 2

`core`: every case through ``check_c3d_bytes`` + ``read_c3d_isolated`` (what the upload route uses):
each must give a Trial or a CoreError within the time bound. `upload`: a real ``gaitid serve``
(uvicorn on 127.0.0.1, one embedded worker) receives every case as a walking-trial upload: each
answer must be 2xx or a 4xx JSON error naming the problem, never 5xx; the server process (and its
worker) must be alive after every case, and every job that was queued must end done/failed
(failed with a CoreError code, not internal_error). Prints a JSON summary; exit 1 on any violation.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from scripts.reliability.c3d_mutations import cases  # noqa: E402

DATA = REPO.parent / "shared" / "data" / "c3d"
SOURCES = ("PiGKad_Calibration.c3d", "type-2a.c3d", "PiGKad_Motion.c3d", "GaitMotion.c3d")
TIME_BOUND_S = 35.0  # the isolated reader's 30 s timeout plus the fork and the pickle


def _sources(names: tuple[str, ...]) -> dict[str, bytes]:
    return {n: (DATA / n).read_bytes() for n in names}


def run_core(n: int, seed: int, sources: dict[str, bytes], *, timeout_s: float = 30.0) -> dict[str, Any]:
    from core.errors import CoreError
    from core.io.c3d import check_c3d_bytes, read_c3d_isolated

    outcomes: collections.Counter[str] = collections.Counter()
    by_kind: dict[str, collections.Counter[str]] = collections.defaultdict(collections.Counter)
    violations: list[dict[str, Any]] = []
    times: list[float] = []
    for case_seed, name, kind, data in cases(sources, n, seed):
        t0 = time.perf_counter()
        try:
            check_c3d_bytes(data)
            read_c3d_isolated(data, timeout_s=timeout_s)
            outcome = "accepted"
        except CoreError as exc:
            if not exc.message:
                violations.append({"seed": case_seed, "source": name, "kind": kind, "error": "empty message"})
            outcome = f"refused:{exc.code}"
            if "crashed" in exc.message:
                outcome = "contained_crash"
            elif "took longer" in exc.message:
                outcome = "timeout"
        except Exception as exc:  # anything but a CoreError is a violation
            outcome = "violation"
            violations.append({"seed": case_seed, "source": name, "kind": kind, "error": repr(exc)})
        dt = time.perf_counter() - t0
        times.append(dt)
        if dt > TIME_BOUND_S:
            violations.append({"seed": case_seed, "source": name, "kind": kind, "error": f"took {dt:.1f} s"})
        outcomes[outcome] += 1
        by_kind[kind.split("+")[0]][outcome.split(":")[0]] += 1
    return {
        "mode": "core",
        "cases": n,
        "seed": seed,
        "outcomes": dict(outcomes.most_common()),
        "by_mutation": {k: dict(v) for k, v in sorted(by_kind.items())},
        "max_case_s": round(max(times), 3),
        "mean_case_s": round(sum(times) / len(times), 4),
        "violations": violations[:50],
        "n_violations": len(violations),
    }


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start_server(data_dir: Path, *, workers: int = 1, extra_env: dict[str, str] | None = None) -> Any:
    """A migrated SQLite database with one account, and ``gaitid serve`` on 127.0.0.1."""
    from app.auth import service as auth_service
    from app.db import make_engine, make_sessionmaker
    from app.migrate import upgrade

    url = f"sqlite:///{data_dir / 'gaitid.sqlite3'}"
    upgrade(url)
    engine = make_engine(url)
    with make_sessionmaker(engine)() as db:
        user = auth_service.create_user(db, email="fuzz@lab.example", lab_name="fuzz-lab", password="pw-fuzz")
        token = auth_service.issue_token(db, user).secret
        db.commit()
    engine.dispose()
    port = _free_port()
    env = {
        **os.environ,
        "GAITID_DATA_DIR": str(data_dir),
        "GAITID_DATABASE_URL": url,
        "GAITID_WORKERS": str(workers),
        "GAITID_POLL_INTERVAL_SECONDS": "0.1",
        "PYTHONPATH": str(REPO),
        **(extra_env or {}),
    }
    log = open(data_dir / "server.log", "wb")  # noqa: SIM115
    proc = subprocess.Popen(
        [sys.executable, "-m", "app.cli", "serve", "--host", "127.0.0.1", "--port", str(port), "--no-demo"],
        env=env,
        cwd=REPO,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    import httpx

    base = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 60
    while True:
        try:
            if httpx.get(base + "/api/v1/health", timeout=2).status_code == 200:
                break
        except httpx.HTTPError:
            pass
        if proc.poll() is not None or time.monotonic() > deadline:
            raise RuntimeError(f"server did not start: {(data_dir / 'server.log').read_text()[-2000:]}")
        time.sleep(0.2)
    return proc, base, token, url


def stop_server(proc: Any) -> None:
    proc.terminate()
    try:
        proc.wait(30)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(10)


def run_upload(
    n: int,
    seed: int,
    sources: dict[str, bytes],
    data_dir: Path,
    *,
    drain_s: float = 1800.0,
    walking_every: int = 5,
) -> dict[str, Any]:
    """Every case uploaded; one in ``walking_every`` as a walking trial (queues an analysis job),
    the others as static trials (validated and stored, no job) so the worker keeps up."""
    import httpx

    proc, base, token, url = start_server(data_dir)
    headers = {"Authorization": f"Bearer {token}"}
    outcomes: collections.Counter[str] = collections.Counter()
    violations: list[dict[str, Any]] = []
    times: list[float] = []
    job_ids: list[int] = []
    try:
        with httpx.Client(base_url=base, headers=headers, timeout=TIME_BOUND_S + 30) as http:
            sid = http.post("/api/v1/subjects", json={"name": "Fuzz", "mass_kg": 70, "height_m": 1.7}).json()[
                "id"
            ]
            session_id = http.post(f"/api/v1/subjects/{sid}/sessions", json={"label": "fuzz"}).json()["id"]
            for i, (case_seed, name, kind, data) in enumerate(cases(sources, n, seed)):
                t0 = time.perf_counter()
                try:
                    r = http.post(
                        f"/api/v1/sessions/{session_id}/trials",
                        files={"file": (f"{case_seed}.c3d", data, "application/octet-stream")},
                        data={"kind": "walking" if i % walking_every == 0 else "static"},
                    )
                except httpx.HTTPError as exc:
                    violations.append({"seed": case_seed, "source": name, "kind": kind, "error": repr(exc)})
                    outcomes["no_answer"] += 1
                    if proc.poll() is not None:
                        break
                    continue
                dt = time.perf_counter() - t0
                times.append(dt)
                body = r.json() if r.headers.get("content-type", "").startswith("application/json") else {}
                if r.status_code >= 500 or (r.status_code >= 400 and not body.get("detail")):
                    violations.append(
                        {
                            "seed": case_seed,
                            "source": name,
                            "kind": kind,
                            "status": r.status_code,
                            "body": r.text[:300],
                        }
                    )
                if r.status_code in (201, 202):
                    outcomes["accepted"] += 1
                    if body.get("job_id"):
                        job_ids.append(int(body["job_id"]))
                else:
                    outcomes[f"{r.status_code}:{body.get('error')}"] += 1
                if dt > TIME_BOUND_S:
                    violations.append(
                        {"seed": case_seed, "source": name, "kind": kind, "error": f"took {dt:.1f} s"}
                    )
                if proc.poll() is not None:
                    violations.append({"seed": case_seed, "error": f"server exited with {proc.returncode}"})
                    break
            jobs = _drain(http, job_ids, drain_s)
        alive = proc.poll() is None
    finally:
        stop_server(proc)
    stuck = [j for j, s in jobs.items() if s["status"] not in ("done", "failed")]
    internal = [j for j, s in jobs.items() if s.get("error_code") == "internal_error"]
    if stuck:
        violations.append(
            {"error": f"{len(stuck)} job(s) not finished after {drain_s:.0f} s", "jobs": stuck[:20]}
        )
    if internal:
        violations.append(
            {"error": f"{len(internal)} job(s) failed with internal_error", "jobs": internal[:20]}
        )
    if not alive:
        violations.append({"error": "the server (and its embedded worker) did not survive"})
    job_outcomes = collections.Counter(
        s["status"] if s["status"] != "failed" else f"failed:{s.get('error_code')}" for s in jobs.values()
    )
    times.sort()
    return {
        "mode": "upload",
        "cases": n,
        "walking_every": walking_every,
        "seed": seed,
        "outcomes": dict(outcomes.most_common()),
        "jobs": dict(job_outcomes.most_common()),
        "server_alive_after_all_cases": alive,
        "p50_case_s": round(times[len(times) // 2], 4) if times else None,
        "p95_case_s": round(times[int(0.95 * (len(times) - 1))], 4) if times else None,
        "max_case_s": round(times[-1], 3) if times else None,
        "violations": violations[:50],
        "n_violations": len(violations),
    }


def _drain(http: Any, job_ids: list[int], drain_s: float) -> dict[int, dict[str, Any]]:
    deadline = time.monotonic() + drain_s
    state: dict[int, dict[str, Any]] = {}
    pending = list(job_ids)
    while pending and time.monotonic() < deadline:
        rest = []
        for j in pending:
            s = http.get(f"/api/v1/jobs/{j}").json()
            state[j] = s
            if s["status"] not in ("done", "failed"):
                rest.append(j)
        pending = rest
        if pending:
            time.sleep(1.0)
    return state


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("mode", choices=("core", "upload"))
    ap.add_argument("--cases", type=int, default=10_000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--sources", nargs="*", default=list(SOURCES))
    ap.add_argument("--walking-every", type=int, default=5, help="upload: every k-th case as walking")
    ap.add_argument("--out", type=Path, help="also write the JSON summary here")
    args = ap.parse_args()
    sources = _sources(tuple(args.sources))
    t0 = time.perf_counter()
    if args.mode == "core":
        summary = run_core(args.cases, args.seed, sources)
    else:
        with tempfile.TemporaryDirectory(prefix="gaitid-fuzz-") as tmp:
            summary = run_upload(args.cases, args.seed, sources, Path(tmp), walking_every=args.walking_every)
    summary["wall_s"] = round(time.perf_counter() - t0, 1)
    summary["sources"] = sorted(sources)
    text = json.dumps(summary, indent=2)
    print(text)
    if args.out:
        args.out.write_text(text + "\n")
    return 1 if summary["n_violations"] else 0


if __name__ == "__main__":
    sys.exit(main())
