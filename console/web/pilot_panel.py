"""Who holds the controls, above the tabs: the pilot's lock (console/live/pilot.py) with Take,
Release and Ask buttons. Every browser sees the same line; each browser's own buttons send its
client id, and the session decides."""

from __future__ import annotations

from amc.console.live.commands import AskForControls, ReleaseControls, TakeControls
from amc.console.live.views import Settings
from amc.console.web.context import PanelContext

__all__ = ["PilotPanel"]


class PilotPanel:
    """The controls' holder and the lock's buttons (handles: pilot, pilot_take, pilot_release, pilot_ask)."""

    def __init__(self, ctx: PanelContext) -> None:
        self.ctx = ctx

    def build(self) -> None:
        """Create the line and the buttons in the current GUI container."""
        gui, h, ctx = self.ctx.server.gui, self.ctx.handles, self.ctx
        s, cid = ctx.session, ctx.cid
        h["pilot"] = gui.add_markdown(self.text(s.settings))
        h["pilot_take"] = gui.add_button_group("Controls", ("Take", "Release", "Ask for them"))
        h["pilot_take"].on_click(ctx.guard(lambda ev: s.submit(
            {"Take": TakeControls, "Release": ReleaseControls, "Ask for them": AskForControls}[ev.target.value](cid(ev))),
            operates=False))

    @staticmethod
    def text(st: Settings) -> str:
        """The holder in words."""
        if st.pilot is None:
            return "**Controls free**: anyone may fly; **Take** them to fly alone (the others then watch)."
        asking = f"; client {', '.join(map(str, st.asking))} asked for them" if st.asking else ""
        return f"**Controls held by client {st.pilot}**{asking}: the others watch and may **Ask for them**."

    def sync(self, st: Settings) -> None:
        """Show the session's holder."""
        self.ctx.handles["pilot"].content = self.text(st)
