"""The live session behind the web console: one Runner, a command queue, real-time pacing and
the snapshots the render loop draws from.

Threads (docs: /work/shared/ARCHITECTURE.md, "Threads in the web app"):

- The **simulation thread** (`Session.start`, or the caller of `Session.advance` in tests) owns
  the MuJoCo data, the controllers and the predictor. It drains the command queue between two
  control ticks, applies each command, steps `console.runner.Runner.tick()` unchanged and
  publishes immutable `Snapshot`, `Status`, `PlotData` and `Settings` objects by swapping one
  reference (a double buffer without a lock: readers keep whatever object they took).
- Everyone else (viser callbacks, the render loop) only calls `submit()` and reads the published
  objects and `notices`.

Pacing (STYLE item 7): a time accumulator gains wall time times the speed factor and pays one
control period per tick. When the simulation falls more than `MAX_LAG` behind, the excess is
dropped and counted as missed ticks (the real-time factor then shows it). `paced=False` (tests,
benchmarks) runs ticks as fast as `advance` is called.

With no command submitted, the session calls exactly what `Runner.run` calls, so the metrics
equal `amc run`'s for the same mission and seed (tests/console/test_session.py checks it).
"""

from __future__ import annotations

import collections
import math
import os
import queue
import threading
import time
import traceback
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

from amc.console.live.commands import (
    Command,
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
)
from amc.console.mission.schema import ControllerSpec, Mission, PredictorSpec, with_overrides
from amc.console.record.recorder import SessionRecorder, default_session_folder
from amc.console.registry import CONTROLLERS, PREDICTORS, make_controller, make_predictor
from amc.console.run.runner import PREDICTION_HORIZONS, Runner
from amc.control.frames import arm_base_to_world, euler_to_mat, mat_to_quat, quat_to_mat, world_to_arm_base
from amc.control.metrics import error_stats
from amc.control.mpc.controller import MPCConfig
from amc.control.predict.base import PredictorContext
from amc.control.reference.sequencer import PegInHoleRef
from amc.control.reference.trajectories import CircleRef, EllipseRef, SetpointRef, WaypointsRef
from amc.control.types import SafeRegion
from amc.sim.config import RotorNoiseConfig, SimConfigError
from amc.sim.peg_scene import has_task_objects, place_task_objects

__all__ = [
    "Session",
    "Snapshot",
    "Status",
    "PlotData",
    "Settings",
    "Notice",
    "targets",
    "with_target",
    "target_is_safe",
    "MAX_LAG",
    "PLOT_WINDOW",
    "TIMING_FIELDS",
    "comparable_metrics",
]

MAX_LAG = 0.1
"""Largest backlog of simulated time the pacing catches up on [s]; beyond it ticks are dropped."""
PLOT_WINDOW = 15.0
"""Time span of the live plots [s]."""
TRACE_WINDOW = 3.0
"""Time span of the end-effector trace in the scene [s]."""
SNAPSHOT_PERIOD = 1.0 / 90.0
"""Wall time between two published snapshots [s] (the render loop reads at 30-60 Hz)."""
STATUS_PERIOD = 0.25
"""Wall time between two published status objects [s]."""
PLOT_PERIOD = 0.5
"""Wall time between two published plot data sets [s]."""
PLOT_POINTS = 300
"""Points per plotted series (decimated)."""
TIMING_FIELDS = ("wall_time_s", "realtime_factor", "timing_us")
"""metrics.json fields that depend on the machine's speed, not on the simulation."""


def comparable_metrics(metrics: dict[str, Any]) -> dict[str, Any]:
    """metrics without wall-clock timing fields (those differ between two identical runs)."""
    out = {k: v for k, v in metrics.items() if k not in TIMING_FIELDS}
    if "qp" in out:
        out["qp"] = {k: v for k, v in out["qp"].items() if not k.startswith("solve_us")}
    return out


# ------------------------------------------------------------------------------ published state
@dataclass(frozen=True)
class Snapshot:
    """What the scene draws, copied at one instant. World frame [m], quaternions (w, x, y, z)."""

    seq: int
    """Increases with every published snapshot (the render loop skips repeats)."""
    t: float
    """Simulated time [s]."""
    xpos: np.ndarray
    """Body positions, shape (nbody, 3)."""
    xquat: np.ndarray
    """Body orientations, shape (nbody, 4)."""
    ee_pos: np.ndarray
    """End-effector, shape (3,)."""
    ee_ref: np.ndarray
    """Desired end-effector position now, shape (3,)."""
    forecast_pos: np.ndarray
    """Predicted UAV positions over the horizon, shape (N, 3)."""
    forecast_axes_pos: np.ndarray
    """Positions of a few forecast steps drawn as axes, shape (K, 3)."""
    forecast_axes_quat: np.ndarray
    """Their orientations, shape (K, 4)."""
    plan: np.ndarray | None
    """The MPC's planned end-effector path y_1..y_N mapped to the world with the forecast poses,
    shape (N, 3); None for controllers without a plan."""
    reference_tf: np.ndarray | None
    """The eq.-10 transformed reference y_ref(t+i) placed in the arm-base frame as it is now
    (where the arm must go, relative to its moving base), shape (N, 3); None without a plan."""
    trace_actual: np.ndarray
    """Recent end-effector positions, shape (K, 3)."""
    trace_desired: np.ndarray
    """Recent desired end-effector positions, shape (K, 3)."""
    fans: tuple[tuple[np.ndarray, np.ndarray, bool, float], ...]
    """Per fan: (origin, unit jet axis, enabled, speed at the target [m/s])."""
    layout: int = 0
    """Increases whenever bodies welded to the world move or change shape (the peg-in-hole
    objects placed, a new run's model): the scene then redraws them."""
    model: Any = None
    """The compiled model the poses belong to (read only: the scene takes its geometry)."""


