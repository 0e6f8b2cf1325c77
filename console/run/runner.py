"""The headless runner: steps sim/ and calls control/ at their rates, records telemetry and
computes the metrics. The only place (with the web app) that imports both sim/ and control/: it
adapts sim readings into control's Measurement and control's ArmCommand into sim inputs.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

from amc.assets import asset_path
from amc.console.kernels import limit_blas_threads, software
from amc.console.mission.schema import Mission, initial_joints
from amc.console.paths import atomic_file
from amc.console.registry import make_controller, make_predictor
from amc.console.run.flight_stats import FlightStats
from amc.console.run.telemetry import BLOCK_ROWS, MEMORY_ROWS, PREDICTION_HORIZONS, Telemetry
from amc.control.controllers.base import ControlContext, Controller
from amc.control.estimation import MeasurementAdapter
from amc.control.metrics import RunningErrorStats
from amc.control.predict.base import MAX_HORIZON, Predictor, PredictorContext
from amc.control.supervisor import Supervisor
from amc.control.types import ArmCommand, Forecast, Measurement, ReferenceWindow, SafeRegion
from amc.control.validate import ControlConfigError
from amc.sim.lab import Lab

__all__ = ["Runner", "RunResult", "HORIZON", "DEGRADED_TILT_DEG", "json_safe", "write_metrics"]

HORIZON = MAX_HORIZON
"""Reference window and forecast length handed to controllers (steps ahead); they use up to this."""
DEGRADED_TILT_DEG = 30.0
"""A run whose UAV tilted beyond this [deg] (anywhere in it) is `degraded`, not `ok`."""


def _row_kernel() -> Any:
    """console/run/row_kernel.py's `write_row`, imported on first use (it loads numba, which `amc`
    itself does not), then kept."""
    global _write_row, _ROW_WIDTHS
    if _write_row is None:
        from amc.console.run.row_kernel import WIDTHS, write_row

        _write_row, _ROW_WIDTHS = write_row, WIDTHS
    return _write_row


_write_row = None
"""row_kernel.write_row once `_row_kernel` has loaded it."""
_ROW_WIDTHS = None
"""row_kernel.WIDTHS, loaded with it."""


def _row_error(bad: int, forecast: Forecast) -> str:
    """What `write_row`'s answer `bad` says was wrong with the tick's values."""
    from amc.console.run.row_kernel import PIECES

    if bad < len(PIECES):
        return f"telemetry: {PIECES[bad]} has the wrong length (must be {Telemetry.SPEC[PIECES[bad]]})"
    return (f"telemetry: the forecast ({np.shape(forecast.pos)} positions, {np.shape(forecast.rot)} rotations) "
            f"must have (N, 3) and (N, 3, 3) rows up to step {PREDICTION_HORIZONS[-1]}")


@dataclass
class RunResult:
    """What a run produced."""

    metrics: dict[str, Any]
    telemetry: Telemetry

    @property
    def ok(self) -> bool:
        return self.metrics["status"] == "ok"


def json_safe(obj: Any) -> Any:
    """A copy of obj with NaN/inf replaced by None and numpy scalars by Python ones (strict JSON)."""
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def write_metrics(metrics: dict[str, Any], path: Path) -> None:
    """Write metrics.json (strict JSON: NaN becomes null), complete or not at all."""
    import json

    text = json.dumps(json_safe(metrics), indent=2, allow_nan=False) + "\n"
    with atomic_file(path) as f:
        f.write(text.encode())


class Runner:
    """Runs one mission headless.

    Args:
        mission: the validated mission.
        controller: override of the mission's controller name.
        model_path: override of the MJCF scene (tests).
        telemetry: "all" (every row kept: old ones spill to disk, in `spill_dir`) or "recent"
            (the newest rows only: the console); memory stays bounded either way.
        memory_s: flight time the telemetry keeps in memory, at least (default: `MEMORY_ROWS` rows,
            131 s at 500 Hz) [s].
    """

    def __init__(self, mission: Mission, controller: str | None = None, model_path: Path | str | None = None,
                 predictor: str | None = None, safe_region: SafeRegion | None = None,
                 telemetry: str = "all", spill_dir: Path | str | None = None,
                 memory_s: float | None = None) -> None:
        limit_blas_threads()
        self.mission = mission
        self.q0 = initial_joints(mission)
        cfg = mission.lab_config(self.q0)
        self.lab = Lab(cfg, asset_path(mission.scene) if model_path is None else model_path)
        if mission.reference.kind == "peg-in-hole":   # the pen and the cylinder stand where the mission says
            from amc.console.mission.schema import MissionError
            from amc.sim.config import SimConfigError
            from amc.sim.peg_scene import has_task_objects, place_task_objects

            if has_task_objects(self.lab.model):
                ref = mission.reference
                try:
                    place_task_objects(self.lab.model, self.lab.data, ref.pick, ref.hole, ref.tip_below_grasp)
                except SimConfigError as exc:
                    raise MissionError(exc.field, exc.value, exc.allowed) from exc
        self.dt = self.lab.dt
        self.set_trajectory(mission.reference.build())
        self.last_measurement: Measurement | None = None
        """What the companion computer measured in the last tick (None before the first)."""
        self.controller_name = controller or mission.controller.name
        params = mission.controller.params if self.controller_name == mission.controller.name else {}
        self.controller_params: dict[str, Any] = dict(params)
        """The controller's parameters as flown (the mission's for its own controller, else defaults)."""
        if safe_region is None:
            from amc.console.mission.workspace import compute_workspace

            safe_region = compute_workspace().region
        self.context = ControlContext(dt=self.dt, hover_pos=np.asarray(mission.hover), hover_yaw=mission.yaw,
                                      safe_region=safe_region)
        self.controller: Controller = make_controller(self.controller_name, params, self.context)
        self.predictor_name = predictor or mission.predictor.name
        pparams = mission.predictor.params if self.predictor_name == mission.predictor.name else {}
        self.predictor_params: dict[str, Any] = dict(pparams)
        self.predictor: Predictor = make_predictor(self.predictor_name, pparams, PredictorContext(dt=self.dt))
        self.supervisor = Supervisor(mission.supervisor, self.dt, np.asarray(mission.hover), mission.yaw)
        """The failsafe: takes the arm from the controller into a retracted hold when the flight
        leaves its envelope (`supervisor.resume()` hands it back)."""
        self.last_command: ArmCommand | None = None
        """The command sent in the last tick (None before the first)."""
        attach = getattr(self.predictor, "attach", None)
        if attach is not None:  # analysis predictors that read the simulator (oracle): non-causal
            attach(self)
        self._fc_rows = np.array(PREDICTION_HORIZONS, np.int64) - 1
        """The forecast rows telemetry keeps (steps 5, 10, 15, 20 ahead)."""
        _row_kernel()     # numba's load (about 0.5 s the first time in a process) now, not in the first tick
        self.on_tick: list[Callable[["Runner"], None]] = []
        """Called after every recorded tick (recorders, live views); must be quick."""
        self.adapter = MeasurementAdapter(self.dt)
        self.n_ticks = int(round(mission.duration / self.dt))
        rows = MEMORY_ROWS if memory_s is None else max(MEMORY_ROWS, int(math.ceil(memory_s / self.dt)) + BLOCK_ROWS)
        self.telemetry = Telemetry(self.n_ticks, keep=telemetry, spill_dir=spill_dir, memory_rows=rows)
        self.stats = FlightStats(mission)
        """The metrics' streaming statistics, fed every full telemetry block."""
        self.telemetry.on_block.append(self.stats.fold)
        self.ee_mocap_err: list[float] | None = None if self.lab.realism is None or self.lab.realism.ee_track is None else []
        """Under the realism profile's `ee_mocap`: each recorded tick's error norm [mm] of the end-effector
        as motion capture measures it (telemetry row k is entry k; metrics.json `ee_mocap_mm`)."""
        self._offsets = np.arange(HORIZON + 1) * self.dt
        self.status = "ok"
        self.reason = ""
        self._started = False

    @property
    def mission(self) -> Mission:
        """The mission flown (the console may change it mid-run: fans, controller)."""
        return self._mission

    @mission.setter
    def mission(self, mission: Mission) -> None:
        self._mission = mission
        stats = getattr(self, "stats", None)
        if stats is not None:       # blocks from now on are scored against its window and hover
            stats.mission = mission

    def reference_window(self, t: float) -> ReferenceWindow:
        """The world-frame reference over the horizon from time t [s]."""
        pos, vel = self.trajectory.sample(t + self._offsets)
        return ReferenceWindow(t=t, dt=self.dt, pos=pos, vel=vel, gripper=self.trajectory.gripper(t),
                               tool=getattr(self.trajectory, "tool_point", None))

    def tick(self) -> bool:
        """One control tick. Returns False when the run has ended (finished or aborted)."""
        if self.status != "ok" or self.telemetry.k >= self.n_ticks:
            return False
        t0 = time.perf_counter_ns()
        lab = self.lab
        meas = self.adapter(lab.readings)
        if self.ee_mocap_err is not None:    # realism `ee_mocap`: the end-effector's markers, as streamed
            i = lab.idx.ee_site
            meas = replace(meas, ee_mocap=lab.realism.ee_track.see_pose(lab.t, lab.data.site_xpos[i], lab.data.site_xmat[i]))
        self.last_measurement = meas
        if self._observe is not None:  # references that react to measurements (the peg-in-hole sequencer)
            self._observe(meas)
        ref = self.reference_window(lab.t)
        p0 = time.perf_counter_ns()
        if not self._started:
            self.predictor.reset(meas)
            self.controller.reset(meas, ref)
            self.supervisor.reset(meas, ref)
            self._started = True
        self.predictor.update(meas)
        forecast = self.predictor.forecast(HORIZON)
        c0 = time.perf_counter_ns()
        held = self.supervisor.check(meas, ref, self.last_command)   # None: the controller flies
        if held is None and self.supervisor.take_resume():
            self.controller.reset(meas, ref)
        try:
            cmd: ArmCommand = self.controller.step(meas, ref, forecast) if held is None else held
        except (ValueError, ControlConfigError, np.linalg.LinAlgError) as exc:
            self.abort(f"controller {self.controller_name} failed: {exc}")
            return False
        c1 = time.perf_counter_ns()
        self.last_forecast = forecast
        self.last_command = cmd
        self._record(meas, ref, cmd, forecast, (c0 - p0) * 1e-3, (c1 - c0) * 1e-3)
        lab.step(cmd.q, cmd.gripper)
        self.telemetry.set_tick_time((time.perf_counter_ns() - t0) * 1e-3)
        for fn in self.on_tick:
            fn(self)
        if lab.diverged:
            self.abort(lab.diverged)
            return False
        return self.telemetry.k < self.n_ticks

    def _record(self, meas: Measurement, ref: ReferenceWindow, cmd: ArmCommand, forecast: Forecast,
                pred_us: float, ctrl_us: float) -> None:
        lab = self.lab
        readings = lab.readings
        tel = self.telemetry
        block, i = tel.next_row()
        # TelemetryRow's fields in order, written in place by one compiled call (row_kernel.py:
        # 1.5 us against 6 us for the tuple and np.concatenate of `Telemetry.append_values`)
        bad = _row_kernel()(
            block, i, _ROW_WIDTHS, lab.t, lab.uav_pos, lab.uav_quat, lab.uav_vel, meas.uav_pos, meas.uav_rpy,
            readings.roll, readings.pitch, lab.ee_pos if ref.tool is None else lab.tool_point(ref.tool), ref.pos[0],
            lab.q, lab.qd, meas.q, cmd.q, lab.servo_target, lab.gripper_opening, cmd.gripper, lab.rotor_thrust_cmd,
            lab.wind.last_wind, lab.drag_force, forecast.pos, forecast.rot, self._fc_rows, pred_us, ctrl_us)
        if bad >= 0:
            tel.unwrite_row()
            raise ValueError(_row_error(bad, forecast))

        if meas.ee_mocap is not None:     # the paper's scoring: OptiTrack's end-effector (realism `ee_mocap`)
            p = meas.ee_mocap[:3] if ref.tool is None else meas.ee_mocap[:3] + meas.ee_mocap[3:].reshape(3, 3) @ ref.tool
            self.ee_mocap_err.append(float(np.linalg.norm(p - ref.pos[0])) * 1000.0)

    def set_trajectory(self, trajectory: Any) -> None:
        """Fly another reference from the next tick on (one that observes measurements, like the
        peg-in-hole sequencer, is fed them from then on)."""
        self.trajectory = trajectory
        self._observe = getattr(trajectory, "observe", None)

    def abort(self, reason: str) -> None:
        self.status = "aborted"
        self.reason = reason

    def run(self, progress: Callable[[float, float], None] | None = None) -> RunResult:
        """Run to the end (or until aborted). `progress(sim_time, duration)` is called about
        twice a second of wall time."""
        wall0 = time.perf_counter()
        last = wall0
        while self.tick():
            if progress is not None:
                now = time.perf_counter()
                if now - last > 0.5:
                    last = now
                    progress(self.lab.t, self.mission.duration)
        wall = time.perf_counter() - wall0
        if progress is not None:
            progress(self.lab.t, self.mission.duration)
        return RunResult(self.metrics(wall), self.telemetry)

    def metrics(self, wall_time: float) -> dict[str, Any]:
        """metrics.json for the ticks recorded so far."""
        m = self.mission
        sim_time = float(self.lab.t)
        out: dict[str, Any] = {
            "mission": m.name,
            "controller": self.controller_name,
            "controller_params": dict(self.controller_params),
            "predictor": self.predictor_name,
            "predictor_params": dict(self.predictor_params),
            "predictor_causal": bool(getattr(self.predictor, "causal", True)),
            "seed": m.seed,
            "status": self.status,
            "sim_time_s": sim_time,
            "wall_time_s": wall_time,
            "realtime_factor": sim_time / wall_time if wall_time > 0 else math.nan,
            "metrics_window_s": [m.metrics.start, m.metrics_end],
            "software": software(),
        }
        stats = self.stats.with_pending(*self.telemetry.pending)
        out.update(stats.summary())
        if self.ee_mocap_err is not None:
            mocap = RunningErrorStats()
            e = np.array(self.ee_mocap_err)
            mocap.add(e[m.in_metrics_window(np.arange(len(e)) * self.dt)])
            out["ee_mocap_mm"] = mocap.result()
        out["supervisor"] = self.supervisor.report()
        if self.status != "ok":
            out["reason"] = self.reason
        else:
            degraded = [f"supervisor held the arm at {e.t:.2f} s: {e.text}" for e in self.supervisor.trips]
            tilt_all = stats.run_tilt_max
            if tilt_all > DEGRADED_TILT_DEG:
                degraded.append(f"UAV tilt reached {tilt_all:.1f} deg > {DEGRADED_TILT_DEG:g} deg")
            if degraded:
                out["status"], out["reason"] = "degraded", "; ".join(degraded)
        out.update(self.controller.stats())
        out.update(self.predictor.stats())
        return out
