"""`gaitid serve` as a real process: refuses an outdated schema; first start creates the local
account, says how to log in and queues the demo trial; the embedded worker analyses it."""

from __future__ import annotations

import os
import re
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx

from app.migrate import upgrade
from tests.app.conftest import REPO


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_serve_refuses_an_outdated_schema(tmp_path: Path) -> None:
    env = {**os.environ, "GAITID_DATABASE_URL": f"sqlite:///{tmp_path / 'x.sqlite3'}"}
    p = subprocess.run(
        [sys.executable, "-m", "app.cli", "serve", "--port", str(_free_port())],
        env=env,
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert p.returncode == 2 and "gaitid db upgrade" in p.stderr


def test_first_start_account_and_demo(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'gaitid.sqlite3'}"
    upgrade(url)
    port = _free_port()
    env = {
        **os.environ,
        "GAITID_DATABASE_URL": url,
        "GAITID_WORKERS": "1",
        "GAITID_UPLOAD_LIMIT_BYTES": "200000",
    }
    log_path = tmp_path / "serve.log"
    log = log_path.open("w")  # a file, not a pipe: the request log must never block the server
    proc = subprocess.Popen(
        [sys.executable, "-m", "app.cli", "serve", "--port", str(port)],
        env=env,
        cwd=REPO,
        stdout=log,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        deadline = time.monotonic() + 60
        text = ""
        while "API token" not in text:
            assert proc.poll() is None and time.monotonic() < deadline, log_path.read_text()
            time.sleep(0.1)
            text = log_path.read_text()
        password = re.search(r"admin@localhost / (\S+)", text)
        assert password, text
        base = f"http://127.0.0.1:{port}"
        deadline = time.monotonic() + 30
        while True:
            try:
                httpx.get(f"{base}/api/v1/health", timeout=1)
                break
            except httpx.TransportError:
                assert time.monotonic() < deadline
                time.sleep(0.1)
        with httpx.Client(base_url=base, timeout=30) as c:
            token = c.post(
                "/api/v1/auth/token", json={"email": "admin@localhost", "password": password.group(1)}
            ).json()["access_token"]
            h = {"Authorization": f"Bearer {token}"}
            jobs = c.get("/api/v1/jobs", headers=h).json()
            assert len(jobs) == 1 and jobs[0]["kind"] == "analyze"
            while (job := c.get(f"/api/v1/jobs/{jobs[0]['id']}", headers=h).json())["status"] in (
                "queued",
                "running",
            ):
                assert time.monotonic() < deadline + 30
                time.sleep(0.1)
            assert job["status"] == "done", job
            assert c.get(f"/api/v1/trials/{job['trial_id']}/result", headers=h).status_code == 200
            # over real HTTP, an oversize upload (limit 200 kB here) is refused with 413
            session_id = c.get(f"/api/v1/trials/{job['trial_id']}", headers=h).json()["session_id"]
            r = c.post(
                f"/api/v1/sessions/{session_id}/trials",
                headers=h,
                files={"file": ("big.c3d", b"\0" * 1_000_000)},
            )
            assert r.status_code == 413 and r.json()["error"] == "payload_too_large"
    finally:
        proc.terminate()
        proc.wait(60)
        log.close()
    assert "Traceback" not in log_path.read_text()