@dataclass(frozen=True)
class Status:
    """Numbers for the status panel."""

    t: float
    """Simulated time [s]."""
    duration: float
    """Mission duration [s]."""
    state: str
    """'paused', 'running', 'finished', 'aborted' or 'error'."""
    phase: str
    """Mission phase in words."""
    rtf: float
    """Real-time factor over the last seconds (simulated / wall) [-]; NaN when paused."""
    missed_ticks: int
    """Ticks dropped because the simulation could not keep up (since the last reset)."""
    ee_err_mm: float
    """End-effector error now [mm]."""
    uav_err_mm: float
    """UAV distance from its hover setpoint now [mm]."""
    ee_stats: dict[str, float]
    """kappa, mu, sigma of the end-effector error over the metrics window so far [mm]."""
    uav_stats: dict[str, float]
    """kappa, mu, sigma of the UAV error over the metrics window so far [mm]."""
    qp_status: str
    """The MPC's last status ('ok', 'refined', 'fallback'), '-' for other controllers."""
    solve_us: float
    """The MPC's solve time in the last tick [us] (NaN for other controllers)."""
    pred_err_mm: float
    """Mean error of the 20-step forecasts over the last second [mm]."""
    controller: str
    predictor: str
    reason: str = ""
    """Why the run ended, if it was aborted."""


@dataclass(frozen=True)
class PlotData:
    """The live plots' series over the last PLOT_WINDOW seconds."""

    t: np.ndarray
    """[s], shape (K,)."""
    ee_err_mm: np.ndarray
    uav_err_mm: np.ndarray
    solve_us: np.ndarray
    """Controller wall time per tick [us] (the MPC's: all QP solves of the tick)."""


@dataclass(frozen=True)
class Settings:
    """The session's settings as the panels show them (every client the same)."""

    version: int
    """Increases whenever a setting changes."""
    mission: Mission
    """The current mission, with edited targets, controller, MPC weights and disturbances."""
    controller: str
    predictor: str
    mpc: MPCConfig
    """The MPC configuration (used by the 'mpc' controller, now or when switched to)."""
    speed: float
    running: bool
    gain_scale: tuple[float, float]
    """Translational and rotational autopilot gain scales [-]."""
    predictor_flags: dict[str, bool]
    """Boolean switches the running predictor exposes (e.g. {'rls_enabled': True})."""
    recording: bool = False
    """A session recording is being written."""


@dataclass(frozen=True)
class Notice:
    """A message for the operator: level 'info', 'warning' or 'error'; client None: everyone."""

    level: str
    title: str
    text: str
    client: int | None = None


# ------------------------------------------------------------------------------ targets
PEG_TARGETS = ("pick", "hole")
"""The peg-in-hole reference's editable points, in `targets()` order: the pen's grasp point and
the rim centre (each moves its physical object too)."""


def targets(mission: Mission) -> list[tuple[float, float, float]]:
    """The reference's editable points, world frame [m]: the setpoint, the ellipse or circle
    centre, every waypoint, or the peg-in-hole task's pick (the pen's grasp point) and hole (the
    rim centre)."""
    ref = mission.reference
    if isinstance(ref, SetpointRef):
        return [tuple(ref.position)]
    if isinstance(ref, (EllipseRef, CircleRef)):
        return [tuple(ref.centre)]
    if isinstance(ref, WaypointsRef):
        return [tuple(w.position) for w in ref.waypoints]
    if isinstance(ref, PegInHoleRef):
        return [tuple(getattr(ref, name)) for name in PEG_TARGETS]
    return []


def with_target(mission: Mission, index: int, p: tuple[float, float, float]) -> Mission:
    """The mission with target `index` moved to p [m] (not validated). Raises CommandError."""
    ref = mission.reference
    n = len(targets(mission))
    if not 0 <= index < n:
        raise CommandError("target index", index, f"must be in [0, {n - 1}] for a {ref.kind} reference")
    p = tuple(float(v) for v in p)
    if isinstance(ref, SetpointRef):
        new = replace(ref, position=p)
    elif isinstance(ref, (EllipseRef, CircleRef)):
        new = replace(ref, centre=p)
    elif isinstance(ref, PegInHoleRef):
        new = replace(ref, **{PEG_TARGETS[index]: p})   # validated by PegInHoleRef (ControlConfigError)
    else:
        wps = list(ref.waypoints)
        wps[index] = replace(wps[index], position=p)
        new = replace(ref, waypoints=tuple(wps))
    return replace(mission, reference=new)


