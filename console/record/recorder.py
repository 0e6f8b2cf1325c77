"""Session recordings: one folder per recorded flight.

    mission.toml        the mission as flown (its state at the end: dragged targets, changed weights,
                        switched controller), loadable by `amc run`; a comment block lists the changes
    mission_initial.toml  the mission when the recording started (only if it changed since)
    changes.toml        every change with its simulated time: [[changes]] t, kind, field, from, to
    metrics.json        as `amc run` writes it
    telemetry.mcap      every control tick, JSON channels: see TOPICS; Foxglove-native /tf, /scene,
                        /scene/paths, /log and the flat /plot (console/record/foxglove.py)
    scene.viser         the 3-D scene at 30 Hz for viser's player (`amc replay`)
    snapshots/          with `snapshots=True`: the run's exact state at each telemetry block boundary
                        (every 8.2 s at 500 Hz), snapshot-<tick>.npz (console/run/snapshot_file.py),
                        from which `amc replay` flies on ("Fly from here")

How it stays cheap (STYLE item 9, "batch what moves"): the runner already keeps every tick in
its pre-allocated telemetry buffer, so a tick only copies what the buffer lacks (measured
velocity, angular rates, the MPC's plan and status: one row of a block) and, at 30 Hz of
simulated time, a scene frame (body poses, forecast, plan). Twice a second of wall time the
block goes, as numpy arrays through a pipe, to a writer process (console/record/mcap_io.py's
ProcessSink, multiprocessing 'spawn') that encodes it (one JSON message per row and topic,
msgspec), writes it as one zstd chunk and flushes the file to the OS: a recording process killed
with SIGKILL leaves a file that reads up to the last flush (and a writer that outlives it still
finishes the file). At stop the writer also builds scene.viser from the frames (viser's scene
serializer, sleeps of the frames' simulated time), so the control loop never pays for JSON or
viser messages. `amc replay` rebuilds a missing scene.viser from the MCAP's /scene/frame topic.

Failures never stop the flight: an OSError (unwritable folder, full disk) marks the recorder
failed, `error` says why, `on_error` is called once, and the ticks go on unrecorded.

Threads: `on_tick` runs on the simulation thread (a `Runner.on_tick` hook); `start`, `stop`,
`event` and `zip_bytes` may be called from any thread (one lock).
"""

from __future__ import annotations

import math
import threading
import time
from datetime import datetime
from pathlib import Path
from typing import Any, Callable

import numpy as np

from amc.console.mission.schema import Mission, mission_to_dict, mission_to_toml
from amc.console.paths import next_free
from amc.console.record.scene import idle_fan_bodies
from amc.console.record.scene_file import SCENE_HZ
from amc.console.record.session_files import zip_folder
from amc.console.record.sinks import InlineSink, ProcessSink
from amc.console.record.topics import TOPICS
from amc.console.run.history import HISTORY_EVERY_S, History, Snapshot, capture, forget_shared
from amc.console.run.runner import Runner, json_safe, write_metrics
from amc.console.run.telemetry import PREDICTION_HORIZONS, Telemetry

__all__ = [
    "SessionRecorder",
    "RecordingError",
    "TOPICS",
    "SCENE_HZ",
    "FLUSH_PERIOD",
    "default_session_folder",
    "mission_phase",
]

FLUSH_PERIOD = 0.5
"""Wall time between two flushes of the telemetry file [s]: what a killed run can lose at most."""

_STATUS_FALLBACK = "fallback"


class RecordingError(RuntimeError):
    """A recorder call that cannot be honoured (e.g. zip_bytes while recording)."""


def default_session_folder(mission_name: str, root: Path | str = "recordings", now: datetime | None = None) -> Path:
    """recordings/<mission>-<YYYYmmdd-HHMMSS> (a suffix -2, -3 ... if an earlier output is there)."""
    stamp = (now or datetime.now()).strftime("%Y%m%d-%H%M%S")
    safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in mission_name) or "session"
    return next_free(Path(root) / f"{safe}-{stamp}")   # the outputs' one policy (console/paths.py)


