"""In chromium: the chosen normal corridor as a grey band (with its credit) on the results and
compare pages, SPM cluster spans shaded on the compare page, and "too few cycles" said plainly.

Data, made honestly: lab "Norms lab" imports Schwartz2008.json (Free speed); session A has four
demo-derived walks (tests.app.test_compare_stats.demo_trial_c3d: each with its own marker wobble),
session B the same four files with 4 kg on the left shank (P.json), which the left hip must hold
in swing: the API finds a cluster there (tests/app/test_compare_stats.py)."""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import httpx
import pytest

from tests.app.test_compare_stats import LEFT_SHANK_4KG, demo_trial_c3d
from tests.web.conftest import ROOT, login, shot

NORMATIVE = ROOT.parent / "shared" / "data" / "normative" / "Schwartz2008.json"
EMAIL, PASSWORD = "norms@example.org", "another correct horse battery"

PANELS_JS = """() => [...document.querySelectorAll('#plots .panel')].map((d) => ({
  joint: d.dataset.joint, plane: d.dataset.plane, spm: d.dataset.spm || null,
  corridor: d.data.filter((t) => t.meta && t.meta.corridor).map((t) => ({ fill: t.fill || null,
    color: t.fillcolor || null, n: t.y.filter((v) => v !== null && Number.isFinite(v)).length })),
  first: d.data[0] && d.data[0].meta && d.data[0].meta.corridor === true,
  spans: (d.layout.shapes || []).filter((s) => s.name === 'spm-cluster').map((s) => [s.x0, s.x1]),
  notes: (d.layout.annotations || []).map((a) => a.text) }))"""


@pytest.fixture(scope="module")
def norms_lab(live_server) -> dict[str, Any]:  # type: ignore[no-untyped-def]
    """A second lab on the live server with the corridor set, two analysed sessions, two trials."""
    from app.auth import service as auth_service
    from app.db import make_engine, make_sessionmaker

    engine = make_engine(f"sqlite:///{live_server.data_dir / 'gaitid.sqlite3'}")
    with make_sessionmaker(engine)() as db:
        auth_service.create_user(db, email=EMAIL, lab_name="Norms lab", password=PASSWORD)
        db.commit()
    engine.dispose()
    api = httpx.Client(base_url=f"{live_server.url}/api/v1", timeout=60)
    token = api.post("/auth/token", json={"email": EMAIL, "password": PASSWORD}).json()["access_token"]
    api.headers["Authorization"] = f"Bearer {token}"
    r = api.post(
        "/norms",
        files={"file": ("Schwartz2008.json", NORMATIVE.read_bytes())},
        data={"name": "Schwartz2008", "speed": "Free"},
    )
    assert r.status_code == 201, r.text
    set_id = r.json()["created"][0]["id"]
    subject = api.post("/subjects", json={"name": "N01", "mass_kg": 70.0, "height_m": 1.75}).json()
    sessions, trials, jobs = [], [], []
    for label, params in (("no mass", None), ("4 kg left shank", LEFT_SHANK_4KG)):
        body: dict[str, Any] = {"label": label, **({"params": params} if params else {})}
        s = api.post(f"/subjects/{subject['id']}/sessions", json=body).json()
        sessions.append(s["id"])
        for seed in range(4):
            up = api.post(
                f"/sessions/{s['id']}/trials", files={"file": (f"walk-{seed}.c3d", demo_trial_c3d(seed))}
            )
            assert up.status_code == 202, up.text
            trials.append(up.json()["trial_id"])
            jobs.append(up.json()["job_id"])
    deadline = time.monotonic() + 120
    for job in jobs:
        while (status := api.get(f"/jobs/{job}").json()["status"]) in ("queued", "running"):
            assert time.monotonic() < deadline, "analysis took too long"
            time.sleep(0.1)
        assert status == "done"
    api.close()
    return {
        "set_id": set_id,
        "sessions": sessions,
        "trials": trials,
        "server": dataclasses.replace(live_server, email=EMAIL, password=PASSWORD),
    }


def _panels(page) -> list[dict[str, Any]]:  # type: ignore[no-untyped-def]
    return page.evaluate(PANELS_JS)


