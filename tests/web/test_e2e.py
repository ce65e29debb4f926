"""End to end in chromium: upload a shared C3D by drag and drop, wait for the job, the nine moment
panels, the Plug-in Gait overlay, the 3D replay, a second session compared, a what-if variant."""

from __future__ import annotations

import base64
import subprocess
import sys
import time

import pytest

from app.results.handlers import SUBJECT_FIELDS
from tests.web.conftest import SHARED_C3D, login, shot

MOTION = SHARED_C3D / "PiGKad_Motion.c3d"
JOINTS, PLANES = ("hip", "knee", "ankle"), ("sagittal", "frontal", "transverse")

DROP_JS = """async ([name, b64, selector]) => {
  const bytes = Uint8Array.from(atob(b64), (c) => c.charCodeAt(0));
  const dt = new DataTransfer();
  dt.items.add(new File([bytes], name, { type: "application/octet-stream" }));
  const target = document.querySelector(selector);
  for (const type of ["dragenter", "dragover", "drop"]) {
    target.dispatchEvent(new DragEvent(type, { dataTransfer: dt, bubbles: true, cancelable: true }));
  }
}"""

PANELS_JS = """() => [...document.querySelectorAll('#plots .panel')].map((d) => ({
  joint: d.dataset.joint, plane: d.dataset.plane,
  ytitle: d.layout.yaxis.title.text, shapes: (d.layout.shapes || []).length,
  traces: d.data.filter((t) => t.hoverinfo !== 'skip').map((t) => ({
    name: t.name, side: t.meta && t.meta.side, dash: t.line && t.line.dash,
    n: t.y.filter((v) => v !== null && Number.isFinite(v)).length, y: t.y })) }))"""


def _drop(page, path, selector="#drop"):  # type: ignore[no-untyped-def]
    page.evaluate(DROP_JS, [path.name, base64.b64encode(path.read_bytes()).decode(), selector])


def _upload(page, server, *, subject: str | None, condition: str):  # type: ignore[no-untyped-def]
    page.goto(f"{server.url}/ui/upload")
    if subject is not None:
        page.locator("#subject").select_option("new")
        page.get_by_label("New subject name or code").fill(subject)
    page.locator("#session").select_option("new")
    page.get_by_label("Condition label (new session)").fill(condition)
    _drop(page, MOTION)
    page.locator("#file-rows tr").first.wait_for()
    # pre-filled from the file's PROCESSING group (MANIFEST: 71 kg, 1756 mm, legs 860/865 mm, ...)
    page.wait_for_function("() => document.getElementById('mass_kg').value !== ''")
    return page


@pytest.fixture(scope="module")
def uploaded(browser, live_server):  # type: ignore[no-untyped-def]
    """Subject S01, session "symmetric" with PiGKad_Motion analysed; returns (trial_id, session_id)."""
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    page = context.new_page()
    page.set_default_timeout(30000)
    login(page, live_server)
    _upload(page, live_server, subject="S01", condition="symmetric")
    got = {
        f: page.input_value(f"#{f}")
        for f in SUBJECT_FIELDS[:8]  # the form's fields: mass, height, leg lengths, widths
    }
    assert got == {
        "mass_kg": "71",
        "height_m": "1.756",
        "leg_length_left_m": "0.86",
        "leg_length_right_m": "0.865",
        "knee_width_left_m": "0.102",
        "knee_width_right_m": "0.1034",
        "ankle_width_left_m": "0.0753",
        "ankle_width_right_m": "0.0729",
    }
    page.get_by_label("Knee width left (m)").fill("0.1025")  # editable: the edit is what gets stored
    with page.expect_response(lambda r: r.url.endswith("/trials") and r.request.method == "POST") as resp:
        page.get_by_role("button", name="Upload and analyse").click()
    body = resp.value.json()
    assert resp.value.status == 202, body
    page.get_by_role("link", name="open results").wait_for(timeout=120000)
    assert page.locator("#file-rows progress").first.evaluate("p => p.value") == 1
    shot(page, "upload-done")
    subj = page.request.get(f"{live_server.url}/api/v1/subjects").json()
    assert [s["knee_width_left_m"] for s in subj] == [0.1025]
    trial = page.request.get(f"{live_server.url}/api/v1/trials/{body['trial_id']}").json()
    context.close()
    return body["trial_id"], trial["session_id"]


