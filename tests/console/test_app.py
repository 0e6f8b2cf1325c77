"""The web console server-side, without a browser: a real viser server on a free loopback port,
driven through its GUI handles and the session's command queue."""

from __future__ import annotations

import asyncio
import io
import socket
import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest

import amc.console.web.app as app_mod
from amc.console.live.commands import Start, SwitchController
from amc.console.live.session import Session
from amc.console.live.targets import targets
from amc.console.mission.schema import load_mission, parse_mission, resolve_mission
from amc.console.web.app import ConsoleApp
from amc.console.web.server import ConsoleError, check_port_free, is_loopback, make_server
from tests.conftest import until


@pytest.fixture(scope="module")
def workspace():
    from amc.console.mission.workspace import compute_workspace

    return compute_workspace()


@pytest.fixture
def server():
    srv = make_server("127.0.0.1", 0)
    yield srv
    srv.stop()


def _app(server, workspace, name: str = "setpoint", *overrides: str) -> ConsoleApp:
    m = load_mission(resolve_mission(name), list(overrides))
    return ConsoleApp(server, Session(m, safe_region=workspace.region, paced=False), workspace)


def _fire(handle, **event) -> None:
    """Run a handle's callbacks as viser does for a client event."""
    ev = SimpleNamespace(client=None, client_id=None, target=handle, **event)
    for cb in list(handle._impl.update_cb):
        cb(ev)


def _drag(gizmo, phase: str, p) -> None:
    """Run a transform gizmo's callbacks as viser does for a client's drag."""
    ev = SimpleNamespace(client=None, client_id=None, phase=phase, target=SimpleNamespace(position=np.array(p)))
    for cb in list(gizmo._impl_aux.update_cb):
        cb(ev)


# ------------------------------------------------------------------------------ binding, share
def test_loopback_detection() -> None:
    assert is_loopback("127.0.0.1") and is_loopback("localhost") and is_loopback("::1")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.4") and not is_loopback("example.org")


def test_busy_port_is_an_error_not_a_silent_switch() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(ConsoleError, match=f"port {port} on 127.0.0.1 is already in use"):
            check_port_free("127.0.0.1", port)
        with pytest.raises(ConsoleError, match="already in use"):
            make_server("127.0.0.1", port)


def test_non_loopback_host_prints_the_no_authentication_warning(monkeypatch, capsys) -> None:
    def refuse(host, port):
        raise ConsoleError("stop here")

    monkeypatch.setattr(app_mod, "make_server", refuse)
    with pytest.raises(ConsoleError):
        app_mod.serve("setpoint", host="0.0.0.0", port=8080, block=False)
    assert "no authentication" in capsys.readouterr().err
    with pytest.raises(ConsoleError):
        app_mod.serve("setpoint", host="127.0.0.1", port=8080, block=False)
    assert "no authentication" not in capsys.readouterr().err


def test_share_url_requests_are_neutralised(server, monkeypatch) -> None:
    import viser._viser as viser_impl
    from viser import _messages

    created = []
    monkeypatch.setattr(viser_impl, "ViserTunnel", lambda *a, **k: created.append(a) or (_ for _ in ()).throw(
        AssertionError("a share tunnel was opened")))
    ws = server._websock_server
    fut = asyncio.run_coroutine_threadsafe(ws._handle_incoming_message(0, _messages.ShareUrlRequest()),
                                           server._event_loop)
    fut.result(timeout=5)
    time.sleep(0.2)        # viser would have dispatched the tunnel to its thread pool by now
    assert not created and server._share_tunnel is None
    assert server.request_share_url() is None and not created
    assert _messages.ShareUrlDisconnect not in ws._incoming_handlers


def test_serve_prints_the_url_and_runs(capsys) -> None:
    out = io.StringIO()
    srv, app = app_mod.serve("setpoint", host="127.0.0.1", port=0, block=False, out=out)
    try:
        assert f"http://127.0.0.1:{srv.get_port()}" in out.getvalue()
        app.session.submit(Start())
        # the simulation process builds its run and publishes through a pipe: wait for it, not a fixed time
        until(lambda: app.session.status.t > 0.2 and app.frames > 5, 60.0, "the flight to run and be drawn")
    finally:
        app.stop()
        srv.stop()


