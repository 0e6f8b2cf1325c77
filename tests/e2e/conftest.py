"""Real-browser fixtures: headless Debian Chromium driven by Playwright's Python package (no
`playwright install`: the system browser is used), a console server on a free loopback port.

Without Chromium (or the playwright package) the browser tests are skipped with the reason,
unless CI=true, where a missing browser is a failure.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Iterator

import pytest

from console.app import CHROMIUM, CHROMIUM_ARGS

VIEWPORT = {"width": 800, "height": 600}


def _unavailable(reason: str) -> None:
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(f"{reason} (CI=true: browser tests must run)")
    pytest.skip(f"{reason}; install it (apt-get install chromium; pip install playwright) or set CI=true to fail")


@pytest.fixture(scope="session")
def playwright_api() -> Iterator[Any]:
    if not Path(CHROMIUM).exists():
        _unavailable(f"Chromium not found at {CHROMIUM}")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _unavailable("the playwright Python package is not installed")
    with sync_playwright() as pw:
        yield pw


@pytest.fixture(scope="session")
def browser(playwright_api: Any) -> Iterator[Any]:
    b = playwright_api.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
    yield b
    b.close()


@pytest.fixture(scope="module")
def console(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    """A running console (server, app) on a free loopback port, mission 'setpoint'."""
    from console.analysis import compute_workspace
    from console.app import ConsoleApp, make_server
    from console.mission import load_mission, resolve_mission
    from console.session import Session

    with pytest.MonkeyPatch.context() as mp:
        if "AMC_CACHE_DIR" not in os.environ:
            mp.setenv("AMC_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "amc-cache"))
        ws = compute_workspace()
        server = make_server("127.0.0.1", 0)
        session = Session(load_mission(resolve_mission("setpoint")), safe_region=ws.region)
        app = ConsoleApp(server, session, ws)
        app.start()
        app.url = f"http://127.0.0.1:{server.get_port()}"
        try:
            yield app
        finally:
            app.stop()
            server.stop()


def click(locator: Any) -> None:
    """Click without Playwright's wait for "scheduled navigations": the console is one page and
    never navigates, and that wait needs a round trip to a renderer whose main thread software
    WebGL can keep busy for tens of seconds on a loaded 2-core machine (CI timed out there once
    with the click itself done). Each test then waits for the click's effect, not for the page."""
    locator.click(no_wait_after=True)


def open_console(browser: Any, url: str) -> Any:
    """A new page on the console, returned once the robot is in its scene tree."""
    page = browser.new_page(viewport=VIEWPORT)
    page.goto(url)
    page.wait_for_function(
        "window.__viserSceneTree && Object.keys(window.__viserSceneTree.getState()).includes('/mujoco/uav/opaque')",
        timeout=60_000)
    return page


@pytest.fixture(scope="module")
def page(browser: Any, console: Any) -> Iterator[Any]:
    p = open_console(browser, console.url)
    yield p
    p.close()
