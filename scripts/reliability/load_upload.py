"""Load: N concurrent uploads to a real `gaitid serve` (uvicorn on 127.0.0.1), and the server's
memory on a large upload.

    .venv/bin/python scripts/reliability/load_upload.py --uploads 200 --drain
    .venv/bin/python scripts/reliability/load_upload.py --uploads 0 --large-mb 150 250

Every upload is a distinct walking trial (PiGKad_Motion.c3d with one unused byte of its last
data block changed, so every sha256 differs). Checks: every answer 202, N distinct trial ids,
exactly N trial rows and N jobs in the database (none lost, none duplicated), with --drain every
job done. Reports throughput, latency p50/p95/max and the server's RSS (peak and after).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sqlite3
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from scripts.reliability.fuzz_c3d import DATA, start_server, stop_server  # noqa: E402


def rss_mb(pid: int) -> tuple[float, float]:
    """(current RSS, peak RSS) of a process in MB, from /proc."""
    fields = {}
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        key, _, value = line.partition(":")
        fields[key] = value.strip()
    return int(fields["VmRSS"].split()[0]) / 1024, int(fields["VmHWM"].split()[0]) / 1024


def variants(data: bytes, n: int) -> list[bytes]:
    """n copies differing in a padding byte of the header block (bytes 300..): not read by anyone."""
    out = []
    for i in range(n):
        b = bytearray(data)
        b[300:304] = i.to_bytes(4, "little")
        out.append(bytes(b))
    return out


async def _burst(base: str, token: str, session_id: int, files: list[bytes]) -> list[tuple[int, float, Any]]:
    import httpx

    limits = httpx.Limits(max_connections=len(files) + 10, max_keepalive_connections=len(files) + 10)
    async with httpx.AsyncClient(
        base_url=base, headers={"Authorization": f"Bearer {token}"}, timeout=600, limits=limits
    ) as http:

        async def one(i: int, data: bytes) -> tuple[int, float, Any]:
            t0 = time.perf_counter()
            r = await http.post(
                f"/api/v1/sessions/{session_id}/trials",
                files={"file": (f"load-{i}.c3d", data, "application/octet-stream")},
            )
            return r.status_code, time.perf_counter() - t0, r.json()

        return await asyncio.gather(*(one(i, d) for i, d in enumerate(files)))


def run(n: int, *, drain: bool, large_mb: list[int], workers: int) -> dict[str, Any]:
    import httpx

    summary: dict[str, Any] = {"uploads": n, "workers": workers}
    with tempfile.TemporaryDirectory(prefix="gaitid-load-") as tmp:
        proc, base, token, url = start_server(Path(tmp), workers=workers)
        try:
            h = {"Authorization": f"Bearer {token}"}
            sid = httpx.post(
                base + "/api/v1/subjects", json={"name": "Load", "mass_kg": 70, "height_m": 1.7}, headers=h
            ).json()["id"]
            session_id = httpx.post(
                base + f"/api/v1/subjects/{sid}/sessions", json={"label": "load"}, headers=h
            ).json()["id"]
            summary["rss_idle_mb"] = round(rss_mb(proc.pid)[0], 1)
            if n:
                files = variants((DATA / "PiGKad_Motion.c3d").read_bytes(), n)
                peak = [0.0]
                stop = asyncio.Event()

                async def sample() -> None:
                    while not stop.is_set():
                        peak[0] = max(peak[0], rss_mb(proc.pid)[0])
                        await asyncio.sleep(0.05)

                async def main() -> list[tuple[int, float, Any]]:
                    task = asyncio.create_task(sample())
                    out = await _burst(base, token, session_id, files)
                    stop.set()
                    await task
                    return out

                t0 = time.perf_counter()
                results = asyncio.run(main())
                wall = time.perf_counter() - t0
                codes: dict[str, int] = {}
                for code, _, _ in results:
                    codes[str(code)] = codes.get(str(code), 0) + 1
                lat = sorted(dt for _, dt, _ in results)
                refusals: dict[str, int] = {}
                for code, _, b in results:
                    if code != 202:
                        key = f"{code} {b.get('error')}: {b.get('detail')}"
                        refusals[key] = refusals.get(key, 0) + 1
                summary["refusals"] = refusals
                trial_ids = [b.get("trial_id") for c, _, b in results if c == 202]
                job_ids = [b.get("job_id") for c, _, b in results if c == 202]
                con = sqlite3.connect(url.removeprefix("sqlite:///"))
                rows = con.execute("SELECT COUNT(*), COUNT(DISTINCT sha256) FROM trials").fetchone()
                jobs = con.execute("SELECT COUNT(*), COUNT(DISTINCT trial_id) FROM jobs").fetchone()
                con.close()
                summary.update(
                    statuses=codes,
                    wall_s=round(wall, 2),
                    throughput_per_s=round(n / wall, 1),
                    latency_p50_s=round(lat[n // 2], 3),
                    latency_p95_s=round(lat[int(0.95 * (n - 1))], 3),
                    latency_max_s=round(lat[-1], 3),
                    distinct_trial_ids=len(set(trial_ids)),
                    trial_rows=rows[0],
                    distinct_sha256=rows[1],
                    job_rows=jobs[0],
                    jobs_distinct_trials=jobs[1],
                    rss_peak_during_burst_mb=round(peak[0], 1),
                    rss_after_burst_mb=round(rss_mb(proc.pid)[0], 1),
                )
                summary["ok"] = (
                    codes == {"202": n} and len(set(trial_ids)) == n and rows == (n, n) and jobs == (n, n)
                )
                if drain:
                    t1 = time.perf_counter()
                    pending = set(job_ids)
                    done: dict[str, int] = {}
                    while pending and time.perf_counter() - t1 < 3600:
                        for j in list(pending):
                            s = httpx.get(base + f"/api/v1/jobs/{j}", headers=h).json()["status"]
                            if s in ("done", "failed"):
                                pending.discard(j)
                                done[s] = done.get(s, 0) + 1
                        time.sleep(1)
                    summary["drain"] = {
                        "jobs": done,
                        "pending": len(pending),
                        "s": round(time.perf_counter() - t1, 1),
                    }
                    summary["ok"] = summary["ok"] and done == {"done": n}
            for mb in large_mb:
                summary[f"large_{mb}mb"] = _large(base, token, session_id, proc.pid, mb)
        finally:
            stop_server(proc)
    return summary


def _large(base: str, token: str, session_id: int, pid: int, mb: int) -> dict[str, Any]:
    """One upload of ``mb`` MB of junk (streamed by the client in 1 MB chunks): status, RSS growth."""
    import threading

    import httpx

    before, hwm_before = rss_mb(pid)
    peak = [before]
    done = threading.Event()

    def sample() -> None:
        while not done.is_set():
            peak[0] = max(peak[0], rss_mb(pid)[0])
            time.sleep(0.02)

    boundary = "gaitidboundary"
    head = (
        f'--{boundary}\r\nContent-Disposition: form-data; name="file"; filename="big.c3d"\r\n'
        "Content-Type: application/octet-stream\r\n\r\n"
    ).encode()
    tail = f"\r\n--{boundary}--\r\n".encode()
    chunk = bytes(range(256)) * 4096  # 1 MB

    def body() -> Any:
        yield head
        for _ in range(mb):
            yield chunk
        yield tail

    t = threading.Thread(target=sample, daemon=True)
    t.start()
    t0 = time.perf_counter()
    try:
        r = httpx.post(
            base + f"/api/v1/sessions/{session_id}/trials",
            content=body(),
            headers={
                "Authorization": f"Bearer {token}",
                "Content-Type": f"multipart/form-data; boundary={boundary}",
            },
            timeout=600,
        )
        status, error = r.status_code, r.json().get("error")
    except httpx.HTTPError as exc:  # the server may close the connection after answering 413
        status, error = -1, type(exc).__name__
    done.set()
    t.join()
    return {
        "status": status,
        "error": error,
        "s": round(time.perf_counter() - t0, 2),
        "rss_before_mb": round(before, 1),
        "rss_peak_mb": round(peak[0], 1),
        "rss_growth_mb": round(peak[0] - before, 1),
        "peak_rss_hwm_growth_mb": round(rss_mb(pid)[1] - hwm_before, 1),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--uploads", type=int, default=200)
    ap.add_argument("--workers", type=int, default=1, help="embedded worker threads of the server")
    ap.add_argument("--drain", action="store_true", help="wait for every analysis job to finish")
    ap.add_argument("--large-mb", type=int, nargs="*", default=[], help="also one junk upload of each size")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    summary = run(args.uploads, drain=args.drain, large_mb=args.large_mb, workers=args.workers)
    text = json.dumps(summary, indent=2)
    print(text)
    if args.out:
        args.out.write_text(text + "\n")
    return 0 if summary.get("ok", True) else 1


if __name__ == "__main__":
    sys.exit(main())
