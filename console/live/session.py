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
from dataclasses import fields, replace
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
from amc.console.live.handover import ControllerHandover, PredictorHandover, mpc_params, predictor_flags
from amc.console.live.targets import PEG_TARGETS, target_is_safe, targets, with_target
from amc.console.live.views import (
    Notice,
    PlotData,
    Settings,
    Snapshot,
    Status,
    make_plots,
    make_snapshot,
    make_status,
    realtime_factor,
)
from amc.console.mission.schema import ControllerSpec, Mission, PredictorSpec, with_overrides
from amc.console.record.recorder import SessionRecorder, default_session_folder
from amc.console.registry import CONTROLLERS, PREDICTORS, make_controller, make_predictor
from amc.console.run.runner import Runner
from amc.control.mpc.controller import MPCConfig
from amc.control.predict.base import PredictorContext
from amc.control.reference.sequencer import PegInHoleRef
from amc.control.reference.trajectories import SetpointRef
from amc.control.types import SafeRegion
from amc.sim.config import RotorNoiseConfig, SimConfigError
from amc.sim.peg_scene import has_task_objects, place_task_objects

__all__ = ["Session", "MAX_LAG"]

MAX_LAG = 0.1
"""Largest backlog of simulated time the pacing catches up on [s]; beyond it ticks are dropped."""
SNAPSHOT_PERIOD = 1.0 / 90.0
"""Wall time between two published snapshots [s] (the render loop reads at 30-60 Hz)."""
STATUS_PERIOD = 0.25
"""Wall time between two published status objects [s]."""
PLOT_PERIOD = 0.5
"""Wall time between two published plot data sets [s]."""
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
        runner.supervisor.on_event = lambda e: self._notify(  # the failsafe took or gave back the arm
            "warning" if e.kind == "trip" else "info", f"Supervisor: {e.kind}", f"t = {e.t:.2f} s: {e.text}")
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
        if isinstance(r.controller, ControllerHandover):
            r.controller = r.controller.inner
        if isinstance(r.predictor, PredictorHandover):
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
        if cmd.name not in predictor_flags(pred):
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
        params = mpc_params(self.mpc_config) if name == "mpc" else self._params.get(name, {})
        ctrl = make_controller(name, params, r.context)
        r.controller = ctrl if r.telemetry.k == 0 else ControllerHandover(ctrl)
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
        r.predictor = pred if r.telemetry.k == 0 else PredictorHandover(pred)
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
            self.mission = replace(self.mission, controller=ControllerSpec("mpc", mpc_params(cfg)))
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
            predictor_flags=predictor_flags(pred), recording=getattr(self, "recorder", None) is not None,
        )

    def _publish(self, force: bool = False) -> None:
        now = time.perf_counter()
        if force or now - self._last_snap >= SNAPSHOT_PERIOD:
            self._last_snap = now
            self._snapshot = self._make_snapshot()
        if force or now - self._last_status >= STATUS_PERIOD:
            self._last_status = now
            self._rtf_hist.append((now, self.runner.lab.t))
            self._status = self._make_status()
        if force or now - self._last_plot >= PLOT_PERIOD:
            self._last_plot = now
            self._plots = self._make_plots()

    def _make_snapshot(self) -> Snapshot:
        self._seq += 1
        return make_snapshot(self.runner, self._seq, self.layout)

    def _make_status(self) -> Status:
        rtf = realtime_factor(self._rtf_hist) if self._state == "running" else math.nan
        return make_status(self.runner, self.mission, self._state, self._reason, rtf, self.missed_ticks)

    def _make_plots(self) -> PlotData:
        return make_plots(self.runner, self.mission, self._solve_us)
