"""The web mission console (`amc serve`): a viser server over one live `Session`.

What runs where (docs: /work/shared/ARCHITECTURE.md, "Threads in the web app"):

- the simulation thread (console/live/session.py) owns MuJoCo, the runner and the controllers;
- viser's thread pool runs the GUI callbacks below: they validate the input and `submit` a typed
  command (console/live/commands.py), nothing else;
- the render thread (`ConsoleApp._render_loop`, ~40 Hz) reads the session's latest published
  snapshot, status, plots and settings and pushes them inside `server.atomic()`: scene poses
  (console/record/scene.py, batched), the panels' values (so every browser shows the same state) and
  the notifications.

Every GUI handle is created on `server.gui` / `server.scene`, so all connected browsers share it.
The server binds 127.0.0.1 unless told otherwise, refuses a busy port instead of moving to the
next one, and neutralises viser's share-URL handler (no client can open a public tunnel).

`bench_ui` (also `amc bench-ui`) connects headless Chromium browsers for a while and reports the
real-time factor and the scene update rate the browsers received.
"""

from __future__ import annotations

import ast
import errno
import inspect
import ipaddress
import math
import socket
import sys
import textwrap
import threading
import time
import types
import typing
from dataclasses import fields, replace
from typing import Any, Callable

import numpy as np

from amc.console.live.commands import (
    SPEED_RANGE,
    CommandError,
    LoadMission,
    Pause,
    Reset,
    SetFan,
    SetGainScale,
    SetPredictorFlag,
    SetRecording,
    SetRotorNoise,
    SetSensorNoise,
    SetSpeed,
    SetTarget,
    Start,
    Step,
    SwitchController,
    SwitchPredictor,
    UpdateMPC,
    finite,
)
from amc.console.live.session import Session, Settings, targets
from amc.console.mission.schema import MissionError, load_mission, mission_to_toml, parse_mission, shipped_missions
from amc.console.record.scene import BodyScene, model_structure
from amc.console.registry import CONTROLLERS, PREDICTORS
from amc.control.frames import arm_base_pose, euler_to_mat, mat_to_quat
from amc.control.mpc.controller import MPCConfig
from amc.control.mpc.qp import BACKENDS
from amc.control.validate import ControlConfigError

__all__ = ["ConsoleApp", "ConsoleError", "make_server", "serve", "bench_ui", "is_loopback", "check_port_free",
           "RENDER_HZ", "NO_AUTH_WARNING"]

RENDER_HZ = 40.0
"""Rate of the render loop [Hz]."""
OVERVIEW = ((1.25, -1.15, 1.3), (0.2, 0.0, 0.85))
"""Overview camera: position and look-at point, world frame [m]."""
NO_AUTH_WARNING = ("WARNING: the console has no authentication: anyone who can reach {url} can watch and fly "
                   "the simulation. Bind to 127.0.0.1 (the default) unless you trust the network.")


class ConsoleError(RuntimeError):
    """The console cannot start (busy port, bad host)."""


# ------------------------------------------------------------------------------ server set-up
def is_loopback(host: str) -> bool:
    """True for 'localhost' and loopback addresses (127.0.0.0/8, ::1)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_port_free(host: str, port: int) -> None:
    """Raise ConsoleError if (host, port) cannot be bound (busy, or not an address of this host)."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        # the same option asyncio's server sets: a port in TIME_WAIT is free, a listening one is not
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                raise ConsoleError(f"port {port} on {host} is already in use (another `amc serve`?); "
                                   f"stop that program or pick another port with --port") from None
            raise ConsoleError(f"cannot bind {host}:{port}: {exc.strerror}") from None


def _neutralise_share(server: Any) -> None:
    """Make viser's share-URL requests (message ShareUrlRequest, sent by the share button or by
    any client that crafts one) do nothing: the public tunnel would expose an unauthenticated
    console to the internet."""
    from viser import _messages

    ws = server._websock_server
    for cls in (_messages.ShareUrlRequest, _messages.ShareUrlDisconnect):
        if cls in ws._incoming_handlers:
            ws.unregister_handler(cls)

    def refuse(client_id: int, message: Any) -> None:
        print(f"amc: refused a share-URL request from client {client_id} (public tunnels are disabled)",
              file=sys.stderr)

    ws.register_handler(_messages.ShareUrlRequest, refuse)

    def no_share(*args: Any, **kwargs: Any) -> None:
        return None

    server.request_share_url = no_share   # the instance attribute shadows the method


def make_server(host: str = "127.0.0.1", port: int = 8080) -> Any:
    """A viser server bound to exactly (host, port) (port 0: a free one), share disabled.
    Raises ConsoleError for a busy port (viser would silently take the next one)."""
    import viser

    if not isinstance(port, int) or not 0 <= port <= 65535:
        raise ConsoleError(f"--port = {port!r}: must be an integer in [0, 65535]")
    if port != 0:
        check_port_free(host, port)
    server = viser.ViserServer(host=host, port=port, label="Aerial manipulation console", verbose=False)
    if port != 0 and server.get_port() != port:   # lost a race for the port: viser moved on
        got = server.get_port()
        server.stop()
        raise ConsoleError(f"port {port} on {host} is already in use (viser would have moved to {got}); "
                           "pick another port with --port")
    _neutralise_share(server)
    server.gui.configure_theme(show_share_button=False, control_width="large", dark_mode=False)
    return server


# ------------------------------------------------------------------------------ small helpers
def _field_docs(cls: type) -> dict[str, str]:
    """Attribute docstrings of a dataclass (the string right after each field), for GUI hints."""
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    except (OSError, TypeError, SyntaxError):
        return {}
    body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
    out: dict[str, str] = {}
    for a, b in zip(body, body[1:]):
        if isinstance(a, ast.AnnAssign) and isinstance(a.target, ast.Name) and isinstance(b, ast.Expr) \
                and isinstance(getattr(b, "value", None), ast.Constant) and isinstance(b.value.value, str):
            out[a.target.id] = " ".join(b.value.value.split())
    return out


