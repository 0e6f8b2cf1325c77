"""The Mission tab's flight controls: choose or upload a mission, Start / Pause / Step / Reset,
and the speed factor. Every callback validates and enqueues a command (STYLE item 8)."""

from __future__ import annotations

from typing import Any

from amc.console.live.commands import (
    SPEED_RANGE,
    CommandError,
    LoadMission,
    Pause,
    Reset,
    ResumeArm,
    SetSpeed,
    Start,
    Step,
)
from amc.console.live.views import Settings
from amc.console.mission.schema import MissionError, load_mission, parse_mission, shipped_missions
from amc.console.web.context import PanelContext, operator_text
from amc.console.web.upload_guard import UploadGuard

__all__ = ["MissionTab", "MAX_UPLOAD_BYTES"]

MAX_UPLOAD_BYTES = 1_000_000
"""Largest mission file a browser may upload [bytes]."""


class MissionTab:
    """The mission choice, the upload and the run buttons (handles: mission, mission_desc, upload,
    mission_error, start, pause, step, reset, speed)."""

    def __init__(self, ctx: PanelContext) -> None:
        self.ctx = ctx
        self.upload_guard = UploadGuard(ctx.server, MAX_UPLOAD_BYTES, self._refused)
        """Drops a too-large upload before viser buffers it (viser keeps every part until the last)."""

    def _refused(self, client_id: int, name: str, size: int) -> None:
        """An upload dropped by the guard (on viser's event loop: only quick GUI updates here)."""
        text = f"toml = {name!r}: is {size / 1e6:.1f} MB; a mission file may be at most {MAX_UPLOAD_BYTES / 1e6:g} MB"
        handle = self.ctx.handles.get("mission_error")
        if handle is not None:
            handle.content = f"**Upload refused:** {text}"
        self.ctx.notify("error", "Upload refused", text, client_id)

    def build(self, st: Settings) -> None:
        """Create the controls in the current GUI container."""
        gui, h = self.ctx.server.gui, self.ctx.handles
        names = list(shipped_missions())
        if st.mission.name not in names:
            names.append(st.mission.name)
        h["mission"] = gui.add_dropdown("Mission", names, initial_value=st.mission.name,
                                        hint="a shipped mission; choosing one loads it (paused at t = 0)")
        h["mission_desc"] = gui.add_markdown(st.mission.description)
        h["upload"] = gui.add_upload_button("Upload mission TOML", icon=None, mime_type=".toml,text/plain,application/toml")
        h["mission_error"] = gui.add_markdown("")
        h["start"] = gui.add_button("Start", color="green")
        h["pause"] = gui.add_button("Pause")
        h["step"] = gui.add_button("Step 10 ms", hint="5 control ticks, then paused")
        h["reset"] = gui.add_button("Reset as edited", color="red",
                                    hint="back to t = 0, paused, keeping your edits (targets, controller, weights, "
                                         "disturbances)")
        h["reset_file"] = gui.add_button("Reset as the mission file", color="red",
                                         hint="back to t = 0, paused, with the mission as its file gives it (every "
                                              "edit dropped)")
        h["resume_arm"] = gui.add_button("Resume arm", color="yellow", visible=False,
                                         hint="the supervisor took the arm into its hold: give it back to the "
                                              "controller (change the setting that caused the trip first)")
        h["speed"] = gui.add_slider("Speed", min=SPEED_RANGE[0], max=SPEED_RANGE[1], step=0.05,
                                    initial_value=st.speed, hint="simulated seconds per wall second")
        self._connect()

    def _connect(self) -> None:
        ctx, h, s = self.ctx, self.ctx.handles, self.ctx.session
        guard, cid = ctx.guard, ctx.cid
        h["mission"].on_update(guard(self._choose))
        h["upload"].on_upload(guard(self._upload))
        h["start"].on_click(guard(lambda ev: s.submit(Start(cid(ev)))))
        h["pause"].on_click(guard(lambda ev: s.submit(Pause(cid(ev)))))
        h["step"].on_click(guard(lambda ev: s.submit(Step(5, cid(ev)))))
        h["reset"].on_click(guard(lambda ev: s.submit(Reset(cid(ev)))))
        h["reset_file"].on_click(guard(lambda ev: s.submit(Reset(cid(ev), as_file=True))))
        h["resume_arm"].on_click(guard(lambda ev: s.submit(ResumeArm(cid(ev)))))
        h["speed"].on_update(guard(lambda ev: s.submit(SetSpeed(h["speed"].value, cid(ev)))))

    def _choose(self, ev: Any) -> None:
        """A shipped mission picked in the dropdown."""
        name = self.ctx.handles["mission"].value
        if name == self.ctx.session.settings.mission.name:
            return
        shipped = shipped_missions()
        if name not in shipped:
            raise CommandError("mission", name, f"must be one of {', '.join(shipped)}")
        self.ctx.session.submit(LoadMission(load_mission(shipped[name]), self.ctx.cid(ev)))

    def _upload(self, ev: Any) -> None:
        """A mission file uploaded: parsed and validated here, its errors shown under the button."""
        h = self.ctx.handles
        f = h["upload"].value
        try:
            if len(f.content) > MAX_UPLOAD_BYTES:
                raise MissionError("toml", f.name, f"is larger than {MAX_UPLOAD_BYTES / 1e6:g} MB")
            try:
                text = f.content.decode("utf-8")
            except UnicodeDecodeError as exc:
                raise MissionError("toml", f.name, f"is not UTF-8 text ({exc.reason})") from None
            mission = parse_mission(text, source=f.name)
        except MissionError as exc:
            h["mission_error"].content = f"**Upload refused:** {operator_text(exc)}"
            raise
        h["mission_error"].content = ""
        self.ctx.session.submit(LoadMission(mission, self.ctx.cid(ev)))

    def offer(self, name: str) -> None:
        """Add mission `name` (an uploaded one) to the dropdown's choices."""
        h = self.ctx.handles
        if name not in h["mission"].options:
            h["mission"].options = list(h["mission"].options) + [name]

    def sync(self, st: Settings) -> None:
        """Show the session's mission and speed."""
        h = self.ctx.handles
        self.ctx.set(h["mission"], st.mission.name)
        h["mission_desc"].content = st.mission.description
        self.ctx.set(h["speed"], float(st.speed))
