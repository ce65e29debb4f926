"""Malformed C3D through the isolated reader and the upload route (the CI part of
scripts/reliability/fuzz_c3d.py): a Trial or a 4xx naming the problem, within a time bound, no 5xx,
the embedded worker alive afterwards."""

from __future__ import annotations

import subprocess
import sys
import time

from fastapi.testclient import TestClient

from scripts.reliability.c3d_mutations import cases, parameters
from scripts.reliability.fuzz_c3d import SOURCES as FUZZ_SOURCES
from scripts.reliability.fuzz_c3d import TIME_BOUND_S, _sources, run_core
from tests.app.conftest import REPO, Account, c3d, make_session, upload, wait_job

SMALL = ("PiGKad_Calibration.c3d", "type-2a.c3d", "PiGKad_Motion.c3d")


def _ezc3d_crasher() -> bytes:
    """type-2a.c3d with POINT:DESCRIPTIONS declaring 0 dimensions: passes check_c3d_bytes, and ezc3d
    dies with SIGSEGV on it (found by scripts/reliability/fuzz_c3d.py, seed 7000266)."""
    data = bytearray(c3d("type-2a.c3d"))
    [p] = [p for p in parameters(bytes(data)) if (p.group, p.name) == ("POINT", "DESCRIPTIONS")]
    data[p.ndims] = 0
    return bytes(data)


def test_a_file_that_crashes_ezc3d_is_refused_and_the_server_lives(
    client: TestClient, account: Account, tmp_path
) -> None:  # type: ignore[no-untyped-def]
    crasher = _ezc3d_crasher()
    path = tmp_path / "crasher.c3d"
    path.write_bytes(crasher)
    # the premise: read in-process, this file kills the process (so the upload must not do that)
    code = "import sys; from core.io.c3d import read_c3d; read_c3d(open(sys.argv[1], 'rb').read())"
    proc = subprocess.run([sys.executable, "-c", code, str(path)], cwd=REPO, capture_output=True, timeout=60)
    assert proc.returncode < 0, (proc.returncode, proc.stderr[-500:])
    _, session_id = make_session(client, account)
    r = upload(client, account, session_id, crasher)  # in-process ezc3d here would take pytest down
    assert r.status_code == 422, r.text
    assert r.json()["error"] == "invalid_c3d" and "crashed" in r.json()["detail"]
    r = upload(client, account, session_id, c3d("PiGKad_Motion.c3d"))
    assert r.status_code == 202, r.text
    assert wait_job(client, account, r.json()["job_id"])["status"] == "done"


def test_mutations_through_the_isolated_reader() -> None:
    summary = run_core(200, 11, _sources(SMALL), timeout_s=10.0)
    assert summary["n_violations"] == 0, summary["violations"]
    assert summary["max_case_s"] < 10.5
    assert sum(v for k, v in summary["outcomes"].items() if k.startswith("refused")) > 50  # mutations bite


def test_mutations_through_the_upload_route(client: TestClient, account: Account) -> None:
    _, session_id = make_session(client, account)
    statuses: dict[int, int] = {}
    jobs: list[int] = []
    for i, (seed, _name, kind, data) in enumerate(cases(_sources(SMALL), 90, 23)):
        t0 = time.perf_counter()
        r = upload(client, account, session_id, data, kind="walking" if i % 4 == 0 else "static")
        assert time.perf_counter() - t0 < TIME_BOUND_S, (seed, kind)
        statuses[r.status_code] = statuses.get(r.status_code, 0) + 1
        assert r.status_code in (201, 202, 413, 422), (seed, kind, r.status_code, r.text)
        if r.status_code >= 400:
            body = r.json()
            assert body["error"] and len(body["detail"]) > 10, (seed, kind, body)
        elif r.json()["job_id"]:
            jobs.append(r.json()["job_id"])
    assert statuses.get(422, 0) > 20 and statuses.get(201, 0) + statuses.get(202, 0) > 5, statuses
    pool = client.app.state.worker_pool  # type: ignore[attr-defined]
    for job_id in jobs:
        job = wait_job(client, account, job_id, timeout_s=60)
        assert job["status"] in ("done", "failed"), job
        assert job["error_code"] != "internal_error", job
    assert all(t.is_alive() for t in pool.threads)
    r = upload(client, account, session_id, c3d("PiGKad_Motion.c3d"))
    assert r.status_code == 202 and wait_job(client, account, r.json()["job_id"])["status"] == "done"


def test_undecodable_label_bytes_do_not_break_the_answer(client: TestClient, account: Account) -> None:
    """A marker label byte that is not UTF-8 reached the JSON answer as a lone surrogate: the trial
    was stored and the client got a 500 (found by the upload fuzz, seed 23000126)."""
    data = bytearray(c3d("PiGKad_Motion.c3d"))
    [p] = [p for p in parameters(bytes(data)) if (p.group, p.name) == ("POINT", "LABELS")]
    data[p.data + 1] = 0xA9  # second character of the first label
    _, session_id = make_session(client, account)
    r = upload(client, account, session_id, bytes(data))
    assert r.status_code == 202, r.text
    assert "\ufffd" in r.json()["summary"]["markers"][0]
    r = client.get(f"/api/v1/trials/{r.json()['trial_id']}", headers=account.headers)
    assert r.status_code == 200 and "\ufffd" in r.json()["summary"]["markers"][0]


def test_errors_with_other_constructor_arguments_cross_the_isolation_pipe(
    client: TestClient, account: Account
) -> None:
    """A ParameterError raised in the isolated reader's child could not be unpickled (its __init__
    takes field and message): the parent got a TypeError and the upload a 500 (found by the core
    fuzz, seed 1000710: a spliced PiGKad_Motion.c3d whose plate data become infinite)."""
    import pickle

    import core.errors as errors

    for cls in (errors.ParameterError, errors.MissingMarkersError):
        err = cls("segments.left_shank", "bad") if cls is errors.ParameterError else cls({"pelvis": ["LASI"]})
        again = pickle.loads(pickle.dumps(err))
        assert type(again) is cls and again.message == err.message and again.__dict__ == err.__dict__
    [data] = [d for seed, _n, _k, d in cases(_sources(FUZZ_SOURCES), 711, 1) if seed == 1000710]
    _, session_id = make_session(client, account)
    r = upload(client, account, session_id, data)
    assert r.status_code == 422, r.text
    assert r.json()["error"] == "invalid_parameter"


def test_a_crashing_read_leaves_no_temporary_file(
    client: TestClient, account: Account, tmp_path, monkeypatch
) -> None:  # type: ignore[no-untyped-def]
    """The isolated child wrote the upload to a temporary file and removed it in a `finally` that a
    SIGSEGV never reaches: every crashing upload left its bytes in /tmp (found after the fuzz)."""
    import tempfile

    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    _, session_id = make_session(client, account)
    r = upload(client, account, session_id, _ezc3d_crasher())
    assert r.status_code == 422 and "crashed" in r.json()["detail"]
    r = upload(client, account, session_id, c3d("PiGKad_Motion.c3d"))
    assert r.status_code == 202
    # the queued analysis reads the same bytes through a temporary file of its own: wait for it
    # (checking while it runs saw that file, still in use, on a loaded CI machine)
    assert wait_job(client, account, r.json()["job_id"], timeout_s=120)["status"] == "done"
    assert list(scratch.iterdir()) == []
