"""The peg-in-hole objects in a real headless Chromium: a hole typed in the Targets form moves the
hollow cylinder the browser draws, and an unreachable one is refused with a message."""

from __future__ import annotations

import os
import time
from typing import Any, Callable, Iterator

import numpy as np
import pytest

from tests.e2e.conftest import click, open_console, until

pytestmark = pytest.mark.slow

HOLE_NODE = "/mujoco/hole/opaque"


@pytest.fixture(scope="module")
def peg_console(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    """A running console on a free loopback port, mission 'peg-in-hole', paused at t = 0."""
    from amc.console.live.session import Session
    from amc.console.mission.schema import load_mission, resolve_mission
    from amc.console.mission.workspace import compute_workspace
    from amc.console.web.app import ConsoleApp
    from amc.console.web.server import make_server

    with pytest.MonkeyPatch.context() as mp:
        if "AMC_CACHE_DIR" not in os.environ:
            mp.setenv("AMC_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "amc-cache"))
        ws = compute_workspace()
        server = make_server("127.0.0.1", 0)
        app = ConsoleApp(server, Session(load_mission(resolve_mission("peg-in-hole")), safe_region=ws.region), ws)
        app.start()
        app.url = f"http://127.0.0.1:{server.get_port()}"
        try:
            yield app
        finally:
            app.stop()
            server.stop()


def _until(cond: Callable[[], Any], timeout: float = 10.0, what: str = "condition") -> Any:
    """`until` with this module's patience."""
    return until(cond, timeout, what)

def _drawn(page: Any, node: str) -> np.ndarray:
    """The first batched position of a mesh node as the browser has it [m], shape (3,)."""
    p = page.evaluate(f"() => Array.from(window.__viserSceneTree.getState()['{node}'].message.props"
                      ".batched_positions.slice(0, 3))")
    return np.asarray(p, float)


def _vector_inputs(page: Any, label: str) -> Any:
    """The x, y, z inputs of the vector row labelled `label`."""
    return page.locator(f"xpath=//label[normalize-space(.)='{label}']"
                        "/ancestor::div[contains(@class, 'mantine-Flex-root')][1]//input")


def test_a_typed_hole_moves_the_drawn_cylinder_and_an_unreachable_one_is_refused(browser: Any, peg_console) -> None:
    page = open_console(browser, peg_console.url)
    try:
        page.wait_for_function(f"Object.keys(window.__viserSceneTree.getState()).includes('{HOLE_NODE}')",
                               timeout=30_000)
        session = peg_console.session
        hole = np.asarray(session.mission.reference.hole, float)
        np.testing.assert_allclose(_drawn(page, HOLE_NODE), hole, atol=1e-6)
        click(page.get_by_role("tab", name="Mission"))
        inputs = _vector_inputs(page, "hole (rim centre) x, y, z [m]")
        assert inputs.count() == 3
        new_y = round(float(hole[1]) - 0.02, 3)
        inputs.nth(1).fill(f"{new_y}")
        click(page.get_by_role("button", name="Apply targets"))
        _until(lambda: abs(session.mission.reference.hole[1] - new_y) < 1e-9, what="the mission's hole to move")
        _until(lambda: abs(_drawn(page, HOLE_NODE)[1] - new_y) < 1e-5, what="the browser to draw the cylinder there")
        assert abs(session.runner.lab.data.site("hole_rim").xpos[1] - new_y) < 1e-9
        # out of the arm's reach: refused, told, nothing moves
        inputs.nth(0).fill(f"{float(hole[0]) + 0.3:.3f}")
        click(page.get_by_role("button", name="Apply targets"))
        page.get_by_text("outside the arm's safe workspace").first.wait_for(state="visible", timeout=10_000)
        assert session.mission.reference.hole[0] == pytest.approx(hole[0])
        time.sleep(0.3)
        assert abs(_drawn(page, HOLE_NODE)[0] - hole[0]) < 1e-5
        _until(lambda: abs(float(inputs.nth(0).input_value()) - hole[0]) < 1e-6, what="the field to show the hole again")
    finally:
        page.close()
