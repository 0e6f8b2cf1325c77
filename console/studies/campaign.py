"""`amc campaign FILE`: every trial of a campaign (console/studies/campaign_file.py) through the
executor (console/studies/executor.py), into one folder that survives kills and Ctrl-C.

    OUT/campaign.toml           the campaign file as run (--resume checks it is the same)
    OUT/index.jsonl             one line per trial attempt, appended as it ends
    OUT/trials/<id>/            one folder per trial: mission.toml (the mission as flown: amc run and
                                amc serve take it), metrics.json, and with record = "all" or a failure
                                under "failures" the session recording (telemetry.mcap, scene.viser:
                                amc replay OUT/trials/<id> --at T)
    OUT/summary.json, table.md, table.csv, plot_*.png/svg    console/studies/campaign_results.py

A trial's id is `<condition id>-seed<N>`. An index line holds the trial's verdict (success, the
failure reason and detail, the time of its first failure event [s sim]), the end-effector's and
the UAV's kappa/mu/sigma [mm], and its status: ok (it flew; success or not), error (the trial
raised: recorded, not retried), crashed or timed out (its worker was lost or killed: recorded and
tried again, `retries` times). `--resume` reads the index and flies only the trials without an ok
line. A torn last line (a kill mid-write) is skipped. A stop (Ctrl-C, SIGTERM, SIGHUP) ends the
workers, writes the summary of what is done (`complete: false`) and says how to continue.

Success: a mission with the peg-in-hole task objects is judged by the task referee (sim/task.py,
as `amc run --trials`); any other mission succeeds when it flies to its end with status ok (no
supervisor trip, no abort, no tilt beyond 30 deg).
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any, Callable

from amc.console.mission.schema import load_mission, mission_to_toml
from amc.console.run.runner import Runner, json_safe, write_metrics
from amc.console.studies.campaign_file import Campaign
from amc.console.studies.executor import Executor, Outcome
from amc.console.studies.trials import attach_task

__all__ = ["CampaignFolderError", "fly_trial", "read_index", "run_campaign", "trial_jobs", "INDEX", "RECORDING_FILES"]

INDEX = "index.jsonl"
"""The campaign folder's index of trial attempts."""

RECORDING_FILES = ("telemetry.mcap", "scene.viser", "changes.toml")
"""A trial folder's recording files (deleted again for a success under record = "failures")."""

TASK_KEYS = ("phase_reached", "grasp_offset_mm", "insert_lateral_error_mm", "tip_estimate_error_mm", "duration_s")
"""The task referee's figures kept in the index."""


class CampaignFolderError(ValueError):
    """A campaign folder that cannot be resumed (another campaign's, or unreadable)."""


# ---------------------------------------------------------------------------- one trial
def _verdict(runner: Runner, metrics: dict[str, Any]) -> tuple[bool, str | None, str, float | None]:
    """(success, failure reason, detail, time of the first failure event [s sim])."""
    trips = [e.t for e in runner.supervisor.trips]
    task = metrics.get("task")
    if task is not None:
        ok, reason, detail = bool(task["success"]), task["failure"], task.get("detail") or ""
        decided = task.get("duration_s")
    else:
        ok = metrics["status"] == "ok"
        detail = metrics.get("reason", "")
        if ok:
            reason = None
        elif metrics["status"] == "aborted":
            reason = "run aborted"
        elif runner.supervisor.trips:
            reason = f"supervisor: {runner.supervisor.trips[0].reason}"
        else:
            reason = "UAV tilt beyond 30 deg"
        decided = float(runner.lab.t)
    if ok:
        return True, None, "", None
    times = trips + ([float(decided)] if decided is not None and math.isfinite(decided) else [])
    return False, reason, detail, (min(times) if times else float(runner.lab.t))


def fly_trial(job: dict[str, Any]) -> dict[str, Any]:
    """Fly one campaign trial (an executor's job: a dict of id, condition, mission_path,
    overrides, seed, folder, record); write its folder; return its index line."""
    from amc.console.record.recorder import SessionRecorder

    folder = Path(job["folder"])
    folder.mkdir(parents=True, exist_ok=True)
    for name in RECORDING_FILES:      # a retried trial starts from a clean folder
        (folder / name).unlink(missing_ok=True)
    mission = load_mission(job["mission_path"], list(job["overrides"]) + [f"seed={job['seed']}"])
    runner = Runner(mission)
    watch = attach_task(runner)
    rec = None
    if job["record"] != "none":
        rec = SessionRecorder(background=False)    # encoded in this worker: no process more per trial
        rec.start(folder, runner)
    (folder / "mission.toml").write_text(mission_to_toml(mission))
    wall0 = time.perf_counter()
    while runner.tick():
        if watch is not None and watch.decided:
            break
    metrics = runner.metrics(time.perf_counter() - wall0)
    if watch is not None:
        metrics["task"] = watch.task()
    success, reason, detail, failure_t = _verdict(runner, metrics)
    recorded = False
    if rec is not None:
        if not success:
            rec.event("failure", f"{reason}: {detail}" if detail else str(reason), {"reason": reason}, t=failure_t)
        rec.stop(metrics)
        recorded = rec.error is None and (job["record"] == "all" or not success)
        if not recorded:
            for name in RECORDING_FILES:
                (folder / name).unlink(missing_ok=True)
    write_metrics(metrics, folder / "metrics.json")
    task = metrics.get("task") or {}
    return json_safe({
        "id": job["id"], "condition": job["condition"], "seed": job["seed"], "status": "ok",
        "success": success, "failure": reason, "detail": detail, "failure_t": failure_t,
        "run_status": metrics["status"], "ee_mm": metrics["ee_mm"], "uav_mm": metrics["uav_mm"],
        "sim_time_s": metrics["sim_time_s"], "trial_wall_s": metrics["wall_time_s"],
        "task": {k: task.get(k) for k in TASK_KEYS} if task else None,
        "recording": recorded, "folder": str(Path("trials") / job["id"]),
    })