def test_a_browser_sees_the_console_starting_until_it_is_built(monkeypatch) -> None:
    """Between the server's start (viser prints its address then) and the console's GUI, which
    waits for the simulation process (on a fresh install: numba compiling the flight loops, tens of
    seconds), the page says what is happening instead of being blank; the notice is gone after."""
    from viser._gui_handles import GuiMarkdownHandle

    servers, seen = [], []

    def markdown(srv) -> list[str]:
        root = srv.gui._container_handle_from_uuid["root"]
        return [h.content for h in root._children.values() if isinstance(h, GuiMarkdownHandle)]

    def spy_server(host, port):
        servers.append(make_server(host, port))
        return servers[-1]

    real_process = app_mod.SessionProcess

    def spy_process(*args, **kwargs):
        seen.append(markdown(servers[-1]))
        return real_process(*args, **kwargs)

    monkeypatch.setattr(app_mod, "make_server", spy_server)
    monkeypatch.setattr(app_mod, "SessionProcess", spy_process)
    srv, app = app_mod.serve("setpoint", host="127.0.0.1", port=0, block=False, out=io.StringIO())
    try:
        assert seen == [[app_mod.STARTING_NOTICE]]
        assert app_mod.STARTING_NOTICE not in markdown(srv)
    finally:
        app.stop()
        srv.stop()


# ------------------------------------------------------------------------------ panels
def test_panels_reach_the_session(server, workspace) -> None:
    app = _app(server, workspace, "setpoint", 'controller.name="hold"', 'predictor.name="none"')
    s, h = app.session, app.handles
    _fire(h["start"])
    h["controller"].value = "mpc"
    s.advance(20)
    assert s.runner.controller_name == "mpc" and s.status.state == "running"
    app.mpc_fields["track_weight"].value = "2e6"
    app.mpc_fields["horizon"].value = 12
    app.mpc_fields["shortcut"].value = False
    s.advance(1)
    assert s.runner.controller.cfg.track_weight == 1e6      # typed, not applied yet
    _fire(h["mpc_apply"])
    s.advance(1)
    cfg = s.runner.controller.cfg
    assert (cfg.track_weight, cfg.horizon, cfg.shortcut) == (2e6, 12, False), (app.messages[-3:], list(s.notices)[-3:])
    h["speed"].value = 2.0
    s.advance(1)
    assert s.speed == 2.0
    _fire(h["pause"])
    s.advance(1)
    assert s.status.state == "paused"
    _fire(h["step"])
    k = s.runner.telemetry.k
    s.advance(0)
    assert s.runner.telemetry.k == k + 5


def test_invalid_input_is_rejected_with_a_message(server, workspace) -> None:
    app = _app(server, workspace, "setpoint", 'controller.name="mpc"')
    s = app.session
    for bad, expect in (("NaN", "must be a finite number"), ("abc", "must be a number"), ("inf", "finite"),
                        ("-5", "mpc.track_weight = -5.0: must be a finite number in")):
        app.mpc_fields["track_weight"].value = bad
        _fire(app.handles["mpc_apply"])
        assert app.messages[-1][0] == "error" and expect in app.messages[-1][2], (bad, app.messages[-1])
        assert "mpc.track_weight" in app.messages[-1][2]
        app.tick_ui()     # the field shows the session's value again
        assert app.mpc_fields["track_weight"].value == "1e+06"
    field = app.target_handles[0][1]
    field.value = (float("nan"), 0.0, 0.7)
    _fire(app.handles["targets_apply"])
    assert "target 1 [x]" in app.messages[-1][2] and "finite" in app.messages[-1][2]
    app.tick_ui()
    assert field.value == (0.35, 0.03, 0.74)
    s.advance(0)
    assert s.settings.mpc.track_weight == 1e6 and targets(s.mission) == [(0.35, 0.03, 0.74)]


def test_typed_targets_apply_on_submit(server, workspace) -> None:
    app = _app(server, workspace, "setpoint")
    field = app.target_handles[0][1]
    field.value = (0.36, 0.0, 0.75)
    app.session.advance(0)
    assert targets(app.session.mission) == [(0.35, 0.03, 0.74)]
    app.targets_panel.form.submit()                  # Enter in the form
    app.session.advance(0)
    app.tick_ui()
    assert targets(app.session.mission) == [(0.36, 0.0, 0.75)]
    np.testing.assert_allclose(app.target_handles[0][0].position, (0.36, 0.0, 0.75))


def test_uploaded_mission_errors_name_the_field(server, workspace) -> None:
    from viser._gui_handles import UploadedFile

    app = _app(server, workspace)
    up = app.handles["upload"]
    bad = b'name = "x"\nduration = 20.0\n[reference]\nkind = "setpoint"\nposition = [0.35, 0.03]\n'
    up._impl.value = UploadedFile("bad.toml", bad)
    _fire(up)
    assert "reference.position" in app.messages[-1][2] and "bad.toml" in app.messages[-1][2]
    assert "reference.position" in app.handles["mission_error"].content
    up._impl.value = UploadedFile("junk.toml", b"\xff\xfe not toml [[[")
    _fire(up)
    assert "junk.toml" in app.messages[-1][2]
    good = b'name = "mine"\nduration = 20.0\n[reference]\nkind = "setpoint"\nposition = [0.36, 0.0, 0.74]\n'
    up._impl.value = UploadedFile("mine.toml", good)
    _fire(up)
    app.session.advance(0)
    app.tick_ui()
    assert app.session.mission.name == "mine" and app.handles["mission"].value == "mine"
    assert app.handles["mission_error"].content == ""