def mission_phase(runner: Runner) -> str:
    """The mission phase in words: settling / metrics window / after, gain phase, task phase,
    waypoint."""
    m, t = runner.mission, runner.lab.t
    if runner.status != "ok":
        return f"aborted: {runner.reason}"
    parts = ["settling" if t < m.metrics.start else "metrics window" if t <= m.metrics_end else "after the metrics window"]
    k = getattr(runner.lab, "gain_phase", -1)
    if m.gain_schedule and 0 <= k < len(m.gain_schedule):
        ph = m.gain_schedule[k]
        parts.append(f"gains {ph.label or k} (x{ph.translational:g}/x{ph.rotational:g})")
    traj = runner.trajectory
    task_phase = getattr(traj, "phase", None)   # a sequenced task (peg-in-hole): its own phase
    if isinstance(task_phase, str):
        failure = getattr(traj, "failure", None)
        parts.append(f"task: {task_phase}" + (f" (failed: {failure})" if failure else ""))
    if hasattr(traj, "end_hold") and hasattr(traj, "points"):
        i = int(np.clip(np.searchsorted(traj.end_hold, t, side="right"), 0, len(traj.points) - 1))
        parts.append(f"waypoint {i + 1}/{len(traj.points)}")
    return ", ".join(parts)


def _flat(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and v:
            out.update(_flat(v, key + "."))
        else:
            out[key] = v
    return out


def mission_diff(old: Mission, new: Mission) -> dict[str, tuple[Any, Any]]:
    """Changed fields, dotted key -> (old value, new value)."""
    a, b = _flat(mission_to_dict(old)), _flat(mission_to_dict(new))
    return {k: (a.get(k), b.get(k)) for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)}


def _reference_path(runner: Runner, max_points: int = 1500) -> np.ndarray:
    d = runner.mission.duration
    n = int(min(max_points, max(2, d * 25)))
    pos, _ = runner.trajectory.sample(np.linspace(0.0, d, n))
    return np.asarray(pos, float)