# ---------------------------------------------------------------------------- the folder
def trial_jobs(campaign: Campaign, out: Path) -> list[dict[str, Any]]:
    """Every trial of the campaign as an executor job, condition by condition, seed by seed."""
    jobs = []
    for c in campaign.conditions:
        for seed in campaign.seeds:
            tid = f"{c.id}-seed{seed}"
            jobs.append({"id": tid, "condition": c.id, "mission_path": c.mission_path, "overrides": list(c.overrides),
                         "seed": seed, "folder": str(out / "trials" / tid), "record": campaign.record})
    return jobs


def read_index(out: Path) -> list[dict[str, Any]]:
    """The index's lines, in order (a torn or unreadable line is skipped)."""
    p = Path(out) / INDEX
    if not p.is_file():
        return []
    rows = []
    for line in p.read_text(encoding="utf-8", errors="replace").splitlines():
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(row, dict) and "id" in row:
            rows.append(row)
    return rows


def _append(out: Path, row: dict[str, Any]) -> None:
    with open(out / INDEX, "a", encoding="utf-8") as f:
        f.write(json.dumps(json_safe(row), allow_nan=False) + "\n")
        f.flush()


def _prepare(campaign: Campaign, out: Path, resume: bool) -> None:
    out.mkdir(parents=True, exist_ok=True)
    copy = out / "campaign.toml"
    if resume and copy.is_file():
        if copy.read_text(encoding="utf-8") != campaign.text:
            raise CampaignFolderError(f"--resume: {out} holds another campaign (its campaign.toml differs from "
                                      f"{campaign.source}); give a new --out, or the campaign file it ran")
    elif resume and any(out.iterdir()):
        raise CampaignFolderError(f"--resume: {out} is not a campaign folder (no campaign.toml)")
    else:
        copy.write_text(campaign.text, encoding="utf-8")
    (out / "trials").mkdir(exist_ok=True)


# ---------------------------------------------------------------------------- the campaign
def run_campaign(campaign: Campaign, out: Path, executor: Executor, resume: bool = False,
                 progress: Callable[[int, int, str], None] | None = None) -> dict[str, Any]:
    """Fly the campaign's trials not yet done in `out` through `executor`; write the index as they
    end, then the summary, tables and plots (console/studies/campaign_results.py). A stop
    (KeyboardInterrupt: Ctrl-C, SIGTERM, SIGHUP) writes the partial summary and is raised again.
    Returns the summary."""
    from amc.console.studies.campaign_results import write_results

    out = Path(out)
    _prepare(campaign, out, resume)
    jobs = trial_jobs(campaign, out)
    done = {r["id"] for r in read_index(out) if r.get("status") == "ok"}
    todo = [j for j in jobs if j["id"] not in done]
    total, n_done = len(jobs), len(done)
    attempts = {j["id"]: 0 for j in todo}
    t0 = time.perf_counter()
    flown = 0
    stopped = False
    try:
        while todo:
            retry = []
            outcomes = executor.run(fly_trial, todo, timeout_s=campaign.timeout_s)
            for o in outcomes:
                job = todo[o.index]
                attempts[job["id"]] += 1
                row = _row(o, job, attempts[job["id"]])
                _append(out, row)
                if o.ok:
                    n_done += 1
                    flown += 1
                elif o.status in ("crashed", "timed out") and attempts[job["id"]] <= campaign.retries:
                    retry.append(job)
                if progress is not None:
                    rate = flown / max(time.perf_counter() - t0, 1e-9) * 60.0
                    eta = (total - n_done) / rate * 60.0 if rate > 0 else math.inf
                    what = ("success" if row.get("success") else row.get("failure")) if o.ok else o.status
                    progress(n_done, total, f"{rate:.1f}/min, ETA {_clock(eta)}; seed {job['seed']}: {what}")
            todo = retry
    except KeyboardInterrupt:
        stopped = True
        raise
    finally:
        wall = time.perf_counter() - t0
        summary = write_results(campaign, out, read_index(out), {"executor": executor.describe(),
                                                                 "workers": executor.workers, "wall_s": wall,
                                                                 "trials_flown_now": flown, "stopped": stopped})
    return summary


def _clock(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    s = int(round(s))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"


def _row(o: Outcome, job: dict[str, Any], attempt: int) -> dict[str, Any]:
    if o.ok:
        row = dict(o.value)
    else:
        row = {"id": job["id"], "condition": job["condition"], "seed": job["seed"], "status": o.status,
               "error": o.error.splitlines()[0] if o.error else "", "folder": str(Path("trials") / job["id"])}
        if o.status == "error":
            row["traceback"] = o.error
    row["attempt"] = attempt
    row["wall_s"] = o.wall_s
    return row

