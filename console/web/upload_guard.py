"""Refuse browser uploads before they are buffered past a size limit.

viser keeps every part of an upload in memory until the last one arrives and only then calls the
app, so an app-side size check comes after the memory is spent: a script client could send
150 MB parts to an upload button meant for a mission file. `UploadGuard` listens to the same
websocket messages, after viser's own handlers, and drops a transfer (viser then ignores its
remaining parts) as soon as its declared size, its part count or the bytes it actually sent pass
the limit. At most one websocket message beyond the limit is ever held: viser's own cap on a
message is 50 MB. A client that disconnects mid-upload is purged by viser itself (1.1.1).

This reads viser's in-flight upload table (`GuiApi._current_file_upload_states`), which is not
public API; `tests/console/test_upload_guard.py` fails if a viser release changes it.
"""

from __future__ import annotations

from typing import Any, Callable

import viser
from viser import _messages

__all__ = ["UploadGuard"]


class UploadGuard:
    """Drops uploads over `limit_bytes` on `server`; calls `on_refused(client_id, filename,
    size_bytes)` once per refused transfer (size_bytes: what the client declared or sent)."""

    def __init__(self, server: viser.ViserServer, limit_bytes: int,
                 on_refused: Callable[[int, str, int], None] | None = None) -> None:
        if limit_bytes < 1:
            raise ValueError(f"upload limit = {limit_bytes}: must be at least 1 byte")
        self.limit = int(limit_bytes)
        self.on_refused = on_refused
        self.refused = 0
        """Transfers dropped so far."""
        self._states: dict[str, Any] = server.gui._current_file_upload_states
        ws = server._websock_server
        ws.register_handler(_messages.FileTransferStartUpload, self._on_start)
        ws.register_handler(_messages.FileTransferPart, self._on_part)

    def _refuse(self, client_id: int, transfer_uuid: str, size: int) -> None:
        state = self._states.pop(transfer_uuid, None)
        if state is None:
            return
        self.refused += 1
        if self.on_refused is not None:
            self.on_refused(client_id, str(state.get("filename", "?")), int(size))

    def _on_start(self, client_id: int, message: _messages.FileTransferStartUpload) -> None:
        if message.size_bytes > self.limit or message.part_count > self.limit:
            self._refuse(client_id, message.transfer_uuid, message.size_bytes)

    def _on_part(self, client_id: int, message: _messages.FileTransferPart) -> None:
        state = self._states.get(message.transfer_uuid)
        if state is None:
            return
        sent = int(state.get("transferred_bytes", 0))
        if sent > self.limit or sent > int(state.get("total_bytes", 0)):
            self._refuse(client_id, message.transfer_uuid, sent)
