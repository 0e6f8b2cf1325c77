"""The web mission console (`amc serve`): a viser server over one live `Session`.

What runs where (docs: /work/shared/ARCHITECTURE.md, "Threads in the web app"):

- the simulation runs in a process of its own (console/live/sim_process.py: `SessionProcess`, a
  stand-in with the Session's attributes; `amc bench-ui` showed the thread in this process starved
  of CPU, and only a process can be given a higher priority): its simulation thread
  (console/live/session.py) owns MuJoCo, the runner and the controllers, and a relay thread there
  sends every publication through a pipe; tests may pass an in-process `Session` instead;
- viser's thread pool runs the GUI callbacks of the panels: they validate the input and `submit` a
  typed command (console/live/commands.py), nothing else;
- the render thread (`ConsoleApp._render_loop`, ~40 Hz) reads the session's latest published
  snapshot, status, plots and settings and pushes them inside `server.atomic()`: scene poses
  (scene_view.py, batched), the panels' values (so every browser shows the same state) and the
  notifications.

`ConsoleApp` only wires the pieces: the scene (scene_view.py), the panels (status_panel.py in a
panel docked left, so the status and the plots stay in view beside the scene, with the timeline
(timeline_panel.py) between them; the tabs docked right: mission_tab.py, recording_panel.py and
targets_panel.py in the Mission tab;
control_tab.py, disturb_tab.py, view_tab.py) and what they share (context.py).

Every GUI handle is created on `server.gui` / `server.scene`, so all connected browsers share it.
The server binds 127.0.0.1 unless told otherwise, refuses a busy port instead of moving to the
next one, and neutralises viser's share-URL handler (no client can open a public tunnel).

`bench_ui` (also `amc bench-ui`) connects headless Chromium browsers for a while and reports the
real-time factor and the scene update rate the browsers received.
"""

from __future__ import annotations

import sys
import threading
import time
from pathlib import Path
from typing import Any

from amc.console.foreground import announce_and_serve
from amc.console.live.commands import CommandError, ReleaseControls
from amc.console.live.session import Session
from amc.console.live.sim_process import SessionProcess
from amc.console.live.targets import targets
from amc.console.live.views import Settings
from amc.console.mission.schema import Mission, load_mission
from amc.console.record.scene import BodyScene
from amc.console.web.context import PanelContext
from amc.console.web.control_tab import ControlTab
from amc.console.web.disturb_tab import DisturbTab
from amc.console.web.mission_tab import MissionTab
from amc.console.web.pilot_panel import PilotPanel
from amc.console.web.recording_panel import RecordingPanel
from amc.console.web.scene_view import OVERVIEW, SceneView
from amc.console.web.server import NO_AUTH_WARNING, is_loopback, make_server
from amc.console.web.status_panel import StatusPanel
from amc.console.web.targets_panel import TargetsPanel
from amc.console.web.timeline_panel import TimelinePanel
from amc.console.web.view_tab import ViewTab

__all__ = ["ConsoleApp", "serve", "RENDER_HZ"]

RENDER_HZ = 40.0
"""Rate of the render loop [Hz]."""
STATUS_WIDTH = 330
"""Width of the status and plots panel docked on the left [px]."""
CONTROLS_WIDTH = 330
"""Width of the controls panel docked on the right [px]."""


