"""`amc replay`: the loopback server (viser's client page and the session's scene.viser), the
scene rebuilt from telemetry.mcap after a crash, and a real headless Chromium playing the
recording until the robot's nodes are in the scene tree and moving.

Without Chromium (or the playwright package) the browser test is skipped with the reason,
unless CI=true, where a missing browser is a failure."""

from __future__ import annotations

import json
import os
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any, Iterator

import pytest

from amc.console.record.recorder import SessionRecorder
from amc.console.record.replay import ReplayServer, SceneFrames, client_build, ensure_scene, write_scene
from amc.console.run.runner import Runner
from tests.conftest import chromium
from tests.conftest import mission as shipped

UAV_NODE = "/mujoco/uav/opaque"


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 2 s recorded setpoint flight (MPC), scene and snapshots included."""
    from amc.console.mission.workspace import compute_workspace

    with pytest.MonkeyPatch.context() as mp:
        if "AMC_CACHE_DIR" not in os.environ:
            mp.setenv("AMC_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "amc-cache"))
        ws = compute_workspace()
        r = Runner(shipped("setpoint", "duration=2", "metrics.start=0.5"), safe_region=ws.region)
        rec = SessionRecorder(workspace=ws, snapshots=True)      # one snapshot: t = 0
        folder = tmp_path_factory.mktemp("replay") / "setpoint"
        assert rec.start(folder, r)
        r.run()
        rec.stop()
        assert rec.error is None, rec.error
    return folder


def _get(url: str) -> tuple[int, bytes]:
    try:
        with urllib.request.urlopen(url, timeout=10) as resp:
            return resp.status, resp.read()
    except urllib.error.HTTPError as exc:
        return exc.code, b""


def test_the_server_serves_the_client_and_the_scene_on_loopback(session: Path) -> None:
    srv = ReplayServer(session / "scene.viser").start()
    try:
        assert srv.host == "127.0.0.1" and srv.url == f"http://127.0.0.1:{srv.port}/?playbackPath=/scene.viser"
        status, page = _get(f"http://127.0.0.1:{srv.port}/")
        assert status == 200 and page == client_build().read_bytes()
        status, scene = _get(f"http://127.0.0.1:{srv.port}/scene.viser")
        assert status == 200 and scene == (session / "scene.viser").read_bytes()
        assert _get(f"http://127.0.0.1:{srv.port}/../metrics.json")[0] == 404
        assert _get(f"http://127.0.0.1:{srv.port}/fly?t=1")[0] == 404       # a scene file alone: no snapshots
    finally:
        srv.stop()
    # the session folder, which carries a snapshot: the pages carry "Fly from here", which refuses
    # a moment before the first snapshot by name (the browser test flies from one)
    srv = ReplayServer(session / "scene.viser", session=session).start()
    try:
        assert srv.fly is not None
        for path in ("/", "/at"):
            assert b"amc-fly-button" in _get(f"http://127.0.0.1:{srv.port}{path}")[1]
        status, body = _get(f"http://127.0.0.1:{srv.port}/fly?t=-1")
        assert status == 200 and json.loads(body) == {
            "error": "t = -1.00 s is before the recording's first snapshot (0.00 s)"}
        assert "is not a time" in json.loads(_get(f"http://127.0.0.1:{srv.port}/fly?t=x")[1])["error"]
    finally:
        srv.stop()


def test_a_missing_scene_is_rebuilt_from_the_telemetry(session: Path, tmp_path: Path) -> None:
    crashed = tmp_path / "crashed"
    crashed.mkdir()
    for name in ("telemetry.mcap", "mission.toml"):
        (crashed / name).write_bytes((session / name).read_bytes())
    scene = ensure_scene(crashed)
    size, orig = scene.stat().st_size, (session / "scene.viser").stat().st_size
    assert scene == crashed / "scene.viser" and 0.5 * orig < size < 1.5 * orig


def test_a_static_body_moved_during_the_recording_is_moved_in_the_scene(tmp_path: Path,
                                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    """The operator moved the hole mid-session: the replay re-poses it in that frame (and only then)."""
    import mujoco
    import numpy as np

    from amc.assets import asset_path
    from amc.console.record.scene import BodyScene

    model = mujoco.MjModel.from_xml_path(str(asset_path("lab_peg.xml")))
    data = mujoco.MjData(model)
    hole = model.body("hole").id
    frames = SceneFrames([model.body(i).name for i in range(model.nbody)])
    for k in range(6):
        if k == 3:
            model.body_pos[hole, 1] -= 0.02
        mujoco.mj_kinematics(model, data)
        frames.t.append(k / 30.0)
        frames.xpos.append(data.xpos.copy())
        frames.xquat.append(data.xquat.copy())
        frames.ee.append(np.zeros(3))
        frames.ee_ref.append(np.zeros(3))
        frames.forecast.append(np.zeros((15, 3)))
        frames.plan.append(np.zeros((0, 3)))
    moved_to = frames.xpos[-1][hole].copy()
    calls: list[int] = []
    poses: list[np.ndarray] = []
    original = BodyScene.refresh_static

    def spy(self: BodyScene, m: Any, xpos: np.ndarray, xquat: np.ndarray, tol: float = 1e-6) -> int:
        n = original(self, m, xpos, xquat, tol)
        calls.append(n)
        gr = next(g for g in self.groups if hole in g.bodies)
        poses.append(np.asarray(gr.handles[0].batched_positions)[gr.bodies.index(hole)].copy())
        return n

    monkeypatch.setattr(BodyScene, "refresh_static", spy)
    model.body_pos[hole, 1] += 0.02   # the replay's model is the mission's, as loaded
    write_scene(tmp_path / "scene.viser", model, frames)
    assert calls == [1]
    np.testing.assert_allclose(poses[0], moved_to, atol=1e-6)


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    with chromium() as b:
        yield b


def test_chromium_plays_the_recording_with_the_robot_moving(session: Path, browser: Any) -> None:
    """The player plays the recording; its "Fly from here" asks for a live console at the moment shown."""
    srv = ReplayServer(session / "scene.viser", session=session).start()
    page = browser.new_page(viewport={"width": 800, "height": 600})
    try:
        page.goto(srv.url)
        page.wait_for_function(
            f"window.__viserSceneTree && window.__viserSceneTree.getState()['{UAV_NODE}']", timeout=60_000)
        nodes = set(page.evaluate("Object.keys(window.__viserSceneTree.getState())"))
        for name in (UAV_NODE, "/workspace", "/trajectories/reference", "/ee/actual", "/ee/desired", "/uav_forecast",
                     "/mpc/plan"):
            assert name in nodes, name
        assert sum(1 for n in nodes if n.startswith("/mujoco/")) >= 5
        # the player applies the recorded pose updates over time: the UAV's batched positions change
        # (waited for in the page itself: the player loops, so a second read may see the start again)
        read = (f"(() => {{ const n = window.__viserSceneTree.getState()['{UAV_NODE}'];"
                " return Array.from(n.message.props.batched_positions); })()")
        first = page.evaluate(read)
        page.wait_for_function(
            f"(first) => {{ const n = window.__viserSceneTree.getState()['{UAV_NODE}'];"
            " const p = Array.from(n.message.props.batched_positions);"
            " return p.some((v, i) => Math.abs(v - first[i]) > 1e-6); }", arg=first, timeout=30_000)
        # "Fly from here" asks the server for a console at the player's moment (the console itself,
        # `amc serve --fly-from`, is Session.fly_from_recording: tests/console/test_history.py); the
        # page at 1.25 s, paused there (?at=), as an operator would stop at a moment
        asked: list[float] = []
        srv.fly.start = lambda t: (asked.append(t), {"url": srv.url, "t": t})[1]
        page.goto(f"http://127.0.0.1:{srv.port}/at?playbackPath=/scene.viser&at=1.25")
        page.wait_for_function("window.__amcReplayAt === 1.25", polling=200, timeout=60_000)
        page.evaluate("window.__opened = []; window.open = (u) => { window.__opened.push(u); return null; }")
        page.dispatch_event("#amc-fly-button", "click")   # (a click waits for the WebGL page to settle)
        page.wait_for_function("!!document.getElementById('amc-fly-link')", polling=200, timeout=30_000)
        link = page.query_selector("#amc-fly-link")
        assert "t = 1.25 s (press Start there)" in link.inner_text() and link.get_attribute("href") == srv.url
        assert asked == [pytest.approx(1.25, abs=0.01)]
        assert srv.url in page.evaluate("window.__opened")          # and opened in a new tab
    finally:
        page.close()
        srv.stop()


def test_the_lab_fans_a_mission_has_not_are_left_out_of_its_recorded_scenes(session: Path, tmp_path: Path,
                                                                            monkeypatch: pytest.MonkeyPatch) -> None:
    """setpoint has no fans: neither the replay's scene nor Foxglove's draws the lab's two fan
    bodies; a one-fan mission's second fan body is drawn at scale 0."""
    import contextlib
    import io

    import mujoco
    import numpy as np
    import viser

    from amc.assets import LAB_XML
    from amc.console.record import replay
    from amc.console.record.foxglove import FoxgloveScene
    from amc.console.record.scene import BodyScene, idle_fan_bodies

    model = mujoco.MjModel.from_xml_path(str(LAB_XML))
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    fans = [model.body(n).id for n in ("fan_0", "fan_1")]
    assert idle_fan_bodies(model, 0) == tuple(fans) and idle_fan_bodies(model, 1) == (fans[1],)
    assert idle_fan_bodies(model, 2) == ()
    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        for n_fans, scales in ((1, [1.0, 0.0]), (0, None)):
            bodies = BodyScene(server.scene, model, data.xpos, data.xquat, root=f"/f{n_fans}",
                               hidden=idle_fan_bodies(model, n_fans))
            (group,) = [g for g in bodies.groups if set(g.bodies) == set(fans)]
            for h in group.handles:
                assert h.visible == (scales is not None)
                if scales is not None:
                    assert np.asarray(h.batched_scales).tolist() == scales
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()
    names = [model.body(b).name for b in range(model.nbody)]
    drawn = {e["id"] for e in FoxgloveScene(model, names, hidden=idle_fan_bodies(model, 0)).scene(0.0, None)["entities"]}
    assert not drawn & {"body/fan_0", "body/fan_1"} and "body/uav" in drawn
    assert {"body/fan_0", "body/fan_1"} <= {e["id"] for e in FoxgloveScene(model, names).scene(0.0, None)["entities"]}
    hidden: list[tuple[int, ...]] = []
    monkeypatch.setattr(replay, "write_scene", lambda *a: hidden.append(a[-1]) or tmp_path / "scene.viser")
    crashed = tmp_path / "crashed"
    crashed.mkdir()
    for name in ("telemetry.mcap", "mission.toml"):
        (crashed / name).write_bytes((session / name).read_bytes())
    replay.ensure_scene(crashed)
    assert hidden == [tuple(fans)]
