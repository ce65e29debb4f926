"""Browser-side pieces checked against the server: the C3D parameter reader (form pre-fill) agrees
with the core's reader on every shared file; every control has a label; tablet width fits."""

from __future__ import annotations

import base64

import pytest
from playwright.sync_api import TimeoutError as PlaywrightTimeout

from app.results.handlers import SUBJECT_FIELDS
from tests.web.conftest import SHARED_C3D, login, shot

FILES = sorted(SHARED_C3D.glob("*.c3d"))
FIELDS = SUBJECT_FIELDS

PARSE_JS = """async (b64) => {
  const { parseC3DParameters, anthropometrics } = await import('/static/js/c3dparams.js');
  const bytes = Uint8Array.from(atob(b64), (c) => c.charCodeAt(0));
  return anthropometrics(parseC3DParameters(bytes.buffer));
}"""


UNLABELLED_JS = """() => [...document.querySelectorAll('input:not([type=hidden]), select, textarea, button')]
  .filter((e) => !e.hidden && !(e.labels && e.labels.length) && !e.getAttribute('aria-label')
                 && !(e.textContent || '').trim())
  .map((e) => e.outerHTML.slice(0, 80))"""


def _parameter_section(data: bytes) -> bytes:
    start = (data[0] - 1) * 512
    return data[: start + 512 * max(1, data[start + 2])]


def test_c3d_reader_in_the_browser_matches_the_core(page, live_server):
    from core.io.c3d import read_c3d

    assert len(FILES) >= 9
    page.goto(f"{live_server.url}/ui/login")
    checked = 0
    for path in FILES:
        data = path.read_bytes()
        js = page.evaluate(PARSE_JS, base64.b64encode(_parameter_section(data)).decode())
        subject = read_c3d(data).subject
        core = {f: getattr(subject, f) for f in FIELDS if getattr(subject, f) is not None}
        assert set(js) == set(core), path.name
        for f, v in core.items():
            assert js[f] == pytest.approx(v, rel=1e-6, abs=1e-6), (path.name, f)
        checked += len(core)
    assert checked >= 10  # PiGKad (x2), GaitCalib, ... carry anthropometrics: real values compared


@pytest.mark.parametrize("name", ["", "upload", "compare"])
def test_every_control_is_labelled(page, live_server, name):
    login(page, live_server)
    page.goto(f"{live_server.url}/ui/{name}")
    page.wait_for_load_state("networkidle")
    unlabelled = page.evaluate(UNLABELLED_JS)
    assert unlabelled == []


def test_tablet_width_and_keyboard(page, live_server):
    page.set_viewport_size({"width": 768, "height": 1024})
    login(page, live_server)
    page.goto(f"{live_server.url}/ui/upload")
    page.wait_for_load_state("networkidle")
    assert page.evaluate("() => document.documentElement.scrollWidth") <= 768
    # the drop zone is reachable by keyboard (Tab order) and opens the file chooser with Enter
    page.wait_for_function("() => document.querySelector('header.top nav') !== null")
    drop = page.locator("#drop")
    assert drop.get_attribute("tabindex") == "0" and drop.get_attribute("role") == "button"
    chooser = None
    for _ in range(2):  # headless Chromium under load has dropped the first synthetic key press (CI)
        try:
            with page.expect_file_chooser(timeout=8000) as fc:
                drop.press("Enter")
            chooser = fc.value
            break
        except PlaywrightTimeout:
            continue
    assert chooser is not None, "Enter on the drop zone opened no file chooser"
    assert chooser.is_multiple()
    shot(page, "upload-768")