def _colormap(v: np.ndarray) -> np.ndarray:
    """Density in [0, 1] -> RGB uint8 (dark blue, teal, yellow), shape (n, 3)."""
    anchors = np.array([[40, 30, 120], [30, 140, 150], [120, 200, 80], [250, 230, 40]], float)
    x = np.clip(np.asarray(v, float), 0.0, 1.0) * (len(anchors) - 1)
    i = np.minimum(x.astype(int), len(anchors) - 2)
    f = (x - i)[:, None]
    return (anchors[i] * (1 - f) + anchors[i + 1] * f).astype(np.uint8)


def _fmt(v: float, digits: int = 1) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:.{digits}f}"


def _segments(p: np.ndarray) -> np.ndarray:
    """A polyline (K, 3) as K-1 segments (K-1, 2, 3); a degenerate segment for K < 2."""
    p = np.asarray(p, np.float32)
    if len(p) < 2:
        q = p[0] if len(p) else np.zeros(3, np.float32)
        return np.stack([q, q])[None]
    return np.stack([p[:-1], p[1:]], axis=1)


# ------------------------------------------------------------------------------ the app
def _optional_float(tp: Any) -> bool:
    """True for an annotation `float | None`."""
    return typing.get_origin(tp) in (typing.Union, types.UnionType) and set(typing.get_args(tp)) == {float, type(None)}


RLS_FLAG = "rls_enabled"
"""The ESN-RLS predictor's online-learning switch (control/predict/esn.py)."""

PEG_LABELS = ("pick (pen grasp point)", "hole (rim centre)")
"""Names of the peg-in-hole task's targets, in `console.session.targets` order."""