class ConsoleApp:
    """The panels, the scene and the render loop over one session.

    Args:
        server: a viser server (from `make_server`).
        session: the live session (its thread is started by `start`): a `Session` in this process
            (tests) or a `SessionProcess` running one in a child process (`serve`, bench-ui).
        workspace: the arm's workspace model (points, density) for the point cloud; default the
            cached `amc.console.mission.workspace.compute_workspace()`.
    """

    def __init__(self, server: Any, session: Session | SessionProcess, workspace: Any | None = None) -> None:
        self.server = server
        self.session = session
        if workspace is None:
            from amc.console.mission.workspace import compute_workspace

            workspace = compute_workspace()
        self.workspace = workspace
        session.workspace = workspace  # a recording's scene carries the workspace cloud
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self.ctx = PanelContext(server, session, on_revert=self._revert)
        """What the panels share (handles, notifications, the input guard)."""
        self.handles = self.ctx.handles
        """GUI handles by name (tests drive the app through these)."""
        self.messages = self.ctx.messages
        """Every notification sent: (level, title, text)."""
        self._shown_mission: Mission | None = None
        self._last_status = self._last_plot = self._last_camera = 0.0
        with server.atomic():
            self.server.initial_camera.position = OVERVIEW[0]
            self.server.initial_camera.look_at = OVERVIEW[1]
            self.view = SceneView(server, session, workspace)
            self.status_panel = StatusPanel(self.ctx)
            self.pilot_panel = PilotPanel(self.ctx)
            self.timeline_panel = TimelinePanel(self.ctx)
            self.mission_tab = MissionTab(self.ctx)
            self.recording_panel = RecordingPanel(self.ctx)
            self.targets_panel = TargetsPanel(self.ctx)
            self.control_tab = ControlTab(self.ctx)
            self.disturb_tab = DisturbTab(self.ctx)
            self.view_tab = ViewTab(self.ctx, self.view)
            self._build_gui(session.settings)
        self.sync(force=True)
        # a pilot whose browser goes releases the controls (a watcher that goes asks no more)
        server.on_client_disconnect(lambda client: session.submit(ReleaseControls(client.client_id, reason="left")))

    # -- lifecycle -------------------------------------------------------------------------------
    def start(self) -> None:
        """Start the simulation thread and the render loop."""
        self.session.start()
        if self._thread is None:
            self._thread = threading.Thread(target=self._render_loop, name="amc-render", daemon=True)
            self._thread.start()

    def stop(self) -> None:
        """Stop the render loop and the simulation thread (the server is left to the caller)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)
            self._thread = None
        self.session.stop()

    @property
    def alive(self) -> bool:
        """True while the render loop runs."""
        return self._thread is not None and self._thread.is_alive()

    # -- what tests and tools look at ------------------------------------------------------------
    @property
    def bodies(self) -> BodyScene:
        """The MuJoCo bodies in the scene."""
        return self.view.bodies

    @property
    def frames(self) -> int:
        """Scene frames pushed [-]."""
        return self.view.frames

    @property
    def mpc_fields(self) -> dict[str, Any]:
        """The MPC form's field handles by MPCConfig field name."""
        return self.control_tab.mpc_fields

    @property
    def target_handles(self) -> list[tuple[Any, Any]]:
        """(gizmo, field) of each target of the mission."""
        return self.targets_panel.handles

    @property
    def fan_handles(self) -> list[tuple[Any, Any]]:
        """(on, speed) handles of each fan of the mission."""
        return self.disturb_tab.fan_handles

    @property
    def last_download(self) -> tuple[str, bytes] | None:
        """The last file sent to a browser: (name, content)."""
        return self.recording_panel.last_download

    # -- GUI -------------------------------------------------------------------------------------
    def _build_gui(self, st: Settings) -> None:
        gui = self.server.gui
        # the layout: the status and the live plots in a panel docked left, the controls docked
        # right, the 3-D view between them (1280 px wide: about 600 px of scene)
        gui.main_panel.dock_right()
        gui.main_panel.set_width(CONTROLS_WIDTH)
        self.status_dock = gui.add_panel()
        """The docked panel holding the status and the live plots."""
        with self.status_dock.add_tab("Status and live plots"):
            self.status_panel.build_status()
            self.timeline_panel.build()
            self.status_panel.build_plots()
        self.status_dock.dock_left()
        self.status_dock.set_width(STATUS_WIDTH)
        self.pilot_panel.build()
        tabs = self.server.gui.add_tab_group()
        with tabs.add_tab("Mission"):
            self.mission_tab.build(st)
            self.recording_panel.build(st)
            self.targets_panel.build_form()
        with tabs.add_tab("Control"):
            self.control_tab.build(st)
        with tabs.add_tab("Disturb"):
            self.disturb_tab.build(st)
        with tabs.add_tab("View"):
            self.view_tab.build()

    def _revert(self) -> None:
        """After a rejected input: the forms too show the session's values at the next sync."""
        self.control_tab.forget()
        self.targets_panel.forget()

    # -- synchronisation -------------------------------------------------------------------------
    def sync(self, force: bool = False) -> None:
        """Bring the panels to the session's settings (every client sees the same values)."""
        st = self.session.settings
        if not force and st.version == self.ctx.shown_version:
            return
        with self._lock, self.server.atomic():
            self.ctx.shown_version = st.version
            if st.mission is not self._shown_mission:
                self._remake(self._shown_mission, st)
                self._shown_mission = st.mission
            self.pilot_panel.sync(st)
            self.mission_tab.sync(st)
            self.recording_panel.sync(st)
            self.control_tab.sync(st)
            self.targets_panel.sync(st)
            self.disturb_tab.sync(st)

    def _remake(self, old: Mission | None, st: Settings) -> None:
        """A new mission, or one edited: rebuild what depends on its shape (targets, fans, where
        the workspace cloud sits, the mission choices)."""
        m = st.mission
        new_name = old is None or m.name != old.name
        if new_name or len(targets(m)) != len(targets(old)) or m.reference.kind != old.reference.kind:
            self.targets_panel.build(st)
        if new_name or len(m.wind.fans) != len(old.wind.fans):
            self.disturb_tab.build_fans(st)
        if new_name or [(f.position, f.target) for f in m.wind.fans] != [(f.position, f.target) for f in old.wind.fans]:
            self.view.place_fans(m)
        if new_name or m.hover != old.hover or m.yaw != old.yaw:
            self.view.place_workspace()
        self.mission_tab.offer(m.name)

    def render_once(self) -> bool:
        """Push the latest snapshot to the scene (if new). Returns True if a frame was pushed."""
        return self.view.render(bool(self.handles["show_plan"].value))

    def flush_notices(self) -> None:
        """Send the session's notices to their clients."""
        q = self.session.notices
        while q:
            n = q.popleft()
            self.ctx.notify(n.level, n.title, n.text, n.client)
            if n.level == "error" and n.title == "Target refused":
                self.targets_panel.forget()   # a refused target: fields and gizmos back to the mission's
                self.ctx.invalidate()

    def tick_ui(self, now: float | None = None) -> None:
        """One pass of the render loop (tests call it directly)."""
        now = time.perf_counter() if now is None else now
        self.render_once()
        self.flush_notices()
        self.sync()
        if now - self._last_status >= 0.25:
            self._last_status = now
            self.status_panel.update_status()
            self.timeline_panel.update()
        if now - self._last_plot >= 0.5:
            self._last_plot = now
            self.status_panel.update_plots()
        if self.view_tab.camera_mode and now - self._last_camera >= 1.0 / 20.0:
            self._last_camera = now
            self.view.update_cameras(self.session.snapshot, self.view_tab.camera_mode)

    def _render_loop(self) -> None:
        period = 1.0 / RENDER_HZ
        nxt = time.perf_counter()
        while not self._stop.is_set():
            try:
                self.tick_ui()
            except Exception as exc:   # the render loop must not die either
                print(f"amc: render loop: {type(exc).__name__}: {exc}", file=sys.stderr)
            nxt += period
            delay = nxt - time.perf_counter()
            if delay < -period:
                nxt = time.perf_counter()
            else:
                self._stop.wait(max(0.0, delay))


