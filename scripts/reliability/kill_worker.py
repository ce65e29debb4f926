"""Faults: N analysis jobs while the process running them is SIGKILLed at random points.

    .venv/bin/python scripts/reliability/kill_worker.py --jobs 100 --seed 1

N walking trials (PiGKad_Motion.c3d, each with a distinct sha256) are uploaded with no worker
running, so N jobs are queued. Then, until every job is finished, a victim process is started and
SIGKILLed after a random delay: alternately a `gaitid worker` and a `gaitid serve` (the server
with its embedded worker, i.e. a server restart with jobs queued). Leases are short so that the
next process reclaims what the dead one held. At the end: every job done, every trial has exactly
one result row, no job lost. Prints a JSON summary; exit 1 on any violation.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from scripts.reliability.fuzz_c3d import DATA, _free_port, start_server, stop_server  # noqa: E402
from scripts.reliability.load_upload import variants  # noqa: E402

LEASE_S = 2.0


def _counts(db: str) -> dict[str, Any]:
    con = sqlite3.connect(db, timeout=30)
    try:
        status = dict(con.execute("SELECT status, COUNT(*) FROM jobs GROUP BY status").fetchall())
        per_trial = con.execute(
            "SELECT t.id, COUNT(r.id) FROM trials t LEFT JOIN results r ON r.trial_id = t.id "
            "WHERE t.kind = 'walking' GROUP BY t.id"
        ).fetchall()
        attempts = dict(con.execute("SELECT attempts, COUNT(*) FROM jobs GROUP BY attempts").fetchall())
    finally:
        con.close()
    return {"status": status, "per_trial": per_trial, "attempts": attempts}


def run(
    n: int, seed: int, *, kill_after: tuple[float, float] = (0.5, 6.0), budget_s: float = 1800
) -> dict[str, Any]:
    import httpx

    rng = random.Random(seed)
    with tempfile.TemporaryDirectory(prefix="gaitid-kill-") as tmp:
        data_dir = Path(tmp)
        env_extra = {"GAITID_MAX_ATTEMPTS": "50", "GAITID_LEASE_SECONDS": str(LEASE_S)}
        proc, base, token, url = start_server(data_dir, workers=0, extra_env=env_extra)
        h = {"Authorization": f"Bearer {token}"}
        try:
            sid = httpx.post(
                base + "/api/v1/subjects", json={"name": "Kill", "mass_kg": 70, "height_m": 1.7}, headers=h
            ).json()["id"]
            session_id = httpx.post(
                base + f"/api/v1/subjects/{sid}/sessions", json={"label": "k"}, headers=h
            ).json()["id"]
            for i, data in enumerate(variants((DATA / "PiGKad_Motion.c3d").read_bytes(), n)):
                r = httpx.post(
                    base + f"/api/v1/sessions/{session_id}/trials",
                    files={"file": (f"k{i}.c3d", data)},
                    headers=h,
                    timeout=120,
                )
                assert r.status_code == 202, r.text
        finally:
            stop_server(proc)
        db = url.removeprefix("sqlite:///")
        env = {
            **os.environ,
            "GAITID_DATA_DIR": str(data_dir),
            "GAITID_DATABASE_URL": url,
            "GAITID_POLL_INTERVAL_SECONDS": "0.1",
            "PYTHONPATH": str(REPO),
            **env_extra,
        }
        kills = {"worker": 0, "serve": 0}
        t0 = time.perf_counter()
        round_ = 0
        log = open(data_dir / "victims.log", "ab")  # noqa: SIM115
        while time.perf_counter() - t0 < budget_s:
            c = _counts(db)
            if c["status"].get("queued", 0) + c["status"].get("running", 0) == 0:
                break
            kind = "worker" if round_ % 2 == 0 else "serve"
            cmd = [sys.executable, "-m", "app.cli", kind]
            if kind == "serve":
                cmd += ["--host", "127.0.0.1", "--port", str(_free_port()), "--no-demo"]
            victim = subprocess.Popen(
                cmd, env={**env, "GAITID_WORKERS": "1"}, cwd=REPO, stdout=log, stderr=log
            )
            delay = rng.uniform(*kill_after)
            try:
                victim.wait(delay)
            except subprocess.TimeoutExpired:
                os.kill(victim.pid, signal.SIGKILL)
                victim.wait(10)
                kills[kind] += 1
            round_ += 1
            time.sleep(rng.uniform(0, LEASE_S))  # sometimes the next one starts before the lease expired
        # the survivor: one last worker, not killed, finishes whatever is left
        final = subprocess.Popen(
            [sys.executable, "-m", "app.cli", "worker"],
            env={**env, "GAITID_WORKERS": "1"},
            cwd=REPO,
            stdout=log,
            stderr=log,
        )
        deadline = time.perf_counter() + 600
        while time.perf_counter() < deadline:
            c = _counts(db)
            if c["status"].get("queued", 0) + c["status"].get("running", 0) == 0:
                break
            time.sleep(0.5)
        final.send_signal(signal.SIGTERM)
        try:
            final.wait(30)
        except subprocess.TimeoutExpired:
            final.kill()
        c = _counts(db)
        wall = time.perf_counter() - t0
    results = [k for _, k in c["per_trial"]]
    summary = {
        "jobs": n,
        "seed": seed,
        "kill_after_s": list(kill_after),
        "lease_s": LEASE_S,
        "victims_killed": kills,
        "job_status": c["status"],
        "attempts_histogram": c["attempts"],
        "trials": len(results),
        "trials_with_exactly_one_result": sum(1 for k in results if k == 1),
        "trials_with_no_result": sum(1 for k in results if k == 0),
        "trials_with_several_results": sum(1 for k in results if k > 1),
        "wall_s": round(wall, 1),
    }
    summary["ok"] = c["status"] == {"done": n} and summary["trials_with_exactly_one_result"] == n == len(
        results
    )
    return summary


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--jobs", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    summary = run(args.jobs, args.seed)
    text = json.dumps(summary, indent=2)
    print(text)
    if args.out:
        args.out.write_text(text + "\n")
    return 0 if summary["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