def _panels(page):  # type: ignore[no-untyped-def]
    return page.evaluate(PANELS_JS)


def test_trial_page_nine_moment_panels(page, live_server, uploaded):
    trial_id, _ = uploaded
    login(page, live_server)
    replays = []
    page.on("response", lambda r: replays.append(r) if "/replay" in r.url else None)
    page.goto(f"{live_server.url}/ui/trial?id={trial_id}")
    page.wait_for_selector("#plots[data-ready=moments]")
    panels = _panels(page)
    assert [(p["joint"], p["plane"]) for p in panels] == [(j, pl) for j in JOINTS for pl in PLANES]
    for p in panels:
        sides = {t["side"] for t in p["traces"] if t["n"] > 50}
        assert sides == {"left", "right"}, p["joint"] + p["plane"]
        assert "N·m/kg" in p["ytitle"]
        assert p["shapes"] == 2  # foot-off line per side
    assert "extensor +" in panels[0]["ytitle"] and "plantarflexor +" in panels[6]["ytitle"]
    assert page.locator("#plots .panel .legend").count() == 1
    # the mean ± SD band: two fill traces per side in every panel
    n_band = page.evaluate(
        "() => document.querySelector('#plots .panel').data.filter(t => t.hoverinfo === 'skip').length"
    )
    assert n_band == 4
    shot(page, "trial-moments-1280")

    # PiG moments stored in the file: the overlay toggle adds dashed reference curves
    toggle = page.get_by_label("As stored in the file (Plug-in Gait)")
    toggle.check()
    page.wait_for_function(
        "() => document.querySelector('#plots .panel').data.some(t => (t.name || '').includes('file'))"
    )
    ref = [t for t in _panels(page)[3]["traces"] if "file" in t["name"]]
    assert {t["side"] for t in ref} == {"left", "right"} and all(
        t["n"] > 50 and t["dash"] == "dash" for t in ref
    )
    shot(page, "trial-moments-pig-overlay")
    toggle.uncheck()

    # keyboard: arrow keys move between the tabs
    page.get_by_role("tab", name="Joint moments").focus()
    page.keyboard.press("ArrowRight")
    page.wait_for_selector("#plots[data-ready=angles]")
    assert page.get_by_role("tab", name="Angles").get_attribute("aria-selected") == "true"
    assert "flexion +" in _panels(page)[0]["ytitle"]
    page.keyboard.press("ArrowRight")
    page.wait_for_selector("#plots[data-ready=powers]")
    page.keyboard.press("ArrowRight")
    page.wait_for_selector("#plots .panel[data-kind=grf]")
    page.keyboard.press("Home")
    page.wait_for_selector("#plots[data-ready=moments]")

    # downloads point at the service's exports
    hrefs = page.locator("#downloads a").evaluate_all("as => as.map(a => a.getAttribute('href'))")
    for fmt in ("csv", "c3d", "mot", "sto"):
        url = f"/api/v1/trials/{trial_id}/exports/{fmt}"
        assert url in hrefs
        assert page.request.get(live_server.url + url).status == 200, fmt

    # the 3D replay: the iframe loads viser's client, which fetches the recording from our route
    page.locator("#replay").scroll_into_view_if_needed()
    t0 = time.monotonic()
    while not replays and time.monotonic() - t0 < 60:
        page.wait_for_timeout(200)
    assert replays, "the viser client never requested the recording"
    assert replays[0].url == f"{live_server.url}/api/v1/trials/{trial_id}/replay"
    assert replays[0].status == 200
    # Chromium may drop a frame's response body once the client has consumed it (the body() call
    # then fails with "No data found for resource"), so check the size the server sent and fetch
    # the same authenticated URL again for its bytes.
    assert int(replays[0].header_value("content-length") or 0) > 10000
    again = page.request.get(replays[0].url)
    assert again.status == 200 and len(again.body()) > 10000
    frame = page.frame_locator("#replay")
    frame.locator("canvas").first.wait_for(timeout=30000)
    time.sleep(2)
    shot(page, "trial-replay")

    page.set_viewport_size({"width": 768, "height": 1024})
    page.wait_for_timeout(500)
    shot(page, "trial-moments-768")
    width = page.evaluate("() => document.documentElement.scrollWidth")
    assert width <= 768