# ------------------------------------------------------------------------------ entry points
STARTING_NOTICE = ("**Starting the console**: the workspace, then the simulation process. The first start "
                   "after an install also compiles the flight loops (about 20-40 s); the controls appear "
                   "here when it is ready.")
"""What a browser shows between the server's start and the console's (`serve`)."""


def serve(mission_name: str = "setpoint", host: str = "127.0.0.1", port: int = 8080, block: bool = True,
          out: Any = None, fly_from: str | Path | None = None, at: float = 0.0) -> tuple[Any, ConsoleApp]:
    """Start the console: load the mission, bind the server, start the threads, print the URL.
    With `fly_from` (a recording folder with snapshots), start paused at its moment `at` [s]
    instead (`Session.fly_from_recording`). With block=True, run until Ctrl-C. Raises
    MissionError or ConsoleError."""
    out = sys.stdout if out is None else out   # the stream of the call, not of the import
    from amc.console.mission.schema import resolve_mission
    from amc.console.mission.workspace import compute_workspace

    mission = load_mission(resolve_mission(mission_name))
    if not is_loopback(host):
        print(NO_AUTH_WARNING.format(url=f"http://{host}:{port}"), file=sys.stderr)
    server = make_server(host, port)
    # viser has printed its address: a browser opened now sees this until the console is built
    starting = server.gui.add_markdown(STARTING_NOTICE)
    try:
        ws = compute_workspace()
        session = SessionProcess(mission, safe_region=ws.region)
        if fly_from is not None:
            try:
                session.fly_from_recording(fly_from, at)
            except CommandError as exc:
                from amc.console.web.server import ConsoleError

                raise ConsoleError(f"fly from {str(fly_from)!r} at {at:g} s: {exc}") from exc
            mission = session.mission
        starting.remove()
        app = ConsoleApp(server, session, ws)
        app.start()
    except BaseException:
        if "session" in locals():
            session.stop()
        server.stop()
        raise
    shown = "127.0.0.1" if host in ("0.0.0.0", "") else host
    announce_and_serve(f"amc console: http://{shown}:{server.get_port()}  (mission {mission.name}; Ctrl-C to stop)",
                       out, block, app.stop, server.stop)
    return server, app
