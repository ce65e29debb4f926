"""Service benchmark: end-to-end trials per second and upload-to-result latency on loopback.

Starts `gaitid serve` (embedded worker, SQLite in a temporary directory, or GAITID_DATABASE_URL)
as a real process, uploads a trial over HTTP, polls its job and fetches the result.

    .venv/bin/python bench/bench_service.py [--trial ../shared/data/c3d/PiGKad_Motion.c3d]
        [--n 20] [--workers 1]

Latency: one trial at a time (upload -> result JSON received), p50 / p95 over --n trials.
Throughput: --n trials uploaded back to back, time until the last result is received.
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np

REPO = Path(__file__).resolve().parents[1]
DEFAULT_TRIAL = REPO.parent / "shared" / "data" / "c3d" / "PiGKad_Motion.c3d"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait_result(c: httpx.Client, h: dict[str, str], job_id: int, trial_id: int) -> None:
    while True:
        job = c.get(f"/api/v1/jobs/{job_id}", headers=h).json()
        if job["status"] == "done":
            break
        if job["status"] == "failed":
            raise SystemExit(f"job {job_id} failed: {job['error_code']}: {job['error_message']}")
        time.sleep(0.01)
    r = c.get(f"/api/v1/trials/{trial_id}/result", headers=h)
    r.raise_for_status()


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--trial", type=Path, default=DEFAULT_TRIAL)
    ap.add_argument("--mass", type=float, default=71.0)
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--workers", type=int, default=1)
    args = ap.parse_args()
    data = args.trial.read_bytes()

    with tempfile.TemporaryDirectory(prefix="gaitid-bench-") as tmp:
        url = os.environ.get("GAITID_DATABASE_URL") or f"sqlite:///{Path(tmp) / 'bench.sqlite3'}"
        env = {
            **os.environ,
            "GAITID_DATABASE_URL": url,
            "GAITID_WORKERS": str(args.workers),
            "GAITID_POLL_INTERVAL_SECONDS": "0.05",
        }
        subprocess.run([sys.executable, "-m", "app.cli", "db", "upgrade"], env=env, cwd=REPO, check=True)
        port = _free_port()
        log_path = Path(tmp) / "serve.log"
        log = log_path.open("w")  # a file, not a pipe: the server's request log must never block it
        proc = subprocess.Popen(
            [sys.executable, "-m", "app.cli", "serve", "--port", str(port), "--no-demo"],
            env=env,
            cwd=REPO,
            stdout=log,
            stderr=subprocess.STDOUT,
            text=True,
        )
        try:
            text = ""
            while "API token" not in text:
                if proc.poll() is not None:
                    raise SystemExit("gaitid serve exited:\n" + log_path.read_text())
                time.sleep(0.1)
                text = log_path.read_text()
            token = re.search(r"API token.*?(gid_\S+)", text)
            assert token
            h = {"Authorization": f"Bearer {token.group(1)}"}
            base = f"http://127.0.0.1:{port}"
            with httpx.Client(base_url=base, timeout=120) as c:
                while True:
                    try:
                        c.get("/api/v1/health")
                        break
                    except httpx.TransportError:
                        time.sleep(0.1)
                sid = c.post(
                    "/api/v1/subjects",
                    headers=h,
                    json={"name": "bench", "mass_kg": args.mass, "height_m": 1.75},
                ).json()["id"]
                session_id = c.post(
                    f"/api/v1/subjects/{sid}/sessions", headers=h, json={"label": "bench"}
                ).json()["id"]

                def submit() -> tuple[int, int]:
                    r = c.post(
                        f"/api/v1/sessions/{session_id}/trials",
                        headers=h,
                        files={"file": (args.trial.name, data, "application/octet-stream")},
                    )
                    r.raise_for_status()
                    return r.json()["trial_id"], r.json()["job_id"]

                trial_id, job_id = submit()  # warm-up (imports, first viser start)
                _wait_result(c, h, job_id, trial_id)

                latencies = []
                for _ in range(args.n):
                    t0 = time.perf_counter()
                    trial_id, job_id = submit()
                    _wait_result(c, h, job_id, trial_id)
                    latencies.append(time.perf_counter() - t0)

                t0 = time.perf_counter()
                submitted = [submit() for _ in range(args.n)]
                for trial_id, job_id in submitted:
                    _wait_result(c, h, job_id, trial_id)
                elapsed = time.perf_counter() - t0
        finally:
            proc.terminate()
            proc.wait(60)
            log.close()

    lat = np.array(latencies)
    backend = url.split(":", 1)[0]
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}; "
        f"database {backend}; embedded workers {args.workers}"
    )
    print(f"trial: {args.trial.name} ({len(data) / 1e6:.2f} MB), n = {args.n}")
    print(
        f"upload-to-result latency: p50 {np.percentile(lat, 50):.3f} s, p95 {np.percentile(lat, 95):.3f} s, "
        f"min {lat.min():.3f} s, max {lat.max():.3f} s"
    )
    print(f"throughput: {args.n / elapsed:.2f} trials/s ({args.n} trials in {elapsed:.2f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
