"""Browser tests: the real app (uvicorn in a thread, temp SQLite, embedded worker) driven by
Debian's chromium through Playwright. Screenshots go to test-output/web/."""

from __future__ import annotations

import os
import socket
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SHARED_C3D = ROOT.parent / "shared" / "data" / "c3d"
SCREENSHOTS = ROOT / "test-output" / "web"
CHROMIUM = os.environ.get("GAITID_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--use-gl=swiftshader",
    "--enable-unsafe-swiftshader",
]
EMAIL, PASSWORD, LAB = "clinician@example.org", "correct horse battery staple", "Gait lab A"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class LiveServer:
    url: str
    email: str
    password: str
    data_dir: Path


def serve(app, port: int) -> tuple[object, threading.Thread]:  # type: ignore[no-untyped-def]
    import uvicorn

    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    t0 = time.monotonic()
    while not server.started:
        if not thread.is_alive() or time.monotonic() - t0 > 30:
            raise RuntimeError("uvicorn did not start")
        time.sleep(0.05)
    return server, thread


@pytest.fixture(scope="session")
def live_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    from app.auth import service as auth_service
    from app.db import make_engine, make_sessionmaker
    from app.main import create_app
    from app.migrate import upgrade
    from app.settings import Settings

    data_dir = tmp_path_factory.mktemp("gaitid-web")
    url = f"sqlite:///{data_dir / 'gaitid.sqlite3'}"
    upgrade(url)
    engine = make_engine(url)
    with make_sessionmaker(engine)() as db:
        auth_service.create_user(db, email=EMAIL, lab_name=LAB, password=PASSWORD)
        db.commit()
    engine.dispose()
    settings = Settings(data_dir=data_dir, database_url=url, workers=1)
    port = free_port()
    server, thread = serve(create_app(settings), port)
    yield LiveServer(f"http://127.0.0.1:{port}", EMAIL, PASSWORD, data_dir)
    server.should_exit = True  # type: ignore[attr-defined]
    thread.join(timeout=30)


@pytest.fixture(scope="session")
def browser() -> Iterator[object]:
    if not Path(CHROMIUM).exists():
        pytest.fail(f"chromium not found at {CHROMIUM}: `apt-get install -y chromium` or set GAITID_CHROMIUM")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
        yield b
        b.close()


class ConsoleLog(list):
    """Console messages and page errors of one page (CSP violations arrive here)."""

    def text(self) -> str:
        return "\n".join(self)


@pytest.fixture
def page(browser):  # type: ignore[no-untyped-def]
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    pg = context.new_page()
    log = ConsoleLog()
    pg.on("console", lambda m: log.append(f"{m.type}: {m.text}"))
    pg.on("pageerror", lambda e: log.append(f"pageerror: {e}"))
    pg.console_log = log
    pg.set_default_timeout(20000)
    yield pg
    context.close()


def login(pg, server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    pg.goto(f"{server.url}/ui/login")
    pg.get_by_label("Email").fill(server.email)
    pg.get_by_label("Password").fill(server.password)
    pg.get_by_role("button", name="Sign in").click()
    pg.wait_for_url(f"{server.url}/ui/")


def shot(pg, name: str) -> Path:  # type: ignore[no-untyped-def]
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    path = SCREENSHOTS / f"{name}.png"
    pg.screenshot(path=str(path), full_page=True)
    return path