def test_an_oversized_upload_is_refused_before_it_is_buffered(server, workspace) -> None:
    """A client declaring a 150 MB mission file: the transfer is dropped at its first message,
    the operator told why, and its parts never buffered."""
    import asyncio

    from viser import _messages

    app = _app(server, workspace)
    up = app.handles["upload"]
    start = _messages.FileTransferStartUpload(source_component_uuid=up._impl.uuid, transfer_uuid="big",
                                              filename="huge.toml", mime_type="text/plain", part_count=150,
                                              size_bytes=150 * 2**20)
    asyncio.run(server._websock_server._handle_incoming_message(0, start))
    assert "big" not in server.gui._current_file_upload_states
    assert "huge.toml" in app.handles["mission_error"].content and "at most 1 MB" in app.messages[-1][2]
    # in the words of every other refusal (a malformed upload's too: "Upload refused: ...")
    assert app.handles["mission_error"].content.startswith("**Upload refused:**") and app.messages[-1][1] == \
        "Upload refused"
    assert app.mission_tab.upload_guard.refused == 1


def test_gizmo_drag_moves_the_target_and_clamps_outside(server, workspace) -> None:
    app = _app(server, workspace)
    s = app.session
    gizmo, field = app.target_handles[0]

    def drag(phase, p):
        _drag(gizmo, phase, p)

    drag("start", (0.35, 0.03, 0.74))
    drag("update", (0.36, 0.02, 0.75))
    s.advance(0)
    assert targets(s.mission) == [(0.36, 0.02, 0.75)]
    drag("update", (2.0, 0.02, 0.75))
    drag("end", (2.0, 0.02, 0.75))
    s.advance(0)
    app.tick_ui()
    (p,) = targets(s.mission)
    assert p[0] < 0.6 and app.messages[-1][0] == "warning"
    np.testing.assert_allclose(gizmo.position, p, atol=1e-6)     # snapped to the accepted point
    np.testing.assert_allclose(field.value, p, atol=1e-6)


def test_every_client_sees_the_same_settings(server, workspace) -> None:
    app = _app(server, workspace, "wind")
    s = app.session
    s.submit(SwitchController("baseline1"))       # e.g. another browser's change
    s.advance(0)
    app.tick_ui()
    assert app.handles["controller"].value == "baseline1"
    on, speed = app.fan_handles[0]
    speed.value = 2.5
    s.advance(0)
    assert s.runner.lab.wind.fans[0].speed == 2.5
    app.handles["gain_t"].value = 1.3
    s.advance(0)
    assert s.runner.lab.autopilot.trans_scale == 1.3
    assert app.handles["realism"].options == ("ideal", "paper") and app.handles["realism"].value == "ideal"
    app.handles["realism"].value = "paper"       # the Disturb tab's Lab realism: resets as edited
    s.advance(0)
    app.tick_ui()
    assert s.runner.lab.realism is not None and s.runner.telemetry.k == 0 and s.runner.lab.wind.fans[0].speed == 2.5
    assert app.handles["realism"].value == "paper"
    _fire(app.handles["save"])
    name, data = app.last_download
    saved = parse_mission(data.decode())
    assert name == "wind.toml" and saved.controller.name == "baseline1" and saved.wind.fans[0].speed == 2.5
    assert saved.lab.realism == "paper"


def test_scene_has_the_bodies_and_updates_in_batches(server, workspace) -> None:
    app = _app(server, workspace, "wind")
    names = app.bodies.node_names
    for body in ("uav", "link1", "link4", "finger_left", "fan_0"):
        assert any(f"/{body}" in n for n in names), (body, names)
    assert any(len(g.bodies) == 2 for g in app.bodies.groups)      # the two identical fans share a handle
    s = app.session
    s.submit(Start())
    s.advance(10)
    assert app.render_once()
    assert not app.render_once()                  # no new snapshot: nothing pushed
    s.advance(10)
    before = app.bodies.updates
    app.render_once()
    assert 5 <= app.bodies.updates - before <= len(app.bodies.groups)
    # a mission with one fan: one fan in the Disturb tab and one in the scene (the lab's other fan
    # body, in the same batched handle, drawn at scale 0), none for a mission without fans
    import dataclasses

    m = s.mission
    one = dataclasses.replace(m, wind=dataclasses.replace(m.wind, fans=m.wind.fans[1:]))
    fan_group = next(g for g in app.bodies.groups if len(g.bodies) == 2)
    assert app.view.place_fans(one) == 1
    for h in fan_group.handles:
        assert h.visible and h.batched_scales.tolist() == [1.0, 0.0]
        np.testing.assert_allclose(h.batched_positions[0], one.wind.fans[0].position, atol=1e-6)
    assert app.view.place_fans(m) == 2 and all(h.batched_scales.tolist() == [1.0, 1.0] for h in fan_group.handles)
    app2 = _app(server, workspace, "setpoint")
    fan_group = next(g for g in app2.bodies.groups if len(g.bodies) == 2)
    assert app2.view.place_fans() == 0 and not any(h.visible for h in fan_group.handles)