def target_is_safe(mission: Mission, region: SafeRegion) -> bool:
    """True if every key point of the reference lies in the safe region at nominal hover
    (control.frames.world_to_arm_base with the mission's hover pose)."""
    rot = euler_to_mat(0.0, 0.0, mission.yaw)
    pts = mission.reference.build().key_points()
    p_delta = world_to_arm_base(pts, np.asarray(mission.hover), rot)
    return bool(np.all(region.distances(p_delta) >= 0.0))


# ------------------------------------------------------------------------------ handovers
class _ControllerHandover:
    """A controller switched in flight: its first step resets it with that tick's measurement
    and reference (Controller.reset: no jump in the command), then it runs on its own."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.name = inner.name

    def reset(self, meas: Any, ref: Any) -> None:
        self.inner.reset(meas, ref)

    def step(self, meas: Any, ref: Any, forecast: Any) -> Any:
        self.inner.reset(meas, ref)
        return self.inner.step(meas, ref, forecast)

    def stats(self) -> dict[str, Any]:
        return self.inner.stats()


class _PredictorHandover:
    """A predictor switched in flight: reset from the first measurement it is given."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.name = inner.name
        self.causal = getattr(inner, "causal", True)

    def reset(self, meas: Any) -> None:
        self.inner.reset(meas)

    def update(self, meas: Any) -> None:
        self.inner.reset(meas)
        self.inner.update(meas)

    def forecast(self, n: int) -> Any:
        return self.inner.forecast(n)

    def stats(self) -> dict[str, Any]:
        return self.inner.stats()


PREDICTOR_FLAGS = ("rls_enabled",)
"""Boolean predictor attributes the console offers as switches, when a predictor has them."""


def _predictor_flags(pred: Any) -> dict[str, bool]:
    return {k: bool(getattr(pred, k)) for k in PREDICTOR_FLAGS if isinstance(getattr(pred, k, None), bool)}


def _mpc_params(cfg: MPCConfig) -> dict[str, Any]:
    """The fields of cfg that differ from the defaults (what a mission file needs)."""
    default = MPCConfig()
    return {f.name: getattr(cfg, f.name) for f in fields(MPCConfig) if getattr(cfg, f.name) != getattr(default, f.name)}