def _upload_into(page, server, session_id: int, path) -> None:  # type: ignore[no-untyped-def]
    page.goto(f"{server.url}/ui/upload?session={session_id}")
    page.wait_for_function("() => document.getElementById('session').value !== 'new'")
    _drop(page, path)
    page.locator("#file-rows tr").first.wait_for()
    page.get_by_role("button", name="Upload and analyse").click()
    page.get_by_role("link", name="open results").wait_for(timeout=120000)


def test_compare_two_sessions(page, live_server, tmp_path):
    """Two sessions of the synthetic demo walk (complete valid cycles on both sides; PiGKad_Motion's
    cycles are not valid throughout, and the service pools only valid cycles for moments):
    "symmetric" and "4 kg left shank" (P.json on the session)."""
    demo = tmp_path / "demo.c3d"
    subprocess.run(
        [sys.executable, "-m", "app.cli", "demo", "--out", str(demo)], check=True, capture_output=True
    )
    login(page, live_server)
    subj = page.request.post(
        f"{live_server.url}/api/v1/subjects", data={"name": "DEMO", "mass_kg": 70.0, "height_m": 1.75}
    ).json()
    base = f"{live_server.url}/api/v1/subjects/{subj['id']}/sessions"
    sa = page.request.post(base, data={"label": "symmetric"}).json()
    sb = page.request.post(
        base,
        data={
            "label": "4 kg left shank",
            "params": {"added_masses": [{"segment": "left_shank", "mass_kg": 4.0, "position_fraction": 0.5}]},
        },
    ).json()
    _upload_into(page, live_server, sa["id"], demo)
    _upload_into(page, live_server, sb["id"], demo)

    page.goto(f"{live_server.url}/ui/compare?a={sa['id']}&b={sb['id']}")
    page.wait_for_selector("#plots[data-ready]")
    panels = _panels(page)
    assert len(panels) == 9
    for p in panels:
        names = [t["name"] for t in p["traces"] if t["n"] > 50]
        assert any(n.startswith("A symmetric") for n in names) and any(n.startswith("B 4 kg") for n in names)
        assert "B − A left" in names
    diff = [t for t in panels[3]["traces"] if t["name"] == "B − A left"][0]  # knee sagittal, left
    peak = max(abs(v) for v in diff["y"] if v is not None)
    print(f"compare: peak |B - A| left knee sagittal = {peak:.3f} N·m/kg")
    assert peak > 0.005  # the 4 kg on the left shank shows in the left knee moment
    shot(page, "compare-sessions")
    page.locator("#side").select_option("right")
    page.wait_for_function(
        "() => document.querySelector('#plots .panel').data.some(t => t.name === 'B − A right')"
    )


def test_whatif_variant_appears(page, live_server, uploaded):
    trial_id, _ = uploaded
    login(page, live_server)
    page.goto(f"{live_server.url}/ui/whatif?id={trial_id}")
    page.wait_for_selector("#plots[data-ready=original]")
    page.get_by_label("shank mass multiplier").fill("1.5")
    page.get_by_label("Segment inertia (off: point masses)").uncheck()
    t0 = time.monotonic()
    page.get_by_role("button", name="Show variant").click()
    page.wait_for_selector("#plots[data-ready=variant]", timeout=60000)
    elapsed = time.monotonic() - t0
    panels = _panels(page)
    for p in panels:
        variant = [t for t in p["traces"] if t["dash"] == "dash" and t["n"] > 50]
        assert {t["side"] for t in variant} == {"left", "right"}
    orig = [t for t in panels[0]["traces"] if t["name"].startswith("original left")][0]["y"]
    var = [t for t in panels[0]["traces"] if t["dash"] == "dash" and t["side"] == "left"][0]["y"]
    assert max(abs(a - b) for a, b in zip(orig, var, strict=True) if a is not None and b is not None) > 1e-3
    print(f"what-if variant shown {elapsed:.2f} s after the click")
    shot(page, "whatif-variant")