def test_compare_page_draws_the_corridor_and_shades_the_cluster(page, norms_lab) -> None:  # type: ignore[no-untyped-def]
    server = norms_lab["server"]
    login(page, server)
    a, b = norms_lab["sessions"]
    page.goto(f"{server.url}/ui/compare?a={a}&b={b}&norms={norms_lab['set_id']}")
    page.wait_for_selector("#plots[data-ready='1']")
    panels = {(p["joint"], p["plane"]): p for p in _panels(page)}
    assert len(panels) == 9
    hip = panels[("hip", "sagittal")]
    # Grey band behind the curves: the first traces, filled, all 101 points.
    assert hip["first"] and len(hip["corridor"]) == 2 and hip["corridor"][1]["fill"] == "tonexty"
    assert hip["corridor"][1]["color"].startswith("rgba(110,110,110") and hip["corridor"][0]["n"] == 101
    # Schwartz 2008 has no transverse moments: no band there.
    assert panels[("hip", "transverse")]["corridor"] == []
    # The added mass: a shaded cluster in swing on the left hip.
    assert hip["spm"] == "clusters" and any(x0 >= 55 for x0, _ in hip["spans"]), hip
    assert any(n.startswith("SPM: ") and "cluster" in n for n in hip["notes"])
    credit = page.locator("#norms-credit")
    assert credit.is_visible()
    assert "Schwartz" in credit.inner_text() and "CC BY-SA 4.0" in credit.inner_text()
    assert "Shaded spans" in page.locator("#stats-notes").inner_text()
    shot(page, "compare-norms-spm")
    # The right side got the same files without added mass: no span anywhere.
    page.locator("#side").select_option("right")
    page.wait_for_function(
        "() => document.querySelector('#plots .panel').data.some(t => / right$/.test(t.name))"
    )
    page.wait_for_function("() => [...document.querySelectorAll('#plots .panel')].every(d => d.dataset.spm)")
    assert all(p["spans"] == [] for p in _panels(page))
    assert not page.console_log.text().count("pageerror"), page.console_log.text()


def test_compare_two_trials_says_too_few_cycles(page, norms_lab) -> None:  # type: ignore[no-untyped-def]
    server = norms_lab["server"]
    login(page, server)
    ta, tb = norms_lab["trials"][0], norms_lab["trials"][4]
    page.goto(f"{server.url}/ui/compare?ta={ta}&tb={tb}")
    page.wait_for_selector("#plots[data-ready='1']")
    text = page.locator("#stats-notes").inner_text()
    assert "Too few cycles for a statistical test: 1 left cycle(s) in A and 1 in B" in text, text
    panels = _panels(page)
    assert all(p["spm"] == "too-few" and p["spans"] == [] for p in panels)
    assert all("too few cycles for a test" in p["notes"] for p in panels)
    assert all(p["corridor"] == [] for p in panels)  # no corridor chosen
    assert page.locator("#norms-credit").inner_text() == ""


def test_results_page_draws_the_corridor_with_its_credit(page, norms_lab) -> None:  # type: ignore[no-untyped-def]
    server = norms_lab["server"]
    login(page, server)
    trial = norms_lab["trials"][0]
    page.goto(f"{server.url}/ui/trial?id={trial}")
    page.wait_for_selector("#plots[data-ready=moments]")
    assert all(p["corridor"] == [] for p in _panels(page))
    page.locator("#norms").select_option(str(norms_lab["set_id"]))
    page.wait_for_function("() => document.querySelector('#plots .panel[data-corridor]')")
    page.wait_for_selector("#plots[data-ready=moments]")
    panels = {(p["joint"], p["plane"]): p for p in _panels(page)}
    knee = panels[("knee", "sagittal")]
    assert knee["first"] and len(knee["corridor"]) == 2  # one band: the set applies to both sides
    assert any(n.startswith("outside ±1 SD: L ") and ", R " in n for n in knee["notes"]), knee["notes"]
    assert panels[("ankle", "transverse")]["corridor"] == []
    credit = page.locator("#norms-credit").inner_text()
    assert "Schwartz2008 · Free speed" in credit and "CC BY-SA 4.0" in credit and "J Biomech" in credit
    page.get_by_role("tab", name="Angles").click()
    page.wait_for_selector("#plots[data-ready=angles]")
    page.wait_for_function("() => document.querySelector('#plots .panel[data-corridor]')")
    shot(page, "trial-norms-angles")
    # (the 3D replay iframe's viser bundle evaluates a string, which the CSP refuses: not ours)
    errors = [m for m in page.console_log if m.startswith("pageerror") and "unsafe-eval" not in m]
    assert errors == [], errors