# ------------------------------------------------------------------------------ the recorder
class SessionRecorder:
    """Records one flight (one Runner) into a session folder.

    Args:
        on_error: called once (from the thread that hit it) with a one-line message when the
            recording fails; the flight goes on.
        scene: write scene.viser at stop.
        workspace: the arm's workspace model for the scene's point cloud (default the cached
            `amc.console.mission.workspace.compute_workspace()`; False: no cloud).
        background: encode and write in a separate process (default); False: in the thread
            that flushes (tests; the control loop then pays for the encoding).
        snapshots: also store the run's snapshots (`snapshots/`): those of the `history` given to
            `start` (the console's timeline) that fall on a telemetry block boundary, or without a
            history its own, taken at the history's ticks (every `snapshot_every_s`: the shared
            objects forget at the same ticks as a console flying on from them, so that its flight
            is this one, bit for bit) and stored at the block boundaries. Written by a thread.
    """

    def __init__(self, on_error: Callable[[str], None] | None = None, scene: bool = True,
                 workspace: Any = None, background: bool = True, snapshots: bool = False,
                 snapshot_every_s: float = HISTORY_EVERY_S) -> None:
        self.on_error = on_error
        self.snapshots = snapshots
        self.snapshot_every_s = snapshot_every_s
        self.snapshot_error: str | None = None
        """Why a snapshot could not be stored (the recording goes on without it)."""
        self.scene = scene
        self.workspace = workspace
        self.background = background
        self.folder: Path | None = None
        self.error: str | None = None
        """Why the recording failed (None: it has not)."""
        self.runner: Runner | None = None
        self.rows = 0
        """Control ticks recorded [-]."""
        self.flushes = 0
        self.info: dict[str, Any] = {}
        """What the writer reported at stop (rows, mcap_bytes, scene_bytes, scene_s)."""
        self.timing = {"tick_s": 0.0, "flush_s": 0.0, "stop_s": 0.0, "capture_s": 0.0, "snapshot_write_s": 0.0}
        """Wall time spent in on_tick (copies and hand-overs), of which in flushes and in captures of
        snapshots, in stop, and (on the snapshot thread) in writing snapshots [s]."""
        self.snapshot_count = 0
        self.snapshot_bytes = 0
        self._lock = threading.RLock()
        self._active = False
        self._sink: Any = None
        self._hook = self.on_tick
        self._atexit = False

    # -- public ------------------------------------------------------------------------------------
    @property
    def active(self) -> bool:
        """Recording now."""
        return self._active

    def start(self, folder: Path | str, runner: Runner, history: History | None = None,
              extras: dict[str, Any] | None = None) -> bool:
        """Start recording `runner` (from its next tick) into `folder` (created). Returns False,
        with `error` set (and `on_error` called), if the folder or the files cannot be written;
        the flight is unaffected either way. `history`: the run's timeline, whose snapshots are
        stored (with `snapshots`); `extras`: without a history, what its snapshots copy beside the
        runner (the referee's watch)."""
        with self._lock:
            if self._active:
                raise RecordingError(f"already recording into {self.folder}")
            self.folder = Path(folder)
            self.runner = runner
            self.error = None
            self.rows = self.flushes = 0
            self.info = {}
            for k in self.timing:
                self.timing[k] = 0.0
            self._events: list[tuple[float, str, str, dict[str, Any]]] = []
            self._changes: list[dict[str, Any]] = []
            self._phases: list[tuple[float, str]] = []
            self._refs: list[tuple[float, np.ndarray]] = []
            self._hovers: list[tuple[float, tuple[float, ...]]] = []
            self._mission0 = self._mission = runner.mission
            self._ctrl_name, self._pred_name = runner.controller_name, runner.predictor_name
            self._k_done = runner.telemetry.k
            self._sup_seen = len(runner.supervisor.events)
            self._cap = 1024
            self._x = np.full((self._cap, 11), np.nan)
            self._obj: list[tuple[Any, str, str, str]] = []
            self._n = 0
            self._phase = ""
            self._status = "-"
            self._next_frame = -math.inf
            self._new_frames()
            lab = runner.lab
            self._wall0 = time.perf_counter()
            self._last_flush = self._wall0
            try:
                self.folder.mkdir(parents=True, exist_ok=True)
                (self.folder / "mission.toml").write_text(self._mission_text(runner.mission, []))
                meta = self._meta(runner)
                path = self.folder / "telemetry.mcap"
                self._sink = ProcessSink(path, meta) if self.background else InlineSink(path, meta)
                if self.snapshots:
                    (self.folder / "snapshots").mkdir(exist_ok=True)
            except OSError as exc:
                self._fail(f"cannot write the session folder {str(self.folder)!r}: {exc.strerror or exc}")
                return False
            self._active = True
            self._history = history
            self._extras = dict(extras or {})
            self._snap_every = max(1, int(round(self.snapshot_every_s / runner.dt)))
            self.snapshot_count = self.snapshot_bytes = 0
            self.snapshot_error = None
            if self.snapshots:
                import queue

                self._snap_queue: Any = queue.SimpleQueue()
                self._snap_thread = threading.Thread(target=self._write_snapshots, args=(self._snap_queue, runner),
                                                     name="amc-snapshots", daemon=True)
                self._snap_thread.start()
                if history is not None:
                    history.on_snapshot.append(self._on_snapshot)
                    if history.snapshots and history.snapshots[-1].k == runner.telemetry.k:
                        self._on_snapshot(history.snapshots[-1])
                elif runner.telemetry.k % runner.telemetry.block_rows == 0:
                    self._on_snapshot(capture(runner, self._extras))
            self._add_event(lab.t, "start", f"recording {runner.mission.name} with {runner.controller_name}", {})
            self._refs.append((float(lab.t), _reference_path(runner)))
            runner.on_tick = runner.on_tick + [self._hook]   # a new list: a running loop keeps its own
            if not self._atexit:
                import atexit
                import weakref

                ref = weakref.ref(self)
                atexit.register(lambda: ref() is not None and ref().stop())   # a clean end on exit
                self._atexit = True
            return True

    def event(self, kind: str, text: str, detail: dict[str, Any] | None = None, t: float | None = None) -> None:
        """Record an event (e.g. kind 'operator', text 'fan 1 on'); `t` defaults to now [s sim].
        Mission changes, controller and predictor switches, QP fallbacks and failures are
        detected by the recorder itself."""
        with self._lock:
            if self._active and self.runner is not None:
                self._add_event(self.runner.lab.t if t is None else t, kind, text, dict(detail or {}))

    def stop(self, metrics: dict[str, Any] | None = None) -> Path | None:
        """End the recording: the last rows, the MCAP summary, mission.toml, changes.toml,
        metrics.json (`metrics`, default the runner's metrics now) and scene.viser. Blocks until
        the files are complete (scene.viser: ~1 s per minute recorded, in the writer process).
        Returns the folder (None if never started). Safe to call twice."""
        w0 = time.perf_counter()
        with self._lock:
            if self.runner is None or self.folder is None:
                return None
            if not self._active:
                return self.folder
            runner = self.runner
            runner.on_tick = [f for f in runner.on_tick if f is not self._hook]
            self._end_snapshots()
            t = float(runner.lab.t)
            if runner.status != "ok":
                self._add_event(t, "failure", runner.reason, {"status": runner.status})
            self._detect_changes(runner)
            self._add_event(t, "stop", f"{self.rows} ticks recorded", {})
            self._flush()
            self._active = False
            sink, self._sink = self._sink, None
            if self.error is None and sink is not None:
                try:
                    self.info = sink.finish(scene=self.scene)
                    if self.snapshots:
                        self.info.update(snapshots=self.snapshot_count, snapshot_bytes=self.snapshot_bytes)
                except OSError as exc:
                    self._fail(f"cannot finish the recording: {exc.strerror or exc}")
            elif sink is not None:
                sink.close()
            if self.error is None:
                try:
                    if metrics is None:
                        metrics = runner.metrics(time.perf_counter() - self._wall0)
                    self._write_files(runner, metrics)
                except OSError as exc:
                    self._fail(f"cannot write the session files: {exc.strerror or exc}")
            self.timing["stop_s"] = time.perf_counter() - w0
            return self.folder

    def zip_bytes(self) -> bytes:
        """The stopped session folder as one zip (for a browser download)."""
        with self._lock:
            if self._active:
                raise RecordingError("stop the recording before downloading it")
            if self.folder is None or not self.folder.is_dir():
                raise RecordingError("nothing recorded yet")
            return zip_folder(self.folder)

    @property
    def zip_name(self) -> str:
        """File name for the download, e.g. 'setpoint-20260101-120000.zip'."""
        return f"{self.folder.name if self.folder else 'session'}.zip"

    # -- the tick hook (simulation thread) -----------------------------------------------------------
    def on_tick(self, runner: Runner) -> None:
        """Runner.on_tick hook: copy what the telemetry buffer lacks; hand a block to the writer
        twice a second."""
        if not self._active or runner is not self.runner:
            return
        c0 = time.perf_counter()
        with self._lock:
            if not self._active:
                return
            i = self._n
            if self.rows == 0:   # started from another thread between two ticks: align on this row
                self._k_done = runner.telemetry.k - 1
            if i >= self._cap:
                self._grow()
            lab = runner.lab
            ctrl = runner.controller
            ctrl = getattr(ctrl, "inner", ctrl)
            row = self._x[i]
            # measured velocity of this tick; true body rates and gyro as of the next tick
            np.concatenate((runner.last_measurement.uav_vel, lab.data.qvel[3:6], lab.readings.gyro), out=row[:9])
            status = getattr(ctrl, "last_status", None)
            if status is not None:
                row[9] = ctrl.last_solve_us
                row[10] = ctrl.last_refinements
                self._obj.append((ctrl.last_plan, status, runner.controller_name, runner.predictor_name))
                if status == _STATUS_FALLBACK and self._status != _STATUS_FALLBACK:
                    self._add_event(lab.t, "qp_fallback", "the MPC held its last feasible plan", {})
                self._status = status
            else:
                row[9] = row[10] = math.nan
                self._obj.append((None, "-", runner.controller_name, runner.predictor_name))
            self._n = i + 1
            self.rows += 1
            for e in runner.supervisor.events[self._sup_seen:]:   # trips and resumes of the failsafe
                self._add_event(e.t, f"supervisor_{e.kind}", e.text, {"reason": e.reason, **e.values})
            self._sup_seen = len(runner.supervisor.events)
            if runner.mission is not self._mission or runner.controller_name != self._ctrl_name \
                    or runner.predictor_name != self._pred_name:
                self._detect_changes(runner)
            if lab.t >= self._next_frame:
                self._capture_frame(runner, ctrl)
            if self.snapshots and self._history is None and runner.telemetry.k % self._snap_every == 0:
                s0 = time.perf_counter()
                if runner.telemetry.k % runner.telemetry.block_rows == 0:
                    self._on_snapshot(capture(runner, self._extras))
                else:
                    forget_shared(runner, self._extras)
                self.timing["capture_s"] += time.perf_counter() - s0
            if c0 - self._last_flush >= FLUSH_PERIOD:
                f0 = time.perf_counter()
                self._flush()
                self.timing["flush_s"] += time.perf_counter() - f0
        self.timing["tick_s"] += time.perf_counter() - c0

    # -- snapshots -----------------------------------------------------------------------------------
    def _on_snapshot(self, snap: Snapshot) -> None:
        """A snapshot of the run (the history's or the recorder's own): queued for writing when it
        falls on a telemetry block boundary."""
        r = self.runner
        if not self._active or r is None or snap.k % r.telemetry.block_rows or r.telemetry.k != snap.k:
            return
        start, rows = r.telemetry.pending     # the block just filled, which the statistics fold at the next row
        if len(rows["t"]):                    # a run flown on from the file has no rows: fold them in now
            state = dict(snap.state)
            state["stats"] = state["stats"].with_pending(start, rows)
            snap = Snapshot(k=snap.k, t=snap.t, state=state, lab=snap.lab, model=snap.model)
        self._snap_queue.put(snap)

    def _write_snapshots(self, q: Any, runner: Runner) -> None:
        from amc.console.run.snapshot_file import SnapshotFileError, snapshot_name, write_snapshot

        while True:
            snap = q.get()
            if snap is None:
                return
            if self.snapshot_error is not None or self.folder is None:
                continue
            w0 = time.perf_counter()
            try:
                p = write_snapshot(snap, runner, self.folder / "snapshots" / snapshot_name(snap.k))
                self.snapshot_bytes += p.stat().st_size
                self.snapshot_count += 1
            except (OSError, SnapshotFileError) as exc:
                self.snapshot_error = f"cannot store the snapshot at t = {snap.t:.2f} s: {exc}"
            self.timing["snapshot_write_s"] += time.perf_counter() - w0

    def _end_snapshots(self) -> None:
        """Stop taking snapshots and wait for the queued ones to be written."""
        if not self.snapshots or not hasattr(self, "_snap_queue"):
            return
        h = self._history
        if h is not None and self._on_snapshot in h.on_snapshot:
            h.on_snapshot.remove(self._on_snapshot)
        self._snap_queue.put(None)
        self._snap_thread.join()
        if self.snapshot_error is not None:
            self._add_event(float(self.runner.lab.t) if self.runner else 0.0, "snapshot_failed",
                            self.snapshot_error, {})

    # -- internals -----------------------------------------------------------------------------------
    def _grow(self) -> None:
        x = np.full((2 * self._cap, self._x.shape[1]), np.nan)
        x[: self._cap] = self._x
        self._x, self._cap = x, 2 * self._cap

    def _new_frames(self) -> None:
        self._fr: dict[str, list[Any]] = {k: [] for k in ("t", "xpos", "xquat", "ee", "ee_ref", "forecast", "plan_y",
                                                          "plan_fp", "plan_frot")}

    def _fail(self, message: str) -> None:
        if self.error is not None:
            return
        self.error = message
        self._active = False
        if self._sink is not None:
            self._sink.close()
            self._sink = None
        if self.runner is not None:
            self.runner.on_tick = [f for f in self.runner.on_tick if f is not self._hook]
        if self.on_error is not None:
            try:
                self.on_error(message)
            except Exception:   # a reporting callback must not break the flight
                pass

    def _add_event(self, t: float, kind: str, text: str, detail: dict[str, Any]) -> None:
        self._events.append((float(t), kind, text, json_safe(detail)))

    def _detect_changes(self, runner: Runner) -> None:
        t = float(runner.lab.t)
        if runner.mission is not self._mission:
            diff = mission_diff(self._mission, runner.mission)
            for k, (a, b) in diff.items():
                self._changes.append({"t": t, "kind": "mission", "field": k, "from": a, "to": b})
            if diff:
                self._add_event(t, "mission_change", ", ".join(diff),
                                {k: {"from": a, "to": b} for k, (a, b) in diff.items()})
            self._mission = runner.mission
            if any(k.startswith("reference.") for k in diff):
                self._refs.append((t, _reference_path(runner)))
            if any(k.startswith("hover") for k in diff):
                self._hovers.append((t, tuple(runner.mission.hover)))
        for attr, kind, fld in (("controller_name", "controller", "controller.name"),
                                ("predictor_name", "predictor", "predictor.name")):
            mine = "_ctrl_name" if kind == "controller" else "_pred_name"
            old, new = getattr(self, mine), getattr(runner, attr)
            if new != old:
                self._changes.append({"t": t, "kind": kind, "field": fld, "from": old, "to": new})
                self._add_event(t, f"{kind}_switch", f"{old} -> {new}", {"from": old, "to": new})
                setattr(self, mine, new)

    def _capture_frame(self, runner: Runner, ctrl: Any) -> None:
        lab, fr = runner.lab, self._fr
        t = float(lab.t)
        self._next_frame = (math.floor(t * SCENE_HZ + 1e-9) + 1) / SCENE_HZ
        k = runner.telemetry.k
        fr["t"].append(t)
        fr["xpos"].append(lab.data.xpos.copy())
        fr["xquat"].append(lab.data.xquat.copy())
        fr["ee"].append(np.array(lab.ee_pos))
        fr["ee_ref"].append(runner.telemetry.last("ee_ref") if k > 0 else np.array(lab.ee_pos))
        fc = getattr(runner, "last_forecast", None)
        fpos = np.array(fc.pos) if fc is not None else np.array(lab.uav_pos)[None, :]
        fr["forecast"].append(fpos)
        if fc is not None and hasattr(ctrl, "last_prediction"):
            y = np.array(ctrl.last_prediction)
            n = min(len(y), len(fc.pos))
            fr["plan_y"].append(y[:n])
            fr["plan_fp"].append(fpos[:n])
            fr["plan_frot"].append(np.array(fc.rot[:n]))
        else:
            fr["plan_y"].append(np.zeros((0, 3)))
            fr["plan_fp"].append(np.zeros((0, 3)))
            fr["plan_frot"].append(np.zeros((0, 3, 3)))
        phase = mission_phase(runner)
        if phase != self._phase:
            self._phase = phase
            self._phases.append((t, phase))

    def _meta(self, runner: Runner) -> dict[str, Any]:
        lab = runner.lab
        names = [lab.model.body(b).name or f"body{b}" for b in range(lab.model.nbody)]
        scene = None
        ws = self._workspace()
        fox = {"model": lab.model, "body_names": names,
               "workspace": (np.asarray(ws.points), np.asarray(ws.density)) if ws is not None else None,
               "hover": tuple(runner.mission.hover), "yaw": float(runner.mission.yaw),
               "hidden": idle_fan_bodies(lab.model, len(runner.mission.wind.fans))}
        if self.scene:
            scene = {"path": str(self.folder / "scene.viser"), **fox}
        return {
            "spec": dict(Telemetry.SPEC), "horizons": list(PREDICTION_HORIZONS), "foxglove": fox,
            "hover": tuple(runner.mission.hover),
            "carry": np.concatenate((lab.data.qvel[3:6], lab.readings.gyro)), "scene": scene,
            "metadata": {
                "session": {"mission": runner.mission.name, "controller": runner.controller_name,
                            "predictor": runner.predictor_name, "seed": str(runner.mission.seed), "dt": repr(runner.dt),
                            "started": datetime.now().isoformat(timespec="seconds"), "start_t": repr(float(lab.t)),
                            "prediction_horizons": ",".join(str(h) for h in PREDICTION_HORIZONS)},
                "mission": {"toml": mission_to_toml(runner.mission)},
                "scene": {"body_names": ",".join(names), "scene_hz": repr(SCENE_HZ)},
                "units": {k: v for k, v in Telemetry.UNITS.items()},
            },
        }

    def _flush(self) -> None:
        """Hand the rows, events and frames gathered since the last flush to the writer."""
        self._last_flush = time.perf_counter()
        r, sink = self.runner, self._sink
        if sink is None or self.error is not None or r is None:
            return
        k0 = self._k_done
        n = min(self._n, r.telemetry.k - k0)
        objs = self._obj[:n]
        plans: Any = [o[0] for o in objs]
        try:
            plans = np.array(plans, float) if n and all(p is not None for p in plans) else plans
        except ValueError:   # horizons changed inside the block
            pass
        fr = self._fr
        frames = None
        if fr["t"]:
            frames = dict(fr)
            frames["xpos"] = np.array(fr["xpos"])
            frames["xquat"] = np.array(fr["xquat"])
            frames["ee"] = np.array(fr["ee"])
            frames["ee_ref"] = np.array(fr["ee_ref"])
        block = {"tel": r.telemetry.rows(k0, k0 + n), "x": self._x[:n].copy(), "plans": plans,
                 "status": [o[1] for o in objs], "ctrl": [o[2] for o in objs], "pred": [o[3] for o in objs],
                 "events": self._events, "phases": self._phases, "refs": self._refs, "frames": frames,
                 "hovers": self._hovers}
        self._events, self._phases, self._refs, self._hovers = [], [], [], []
        self._new_frames()
        rest = self._n - n
        if rest > 0:   # rows whose telemetry is not there yet (not in practice): keep them
            self._x[:rest] = self._x[n:self._n]
        self._n = rest
        self._obj = self._obj[n:]
        self._k_done = k0 + n
        try:
            sink.send(block)
            self.flushes += 1
        except OSError as exc:
            self._fail(f"cannot write telemetry.mcap: {exc.strerror or exc} (recording stopped, the flight goes on)")

    def _mission_text(self, mission: Mission, changes: list[dict[str, Any]]) -> str:
        head = ["# The mission as flown, recorded by `amc` (load it with `amc run mission.toml`)."]
        if changes:
            head.append("# It is the state at the end; changes during the flight (also in changes.toml):")
            for c in changes:
                head.append(f"#   t = {c['t']:8.3f} s  {c['field']}: {c['from']!r} -> {c['to']!r}")
        return "\n".join(head) + "\n\n" + mission_to_toml(mission)

    def _write_files(self, runner: Runner, metrics: dict[str, Any]) -> None:
        import tomli_w

        assert self.folder is not None
        (self.folder / "mission.toml").write_text(self._mission_text(runner.mission, self._changes))
        if self._changes:
            (self.folder / "mission_initial.toml").write_text(
                "# The mission when the recording started (see changes.toml)\n\n" + mission_to_toml(self._mission0))
        doc = {"changes": [{k: v for k, v in json_safe(c).items() if v is not None} for c in self._changes]}
        (self.folder / "changes.toml").write_text(
            "# Changes during the recorded flight: t [s simulated], kind, field, from, to\n" + tomli_w.dumps(doc))
        write_metrics(metrics, self.folder / "metrics.json")

    def _workspace(self) -> Any:
        if self.workspace is False:
            return None
        if self.workspace is None:
            from amc.console.mission.workspace import compute_workspace

            self.workspace = compute_workspace()
        return self.workspace