class ConsoleApp:
    """The panels, the scene and the render loop over one session.

    Args:
        server: a viser server (from `make_server`).
        session: the live session (its thread is started by `start`).
        workspace: the arm's workspace model (points, density) for the point cloud; default the
            cached `amc.console.mission.workspace.compute_workspace()`.
    """

    def __init__(self, server: Any, session: Session, workspace: Any | None = None) -> None:
        self.server = server
        self.session = session
        if workspace is None:
            from amc.console.mission.workspace import compute_workspace

            workspace = compute_workspace()
        self.workspace = workspace
        session.workspace = workspace  # a recording's scene carries the workspace cloud
        self._local = threading.local()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self.handles: dict[str, Any] = {}
        """GUI handles by name (tests drive the app through these)."""
        self.messages: list[tuple[str, str, str]] = []
        """Every notification sent: (level, title, text)."""
        self.frames = 0
        """Scene frames pushed [-]."""
        self._camera_mode: dict[int, str] = {}
        self._dragging: set[int] = set()
        self._shown_version = -1
        self._shown_mission: Any = None
        self._last_seq = -1
        self._last_status = self._last_plot = self._last_camera = 0.0
        self._fan_handles: list[tuple[Any, Any]] = []
        self._shown_targets: list[Any] | None = None
        self._shown_mpc: Any = None
        self._target_handles: list[tuple[Any, Any]] = []
        with server.atomic():
            self._build_scene()
            self._build_gui()
        self.sync(force=True)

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

    # -- guards ----------------------------------------------------------------------------------
    def _syncing(self) -> bool:
        return getattr(self._local, "syncing", False)

    def _set(self, handle: Any, value: Any) -> None:
        """Set a handle's value from the server without re-entering our own callbacks."""
        self._local.syncing = True
        try:
            handle.value = value
        finally:
            self._local.syncing = False

    def _notify(self, level: str, title: str, text: str, client: Any = None) -> None:
        """Show a notification to `client` (a ClientHandle or id), or to everyone for None."""
        self.messages.append((level, title, text))
        colour = {"error": "red", "warning": "yellow"}.get(level, "blue")
        if client is not None and not hasattr(client, "add_notification"):
            client = self.server.get_clients().get(client)
        targets_ = [client] if client is not None else list(self.server.get_clients().values())
        for c in targets_:
            try:
                c.add_notification(title, text, auto_close_seconds=12.0 if level == "error" else 6.0, color=colour)
            except Exception:   # a client that just left
                pass

    def _guard(self, fn: Callable[[Any], None]) -> Callable[[Any], None]:
        """Wrap a GUI callback: ignore our own syncs; report invalid input to whoever sent it."""

        def cb(event: Any) -> None:
            if self._syncing():
                return
            try:
                fn(event)
            except (CommandError, MissionError, ControlConfigError, ValueError) as exc:
                self._notify("error", "Input rejected", str(exc), getattr(event, "client", None))
                self._revert()
            except Exception as exc:  # nothing a user does may kill a callback thread silently
                self._notify("error", "Console error", f"{type(exc).__name__}: {exc}", getattr(event, "client", None))
                self._revert()

        return cb

    def _revert(self) -> None:
        """Put every panel (forms included) back to the session's values at the next sync."""
        self._shown_version = -1
        self._shown_mpc = None
        self._shown_targets = None

    @staticmethod
    def _cid(event: Any) -> int | None:
        return getattr(event, "client_id", None)

    # -- scene -----------------------------------------------------------------------------------
    def _build_scene(self) -> None:
        sc = self.server.scene
        snap = self.session.snapshot
        model = self.session.runner.lab.model
        self.server.initial_camera.position = OVERVIEW[0]
        self.server.initial_camera.look_at = OVERVIEW[1]
        sc.add_grid("/grid", width=8.0, height=8.0, cell_size=0.25, section_size=1.0, position=(0.0, 0.0, 0.001))
        self.bodies = BodyScene(sc, model, snap.xpos, snap.xquat, root="/mujoco")
        self._shown_layout = snap.layout
        ws = self.workspace
        self.h_workspace = sc.add_point_cloud("/workspace", points=np.asarray(ws.points, np.float32),
                                              colors=_colormap(ws.density), point_size=0.004, point_shape="circle",
                                              visible=False)
        self._place_workspace()
        n = max(1, len(snap.forecast_pos))
        self.h_forecast = sc.add_point_cloud("/uav_forecast/points", points=snap.forecast_pos.astype(np.float32),
                                             colors=(255, 140, 0), point_size=0.008, point_shape="circle")
        self.h_forecast_axes = sc.add_batched_axes("/uav_forecast/axes", batched_wxyzs=snap.forecast_axes_quat,
                                                   batched_positions=snap.forecast_axes_pos, axes_length=0.06,
                                                   axes_radius=0.002)
        del n
        empty = np.zeros((1, 3), np.float32) + snap.ee_pos.astype(np.float32)
        self.h_plan = sc.add_point_cloud("/mpc/plan", points=empty, colors=(20, 170, 60), point_size=0.004,
                                         point_shape="circle", visible=False)
        self.h_reftf = sc.add_point_cloud("/mpc/reference", points=empty, colors=(200, 40, 200), point_size=0.004,
                                          point_shape="diamond", visible=False)
        self.h_trace_act = sc.add_line_segments("/ee/trace_actual", points=_segments(empty), colors=(30, 90, 220),
                                                thickness=2.0, thickness_units="screen")
        self.h_trace_des = sc.add_line_segments("/ee/trace_desired", points=_segments(empty), colors=(220, 40, 40),
                                                thickness=2.0, thickness_units="screen")
        self.h_ee = sc.add_icosphere("/ee/actual", radius=0.006, color=(30, 90, 220), position=tuple(snap.ee_pos))
        self.h_ee_ref = sc.add_icosphere("/ee/desired", radius=0.006, color=(220, 40, 40), opacity=0.6,
                                         position=tuple(snap.ee_ref))
        self.h_fans = None
        self._build_fans(snap)

    def _place_workspace(self) -> None:
        m = self.session.settings.mission
        origin, rot = arm_base_pose(np.asarray(m.hover, float), euler_to_mat(0.0, 0.0, m.yaw))
        self.h_workspace.position = tuple(float(v) for v in origin)
        self.h_workspace.wxyz = tuple(float(v) for v in mat_to_quat(rot))

    def _fan_arrows(self, snap: Any) -> tuple[np.ndarray, np.ndarray]:
        pts, cols = [], []
        for origin, axis, on, speed in snap.fans:
            length = 0.15 + 0.06 * speed if on else 0.1
            pts.append([origin + 0.1 * axis, origin + (0.1 + length) * axis])
            cols.append((60, 160, 255) if on and speed > 0 else (150, 150, 150))
        return np.asarray(pts, np.float32), np.asarray(cols, np.uint8)

    def _build_fans(self, snap: Any) -> None:
        if self.h_fans is not None:
            self.h_fans.remove()
            self.h_fans = None
        if snap.fans:
            pts, cols = self._fan_arrows(snap)
            self.h_fans = self.server.scene.add_arrows("/fans/wind", points=pts, colors=cols, shaft_radius=0.015,
                                                       head_radius=0.04, head_length=0.08)
        self._fans_shown = len(snap.fans)

    def render_once(self) -> bool:
        """Push the latest snapshot to the scene (if new). Returns True if a frame was pushed."""
        snap = self.session.snapshot
        if snap.seq == self._last_seq:
            return False
        self._last_seq = snap.seq
        with self.server.atomic():
            if snap.layout != self._shown_layout and snap.model is not None:
                self._refresh_world(snap)
            self.bodies.update(snap.xpos, snap.xquat)
            self.h_forecast.points = snap.forecast_pos.astype(np.float32)
            self.h_forecast_axes.batched_positions = snap.forecast_axes_pos.astype(np.float32)
            self.h_forecast_axes.batched_wxyzs = snap.forecast_axes_quat.astype(np.float32)
            if snap.plan is not None:
                self.h_plan.points = snap.plan.astype(np.float32)
                self.h_reftf.points = snap.reference_tf.astype(np.float32)
            show_plan = snap.plan is not None and self.handles["show_plan"].value
            if self.h_plan.visible != show_plan:
                self.h_plan.visible = show_plan
                self.h_reftf.visible = show_plan
            if len(snap.trace_actual) >= 2:
                self.h_trace_act.points = _segments(snap.trace_actual)
                self.h_trace_des.points = _segments(snap.trace_desired)
            self.h_ee.position = tuple(float(v) for v in snap.ee_pos)
            self.h_ee_ref.position = tuple(float(v) for v in snap.ee_ref)
            if len(snap.fans) != self._fans_shown:
                self._build_fans(snap)
            elif self.h_fans is not None:
                pts, cols = self._fan_arrows(snap)
                self.h_fans.points = pts
                self.h_fans.colors = cols
        self.frames += 1
        return True

    def _refresh_world(self, snap: Any) -> None:
        """The static bodies after a layout change (the peg-in-hole objects moved, a new run's
        model); a model with other bodies (a mission on another scene) gets a new BodyScene."""
        if model_structure(snap.model) != self.bodies.structure:
            self.bodies.remove()
            self.bodies = BodyScene(self.server.scene, snap.model, snap.xpos, snap.xquat, root="/mujoco")
        else:
            self.bodies.refresh_static(snap.model, snap.xpos, snap.xquat)
        self._shown_layout = snap.layout

    def _update_cameras(self, snap: Any) -> None:
        for cid, mode in list(self._camera_mode.items()):
            client = self.server.get_clients().get(cid)
            if client is None:
                self._camera_mode.pop(cid, None)
                continue
            uav = snap.xpos[self.session.runner.lab.idx.uav]
            if mode == "follow":
                look, pos = uav, uav + np.array([-1.1, -0.9, 0.6])
            else:
                look, pos = snap.ee_pos, snap.ee_pos + np.array([0.25, -0.32, 0.12])
            with client.atomic():
                client.camera.look_at = tuple(float(v) for v in look)
                client.camera.position = tuple(float(v) for v in pos)

    # -- GUI -------------------------------------------------------------------------------------
    def _build_gui(self) -> None:
        gui = self.server.gui
        h = self.handles
        st = self.session.settings
        with gui.add_folder("Status"):
            h["status"] = gui.add_markdown("starting ...")
        tabs = gui.add_tab_group()
        with tabs.add_tab("Mission"):
            self._build_mission_tab(st)
        with tabs.add_tab("Control"):
            self._build_control_tab(st)
        with tabs.add_tab("Disturb"):
            self._build_disturbance_tab(st)
        with tabs.add_tab("View"):
            self._build_view_tab()
        with gui.add_folder("Live plots (last 15 s)"):
            series = ({"label": "t [s]"},)
            h["plot_ee"] = gui.add_uplot(data=(np.zeros(2), np.zeros(2)), series=series + (
                {"label": "EE error [mm]", "stroke": "#1f5bd8", "width": 1.5},), title="end-effector error [mm]",
                height=110, scales={"x": {"time": False}})
            h["plot_uav"] = gui.add_uplot(data=(np.zeros(2), np.zeros(2)), series=series + (
                {"label": "UAV error [mm]", "stroke": "#d8401f", "width": 1.5},), title="UAV error [mm]",
                height=110, scales={"x": {"time": False}})
            h["plot_solve"] = gui.add_uplot(data=(np.zeros(2), np.zeros(2)), series=series + (
                {"label": "solve [us]", "stroke": "#2a9a3a", "width": 1.5},), title="QP solve / controller time [us]",
                height=110, scales={"x": {"time": False}})

    def _build_mission_tab(self, st: Settings) -> None:
        gui, h, s = self.server.gui, self.handles, self.session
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
        h["reset"] = gui.add_button("Reset", color="red", hint="restart this mission (with your edits) from t = 0")
        h["speed"] = gui.add_slider("Speed", min=SPEED_RANGE[0], max=SPEED_RANGE[1], step=0.05,
                                    initial_value=st.speed, hint="simulated seconds per wall second")
        h["save"] = gui.add_button("Save mission (TOML)", hint="the current mission with your edits, as a download")
        h["record"] = gui.add_checkbox("Record session", initial_value=st.recording,
                                       hint="write telemetry.mcap, scene.viser, mission.toml and metrics.json to a "
                                            "timestamped folder under the server's recordings folder")
        h["download"] = gui.add_button("Download recording (zip)", hint="the last finished recording")
        h["targets_md"] = gui.add_markdown("**Targets** (world frame, m): drag the gizmos, or type and press "
                                           "Apply (or Enter)")
        self._targets_form = gui.add_form("Targets")
        self._targets_form.on_submit(self._guard(self._targets_apply))
        h["targets_apply"] = None

        @h["mission"].on_update
        @self._guard
        def _(ev: Any) -> None:
            name = h["mission"].value
            if name == self.session.settings.mission.name:
                return
            shipped = shipped_missions()
            if name not in shipped:
                raise CommandError("mission", name, f"must be one of {', '.join(shipped)}")
            s.submit(LoadMission(load_mission(shipped[name]), self._cid(ev)))

        @h["upload"].on_upload
        @self._guard
        def _(ev: Any) -> None:
            f = h["upload"].value
            try:
                if len(f.content) > 1_000_000:
                    raise MissionError("toml", f.name, "is larger than 1 MB")
                try:
                    text = f.content.decode("utf-8")
                except UnicodeDecodeError as exc:
                    raise MissionError("toml", f.name, f"is not UTF-8 text ({exc.reason})") from None
                mission = parse_mission(text, source=f.name)
            except MissionError as exc:
                h["mission_error"].content = f"**Upload rejected:** `{exc}`"
                raise
            h["mission_error"].content = ""
            s.submit(LoadMission(mission, self._cid(ev)))

        h["start"].on_click(self._guard(lambda ev: s.submit(Start(self._cid(ev)))))
        h["pause"].on_click(self._guard(lambda ev: s.submit(Pause(self._cid(ev)))))
        h["step"].on_click(self._guard(lambda ev: s.submit(Step(5, self._cid(ev)))))
        h["reset"].on_click(self._guard(lambda ev: s.submit(Reset(self._cid(ev)))))
        h["speed"].on_update(self._guard(lambda ev: s.submit(SetSpeed(h["speed"].value, self._cid(ev)))))

        @h["save"].on_click
        @self._guard
        def _(ev: Any) -> None:
            m = self.session.settings.mission
            data = mission_to_toml(m).encode()
            if ev.client is not None:
                ev.client.send_file_download(f"{m.name}.toml", data, save_immediately=True)
            self.last_download = (f"{m.name}.toml", data)

        h["record"].on_update(self._guard(lambda ev: s.submit(SetRecording(bool(h["record"].value), self._cid(ev)))))

        @h["download"].on_click
        @self._guard
        def _(ev: Any) -> None:
            rec = self.session.last_recording
            if self.session.settings.recording:
                raise CommandError("download", "recording", "untick Record session first: the files are still open")
            if rec is None:
                raise CommandError("download", "none", "nothing recorded yet: tick Record session, fly, then untick it")
            data = rec.zip_bytes()
            if ev.client is not None:
                ev.client.send_file_download(rec.zip_name, data, save_immediately=True)
            self.last_download = (rec.zip_name, data)

    def _build_targets(self, st: Settings) -> None:
        """(Re)create the target gizmos and fields for the mission's reference."""
        for gizmo, field_ in self._target_handles:
            gizmo.remove()
            field_.remove()
        if self.handles.get("targets_apply") is not None:
            self.handles["targets_apply"].remove()
        self._target_handles = []
        self._dragging.clear()
        pts = targets(st.mission)
        kind = st.mission.reference.kind
        label = {"setpoint": "setpoint", "ellipse": "ellipse centre", "circle": "circle centre"}.get(kind, "waypoint")
        hint = "world frame [m]; outside the safe workspace it is clamped"
        if kind == "peg-in-hole":
            hint = ("world frame [m]; moves the object too, before the approach starts (at t = 0 or while the "
                    "vehicle settles); a spot outside the safe workspace or overlapping is refused")
        for i, p in enumerate(pts):
            name = PEG_LABELS[i] if kind == "peg-in-hole" else label if len(pts) == 1 else f"{label} {i + 1}"
            gizmo = self.server.scene.add_transform_controls(f"/targets/t{i}", scale=0.12, disable_rotations=True,
                                                             depth_test=False, position=p)
            with self._targets_form:
                field_ = self.server.gui.add_vector3(name, initial_value=p, step=0.001, hint=hint)
            gizmo.on_update(self._guard(self._gizmo_cb(i)))
            self._target_handles.append((gizmo, field_))
        with self._targets_form:
            self.handles["targets_apply"] = self.server.gui.add_button("Apply targets")
        self.handles["targets_apply"].on_click(self._guard(self._targets_apply))
        self._shown_targets = pts

    def _gizmo_cb(self, i: int) -> Callable[[Any], None]:
        def cb(ev: Any) -> None:
            if ev.phase == "start":
                self._dragging.add(i)
            p = tuple(float(v) for v in ev.target.position)
            self.session.submit(SetTarget(i, p, self._cid(ev), dragging=ev.phase != "end"))
            if ev.phase == "end":
                self._dragging.discard(i)
                self._shown_version = -1   # show where the target ended up (snapped or clamped)
        return cb

    def _targets_apply(self, ev: Any) -> None:
        """Apply the typed target positions that differ from the mission's."""
        current = targets(self.session.settings.mission)
        cmds = []
        for i, (_, field_) in enumerate(self._target_handles):
            p = tuple(finite(f"target {i + 1} [{'xyz'[k]}]", x, -20.0, 20.0) for k, x in enumerate(field_.value))
            if i < len(current) and p != tuple(current[i]):
                cmds.append(SetTarget(i, p, self._cid(ev)))
        for c in cmds:
            self.session.submit(c)
        self._form_done(self._targets_form)

    def _form_done(self, form: Any) -> None:
        """Clear a form's 'edited' marks in every browser."""
        try:
            from viser._messages import GuiFormSubmitMessage

            self.server.gui._websock_interface.queue_message(GuiFormSubmitMessage(uuid=form._impl.uuid))
        except Exception:   # cosmetic only
            pass

    def _build_control_tab(self, st: Settings) -> None:
        gui, h, s = self.server.gui, self.handles, self.session
        h["controller"] = gui.add_dropdown("Controller", list(CONTROLLERS), initial_value=st.controller,
                                           hint="switch in flight: the new one starts from the current measurement")
        h["controller_desc"] = gui.add_markdown(CONTROLLERS[st.controller].description)
        h["predictor"] = gui.add_dropdown("Predictor", list(PREDICTORS), initial_value=st.predictor,
                                          hint="UAV motion predictor feeding the MPC's reference transform")
        h["rls"] = gui.add_checkbox("Online learning (RLS)",
                                    initial_value=bool(st.predictor_flags.get(RLS_FLAG, False)),
                                    visible=RLS_FLAG in st.predictor_flags)
        h["controller"].on_update(self._guard(lambda ev: s.submit(SwitchController(h["controller"].value,
                                                                                    self._cid(ev)))))
        h["predictor"].on_update(self._guard(lambda ev: s.submit(SwitchPredictor(h["predictor"].value,
                                                                                  self._cid(ev)))))
        h["rls"].on_update(self._guard(lambda ev: s.submit(SetPredictorFlag(RLS_FLAG, bool(h["rls"].value),
                                                                             self._cid(ev)))))
        docs = _field_docs(MPCConfig)
        hints = typing.get_type_hints(MPCConfig)
        self.mpc_fields: dict[str, Any] = {}
        self._mpc_types: dict[str, Any] = {}
        self._mpc_form = gui.add_form("MPC weights and limits")
        with self._mpc_form:
            gui.add_markdown("Type, then **Apply** (or Enter): used from the next tick (`MPCConfig`, "
                             "the MPC's `update_config`).")
            for f in fields(MPCConfig):
                tp = hints[f.name]
                v = getattr(st.mpc, f.name)
                hint = docs.get(f.name, "")[:300] or None
                if tp is bool:
                    hd = gui.add_checkbox(f.name, initial_value=bool(v), hint=hint)
                elif f.name == "backend":
                    hd = gui.add_dropdown(f.name, list(BACKENDS), initial_value=str(v), hint=hint)
                elif tp is int:
                    hd = gui.add_number(f.name, initial_value=int(v), step=1, hint=hint)
                elif tp is float:   # text: weights span 1e-9 .. 1e14, typed as 1e6
                    hd = gui.add_text(f.name, initial_value=f"{v:g}", hint=hint)
                elif _optional_float(tp):   # empty: off
                    hd = gui.add_text(f.name, initial_value="" if v is None else f"{v:g}",
                                      hint=(hint or "") + " (empty: off)")
                else:
                    hd = gui.add_text(f.name, initial_value=str(v), hint=hint)
                self.mpc_fields[f.name] = hd
                self._mpc_types[f.name] = tp
            h["mpc_apply"] = gui.add_button("Apply MPC settings")
        self._mpc_form.on_submit(self._guard(self._mpc_apply))
        h["mpc_apply"].on_click(self._guard(self._mpc_apply))
        self._shown_mpc = st.mpc
        h["show_plan"] = gui.add_checkbox("Show MPC plan and transformed reference", initial_value=True)

    def _mpc_value(self, name: str) -> Any:
        """The typed value of MPC field `name`, converted to the field's type. Raises
        ControlConfigError naming the field."""
        tp, raw = self._mpc_types[name], self.mpc_fields[name].value
        if tp is float:
            try:
                v: Any = float(str(raw).strip())
            except ValueError:
                raise ControlConfigError(f"mpc.{name}", raw, "must be a number (e.g. 1e6)") from None
            if not math.isfinite(v):
                raise ControlConfigError(f"mpc.{name}", raw, "must be a finite number")
            return v
        if tp is int:
            if isinstance(raw, bool) or not isinstance(raw, (int, float)) or not math.isfinite(raw) or raw != int(raw):
                raise ControlConfigError(f"mpc.{name}", raw, "must be an integer")
            return int(raw)
        if tp is bool:
            return bool(raw)
        if _optional_float(tp):
            text = str(raw).strip()
            if text == "" or text.lower() == "none":
                return None
            try:
                v = float(text)
            except ValueError:
                raise ControlConfigError(f"mpc.{name}", raw, "must be a number, or empty for off") from None
            if not math.isfinite(v):
                raise ControlConfigError(f"mpc.{name}", raw, "must be a finite number, or empty for off")
            return v
        return str(raw)

    def _mpc_apply(self, ev: Any) -> None:
        """Validate every MPC field and send the changed ones as one UpdateMPC."""
        cur = self.session.settings.mpc
        changes = {}
        for name in self.mpc_fields:
            v = self._mpc_value(name)
            if v != getattr(cur, name):
                changes[name] = v
        replace(cur, **changes)   # validate here: ControlConfigError names the field and its range
        if changes:
            self.session.submit(UpdateMPC(tuple(changes.items()), self._cid(ev)))
        self._form_done(self._mpc_form)

    def _build_disturbance_tab(self, st: Settings) -> None:
        gui, h, s = self.server.gui, self.handles, self.session
        self._fans_folder = gui.add_folder("Fans")
        m = st.mission
        with gui.add_folder("Rotor and sensor noise"):
            h["rotor_noise"] = gui.add_checkbox("Rotor thrust noise", initial_value=m.rotor_noise.enabled)
            h["rotor_std"] = gui.add_slider("Rotor noise (x hover thrust)", min=0.0, max=0.3, step=0.005,
                                            initial_value=m.rotor_noise.relative_std)
            h["sensor_noise"] = gui.add_checkbox("Sensor noise", initial_value=m.sensors.enabled,
                                                 hint="off: exact sensors (analysis only)")
        with gui.add_folder("Autopilot gains"):
            h["gain_t"] = gui.add_slider("Translational x", min=0.3, max=2.0, step=0.01, initial_value=1.0)
            h["gain_r"] = gui.add_slider("Rotational x", min=0.5, max=1.5, step=0.01, initial_value=1.0)
            h["gain_nominal"] = gui.add_button("Nominal gains")

        def rotor(ev: Any) -> None:
            s.submit(SetRotorNoise(bool(h["rotor_noise"].value), h["rotor_std"].value, self._cid(ev)))

        def gains(ev: Any) -> None:
            s.submit(SetGainScale(h["gain_t"].value, h["gain_r"].value, self._cid(ev)))

        h["rotor_noise"].on_update(self._guard(rotor))
        h["rotor_std"].on_update(self._guard(rotor))
        h["sensor_noise"].on_update(self._guard(lambda ev: s.submit(SetSensorNoise(bool(h["sensor_noise"].value),
                                                                                    self._cid(ev)))))
        h["gain_t"].on_update(self._guard(gains))
        h["gain_r"].on_update(self._guard(gains))
        h["gain_nominal"].on_click(self._guard(lambda ev: s.submit(SetGainScale(1.0, 1.0, self._cid(ev)))))

    def _build_fan_fields(self, st: Settings) -> None:
        for on, speed in self._fan_handles:
            on.remove()
            speed.remove()
        self._fan_handles = []
        with self._fans_folder:
            if "no_fans" not in self.handles:
                self.handles["no_fans"] = self.server.gui.add_markdown("This mission has no fans.")
            self.handles["no_fans"].visible = not st.mission.wind.fans
            for i, fan in enumerate(st.mission.wind.fans):
                on = self.server.gui.add_checkbox(f"Fan {i + 1} on", initial_value=fan.enabled)
                speed = self.server.gui.add_slider(f"Fan {i + 1} speed [m/s]", min=0.0, max=15.0, step=0.1,
                                                   initial_value=fan.speed)

                def cb(ev: Any, i: int = i, on: Any = on, speed: Any = speed) -> None:
                    self.session.submit(SetFan(i, bool(on.value), speed.value, self._cid(ev)))

                on.on_update(self._guard(cb))
                speed.on_update(self._guard(cb))
                self._fan_handles.append((on, speed))

    def _build_view_tab(self) -> None:
        gui, h = self.server.gui, self.handles
        gui.add_markdown("Camera (for your browser only):")
        h["cam_overview"] = gui.add_button("Overview")
        h["cam_follow"] = gui.add_button("Follow the UAV")
        h["cam_ee"] = gui.add_button("Close-up on the end-effector")
        h["show_workspace"] = gui.add_checkbox("Reachable workspace (density, at nominal hover)", initial_value=False)
        h["show_forecast"] = gui.add_checkbox("Predicted UAV trajectory", initial_value=True)
        h["show_trace"] = gui.add_checkbox("End-effector trace (blue actual, red desired)", initial_value=True)
        gui.add_markdown("Orange: forecast UAV positions and axes over the horizon; green: the MPC's planned "
                         "end-effector path; magenta: the reference transformed into the arm-base frame (eq. 10); "
                         "blue arrows: fans' wind (grey: off).")

        def cam(mode: str) -> Callable[[Any], None]:
            def cb(ev: Any) -> None:
                c = ev.client
                if c is None:
                    return
                if mode == "overview":
                    self._camera_mode.pop(c.client_id, None)
                    with c.atomic():
                        c.camera.look_at = OVERVIEW[1]
                        c.camera.position = OVERVIEW[0]
                else:
                    self._camera_mode[c.client_id] = mode
            return cb

        h["cam_overview"].on_click(self._guard(cam("overview")))
        h["cam_follow"].on_click(self._guard(cam("follow")))
        h["cam_ee"].on_click(self._guard(cam("ee")))
        h["show_workspace"].on_update(lambda ev: setattr(self.h_workspace, "visible", bool(h["show_workspace"].value)))

        def show_forecast(ev: Any) -> None:
            v = bool(h["show_forecast"].value)
            self.h_forecast.visible = v
            self.h_forecast_axes.visible = v

        def show_trace(ev: Any) -> None:
            v = bool(h["show_trace"].value)
            self.h_trace_act.visible = v
            self.h_trace_des.visible = v

        h["show_forecast"].on_update(show_forecast)
        h["show_trace"].on_update(show_trace)

    # -- synchronisation -------------------------------------------------------------------------
    def sync(self, force: bool = False) -> None:
        """Bring the panels to the session's settings (every client sees the same values)."""
        st = self.session.settings
        if not force and st.version == self._shown_version:
            return
        h = self.handles
        with self._lock, self.server.atomic():
            self._shown_version = st.version
            m = st.mission
            if m is not self._shown_mission:
                old = self._shown_mission
                new_name = old is None or m.name != old.name
                if new_name or len(targets(m)) != len(targets(old)) or m.reference.kind != old.reference.kind:
                    self._build_targets(st)
                if new_name or len(m.wind.fans) != len(old.wind.fans):
                    self._build_fan_fields(st)
                if new_name or m.hover != old.hover or m.yaw != old.yaw:
                    self._place_workspace()
                if m.name not in h["mission"].options:
                    h["mission"].options = list(h["mission"].options) + [m.name]
                self._shown_mission = m
            self._set(h["mission"], m.name)
            h["mission_desc"].content = m.description
            self._set(h["speed"], float(st.speed))
            self._set(h["record"], bool(st.recording))
            self._set(h["controller"], st.controller)
            h["controller_desc"].content = CONTROLLERS[st.controller].description
            self._set(h["predictor"], st.predictor)
            h["rls"].visible = RLS_FLAG in st.predictor_flags
            if RLS_FLAG in st.predictor_flags:
                self._set(h["rls"], bool(st.predictor_flags[RLS_FLAG]))
            if st.mpc != self._shown_mpc:     # not on every change: a user may be typing in the form
                self._shown_mpc = st.mpc
                for name, hd in self.mpc_fields.items():
                    v = getattr(st.mpc, name)
                    self._set(hd, f"{v:g}" if isinstance(v, float) else ("" if v is None else v))
            pts = targets(m)
            for i, p in enumerate(pts):
                if i < len(self._target_handles):
                    gizmo, field_ = self._target_handles[i]
                    if self._shown_targets is None or i >= len(self._shown_targets) or self._shown_targets[i] != p:
                        self._set(field_, tuple(float(x) for x in p))
                    if i not in self._dragging:
                        gizmo.position = p
            self._shown_targets = pts
            for i, fan in enumerate(m.wind.fans):
                if i < len(self._fan_handles):
                    self._set(self._fan_handles[i][0], fan.enabled)
                    self._set(self._fan_handles[i][1], float(fan.speed))
            self._set(h["rotor_noise"], m.rotor_noise.enabled)
            self._set(h["rotor_std"], float(m.rotor_noise.relative_std))
            self._set(h["sensor_noise"], m.sensors.enabled)
            self._set(h["gain_t"], float(st.gain_scale[0]))
            self._set(h["gain_r"], float(st.gain_scale[1]))

    def update_status(self) -> None:
        """Refresh the status text."""
        s = self.session.status
        state = {"running": "running", "paused": "paused: press **Start**", "finished": "finished",
                 "aborted": "ABORTED", "error": "ERROR"}.get(s.state, s.state)
        rtf = f"{s.rtf:.2f}x" if math.isfinite(s.rtf) else "-"
        e, u = s.ee_stats, s.uav_stats
        qp = f"QP {s.qp_status}, {_fmt(s.solve_us, 0)} us" if s.qp_status != "-" else "no QP"
        text = (
            f"**sim time {s.t:.2f} s** of {s.duration:g} s &nbsp; {state}  \n"
            f"real-time factor {rtf} &nbsp; missed ticks {s.missed_ticks}  \n"
            f"phase: {s.phase}  \n\n"
            f"| [mm] | now | kappa | mu | sigma |\n|---|---|---|---|---|\n"
            f"| EE | {_fmt(s.ee_err_mm)} | {_fmt(e['kappa'])} | {_fmt(e['mu'])} | {_fmt(e['sigma'])} |\n"
            f"| UAV | {_fmt(s.uav_err_mm)} | {_fmt(u['kappa'])} | {_fmt(u['mu'])} | {_fmt(u['sigma'])} |\n\n"
            f"controller **{s.controller}** ({qp}) &nbsp; predictor **{s.predictor}**, "
            f"20-step prediction error {_fmt(s.pred_err_mm)} mm"
        )
        if s.reason:
            text += f"  \n**{s.reason}**"
        self.handles["status"].content = text

    def update_plots(self) -> None:
        """Refresh the live plots."""
        p = self.session.plots
        if len(p.t) < 2:
            return
        t = p.t.astype(np.float64)
        self.handles["plot_ee"].data = (t, p.ee_err_mm.astype(np.float64))
        self.handles["plot_uav"].data = (t, p.uav_err_mm.astype(np.float64))
        self.handles["plot_solve"].data = (t, np.nan_to_num(p.solve_us.astype(np.float64)))

    def flush_notices(self) -> None:
        """Send the session's notices to their clients."""
        q = self.session.notices
        while q:
            n = q.popleft()
            self._notify(n.level, n.title, n.text, n.client)
            if n.level == "error" and n.title.startswith("SetTarget"):
                self._shown_targets = None   # a refused target: fields and gizmos back to the mission's
                self._shown_version = -1

    def tick_ui(self, now: float | None = None) -> None:
        """One pass of the render loop (tests call it directly)."""
        now = time.perf_counter() if now is None else now
        self.render_once()
        self.flush_notices()
        self.sync()
        if now - self._last_status >= 0.25:
            self._last_status = now
            self.update_status()
        if now - self._last_plot >= 0.5:
            self._last_plot = now
            self.update_plots()
        if self._camera_mode and now - self._last_camera >= 1.0 / 20.0:
            self._last_camera = now
            self._update_cameras(self.session.snapshot)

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
def serve(mission_name: str = "setpoint", host: str = "127.0.0.1", port: int = 8080, block: bool = True,
          out: Any = sys.stdout) -> tuple[Any, ConsoleApp]:
    """Start the console: load the mission, bind the server, start the threads, print the URL.
    With block=True, run until Ctrl-C. Raises MissionError or ConsoleError."""
    from amc.console.mission.schema import resolve_mission
    from amc.console.mission.workspace import compute_workspace

    mission = load_mission(resolve_mission(mission_name))
    if not is_loopback(host):
        print(NO_AUTH_WARNING.format(url=f"http://{host}:{port}"), file=sys.stderr)
    server = make_server(host, port)
    try:
        ws = compute_workspace()
        session = Session(mission, safe_region=ws.region)
        app = ConsoleApp(server, session, ws)
        app.start()
    except BaseException:
        server.stop()
        raise
    shown = "127.0.0.1" if host in ("0.0.0.0", "") else host
    print(f"amc console: http://{shown}:{server.get_port()}  (mission {mission.name}; Ctrl-C to stop)", file=out,
          flush=True)
    if block:
        try:
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            pass
        finally:
            app.stop()
            server.stop()
    return server, app


CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--no-first-run", "--use-gl=swiftshader", "--enable-unsafe-swiftshader"]
"""Headless Chromium flags (no network, software GL)."""

_COUNT_UPDATES_JS = """(name) => {
  window.__amcUpdates = 0; window.__amcFrames = 0; let last = null;
  const frame = () => { window.__amcFrames++;
    const t = window.__viserSceneTree; if (t) { const n = t.getState()[name];
      const p = n && n.message && n.message.props ? n.message.props.batched_positions : undefined;
      if (p !== undefined && p !== last) { if (last !== null) window.__amcUpdates++; last = p; } }
    requestAnimationFrame(frame); };
  requestAnimationFrame(frame);
}"""
"""Counts, in the page, rendered frames and the frames in which the UAV's pose had changed (viser
applies scene messages once per rendered frame)."""


def bench_ui(mission_name: str = "setpoint", clients: int = 3, seconds: float = 60.0, controller: str = "mpc",
             out: Any = sys.stdout, browser: Any = None, predictor: str | None = "esn-rls") -> dict[str, Any]:
    """Fly a mission in the console with `clients` headless Chromium browsers connected for
    `seconds` of wall time. Returns (and prints) the real-time factor, missed ticks, the scene
    frames the server pushed, and per browser the websocket messages received, the frames
    rendered and the UAV pose updates applied per second. `browser`: a Playwright browser to
    open the pages in (default: launch /usr/bin/chromium headless)."""
    if browser is None:
        from playwright.sync_api import sync_playwright

        with sync_playwright() as pw:
            b = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
            try:
                return bench_ui(mission_name, clients, seconds, controller, out, b, predictor)
            finally:
                b.close()
    from amc.console.mission.schema import resolve_mission
    from amc.console.mission.workspace import compute_workspace

    overrides = [f'controller.name="{controller}"'] if controller else []
    if predictor:
        overrides.append(f'predictor.name="{predictor}"')
    mission = load_mission(resolve_mission(mission_name), overrides)
    # long enough that the flight outlives the measurement: the page probes around it wait on
    # renderer main threads, which a loaded machine can hold for tens of seconds
    mission = replace(mission, duration=max(mission.duration, seconds + 600.0))
    server = make_server("127.0.0.1", 0)
    ws = compute_workspace()
    session = Session(mission, safe_region=ws.region)
    app = ConsoleApp(server, session, ws)
    app.start()
    url = f"http://127.0.0.1:{server.get_port()}"
    uav_node = next(n for n in app.bodies.node_names if "/uav" in n)
    result: dict[str, Any] = {}
    try:
        pages, received = [], []
        for i in range(clients):
            page = browser.new_page(viewport={"width": 800, "height": 600})
            counter = {"n": 0}
            received.append(counter)

            def on_ws(sock: Any, counter: dict = counter) -> None:
                sock.on("framereceived", lambda _payload: counter.__setitem__("n", counter["n"] + 1))

            page.on("websocket", on_ws)
            page.goto(url)
            page.wait_for_function(f"window.__viserSceneTree && window.__viserSceneTree.getState()['{uav_node}']",
                                   timeout=60000)
            pages.append(page)
        for page in pages:
            page.evaluate(_COUNT_UPDATES_JS, uav_node)
        session.submit(Start())
        time.sleep(0.5)
        probe = "[window.__amcUpdates, window.__amcFrames, performance.now()]"
        p0 = [page.evaluate(probe) for page in pages]     # page-side counts use the page's clock
        t0, s0, f0, m0 = time.perf_counter(), session.runner.lab.t, app.frames, session.missed_ticks
        r0 = [c["n"] for c in received]
        deadline = t0 + seconds
        while time.perf_counter() < deadline:      # keep Playwright's event loop serving the pages
            pages[0].wait_for_timeout(max(1.0, min(500.0, 1000.0 * (deadline - time.perf_counter()))))
        t1, s1, f1, m1 = time.perf_counter(), session.runner.lab.t, app.frames, session.missed_ticks
        st = session.status      # the state at the end of the window, not after the probes below
        r1 = [c["n"] for c in received]
        p1 = [page.evaluate(probe) for page in pages]
        wall = t1 - t0
        page_s = [(b[2] - a[2]) / 1000.0 for a, b in zip(p0, p1)]
        result = {
            "clients": clients, "wall_s": wall, "sim_s": s1 - s0, "realtime_factor": (s1 - s0) / wall,
            "missed_ticks": m1 - m0, "server_frames_per_s": (f1 - f0) / wall,
            "ws_messages_per_s": [(b - a) / wall for a, b in zip(r0, r1)],
            "pose_updates_applied_per_s": [(b[0] - a[0]) / w for a, b, w in zip(p0, p1, page_s)],
            "rendered_fps": [(b[1] - a[1]) / w for a, b, w in zip(p0, p1, page_s)],
            "controller": st.controller, "predictor": st.predictor, "state": st.state,
        }
        for page in pages:
            page.close()
    finally:
        app.stop()
        server.stop()
    print(f"bench-ui: {clients} browser(s), {result['wall_s']:.1f} s wall, {result['sim_s']:.1f} s sim "
          f"({result['controller']} + {result['predictor']}): real-time factor {result['realtime_factor']:.3f}, missed ticks "
          f"{result['missed_ticks']}; scene frames pushed {result['server_frames_per_s']:.1f}/s; per browser: "
          f"websocket messages received {', '.join(f'{v:.1f}' for v in result['ws_messages_per_s'])}/s, "
          f"rendered {', '.join(f'{v:.1f}' for v in result['rendered_fps'])} fps, UAV pose updates applied "
          f"{', '.join(f'{v:.1f}' for v in result['pose_updates_applied_per_s'])}/s", file=out)
    return result
