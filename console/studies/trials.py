"""Peg-in-hole trials: one trial is one run of a peg-in-hole mission with the task referee
(sim/task.py) watching the physics and the sequencer (control/reference/sequencer.py) reporting its phases;
repeated trials run seeds S..S+K-1 through the executor (console/studies/executor.py: local worker
processes on every core, or Ray) and summarise the success rate with its Wilson 95 % interval.

`amc run peg-in-hole --trials K --seed S` writes, under the output folder, `seed<N>/metrics.json`
for each trial and `summary.json`:
    {trials, successes, success_rate, wilson95: [low, high], failures: {reason: count},
     insert_lateral_error_mm: {median, max}, tip_estimate_error_mm: {median, max}, per_trial_wall_s,
     wall_s, ...}

metrics.json of a trial carries the runner's usual metrics plus `task`:
    {success, failure, phase_reached, grasp_offset_mm, insert_lateral_error_mm, duration_s,
     tip_estimate_error_mm, ...}
where `failure` is one of sim.task.FAILURES (or null) and `tip_estimate_error_mm` is the distance of
the sequencer's estimated pen tip from the true one when the align starts (the referee's view: the
sequencer never sees it; null if the align was not reached).
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence, TypeVar

from amc.console.mission.schema import Mission, load_mission
from amc.console.run.runner import Runner, json_safe, write_metrics
from amc.console.run.task_watch import TaskWatch, attach_task
from amc.console.studies.executor import Executor, LocalExecutor, default_workers

R = TypeVar("R")

__all__ = ["attach_task", "TaskWatch", "run_trial", "run_trials", "wilson95", "format_table", "WORKERS", "in_workers"]

WORKERS = default_workers()
"""Worker processes for repeated trials: every core of the machine."""

LINGER_S = 0.0
"""Extra simulated time after the outcome is decided before a trial stops [s]."""


def run_trial(mission: Mission, out: Path | None = None, controller: str | None = None,
              predictor: str | None = None, stop_when_decided: bool = True,
              telemetry: bool = False) -> dict[str, Any]:
    """Fly one trial; returns its metrics (with `task`), written to out/metrics.json if given."""
    runner = Runner(mission, controller=controller, predictor=predictor, telemetry="all" if telemetry else "recent")
    watch = attach_task(runner)
    if watch is None:
        raise ValueError(f"mission {mission.name!r}: scene {mission.scene!r} has no peg-in-hole task objects")
    wall0 = time.perf_counter()
    linger_until = math.inf
    while runner.tick():
        if stop_when_decided and watch.decided:
            if linger_until == math.inf:
                linger_until = runner.lab.t + LINGER_S
            if runner.lab.t >= linger_until:
                break
    wall = time.perf_counter() - wall0
    metrics = runner.metrics(wall)
    metrics["task"] = watch.task()
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        write_metrics(metrics, out / "metrics.json")
        if telemetry:
            runner.telemetry.save(out / "telemetry.npz")
    return metrics


def wilson95(successes: int, n: int) -> tuple[float, float]:
    """Wilson score interval (95 %) of a success rate."""
    if n == 0:
        return (0.0, 1.0)
    z = 1.959963984540054
    p = successes / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))


def in_workers(func: Callable[[Any], R], jobs: Sequence[Any], workers: int) -> Iterator[tuple[int, R]]:
    """(index, func(job)) for every job, as each one ends, `workers` local processes at a time
    (console/studies/executor.py's LocalExecutor; func must be a module-level function); in this
    process, in order, for one worker or one job. A job's exception is raised here."""
    yield from LocalExecutor(workers).map(func, jobs)


def _trial_worker(args: tuple[str, list[str], int, str | None, str | None, str]) -> dict[str, Any]:
    path, overrides, seed, controller, predictor, out = args
    mission = load_mission(path, overrides + [f"seed={seed}"])
    m = run_trial(mission, Path(out) / f"seed{seed}")
    return m


def run_trials(mission_path: str | Path, trials: int, seed: int, out: Path, overrides: list[str] | None = None,
               workers: int = WORKERS, progress: Callable[[int, int, dict[str, Any]], None] | None = None,
               executor: Executor | None = None) -> dict[str, Any]:
    """Run `trials` trials with seeds seed..seed+trials-1 (controller and predictor as the mission
    and `overrides` set them) through `executor` (default: `workers` local processes); write each
    trial's metrics and summary.json."""
    overrides = list(overrides or [])
    mission = load_mission(mission_path, overrides)      # validate once, up front
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(str(mission_path), overrides, seed + i, None, None, str(out)) for i in range(trials)]
    results: list[dict[str, Any]] = []
    wall0 = time.perf_counter()
    executor = executor or LocalExecutor(workers)
    for _, r in executor.map(_trial_worker, jobs):
        results.append(r)
        if progress is not None:
            progress(len(results), trials, r)
    wall = time.perf_counter() - wall0
    results.sort(key=lambda r: r["seed"])
    summary = summarise(results, wall, mission, executor.workers)
    summary["executor"] = executor.describe()
    # throughput per core (issue 14): trials per minute of wall time per worker
    summary["trials_per_core_minute"] = trials / (wall * executor.workers / 60.0) if wall > 0 else math.nan
    (out / "summary.json").write_text(json.dumps(json_safe(summary), indent=2, allow_nan=False) + "\n")
    return summary


