"""`amc bench-ui`: the console under load, measured with headless Chromium browsers watching a
flight (Debian's Chromium through Playwright's Python package: nothing downloaded)."""

from __future__ import annotations

import sys
import time
from dataclasses import replace
from typing import Any

from amc.console.live.commands import Start
from amc.console.live.session import Session
from amc.console.mission.schema import load_mission
from amc.console.web.app import ConsoleApp
from amc.console.web.server import make_server

__all__ = ["CHROMIUM", "CHROMIUM_ARGS", "PAGE_LOAD_TIMEOUT_S", "bench_ui"]

PAGE_LOAD_TIMEOUT_S = 180.0
"""How long a page may take to show the robot [s]: software-GL pages loading one after another
beside the others' rendering took over 60 s on this project's 2-core AVX2 machines."""

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--no-first-run", "--use-gl=swiftshader", "--enable-unsafe-swiftshader"]
"""Headless Chromium flags (no network, software GL)."""

_COUNT_UPDATES_JS = """(name) => {
  window.__amcUpdates = 0; window.__amcFrames = 0; let last = null;
  const frame = () => { window.__amcFrames++;
    const t = window.__viserSceneTree; if (t) { const n = t.getState()[name];
      const p = n && n.message && n.message.props ? n.message.props.batched_positions : undefined;
      if (p !== undefined && p !== last) { if (last !== null) window.__amcUpdates++; last = p; } }
    requestAnimationFrame(frame); };
  requestAnimationFrame(frame);
}"""
"""Counts, in the page, rendered frames and the frames in which the UAV's pose had changed (viser
applies scene messages once per rendered frame)."""


def bench_ui(mission_name: str = "setpoint", clients: int = 3, seconds: float = 60.0, controller: str = "mpc",
             out: Any = None, browser: Any = None, predictor: str | None = "esn-rls") -> dict[str, Any]:
    """Fly a mission in the console with `clients` headless Chromium browsers connected for
    `seconds` of wall time. Returns (and prints) the real-time factor, missed ticks, the scene
    frames the server pushed, and per browser the websocket messages received, the frames
    rendered and the UAV pose updates applied per second. `browser`: a Playwright browser to
    open the pages in (default: launch /usr/bin/chromium headless)."""
    out = sys.stdout if out is None else out   # the stream of the call, not of the import
    if browser is None:
        from playwright.sync_api import sync_playwright

        with sync_playwright() as pw:
            b = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
            try:
                return bench_ui(mission_name, clients, seconds, controller, out, b, predictor)
            finally:
                b.close()
    from amc.console.mission.workspace import compute_workspace

    mission = _flight(mission_name, controller, predictor, seconds)
    server = make_server("127.0.0.1", 0)
    ws = compute_workspace()
    session = Session(mission, safe_region=ws.region)
    app = ConsoleApp(server, session, ws)
    app.start()
    url = f"http://127.0.0.1:{server.get_port()}"
    uav_node = next(n for n in app.bodies.node_names if "/uav" in n)
    result: dict[str, Any] = {}
    try:
        pages, received = _open_pages(browser, url, uav_node, clients)
        result = _measure(app, pages, received, seconds)
        for page in pages:
            page.close()
    finally:
        app.stop()
        server.stop()
    print(_summary(result), file=out)
    return result


def _flight(mission_name: str, controller: str, predictor: str | None, seconds: float) -> Any:
    """The mission flown with `controller` and `predictor`, long enough to outlive the measurement."""
    from amc.console.mission.schema import resolve_mission

    overrides = [f'controller.name="{controller}"'] if controller else []
    if predictor:
        overrides.append(f'predictor.name="{predictor}"')
    mission = load_mission(resolve_mission(mission_name), overrides)
    # long enough that the flight outlives the measurement: the page probes around it wait on
    # renderer main threads, which a loaded machine can hold for tens of seconds
    return replace(mission, duration=max(mission.duration, seconds + 600.0))


def _open_pages(browser: Any, url: str, uav_node: str, clients: int) -> tuple[list[Any], list[dict[str, int]]]:
    """`clients` pages on the console, each once the UAV is in its scene and counting its updates;
    with, per page, a counter of the websocket messages it received."""
    pages, received = [], []
    for i in range(clients):
        page = browser.new_page(viewport={"width": 1280, "height": 800})   # the size the layout is made for
        counter = {"n": 0}
        received.append(counter)

        def on_ws(sock: Any, counter: dict = counter) -> None:
            sock.on("framereceived", lambda _payload: counter.__setitem__("n", counter["n"] + 1))

        page.on("websocket", on_ws)
        page.goto(url)
        page.wait_for_function(f"window.__viserSceneTree && window.__viserSceneTree.getState()['{uav_node}']",
                               timeout=1000.0 * PAGE_LOAD_TIMEOUT_S)
        pages.append(page)
    for page in pages:
        page.evaluate(_COUNT_UPDATES_JS, uav_node)
    return pages, received


def _measure(app: ConsoleApp, pages: list[Any], received: list[dict[str, int]], seconds: float) -> dict[str, Any]:
    """Start the flight and measure `seconds` of wall time of it, server side and in the pages."""
    session = app.session
    session.submit(Start())
    time.sleep(0.5)
    probe = "[window.__amcUpdates, window.__amcFrames, performance.now()]"
    p0 = [page.evaluate(probe) for page in pages]     # page-side counts use the page's clock
    t0, s0, f0, m0 = time.perf_counter(), session.runner.lab.t, app.frames, session.missed_ticks
    r0 = [c["n"] for c in received]
    deadline = t0 + seconds
    while time.perf_counter() < deadline:      # keep Playwright's event loop serving the pages
        pages[0].wait_for_timeout(max(1.0, min(500.0, 1000.0 * (deadline - time.perf_counter()))))
    t1, s1, f1, m1 = time.perf_counter(), session.runner.lab.t, app.frames, session.missed_ticks
    st = session.status      # the state at the end of the window, not after the probes below
    r1 = [c["n"] for c in received]
    p1 = [page.evaluate(probe) for page in pages]
    wall = t1 - t0
    page_s = [(b[2] - a[2]) / 1000.0 for a, b in zip(p0, p1)]
    return {
        "clients": len(pages), "wall_s": wall, "sim_s": s1 - s0, "realtime_factor": (s1 - s0) / wall,
        "missed_ticks": m1 - m0, "server_frames_per_s": (f1 - f0) / wall,
        "ws_messages_per_s": [(b - a) / wall for a, b in zip(r0, r1)],
        "pose_updates_applied_per_s": [(b[0] - a[0]) / w for a, b, w in zip(p0, p1, page_s)],
        "rendered_fps": [(b[1] - a[1]) / w for a, b, w in zip(p0, p1, page_s)],
        "controller": st.controller, "predictor": st.predictor, "state": st.state,
    }


def _summary(result: dict[str, Any]) -> str:
    """The one-line report of a bench-ui result."""
    return (f"bench-ui: {result['clients']} browser(s), {result['wall_s']:.1f} s wall, {result['sim_s']:.1f} s sim "
            f"({result['controller']} + {result['predictor']}): real-time factor {result['realtime_factor']:.3f}, "
            f"missed ticks {result['missed_ticks']}; scene frames pushed {result['server_frames_per_s']:.1f}/s; "
            f"per browser: websocket messages received "
            f"{', '.join(f'{v:.1f}' for v in result['ws_messages_per_s'])}/s, "
            f"rendered {', '.join(f'{v:.1f}' for v in result['rendered_fps'])} fps, UAV pose updates applied "
            f"{', '.join(f'{v:.1f}' for v in result['pose_updates_applied_per_s'])}/s")
