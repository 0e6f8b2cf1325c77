"""Uploads are dropped before viser buffers them past the limit (a real viser server on a free
loopback port; the client's websocket messages fed to its dispatcher as a socket would)."""

from __future__ import annotations

import asyncio

import pytest
from viser import _messages

from amc.console.web.server import make_server
from amc.console.web.upload_guard import UploadGuard

LIMIT = 1000


@pytest.fixture
def setup():
    srv = make_server("127.0.0.1", 0)
    button = srv.gui.add_upload_button("Upload")
    got, refused = [], []
    button.on_upload(lambda ev: got.append(button.value.content))
    guard = UploadGuard(srv, LIMIT, lambda cid, name, size: refused.append((name, size)))
    yield srv, button, guard, got, refused
    srv.stop()


def _send(srv, *messages) -> None:
    ws = srv._websock_server
    for m in messages:
        asyncio.run(ws._handle_incoming_message(7, m))


def _start(button, tid: str, size: int, parts: int) -> _messages.FileTransferStartUpload:
    return _messages.FileTransferStartUpload(source_component_uuid=button._impl.uuid, transfer_uuid=tid,
                                             filename="m.toml", mime_type="text/plain", part_count=parts,
                                             size_bytes=size)


def _part(button, tid: str, i: int, content: bytes) -> _messages.FileTransferPart:
    return _messages.FileTransferPart(source_component_uuid=button._impl.uuid, transfer_uuid=tid, part_index=i,
                                      content=content)


def test_a_small_upload_arrives_whole(setup):
    srv, button, guard, got, refused = setup
    _send(srv, _start(button, "a", 10, 2), _part(button, "a", 0, b"hello"), _part(button, "a", 1, b"world"))
    assert button.value.content == b"helloworld"          # the callbacks need a connected client
    assert not refused and guard.refused == 0


def test_an_upload_declared_too_large_is_dropped_before_its_parts(setup):
    srv, button, guard, got, refused = setup
    _send(srv, _start(button, "b", 150 * 2**20, 3))
    assert "b" not in srv.gui._current_file_upload_states
    _send(srv, _part(button, "b", 0, b"x" * 5000))       # ignored by viser: no state
    assert refused == [("m.toml", 150 * 2**20)] and guard.refused == 1
    assert "b" not in srv.gui._current_file_upload_states


def test_a_client_that_sends_more_than_it_declared_is_cut_off_at_the_first_excess_part(setup):
    srv, button, guard, got, refused = setup
    _send(srv, _start(button, "c", 100, 3), _part(button, "c", 0, b"y" * 4000))
    assert "c" not in srv.gui._current_file_upload_states and refused == [("m.toml", 4000)]
    _send(srv, _part(button, "c", 1, b"y" * 4000), _part(button, "c", 2, b"y" * 4000))
    assert button.value.content == b"" and guard.refused == 1      # never set


def test_the_limit_is_checked():
    srv = make_server("127.0.0.1", 0)
    try:
        with pytest.raises(ValueError, match="upload limit"):
            UploadGuard(srv, 0)
    finally:
        srv.stop()
