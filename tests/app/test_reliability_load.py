"""Concurrent uploads to a real uvicorn on 127.0.0.1 (the CI part of
scripts/reliability/load_upload.py): none lost, none duplicated; the size limit holds while
streaming and a large upload does not grow the server's memory without bound."""

from __future__ import annotations

from scripts.reliability.load_upload import run


def test_concurrent_uploads_and_large_upload_memory() -> None:
    n = 100  # above the pool (5 + 10): before the deps fix, 40 of 80 concurrent uploads timed out (500)
    s = run(n, drain=False, large_mb=[40, 230], workers=0)
    assert s["statuses"] == {"202": n}, s
    assert s["distinct_trial_ids"] == n and s["trial_rows"] == n and s["distinct_sha256"] == n, s
    assert s["job_rows"] == n and s["jobs_distinct_trials"] == n, s
    big, over = s["large_40mb"], s["large_230mb"]
    assert big["status"] == 422 and big["error"] == "invalid_c3d", big
    # the body is held about once (read into memory, checked, dropped): growth well under 4x its size
    assert big["rss_growth_mb"] < 160 and big["peak_rss_hwm_growth_mb"] < 160, big
    # over the 200 MB limit: refused while streaming, never held
    assert over["status"] in (413, -1), over
    assert over["rss_growth_mb"] < 100 and over["peak_rss_hwm_growth_mb"] < 100, over