def test_a_watchers_layer_switch_is_refused_and_the_pilots_applies(server, workspace) -> None:
    """The scene's layers are one scene for every browser: while client 3 holds the controls, client
    7's untick of the forecast goes back, with a message, and the scene still shows it; the pilot's applies."""
    app = _app(server, workspace)
    h, view = app.ctx.handles["show_forecast"], app.view
    app.session.pilot.take(3)

    def toggle(client: int, value: bool) -> None:
        app.ctx.set(h, value)                             # what the client's browser did (no callback yet)
        ev = SimpleNamespace(client=None, client_id=client, target=h)
        for cb in list(h._impl.update_cb):
            cb(ev)

    toggle(7, False)
    assert h.value is True and view.h_forecast.visible and view.h_forecast_axes.visible
    assert app.ctx.messages[-1][1] == "View layers are the pilot's" and "client 3 holds the controls" in \
        app.ctx.messages[-1][2]
    toggle(3, False)
    assert h.value is False and not view.h_forecast.visible and not view.h_forecast_axes.visible


def test_concurrent_users_cannot_crash_the_simulation(server, workspace) -> None:
    app = _app(server, workspace, "ellipse", 'controller.name="mpc"')
    s = app.session
    s.paced = True
    app.start()
    s.submit(Start())
    rng = np.random.default_rng(0)
    values = [0.3, 0.35, float("nan"), 1e9, -3.0, 0.0]

    def user(seed: int) -> None:
        r = np.random.default_rng(seed)
        for _ in range(150):
            p = np.array([0.33, 0.0, 0.73]) + r.normal(0, 0.05, 3)
            if r.random() < 0.1:
                p[r.integers(3)] = values[r.integers(len(values))]
            try:
                gizmo = app.target_handles[0][0]
            except IndexError:    # rebuilt by a reset at this very moment
                continue
            _drag(gizmo, "update", p)
            if r.random() < 0.05:
                app.mpc_fields["u_max"].value = str(values[r.integers(len(values))])
                _fire(app.handles["mpc_apply"])
            if r.random() < 0.02:
                _fire(app.handles["reset"])
                _fire(app.handles["start"])
            time.sleep(0.002)

    try:
        threads = [threading.Thread(target=user, args=(i,)) for i in range(3)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        # the simulation thread may still be applying the last commands it took from the queue
        # (a reset rebuilds the runner: tens of ms, more on a loaded machine)
        deadline = time.time() + 20.0
        while not (s.status.state == "running" and s.status.t > 0.05) and time.time() < deadline:
            time.sleep(0.05)
        t0 = s.status.t
        time.sleep(0.4)
        assert s.status.t > t0 and s.status.state == "running"
        assert s.alive and app.alive
    finally:
        app.stop()
    del rng


def test_record_toggle_and_download_give_a_complete_session(server, workspace, tmp_path, monkeypatch) -> None:
    import io
    import zipfile

    monkeypatch.setenv("AMC_RECORDINGS_DIR", str(tmp_path / "recordings"))
    app = _app(server, workspace, "setpoint", 'predictor.name="none"')
    s = app.session
    assert s.recordings_root == tmp_path / "recordings"
    _fire(app.handles["download"])
    assert "nothing recorded yet" in app.messages[-1][2]
    app.handles["record"].value = True
    _fire(app.handles["record"])
    s.submit(Start())
    s.advance(600)
    assert s.settings.recording
    _fire(app.handles["download"])
    assert "untick Record session first" in app.messages[-1][2]
    app.handles["record"].value = False
    _fire(app.handles["record"])
    s.advance(1)
    s.recording.join(30)
    assert not s.settings.recording and s.last_recording is not None
    _fire(app.handles["download"])
    name, data = app.last_download
    assert name.endswith(".zip")
    files = set(zipfile.ZipFile(io.BytesIO(data)).namelist())
    assert {"mission.toml", "metrics.json", "telemetry.mcap", "scene.viser"} <= {f.split("/")[-1] for f in files}
    s.stop()
