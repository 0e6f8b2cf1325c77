"""The View tab: each browser's own camera (overview, following the UAV, close on the
end-effector) and what the scene shows (the workspace cloud, the UAV forecast, the end-effector
traces). These change only the scene, never the session. The scene is one for every browser, so
while a pilot holds the controls (console/live/pilot.py) only the pilot switches its layers."""

from __future__ import annotations

from typing import Any, Callable

from amc.console.web.context import PanelContext
from amc.console.web.scene_view import COLORMAP_ANCHORS, OVERVIEW, SceneView

__all__ = ["ViewTab"]


class ViewTab:
    """Cameras and scene layers (handles: cam_overview, cam_follow, cam_ee, show_workspace,
    show_forecast, show_trace).

    Args:
        ctx: the panels' shared state.
        view: the scene whose layers the switches show and hide.
    """

    def __init__(self, ctx: PanelContext, view: SceneView) -> None:
        self.ctx = ctx
        self.view = view
        self.camera_mode: dict[int, str] = {}
        """Clients whose camera follows something: client id -> "follow" or "ee"."""
        self._shown: dict[str, bool] = {}
        """What each layer switch shows in the scene now (a refused toggle goes back to it)."""

    def build(self) -> None:
        """Create the tab's controls in the current GUI container."""
        gui, h, guard = self.ctx.server.gui, self.ctx.handles, self.ctx.guard
        gui.add_markdown("Camera (for your browser only):")
        h["cam_overview"] = gui.add_button("Overview")
        h["cam_follow"] = gui.add_button("Follow the UAV")
        h["cam_ee"] = gui.add_button("Close-up on the end-effector")
        h["show_workspace"] = gui.add_checkbox("Reachable workspace (density, at nominal hover)", initial_value=False)
        stops = ", ".join(f"rgb{c}" for c in COLORMAP_ANCHORS)
        h["workspace_legend"] = gui.add_html(
            "<div style='font-size:0.8em;margin:2px 0 6px 0'>Workspace cloud colours: how many arm poses reach "
            "a point<div style='display:flex;align-items:center;gap:6px'><span>few</span>"
            f"<span style='flex:1;height:10px;border-radius:3px;background:linear-gradient(90deg,{stops})'></span>"
            "<span>many</span></div></div>")
        h["show_forecast"] = gui.add_checkbox("Predicted UAV trajectory", initial_value=True)
        h["show_trace"] = gui.add_checkbox("End-effector trace (blue actual, red desired)", initial_value=True)
        gui.add_markdown("Orange: forecast UAV positions and axes over the horizon; green: the MPC's planned "
                         "end-effector path; magenta: the reference transformed into the arm-base frame (eq. 10); "
                         "blue arrows: fans' wind (grey: off).")
        h["cam_overview"].on_click(guard(self._camera("overview"), operates=False))
        h["cam_follow"].on_click(guard(self._camera("follow"), operates=False))
        h["cam_ee"].on_click(guard(self._camera("ee"), operates=False))
        for key, apply in (("show_workspace", self._show_workspace), ("show_forecast", self._show_forecast),
                           ("show_trace", self._show_trace)):
            self._shown[key] = bool(h[key].value)
            h[key].on_update(guard(self._layer(key, apply), operates=False))

    def _camera(self, mode: str) -> Callable[[Any], None]:
        def cb(ev: Any) -> None:
            c = ev.client
            if c is None:
                return
            if mode == "overview":
                self.camera_mode.pop(c.client_id, None)
                with c.atomic():
                    c.camera.look_at = OVERVIEW[1]
                    c.camera.position = OVERVIEW[0]
            else:
                self.camera_mode[c.client_id] = mode
        return cb

    def _layer(self, key: str, apply: Callable[[Any], None]) -> Callable[[Any], None]:
        """A layer switch's callback: the scene's layers are one scene for every browser, so while a
        pilot holds the controls only the pilot switches them; a watcher's switch goes back to what
        the scene shows, with a message saying why."""
        def cb(ev: Any) -> None:
            h = self.ctx.handles[key]
            client = self.ctx.cid(ev)
            lock = self.ctx.session.pilot
            if not lock.allowed(client):
                self.ctx.set(h, self._shown[key])
                self.ctx.session.log(client, f"refused: the view layer '{h.label}' (the pilot chooses the layers)")
                self.ctx.notify("warning", "View layers are the pilot's",
                                f"'{h.label}' is shown the same in every browser, and {lock.who()} holds the controls: "
                                "ask for them to change it (your camera is your own)", getattr(ev, "client", None))
                return
            self._shown[key] = bool(h.value)
            apply(ev)
        return cb

    def _show_workspace(self, ev: Any) -> None:
        self.view.h_workspace.visible = bool(self.ctx.handles["show_workspace"].value)

    def _show_forecast(self, ev: Any) -> None:
        v = bool(self.ctx.handles["show_forecast"].value)
        self.view.h_forecast.visible = v
        self.view.h_forecast_axes.visible = v

    def _show_trace(self, ev: Any) -> None:
        v = bool(self.ctx.handles["show_trace"].value)
        self.view.h_trace_act.visible = v
        self.view.h_trace_des.visible = v
