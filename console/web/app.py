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
import inspect
import math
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
from amc.console.live.session import Session
from amc.console.live.targets import targets
from amc.console.live.views import Settings
from amc.console.mission.schema import MissionError, load_mission, mission_to_toml, parse_mission, shipped_missions
from amc.console.record.scene import BodyScene
from amc.console.registry import CONTROLLERS, PREDICTORS
from amc.console.web.scene_view import OVERVIEW, SceneView
from amc.console.web.server import NO_AUTH_WARNING, is_loopback, make_server
from amc.control.mpc.controller import MPCConfig
from amc.control.mpc.qp import BACKENDS
from amc.control.validate import ControlConfigError

__all__ = ["ConsoleApp", "serve", "RENDER_HZ"]

RENDER_HZ = 40.0
"""Rate of the render loop [Hz]."""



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


def _fmt(v: float, digits: int = 1) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:.{digits}f}"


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
        self._camera_mode: dict[int, str] = {}
        self._dragging: set[int] = set()
        self._shown_version = -1
        self._shown_mission: Any = None
        self._last_status = self._last_plot = self._last_camera = 0.0
        self._fan_handles: list[tuple[Any, Any]] = []
        self._shown_targets: list[Any] | None = None
        self._shown_mpc: Any = None
        self._target_handles: list[tuple[Any, Any]] = []
        with server.atomic():
            self.server.initial_camera.position = OVERVIEW[0]
            self.server.initial_camera.look_at = OVERVIEW[1]
            self.view = SceneView(server, session, workspace)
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
    def render_once(self) -> bool:
        """Push the latest snapshot to the scene (if new). Returns True if a frame was pushed."""
        return self.view.render(bool(self.handles["show_plan"].value))

    @property
    def bodies(self) -> BodyScene:
        """The MuJoCo bodies in the scene."""
        return self.view.bodies

    @property
    def frames(self) -> int:
        """Scene frames pushed [-]."""
        return self.view.frames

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
        h["show_workspace"].on_update(lambda ev: setattr(self.view.h_workspace, "visible", bool(h["show_workspace"].value)))

        def show_forecast(ev: Any) -> None:
            v = bool(h["show_forecast"].value)
            self.view.h_forecast.visible = v
            self.view.h_forecast_axes.visible = v

        def show_trace(ev: Any) -> None:
            v = bool(h["show_trace"].value)
            self.view.h_trace_act.visible = v
            self.view.h_trace_des.visible = v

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
                    self.view.place_workspace()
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
            self.view.update_cameras(self.session.snapshot, self._camera_mode)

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
          out: Any = None) -> tuple[Any, ConsoleApp]:
    """Start the console: load the mission, bind the server, start the threads, print the URL.
    With block=True, run until Ctrl-C. Raises MissionError or ConsoleError."""
    out = sys.stdout if out is None else out   # the stream of the call, not of the import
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