# ------------------------------------------------------------------------------ the session
class Session:
    """A live, operable run of one mission.

    Args:
        mission: the validated mission to start with.
        safe_region: the arm's safe workspace (default: `amc.console.mission.workspace.compute_workspace()`'s).
        paced: keep real time (times the speed factor) in the thread; False runs flat out.
        speed: initial speed factor [-].
    """

    def __init__(self, mission: Mission, safe_region: SafeRegion | None = None, paced: bool = True,
                 speed: float = 1.0) -> None:
        if safe_region is None:
            from amc.console.mission.workspace import compute_workspace

            safe_region = compute_workspace().region
        self.region = safe_region
        self.paced = paced
        self._queue: queue.SimpleQueue[Command] = queue.SimpleQueue()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.notices: collections.deque[Notice] = collections.deque(maxlen=200)
        """Messages for the operator; the app pops them from the left."""
        self.speed = float(speed)
        self.gain_scale = (1.0, 1.0)
        self._version = 0
        self.ticks_total = 0
        """Control ticks run since the session started (all missions) [-]."""
        self.recordings_root = Path(os.environ.get("AMC_RECORDINGS_DIR", "recordings"))
        """Where recordings are saved, one timestamped folder each."""
        self.workspace: Any = None
        """The workspace (its cloud goes into a recording's scene); set by the app."""
        self.recorder: SessionRecorder | None = None
        """The recording in progress, if any."""
        self.last_recording: SessionRecorder | None = None
        """The last finished recording (for the download button)."""
        self._finishing: list[threading.Thread] = []
        self.layout = 0
        """Version of the static world: bumped when the task objects move or a run starts on a
        new model (Snapshot.layout)."""
        self._load(mission)

    # -- public, any thread ----------------------------------------------------------------------
    def submit(self, cmd: Command) -> None:
        """Enqueue a command for the simulation thread (never blocks)."""
        self._queue.put(cmd)
        self._wake.set()

    @property
    def snapshot(self) -> Snapshot:
        """The latest published snapshot."""
        return self._snapshot

    @property
    def status(self) -> Status:
        """The latest published status."""
        return self._status

    @property
    def plots(self) -> PlotData:
        """The latest published plot data."""
        return self._plots

    @property
    def settings(self) -> Settings:
        """The latest published settings."""
        return self._settings

    def start(self) -> None:
        """Start the simulation thread (paused until a Start command)."""
        if self._thread is not None:
            return
        self._thread = threading.Thread(target=self._loop, name="amc-sim", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the simulation thread; a recording in progress is closed with all its files."""
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None
        if self.recorder is not None:
            self._stop_recording(background=False)
        for t in self._finishing:
            t.join(timeout)

    # -- simulation thread -----------------------------------------------------------------------
    def advance(self, ticks: int) -> int:
        """Drain the queue and, if running, run up to `ticks` control ticks now, draining between ticks
        (unpaced; for tests and benchmarks, or from the simulation thread). Returns the ticks run."""
        start = self.ticks_total
        self.drain()
        while self.ticks_total - start < ticks and self._state == "running":
            if not self._tick():
                break
            self.drain()
        self._publish(force=True)
        return self.ticks_total - start

    def drain(self) -> None:
        """Apply every queued command (simulation thread only). Of several SetTarget commands
        for one target in the queue, only the last is applied (a drag sends one per frame)."""
        cmds: list[Command] = []
        while True:
            try:
                cmds.append(self._queue.get_nowait())
            except queue.Empty:
                break
        if not cmds:
            return
        last_target = {c.index: i for i, c in enumerate(cmds) if isinstance(c, SetTarget)}
        for i, cmd in enumerate(cmds):
            if isinstance(cmd, SetTarget) and last_target.get(cmd.index) != i:
                continue
            self._apply_safely(cmd)

    def metrics(self) -> dict[str, Any]:
        """metrics.json of the run so far (as `amc run` writes it; wall time of the ticks run)."""
        return self.runner.metrics(self._tick_wall)

    # -- internals -------------------------------------------------------------------------------
    def _load(self, mission: Mission) -> None:
        """(Re)build the runner for `mission`, paused at t = 0. A recording in progress is closed
        and a new one started for the new run (one recording covers one run)."""
        runner = Runner(mission, safe_region=self.region)
        recording = getattr(self, "recorder", None) is not None
        if recording:
            self._stop_recording()
        self.runner = runner
        self.mission = mission
        self.layout += 1                  # a new model: the scene redraws the static bodies
        self._params = {mission.controller.name: dict(mission.controller.params)}
        if mission.controller.name == "mpc":
            self.mpc_config = MPCConfig(**mission.controller.params)
        elif not hasattr(self, "mpc_config"):
            self.mpc_config = MPCConfig()
        self._state = "paused"
        self._reason = ""
        self._acc = 0.0
        self.missed_ticks = 0
        self._tick_wall = 0.0
        n = runner.n_ticks
        self._solve_us = np.full(n, np.nan)
        self._rtf_hist: collections.deque[tuple[float, float]] = collections.deque(maxlen=64)
        self._seq = getattr(self, "_seq", 0)
        self._last_snap = self._last_status = self._last_plot = -math.inf
        self.gain_scale = (1.0, 1.0)
        if recording:
            self._start_recording()
        self._publish(force=True)
        self._publish_settings()

    # -- recording -------------------------------------------------------------------------------
    def _start_recording(self) -> None:
        if self.recorder is not None:
            return
        rec = SessionRecorder(on_error=lambda msg: self._notify("error", "Recording failed", msg),
                              workspace=self.workspace)
        folder = default_session_folder(self.mission.name, root=self.recordings_root)
        if not rec.start(folder, self.runner):
            raise CommandError("record", str(folder), f"cannot record there: {rec.error}")
        self.recorder = rec
        self._notify("info", "Recording", f"to {folder}")

    def _stop_recording(self, background: bool = True) -> None:
        """Close the recording; its scene file takes a second or two, so by default off this thread."""
        rec, self.recorder = self.recorder, None
        if rec is None:
            return
        metrics = self.runner.metrics(self._tick_wall)

        def finish() -> None:
            folder = rec.stop(metrics)
            if rec.error is None and folder is not None:
                self.last_recording = rec
                self._notify("info", "Recording saved", f"{folder} (Download gives it as a zip)")

        if background:
            t = threading.Thread(target=finish, name="amc-recording-stop", daemon=True)
            self._finishing = [x for x in self._finishing if x.is_alive()] + [t]
            t.start()
        else:
            finish()

    def _loop(self) -> None:
        last = time.perf_counter()
        while not self._stop.is_set():
            try:
                self.drain()
                now = time.perf_counter()
                if self._state != "running":
                    last = now
                    self._acc = 0.0
                    self._publish()
                    self._wake.wait(0.05)
                    self._wake.clear()
                    continue
                dt = self.runner.dt
                if not self.paced:
                    self._tick()
                    self.drain()
                    self._publish()
                    continue
                self._acc += (now - last) * self.speed
                last = now
                t_batch = now
                while self._acc >= dt and self._state == "running":
                    self._tick()
                    self._acc -= dt
                    if not self._queue.empty():
                        self.drain()
                    if time.perf_counter() - t_batch > 0.05:   # let the rest of the loop breathe
                        break
                if self._acc > MAX_LAG:
                    dropped = int(self._acc / dt)
                    self.missed_ticks += dropped
                    self._acc -= dropped * dt
                self._publish()
                wait = (dt - self._acc) / self.speed
                if wait > 2e-4:
                    self._wake.wait(wait)
                    self._wake.clear()
            except Exception as exc:  # never die: report, pause, go on
                self._state = "paused"
                self._notify("error", "Simulation error", f"{type(exc).__name__}: {exc} (paused)")
                traceback.print_exc()

    def _tick(self) -> bool:
        r = self.runner
        w0 = time.perf_counter()
        try:
            more = r.tick()
        except Exception as exc:
            self._state = "error"
            self._reason = f"{type(exc).__name__}: {exc}"
            self._notify("error", "Simulation error", f"the tick raised {self._reason}; reset to fly again")
            traceback.print_exc()
            self._publish(force=True)
            return False
        self._tick_wall += time.perf_counter() - w0
        self.ticks_total += 1
        if isinstance(r.controller, _ControllerHandover):
            r.controller = r.controller.inner
        if isinstance(r.predictor, _PredictorHandover):
            r.predictor = r.predictor.inner
        k = r.telemetry.k
        if 0 < k <= len(self._solve_us):
            self._solve_us[k - 1] = getattr(r.controller, "last_solve_us", math.nan)
        if not more:
            if r.status != "ok":
                self._state = "aborted"
                self._reason = r.reason
                self._notify("error", "Run aborted", r.reason)
            else:
                self._state = "finished"
                m = r.metrics(self._tick_wall)
                self._notify("info", "Mission finished",
                             f"EE kappa/mu/sigma {m['ee_mm']['kappa']:.1f}/{m['ee_mm']['mu']:.1f}/"
                             f"{m['ee_mm']['sigma']:.1f} mm; reset or start to fly again")
            self._publish(force=True)
            self._publish_settings()
        return more

    def _notify(self, level: str, title: str, text: str, client: int | None = None) -> None:
        self.notices.append(Notice(level, title, text, client))

    def _apply_safely(self, cmd: Command) -> None:
        try:
            self._apply(cmd)
        except (ValueError, KeyError, IndexError, TypeError) as exc:
            # MissionError, ControlConfigError, SimConfigError and CommandError are ValueErrors
            # whose messages name the field, the value and the allowed range.
            self._notify("error", f"{type(cmd).__name__} rejected", str(exc), getattr(cmd, "client", None))
        except Exception as exc:
            self._notify("error", f"{type(cmd).__name__} failed", f"{type(exc).__name__}: {exc}",
                         getattr(cmd, "client", None))
            traceback.print_exc()
        self._publish_settings()

    def _apply(self, cmd: Command) -> None:
        handler = self._HANDLERS.get(type(cmd))
        if handler is None:
            raise CommandError("command", type(cmd).__name__, "is not a console command")
        handler(self, cmd)

    # -- command handlers (one per command type; `_HANDLERS` maps them) --------------------------
    def _on_start(self, cmd: Start) -> None:
        if self._state in ("finished", "aborted", "error"):
            self._load(self.mission)
            self._notify("info", "Restarted", f"{self.mission.name} from t = 0")
        if self._state != "running":
            self._rtf_hist.clear()      # the real-time factor measures flying time, not the pause before
        self._state = "running"

    def _on_pause(self, cmd: Pause) -> None:
        if self._state == "running":
            self._state = "paused"

    def _on_step(self, cmd: Step) -> None:
        if self._state == "running":
            self._state = "paused"
        for _ in range(cmd.ticks):
            if self._state != "paused" or not self._tick():
                break
        self._publish(force=True)

    def _on_reset(self, cmd: Reset) -> None:
        self._load(self.mission)

    def _on_speed(self, cmd: SetSpeed) -> None:
        self.speed = cmd.factor

    def _on_load(self, cmd: LoadMission) -> None:
        self._load(cmd.mission)
        self._notify("info", "Mission loaded", f"{cmd.mission.name}: {cmd.mission.description}"[:300])

    def _on_predictor_flag(self, cmd: SetPredictorFlag) -> None:
        r = self.runner
        pred = getattr(r.predictor, "inner", r.predictor)
        if cmd.name not in _predictor_flags(pred):
            raise CommandError("predictor flag", cmd.name, f"predictor {r.predictor_name} has no such switch")
        setattr(pred, cmd.name, bool(cmd.value))

    def _on_recording(self, cmd: SetRecording) -> None:
        if cmd.on:
            self._start_recording()
        else:
            self._stop_recording()

    def _on_gain_scale(self, cmd: SetGainScale) -> None:
        self.runner.lab.set_gain_scale(cmd.translational, cmd.rotational)
        self.gain_scale = (cmd.translational, cmd.rotational)

    def _set_target(self, cmd: SetTarget) -> None:
        if isinstance(self.mission.reference, PegInHoleRef):
            try:
                self._move_task_object(cmd)
            except ValueError:
                if not cmd.dragging:
                    raise
            return
        old = targets(self.mission)
        if not 0 <= cmd.index < len(old):
            raise CommandError("target index", cmd.index, f"must be in [0, {len(old) - 1}]")
        a = np.asarray(old[cmd.index], float)
        b = np.asarray(cmd.position, float)
        want = with_target(self.mission, cmd.index, tuple(b))
        if target_is_safe(want, self.region):
            new, clamped = want, False
        else:
            # the largest step from the current target towards the request that stays safe
            # (the set of safe targets is convex, so bisection finds its border on the segment)
            lo, hi = 0.0, 1.0
            for _ in range(30):
                mid = 0.5 * (lo + hi)
                if target_is_safe(with_target(self.mission, cmd.index, tuple(a + mid * (b - a))), self.region):
                    lo = mid
                else:
                    hi = mid
            p = a + lo * (b - a)
            new, clamped = with_target(self.mission, cmd.index, tuple(p)), True
            for digits in (4, 6):   # a rounder number for the mission file, if it is still safe
                cand = with_target(self.mission, cmd.index, tuple(np.round(p, digits)))
                if target_is_safe(cand, self.region):
                    new = cand
                    break
        # validated; the points are inside the safe region, itself inside the reachable
        # workspace, so the slow IK check of every point is skipped: a drag must not stall the tick
        new = with_overrides(new, check_reach=False)
        self.mission = new
        r = self.runner
        r.mission = new
        r.trajectory = new.reference.build()
        if clamped:
            got = targets(new)[cmd.index]
            self._notify("warning", "Target kept in the workspace",
                         f"{[round(v, 3) for v in cmd.position]} m is outside the arm's safe workspace at nominal "
                         f"hover{' (the whole ellipse must fit)' if cmd.index == 0 and len(old) == 1 and not isinstance(new.reference, SetpointRef) else ''}; "
                         f"clamped to {[round(v, 3) for v in got]} m", cmd.client)

    def _move_task_object(self, cmd: SetTarget) -> None:
        """Move the peg-in-hole task's pick (index 0) or hole (1): the mission's point and the
        physical object with it (the bracket with the pen, or the hollow cylinder).

        Allowed before the approach starts: paused at t = 0 (also after a Reset) or while the
        vehicle settles at its start point (sequencer phase `settle`). Later the pen may be in
        the fingers, so the move is refused; a Reset goes back to t = 0 with the edited mission.
        A point that puts the task outside the safe workspace, or objects that would overlap
        each other, the floor or the vehicle, are refused too; nothing moves then (CommandError,
        ControlConfigError or SimConfigError naming the field)."""
        if not 0 <= cmd.index < len(PEG_TARGETS):
            raise CommandError("target index", cmd.index,
                               f"must be in [0, {len(PEG_TARGETS) - 1}] for a peg-in-hole reference")
        name = PEG_TARGETS[cmd.index]
        field_ = f"reference.{name}"
        shown = [round(float(v), 4) for v in cmd.position]
        r = self.runner
        phase = getattr(r.trajectory, "phase", "settle")
        started = r.telemetry.k > 0
        if self._state in ("finished", "aborted", "error") or \
                (started and (phase != "settle" or getattr(r.trajectory, "failure", None) is not None)):
            raise CommandError(field_, shown, f"the task objects can be moved only before the approach starts "
                                              f"(now: {phase}); press Reset to move them at t = 0")
        p = tuple(round(float(v), 6) for v in cmd.position)     # a micrometre: a round number for the file
        want = with_target(self.mission, cmd.index, p)                 # ControlConfigError if invalid
        if not target_is_safe(want, self.region):
            raise CommandError(field_, shown, "puts a point of the task (grasp, lift, transport, insert) outside the "
                                              "arm's safe workspace at nominal hover; not moved")
        want = with_overrides(want, check_reach=False)   # inside the safe region, itself inside the reachable one
        ref = want.reference
        if has_task_objects(r.lab.model):
            try:
                place_task_objects(r.lab.model, r.lab.data, ref.pick, ref.hole, ref.tip_below_grasp)
            except SimConfigError as exc:          # nothing moved
                raise CommandError(exc.field, exc.value, exc.allowed) from exc
        self.mission = want
        r.mission = want
        r.set_trajectory(ref.build())              # the runner feeds the new sequencer from the next tick
        self.layout += 1
        self._publish(force=True)

    def _switch_controller(self, cmd: SwitchController) -> None:
        name = cmd.name
        if name not in CONTROLLERS:
            raise CommandError("controller", name, f"must be one of {', '.join(CONTROLLERS)}")
        r = self.runner
        params = _mpc_params(self.mpc_config) if name == "mpc" else self._params.get(name, {})
        ctrl = make_controller(name, params, r.context)
        r.controller = ctrl if r.telemetry.k == 0 else _ControllerHandover(ctrl)
        r.controller_name = name
        self.mission = replace(self.mission, controller=ControllerSpec(name, dict(params)))
        r.mission = self.mission

    def _switch_predictor(self, cmd: SwitchPredictor) -> None:
        name = cmd.name
        if name not in PREDICTORS:
            raise CommandError("predictor", name, f"must be one of {', '.join(PREDICTORS)}")
        r = self.runner
        params = self.mission.predictor.params if name == self.mission.predictor.name else {}
        pred = make_predictor(name, params, PredictorContext(dt=r.dt))
        r.predictor = pred if r.telemetry.k == 0 else _PredictorHandover(pred)
        r.predictor_name = name
        self.mission = replace(self.mission, predictor=PredictorSpec(name, dict(params)))
        r.mission = self.mission

    def _update_mpc(self, cmd: UpdateMPC) -> None:
        changes = dict(cmd.changes)
        names = {f.name for f in fields(MPCConfig)}
        for k in changes:
            if k not in names:
                raise CommandError(f"mpc.{k}", changes[k], f"unknown MPC field; allowed: {', '.join(sorted(names))}")
        cfg = replace(self.mpc_config, **changes)   # validates: ControlConfigError names mpc.<field>
        self.mpc_config = cfg
        ctrl = getattr(self.runner.controller, "inner", self.runner.controller)
        if hasattr(ctrl, "update_config") and self.runner.controller_name == "mpc":
            ctrl.update_config(cfg)
        if self.mission.controller.name == "mpc":
            self.mission = replace(self.mission, controller=ControllerSpec("mpc", _mpc_params(cfg)))
            self.runner.mission = self.mission

    def _set_fan(self, cmd: SetFan) -> None:
        fans = self.runner.lab.wind.fans
        if not 0 <= cmd.index < len(fans):
            raise CommandError("fan", cmd.index, f"this mission has {len(fans)} fan(s)")
        fans[cmd.index].enabled = bool(cmd.enabled)
        fans[cmd.index].speed = float(cmd.speed)
        wind = self.mission.wind
        cfgs = list(wind.fans)
        cfgs[cmd.index] = replace(cfgs[cmd.index], enabled=bool(cmd.enabled), speed=float(cmd.speed))
        self.mission = replace(self.mission, wind=replace(wind, fans=tuple(cfgs)))
        self.runner.mission = self.mission

    def _set_rotor_noise(self, cmd: SetRotorNoise) -> None:
        cfg = RotorNoiseConfig(enabled=bool(cmd.enabled), relative_std=cmd.relative_std,
                               corner_hz=self.mission.rotor_noise.corner_hz)
        self.runner.lab.set_rotor_noise(cfg)
        self.mission = replace(self.mission, rotor_noise=cfg)
        self.runner.mission = self.mission

    def _set_sensor_noise(self, cmd: SetSensorNoise) -> None:
        enabled = cmd.enabled
        cfg = replace(self.mission.sensors, enabled=bool(enabled))
        self.runner.lab.set_sensors(cfg)
        self.mission = replace(self.mission, sensors=cfg)
        self.runner.mission = self.mission

    _HANDLERS: dict[type, Callable[["Session", Any], None]] = {
        Start: _on_start, Pause: _on_pause, Step: _on_step, Reset: _on_reset, SetSpeed: _on_speed,
        LoadMission: _on_load, SetTarget: _set_target, SwitchController: _switch_controller,
        SwitchPredictor: _switch_predictor, SetPredictorFlag: _on_predictor_flag, UpdateMPC: _update_mpc,
        SetFan: _set_fan, SetRotorNoise: _set_rotor_noise, SetSensorNoise: _set_sensor_noise,
        SetRecording: _on_recording, SetGainScale: _on_gain_scale,
    }
    """The handler of each command type."""

    # -- publication -----------------------------------------------------------------------------
    def _publish_settings(self) -> None:
        r = self.runner
        self._version += 1
        pred = getattr(r.predictor, "inner", r.predictor)
        self._settings = Settings(
            version=self._version, mission=self.mission, controller=r.controller_name, predictor=r.predictor_name,
            mpc=self.mpc_config, speed=self.speed, running=self._state == "running", gain_scale=self.gain_scale,
            predictor_flags=_predictor_flags(pred), recording=getattr(self, "recorder", None) is not None,
        )

    def _publish(self, force: bool = False) -> None:
        now = time.perf_counter()
        if force or now - self._last_snap >= SNAPSHOT_PERIOD:
            self._last_snap = now
            self._snapshot = self._make_snapshot()
        if force or now - self._last_status >= STATUS_PERIOD:
            self._last_status = now
            self._rtf_hist.append((now, self.runner.lab.t))
            self._status = self._make_status(now)
        if force or now - self._last_plot >= PLOT_PERIOD:
            self._last_plot = now
            self._plots = self._make_plots()

    def _make_snapshot(self) -> Snapshot:
        r = self.runner
        lab = r.lab
        d = lab.data
        self._seq += 1
        k = r.telemetry.k
        a = r.telemetry.arrays
        uav_pos = np.array(lab.uav_pos)
        uav_rot = quat_to_mat(np.array(lab.uav_quat))
        fc = getattr(r, "last_forecast", None)
        if fc is not None and k > 0:
            fpos = np.array(fc.pos)
            sel = np.unique(np.linspace(0, len(fpos) - 1, 5).astype(int))
            fax_pos = fpos[sel]
            fax_quat = np.array([mat_to_quat(fc.rot[i]) for i in sel])
        else:
            fpos = uav_pos[None, :].copy()
            fax_pos, fax_quat = fpos.copy(), np.array([[1.0, 0.0, 0.0, 0.0]])
        plan = ref_tf = None
        ctrl = getattr(r.controller, "inner", r.controller)
        if k > 0 and fc is not None and hasattr(ctrl, "last_prediction") and hasattr(ctrl, "reference"):
            try:
                y = np.asarray(ctrl.last_prediction)
                n = min(len(y), len(fc.pos))
                plan = np.array([arm_base_to_world(y[i], fc.pos[i], fc.rot[i]) for i in range(n)])
                ref = r.reference_window(float(a["t"][k - 1]))
                ref_tf = arm_base_to_world(ctrl.reference(None, ref, fc), uav_pos, uav_rot)
            except Exception:  # a diagnostic only: never let it disturb the run
                plan = ref_tf = None
        n_tr = int(TRACE_WINDOW / r.dt)
        lo = max(0, k - n_tr)
        step = max(1, (k - lo) // 150)
        tr_a = np.array(a["ee_pos"][lo:k:step])
        tr_d = np.array(a["ee_ref"][lo:k:step])
        ee_ref = np.array(a["ee_ref"][k - 1]) if k > 0 else np.asarray(r.trajectory.sample(np.zeros(1))[0][0])
        fans = tuple((f.origin.copy(), f.axis.copy(), bool(f.enabled), float(f.speed)) for f in lab.wind.fans)
        return Snapshot(seq=self._seq, t=float(lab.t), xpos=d.xpos.copy(), xquat=d.xquat.copy(),
                        ee_pos=np.array(lab.ee_pos), ee_ref=ee_ref, forecast_pos=fpos, forecast_axes_pos=fax_pos,
                        forecast_axes_quat=fax_quat, plan=plan, reference_tf=ref_tf, trace_actual=tr_a,
                        trace_desired=tr_d, fans=fans, layout=self.layout, model=lab.model)

    def _phase(self) -> str:
        m, r = self.mission, self.runner
        if self._state == "finished":
            return "finished"
        if self._state in ("aborted", "error"):
            return f"{self._state}: {self._reason}"
        t = r.lab.t
        parts = []
        end = m.metrics.end if m.metrics.end is not None else m.duration
        if t < m.metrics.start:
            parts.append(f"settling (metrics from {m.metrics.start:g} s)")
        elif t <= end:
            parts.append("metrics window")
        else:
            parts.append("after the metrics window")
        if m.gain_schedule and r.lab.gain_phase >= 0:
            ph = m.gain_schedule[r.lab.gain_phase]
            parts.append(f"gains {ph.label or r.lab.gain_phase} (x{ph.translational:g}/x{ph.rotational:g})")
        if isinstance(m.reference, WaypointsRef):
            traj = r.trajectory
            i = int(np.clip(np.searchsorted(traj.end_hold, t, side="right"), 0, len(traj.points) - 1))
            parts.append(f"waypoint {i + 1}/{len(traj.points)}")
        task_phase = getattr(r.trajectory, "phase", None)     # the peg-in-hole sequencer
        if isinstance(task_phase, str):
            failure = getattr(r.trajectory, "failure", None)
            parts.append(f"task: {task_phase}" + (f" (failed: {failure})" if failure else ""))
        return ", ".join(parts)

    def _make_status(self, now: float) -> Status:
        r = self.runner
        m = self.mission
        k = r.telemetry.k
        a = r.telemetry.arrays
        hover = np.asarray(m.hover)
        if k > 0:
            ee_err = float(np.linalg.norm(a["ee_ref"][k - 1] - a["ee_pos"][k - 1]) * 1000.0)
            uav_err = float(np.linalg.norm(a["uav_pos"][k - 1] - hover) * 1000.0)
            t = a["t"][:k]
            end = m.metrics.end if m.metrics.end is not None else m.duration
            win = (t >= m.metrics.start) & (t <= end + 1e-9)
            ee_stats = error_stats(a["ee_ref"][:k][win], a["ee_pos"][:k][win])
            uav_stats = error_stats(np.broadcast_to(hover, (int(win.sum()), 3)), a["uav_pos"][:k][win])
            h = PREDICTION_HORIZONS[-1]
            lo = max(0, k - 1 - int(1.0 / r.dt) - h)
            src = np.arange(lo, k - h)
            j = len(PREDICTION_HORIZONS) - 1
            if len(src):
                d = a["forecast_pos"][src, 3 * j: 3 * j + 3] - a["uav_pos"][src + h]
                pred_err = float(np.mean(np.linalg.norm(d, axis=1)) * 1000.0)
            else:
                pred_err = math.nan
        else:
            ee_err = uav_err = pred_err = math.nan
            ee_stats = uav_stats = error_stats(np.zeros((0, 3)), np.zeros((0, 3)))
        rtf = math.nan
        if self._state == "running" and len(self._rtf_hist) >= 2:
            w0, s0 = self._rtf_hist[max(0, len(self._rtf_hist) - 9)]
            w1, s1 = self._rtf_hist[-1]
            if w1 > w0 and s1 >= s0:
                rtf = (s1 - s0) / (w1 - w0)
        ctrl = getattr(r.controller, "inner", r.controller)
        return Status(
            t=float(r.lab.t), duration=m.duration, state=self._state, phase=self._phase(), rtf=rtf,
            missed_ticks=self.missed_ticks, ee_err_mm=ee_err, uav_err_mm=uav_err, ee_stats=ee_stats,
            uav_stats=uav_stats, qp_status=str(getattr(ctrl, "last_status", "-")),
            solve_us=float(getattr(ctrl, "last_solve_us", math.nan)), pred_err_mm=pred_err,
            controller=r.controller_name, predictor=r.predictor_name, reason=self._reason,
        )

    def _make_plots(self) -> PlotData:
        r = self.runner
        k = r.telemetry.k
        a = r.telemetry.arrays
        lo = max(0, k - int(PLOT_WINDOW / r.dt))
        step = max(1, (k - lo) // PLOT_POINTS)
        sl = slice(lo, k, step)
        hover = np.asarray(self.mission.hover)
        solve = self._solve_us[sl]
        ctrl_us = a["controller_us"][sl]
        return PlotData(
            t=np.array(a["t"][sl]),
            ee_err_mm=np.linalg.norm(a["ee_ref"][sl] - a["ee_pos"][sl], axis=1) * 1000.0,
            uav_err_mm=np.linalg.norm(a["uav_pos"][sl] - hover, axis=1) * 1000.0,
            solve_us=np.where(np.isfinite(solve), solve, ctrl_us),
        )
