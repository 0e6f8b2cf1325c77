"""The peg-in-hole referee watching a runner: `TaskWatch` hooks the task monitor (sim/task.py) onto
a runner's ticks and combines its verdict with the sequencer's and the runner's into the `task`
table of metrics.json (`amc run`, the trials, the console's session)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from amc.console.run.runner import Runner
from amc.sim.task import FAILURES, TaskMonitor

__all__ = ["TaskWatch", "attach_task", "verdict_text"]


class TaskWatch:
    """Attaches the task referee to a runner (an on_tick hook) and combines its verdict with the
    sequencer's and the runner's into the `task` table."""

    def __init__(self, runner: Runner) -> None:
        self.runner = runner
        self.monitor = TaskMonitor(runner.lab.model, runner.lab.data)
        self.sequencer = runner.trajectory if hasattr(runner.trajectory, "report") else None
        self.tip_error: float | None = None
        """Distance of the sequencer's tip estimate from the true tip when the align starts [m]
        (the referee's view: the sequencer never sees it)."""
        runner.on_tick.append(self._tick)

    def _tick(self, runner: Runner) -> None:
        self.monitor.update(runner.lab.t)
        seq = self.sequencer
        if seq is not None and self.tip_error is None and getattr(seq, "phase", None) == "align" \
                and getattr(seq, "tip_est", None) is not None:
            self.tip_error = float(np.linalg.norm(np.asarray(seq.tip_est) - self.monitor.tip))

    @property
    def decided(self) -> bool:
        """True once the outcome is known (the trial may stop)."""
        seq = self.sequencer
        return self.monitor.done or (seq is not None and seq.failure is not None)

    def task(self) -> dict[str, Any]:
        mon, seq, runner = self.monitor, self.sequencer, self.runner
        m = mon.metrics()
        rep = seq.report() if seq is not None else {}
        failure = m["failure"]
        detail = m["failure_detail"]
        if mon.outcome is None:
            if runner.status != "ok":
                failure, detail = "run aborted", runner.reason
            elif seq is not None and seq.failure is not None:
                failure, detail = seq.failure, seq.failure_detail
            else:
                failure, detail = "phase time-out", "the mission ended before the outcome was decided"
        assert failure is None or failure in FAILURES, failure
        t_end = mon.t_decided if not math.isnan(mon.t_decided) else float(runner.lab.t)
        out = {
            "success": mon.outcome == "success",
            "failure": failure,
            "detail": detail,
            "phase_reached": rep.get("phase_reached"),
            "grasp_offset_mm": m["grasp_offset_mm"],
            "insert_lateral_error_mm": m["insert_lateral_error_mm"],
            "duration_s": t_end,
            "max_penetration_mm": m["max_penetration_mm"],
            "pen_penetration_mm": m["pen_penetration_mm"],
            "grasped": m["grasped"],
            "released": m["released"],
            "tip_estimate_error_mm": None if self.tip_error is None else 1000.0 * self.tip_error,
        }
        out.update({k: v for k, v in rep.items() if k != "phase_reached"})
        return out


def attach_task(runner: Runner) -> TaskWatch | None:
    """A TaskWatch on the runner if its scene has the task objects, else None."""
    from amc.sim.task import TaskGeometry

    if TaskGeometry.of(runner.lab.model) is None:
        return None
    return TaskWatch(runner)


def verdict_text(task: dict[str, Any]) -> str:
    """The referee's verdict in words for the operator, from a `TaskWatch.task()` table."""
    if task.get("success"):
        lat = task.get("insert_lateral_error_mm")
        at = f" (lateral error {lat:.1f} mm)" if isinstance(lat, (int, float)) and math.isfinite(lat) else ""
        return f"SUCCESS: peg inserted{at}"
    detail = task.get("detail") or ""
    return f"FAILED: {task.get('failure')}" + (f" ({detail})" if detail else "")
