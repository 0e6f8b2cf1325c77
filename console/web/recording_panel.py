"""The Mission tab's files: save the mission as it is now (edits included), record the session,
download the last recording. The downloads go to the browser that asked."""

from __future__ import annotations

from typing import Any

from amc.console.live.commands import CommandError, SetRecording
from amc.console.live.views import Settings
from amc.console.mission.schema import mission_to_toml
from amc.console.web.context import PanelContext

__all__ = ["RecordingPanel"]


class RecordingPanel:
    """Save, Record and Download (handles: save, record, download)."""

    def __init__(self, ctx: PanelContext) -> None:
        self.ctx = ctx
        self.last_download: tuple[str, bytes] | None = None
        """The last file sent to a browser: (name, content)."""

    def build(self, st: Settings) -> None:
        """Create the controls in the current GUI container."""
        gui, h, ctx = self.ctx.server.gui, self.ctx.handles, self.ctx
        h["save"] = gui.add_button("Save mission (TOML)", hint="the current mission with your edits, as a download")
        h["record"] = gui.add_checkbox("Record session", initial_value=st.recording,
                                       hint="write telemetry.mcap, scene.viser, mission.toml and metrics.json to a "
                                            "timestamped folder under the server's recordings folder")
        h["download"] = gui.add_button("Download recording (zip)", hint="the last finished recording")
        h["save"].on_click(ctx.guard(self._save, operates=False))
        h["record"].on_update(ctx.guard(lambda ev: ctx.session.submit(SetRecording(bool(h["record"].value),
                                                                                   ctx.cid(ev)))))
        h["download"].on_click(ctx.guard(self._download, operates=False))

    def _send(self, ev: Any, name: str, data: bytes) -> None:
        if ev.client is not None:
            ev.client.send_file_download(name, data, save_immediately=True)
        self.last_download = (name, data)

    def _save(self, ev: Any) -> None:
        m = self.ctx.session.settings.mission
        self._send(ev, f"{m.name}.toml", mission_to_toml(m).encode())

    def _download(self, ev: Any) -> None:
        s = self.ctx.session
        rec = s.last_recording
        if s.settings.recording:
            raise CommandError("download", "recording", "untick Record session first: the files are still open")
        if rec is None:
            raise CommandError("download", "none", "nothing recorded yet: tick Record session, fly, then untick it")
        self._send(ev, rec.zip_name, rec.zip_bytes())

    def sync(self, st: Settings) -> None:
        """Show whether the session records."""
        self.ctx.set(self.ctx.handles["record"], bool(st.recording))
