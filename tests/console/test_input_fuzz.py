"""Property tests of every way a mission document enters: the shipped missions mutated (bytes cut,
inserted, numbers replaced by values at and beyond every range, wrong types), through the CLI's
path (load the file, build the runner) and the console's upload (parse, queue, load on the
simulation thread). Each must give a mission that flies or one message naming the field, never
a traceback."""

from __future__ import annotations

import re

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from amc.console.mission.schema import MissionError, load_mission, shipped_missions
from amc.control.predict.esn import ModelFileError
from amc.control.validate import ControlConfigError

SHIPPED = {name: path.read_bytes() for name, path in sorted(shipped_missions().items())}
NUMBER = re.compile(rb"(?<![\w.])-?\d+(\.\d+)?(e-?\d+)?(?![\w.])")
REFUSALS = (MissionError, ControlConfigError, ModelFileError)

values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(lambda v: repr(v).encode()),
    st.integers(-2**70, 2**70).map(lambda v: str(v).encode()),
    st.sampled_from([b"nan", b"-inf", b"inf", b"0", b"-0.0", b"1e308", b"-1e-320", b"true", b'"7"', b"[]",
                     b"{}", b"[1, 2]", b"0x10", b"1_000"]),
)


@st.composite
def documents(draw) -> bytes:
    """A shipped mission with numbers replaced and/or bytes cut and inserted."""
    name = draw(st.sampled_from(sorted(SHIPPED)))
    data = SHIPPED[name]
    spots = list(NUMBER.finditer(data))
    for _ in range(draw(st.integers(0, 3))):
        if not spots:
            break
        m = spots[draw(st.integers(0, len(spots) - 1))]
        data = data[: m.start()] + draw(values) + data[m.end():]
        spots = list(NUMBER.finditer(data))
    buf = bytearray(data)
    for _ in range(draw(st.integers(0, 2))):
        at = draw(st.integers(0, len(buf)))
        junk = st.one_of(st.text(max_size=10).map(str.encode), st.binary(max_size=10))
        buf[at: at + draw(st.integers(0, 30))] = draw(junk)
    return bytes(buf)


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(doc=documents())
def test_the_cli_path_flies_or_refuses_with_one_message(tmp_path_factory, doc) -> None:
    from amc.console.run.runner import Runner

    path = tmp_path_factory.mktemp("fuzz") / "m.toml"
    path.write_bytes(doc)
    try:
        runner = Runner(load_mission(path))
    except REFUSALS as exc:
        assert str(exc) and exc.field
        return
    for _ in range(3):
        runner.tick()


@pytest.fixture(scope="module")
def console():
    from amc.console.live.session import Session
    from amc.console.mission.schema import resolve_mission
    from amc.console.mission.workspace import compute_workspace
    from amc.console.web.app import ConsoleApp
    from amc.console.web.server import make_server

    ws = compute_workspace()
    srv = make_server("127.0.0.1", 0)
    app = ConsoleApp(srv, Session(load_mission(resolve_mission("setpoint")), safe_region=ws.region, paced=False), ws)
    yield app
    srv.stop()


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(doc=documents())
def test_the_console_upload_loads_or_refuses_with_one_message(console, doc) -> None:
    from types import SimpleNamespace

    from viser._gui_handles import UploadedFile

    app = console
    up = app.handles["upload"]
    up._impl.value = UploadedFile("fuzz.toml", doc)
    before = len(app.messages)
    for cb in list(up._impl.update_cb):
        cb(SimpleNamespace(client=None, client_id=None, target=up))
    app.session.advance(0)           # the simulation thread loads what was queued
    app.tick_ui()
    new = app.messages[before:]
    assert not [m for m in new if m[1] == "Console error"], new
    assert app.session.status.state != "error", app.session.status.reason
    for level, title, text in new:
        if level == "error":
            assert "=" in text, text          # names the field: "field = value: ..."