def _median_max(values: Any) -> dict[str, float]:
    """{median (the upper one of an even count), max} of the finite values given (None skipped),
    NaN for none."""
    v = sorted(x for x in values if x is not None and math.isfinite(x))
    return {"median": v[len(v) // 2] if v else math.nan, "max": v[-1] if v else math.nan}


def summarise(results: list[dict[str, Any]], wall: float, mission: Mission, workers: int) -> dict[str, Any]:
    """summary.json of a set of trials."""
    n = len(results)
    wins = sum(1 for r in results if r["task"]["success"])
    failures: dict[str, int] = {}
    for r in results:
        f = r["task"]["failure"]
        if f is not None:
            failures[f] = failures.get(f, 0) + 1
    lo, hi = wilson95(wins, n)
    first = results[0] if results else {}
    return {
        "mission": mission.name,
        "controller": first.get("controller"),
        "predictor": first.get("predictor"),
        "seeds": [r["seed"] for r in results],
        "trials": n,
        "successes": wins,
        "success_rate": wins / n if n else math.nan,
        "wilson95": [lo, hi],
        "failures": failures,
        "insert_lateral_error_mm": _median_max(r["task"]["insert_lateral_error_mm"] for r in results),
        "tip_estimate_error_mm": _median_max(r["task"].get("tip_estimate_error_mm") for r in results),
        "per_trial": [{"seed": r["seed"], "success": r["task"]["success"], "failure": r["task"]["failure"],
                       "phase_reached": r["task"]["phase_reached"],
                       "insert_lateral_error_mm": r["task"]["insert_lateral_error_mm"],
                       "grasp_offset_mm": r["task"]["grasp_offset_mm"],
                       "tip_estimate_error_mm": r["task"].get("tip_estimate_error_mm"),
                       "duration_s": r["task"]["duration_s"],
                       "wall_s": r["wall_time_s"]} for r in results],
        "per_trial_wall_s": sum(r["wall_time_s"] for r in results) / n if n else math.nan,
        "wall_s": wall,
        "workers": workers,
        "cpu_count": os.cpu_count(),
    }


def format_table(summary: dict[str, Any]) -> str:
    """The trials as a text table plus the summary line."""
    def mm(v: float | None) -> str:
        return f"{v:.1f} mm" if v is not None and math.isfinite(v) else "-"

    rows = [f"{'seed':>6} {'result':<16} {'phase':<10} {'insert err':>10} {'grasp off':>10} {'tip est':>8} "
            f"{'sim s':>6} {'wall s':>7}"]
    for r in summary["per_trial"]:
        res = "success" if r["success"] else (r["failure"] or "?")
        rows.append(f"{r['seed']:>6} {res:<16} {str(r['phase_reached']):<10} {mm(r['insert_lateral_error_mm']):>10} "
                    f"{mm(r['grasp_offset_mm']):>10} {mm(r.get('tip_estimate_error_mm')):>8} "
                    f"{r['duration_s']:>6.1f} {r['wall_s']:>7.1f}")
    lo, hi = summary["wilson95"]
    fails = ", ".join(f"{k}: {v}" for k, v in sorted(summary["failures"].items())) or "none"
    rows.append(f"{summary['mission']} [{summary['controller']} + {summary['predictor']}]: "
                f"{summary['successes']}/{summary['trials']} successes (Wilson 95% {lo:.2f}-{hi:.2f}); "
                f"failures: {fails}; median insert error {mm(summary['insert_lateral_error_mm']['median'])}, "
                f"tip estimate error {mm(summary['tip_estimate_error_mm']['median'])}; "
                f"{summary['wall_s']:.0f} s wall ({summary['per_trial_wall_s']:.1f} s per trial, "
                f"{summary['workers']} workers" + (f", {summary['trials_per_core_minute']:.2f} trials per core-minute"
                                                    if summary.get("trials_per_core_minute") else "") + ")")
    return "\n".join(rows)


def trial_progress(trials: int, stream: Any = None) -> Callable[[int, int, dict[str, Any]], None]:
    """A run_trials callback: the progress display (console/progress.py) counting trials and
    successes, with the last trial's outcome."""
    from amc.console.progress import Progress

    bar = Progress("trials", trials, "trials", items=True, stream=stream)
    wins = [0]

    def show(done: int, total: int, r: dict[str, Any]) -> None:
        wins[0] += int(bool(r["task"]["success"]))
        res = "success" if r["task"]["success"] else r["task"]["failure"]
        bar(done, total, f"{wins[0]} successes (seed {r['seed']}: {res})")
        if done == total:
            bar.close()

    return show
