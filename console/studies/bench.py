"""`amc bench`: speed figures measured in one run, so ratios compare like with like on a shared
machine. Sections:

- `mpc`: replays the MPC problems logged from a real `ellipse` run through each QP backend (our
  warm PIQP dense path, the same QP through a plain `qpsolvers.solve_qp(..., solver="piqp")` with
  the same `PIQP_TOLERANCES`, and DAQP / ProxQP where installed) and reports per-solve median and
  p99 and the largest difference between their solutions and ours. The plain call leaves PIQP's
  other settings at their defaults; `qpsolvers_piqp_our_tuning`, timed in a second pass against
  ours, is the same call given our `PIQP_TUNING` as well: the speedup left over it is what the
  kept workspaces and the per-axis split of bound-only problems bring;
- `loop`: the real-time factor of the full loop (physics, autopilot, sensors, MPC, predictor
  `none`), of the proposed stack (MPC + ESN-RLS) and of the lab alone (`hold`), headless and
  unpaced;
- `stacks`: the same three runs (`lab`, `mpc`, `proposed`) as ratios to the physics: the tick's
  wall time (`tick_us`, the runner's whole tick: measurement, supervisor, predictor, controller,
  telemetry row, lab step) beside `physics_us`, the bare `mj_step(model, data, substeps)` of the
  same model timed in the same run (every `PHYSICS_EVERY` ticks, `PHYSICS_STEPS` steps of a
  scratch copy of the flying vehicle's state, outside the loop's timing), their ratio
  `tick_over_physics` (medians), and the predictor's and the controller's share of the tick
  (sums of their telemetry columns over the sum of `tick_us`; the controller's column includes
  the supervisor's check); `cpu`: the same ratio in this thread's CPU time (medians of the mean
  tick over each run of `PHYSICS_EVERY` ticks and of the physics steps), which leaves out the time
  the scheduler gives other processes: on a loaded machine the wall-time ratio counts those pauses
  against the longer tick far more often than against the 25 us physics step;
- `targets`: the issue's budgets as ratios to `physics_us` and whether this run met them;
- `predictor`: per tick, in the proposed stack's run, the wall time of ESN-RLS's update + forecast
  (the N = 20 poses) beside the MPC's step, median and p99 [us]. (Table IV's timing per 1 s of
  prediction for every predictor is `amc experiments table4`.)
"""

from __future__ import annotations

import time
from typing import Any

import mujoco
import numpy as np

from amc.console.mission.schema import load_mission, resolve_mission
from amc.console.run.runner import Runner
from amc.control.mpc.controller import MPCController
from amc.control.mpc.qp import (
    PIQP_TOLERANCES,
    PIQP_TUNING,
    QPProblem,
    QpsolversBackend,
    backend_names,
    benchmark_backends,
)

__all__ = ["record_problems", "run_bench", "format_bench", "STACKS", "TARGETS", "PHYSICS_EVERY", "PHYSICS_STEPS"]

STACKS = {"lab": ("hold", "hold", "none"), "mpc": ("ellipse", "mpc", "none"), "proposed": ("ellipse", "mpc", "esn-rls")}
"""The timed stacks: name -> (mission, controller, predictor)."""

TARGETS = {"lab_tick": 3.0, "proposed_tick": 10.0, "esn_rls": 2.5, "piqp_speedup": 2.0}
"""Budgets (issue 14): the lab's and the proposed stack's tick and ESN-RLS's update + forecast at most
these multiples of `physics_us`; our PIQP path at least this many times faster than qpsolvers'."""

PHYSICS_EVERY = 50
"""Ticks between two samples of the bare physics step [-]."""
PHYSICS_STEPS = 10
"""Bare physics steps timed per sample [-]."""


def record_problems(seconds: float = 4.0, mission: str = "ellipse", seed: int = 0) -> list[QPProblem]:
    """The QP problems the MPC built over `seconds` of a real run (after 1 s of settling)."""
    m = load_mission(resolve_mission(mission), [f"duration={seconds + 1.0}", "metrics.start=0",
                                                 f"seed={seed}", 'controller.name="mpc"', 'predictor.name="none"'])
    runner = Runner(m)
    ctrl = runner.controller
    assert isinstance(ctrl, MPCController)
    settle = int(1.0 / runner.dt)
    for _ in range(settle):
        runner.tick()
    ctrl.recorder = []
    while runner.tick():
        pass
    return ctrl.recorder


def _loop(mission: str, controller: str, seconds: float, predictor: str = "none"
          ) -> tuple[float, Runner, np.ndarray, dict[str, np.ndarray]]:
    """(real-time factor, the runner after the run, bare physics step times [us], the same run's
    CPU times [us]) of `seconds` of the mission, unpaced. The physics samples step a scratch MjData
    copied from the flying lab (same model, same substeps) between ticks, outside the real-time
    factor's clock. The CPU times (this thread's, `time.thread_time_ns`: what the scheduler's other
    processes take is left out) are per tick, the mean over each run of `PHYSICS_EVERY` ticks
    (`tick_us`), and per physics step (`physics_us`)."""
    m = load_mission(resolve_mission(mission), [f"duration={seconds}", "metrics.start=0",
                                                 f'controller.name="{controller}"', "controller.params={}",
                                                 f'predictor.name="{predictor}"', "predictor.params={}"])
    runner = Runner(m)
    lab = runner.lab
    model, scratch, substeps = lab.model, mujoco.MjData(lab.model), lab.cfg.substeps
    physics: list[int] = []
    cpu_ticks: list[float] = []
    cpu_physics: list[int] = []
    wall = 0
    going = True
    cpu = time.thread_time_ns
    while going:
        t0 = time.perf_counter_ns()
        c0 = cpu()
        n = 0
        for _ in range(PHYSICS_EVERY):
            going = runner.tick()
            n += 1
            if not going:
                break
        c1 = cpu()
        wall += time.perf_counter_ns() - t0
        if going:
            cpu_ticks.append((c1 - c0) / n)
            mujoco.mj_copyData(scratch, model, lab.data)
            for _ in range(PHYSICS_STEPS):
                c0 = cpu()
                p0 = time.perf_counter_ns()
                mujoco.mj_step(model, scratch, substeps)
                physics.append(time.perf_counter_ns() - p0)
                cpu_physics.append(cpu() - c0)
    cpu_us = {"tick_us": np.array(cpu_ticks) * 1e-3, "physics_us": np.array(cpu_physics, float) * 1e-3}
    return seconds / (wall * 1e-9), runner, np.array(physics, float) * 1e-3, cpu_us


def _stack(name: str, seconds: float) -> tuple[dict[str, Any], Runner]:
    """One stack's `stacks` entry and its runner."""
    mission, controller, predictor = STACKS[name]
    rtf, runner, physics, cpu = _loop(mission, controller, seconds, predictor)
    tel = runner.telemetry.trimmed()
    tick = tel["tick_us"]
    phys = _us(physics) if len(physics) else {"median_us": float("nan"), "p99_us": float("nan")}
    total = float(np.sum(tick))
    nan = float("nan")
    ct, cp = (float(np.median(cpu[k])) if len(cpu[k]) else nan for k in ("tick_us", "physics_us"))
    out = {
        "mission": mission, "controller": controller, "predictor": predictor, "ticks": int(len(tick)),
        "realtime_factor": rtf, "tick_us": _us(tick), "physics_us": phys,
        "tick_over_physics": float(np.median(tick)) / phys["median_us"],
        "predictor_share": float(np.sum(tel["predictor_us"])) / total,
        "controller_share": float(np.sum(tel["controller_us"])) / total,
        "cpu": {"tick_us": ct, "physics_us": cp, "tick_over_physics": ct / cp},
    }
    return out, runner


def _us(x: np.ndarray) -> dict[str, float]:
    return {"median_us": float(np.median(x)), "p99_us": float(np.percentile(x, 99))}


def run_bench(seconds: float = 4.0, loop_seconds: float = 10.0) -> dict[str, Any]:
    """All sections as one dictionary (the `--json` output)."""
    problems = record_problems(seconds)
    names = [n for n in ("piqp", "qpsolvers-piqp", "daqp", "proxqp") if n in backend_names()]
    res = benchmark_backends(problems, names, reference="piqp")
    ours = res.pop("piqp")
    # a pass of its own, so a fourth interleaved backend does not crowd the caches of the first three
    tuned = benchmark_backends(problems, ["piqp"], reference="piqp", extra={
        "qpsolvers-piqp-our-tuning": lambda: QpsolversBackend("piqp", **PIQP_TOLERANCES, **PIQP_TUNING)})
    constrained = [p for p in problems if p.m > 0]
    mpc: dict[str, Any] = {
        "problems": len(problems),
        "problems_with_inequality_rows": len(constrained),
        "variables": int(np.median([p.n for p in problems])) if problems else 0,
        "ours": {"backend": "piqp", "median_us": ours["median_us"], "p99_us": ours["p99_us"],
                 "failures": ours["failures"]},
    }
    for name, r in res.items():
        mpc[name.replace("-", "_")] = {"median_us": r["median_us"], "p99_us": r["p99_us"],
                                       "failures": r["failures"], "max_abs_diff": r["max_abs_diff"]}
    diffs = [r["max_abs_diff"] for r in res.values() if np.isfinite(r["max_abs_diff"])]
    mpc["max_abs_diff"] = max(diffs) if diffs else float("nan")
    if "qpsolvers_piqp" in mpc:
        mpc["speedup_vs_qpsolvers"] = mpc["qpsolvers_piqp"]["median_us"] / ours["median_us"]
    t = tuned["qpsolvers-piqp-our-tuning"]
    mpc["qpsolvers_piqp_our_tuning"] = {"median_us": t["median_us"], "p99_us": t["p99_us"], "failures": t["failures"],
                                        "max_abs_diff": t["max_abs_diff"]}
    mpc["speedup_vs_qpsolvers_our_tuning"] = t["median_us"] / tuned["piqp"]["median_us"]
    stacks: dict[str, Any] = {}
    runners: dict[str, Runner] = {}
    for name in STACKS:
        stacks[name], runners[name] = _stack(name, loop_seconds)
    loop = {
        "realtime_factor": stacks["mpc"]["realtime_factor"],
        "proposed_realtime_factor": stacks["proposed"]["realtime_factor"],
        "lab_realtime_factor": stacks["lab"]["realtime_factor"],
        "sim_seconds": loop_seconds,
    }
    tel = runners["proposed"].telemetry.trimmed()
    predictor = {"esn-rls": _us(tel["predictor_us"]), "mpc_step": _us(tel["controller_us"]),
                 "horizon": 20, "ticks": int(len(tel["predictor_us"]))}
    phys = stacks["proposed"]["physics_us"]["median_us"]
    predictor["esn-rls_over_physics"] = predictor["esn-rls"]["median_us"] / phys
    speedup = mpc.get("speedup_vs_qpsolvers", float("nan"))
    targets = {
        "lab_tick_over_physics": {"value": stacks["lab"]["tick_over_physics"], "max": TARGETS["lab_tick"]},
        "proposed_tick_over_physics": {"value": stacks["proposed"]["tick_over_physics"],
                                       "max": TARGETS["proposed_tick"]},
        "esn_rls_over_physics": {"value": predictor["esn-rls_over_physics"], "max": TARGETS["esn_rls"]},
        "piqp_speedup_vs_qpsolvers": {"value": speedup, "min": TARGETS["piqp_speedup"]},
    }
    for t in targets.values():
        t["met"] = bool(t["value"] <= t["max"]) if "max" in t else bool(t["value"] >= t["min"])
    return {"mpc": mpc, "loop": loop, "stacks": stacks, "predictor": predictor, "targets": targets}


def format_bench(b: dict[str, Any]) -> str:
    """A human-readable table of run_bench's output."""
    mpc = b["mpc"]
    lines = [f"MPC QP replay: {mpc['problems']} problems from an ellipse run "
             f"({mpc['problems_with_inequality_rows']} with inequality rows), {mpc['variables']} variables",
             f"{'backend':18s} {'median us':>10s} {'p99 us':>10s} {'max |dx|':>10s}"]
    o = mpc["ours"]
    lines.append(f"{'ours (piqp dense)':18s} {o['median_us']:10.1f} {o['p99_us']:10.1f} {'-':>10s}")
    for key, label in (("qpsolvers_piqp", "qpsolvers_piqp"), ("qpsolvers_piqp_our_tuning", "  with our tuning"),
                       ("daqp", "daqp"), ("proxqp", "proxqp")):
        if key in mpc:
            r = mpc[key]
            lines.append(f"{label:18s} {r['median_us']:10.1f} {r['p99_us']:10.1f} {r['max_abs_diff']:10.2e}")
    if "speedup_vs_qpsolvers" in mpc:
        lines.append(f"ours vs qpsolvers-piqp: {mpc['speedup_vs_qpsolvers']:.2f}x faster (median); "
                     f"vs the same call with our tuning: {mpc['speedup_vs_qpsolvers_our_tuning']:.2f}x (own pass)")
    lp = b["loop"]
    lines.append(f"full loop (ellipse, mpc, predictor none): {lp['realtime_factor']:.1f}x real time; "
                 f"proposed (mpc + esn-rls): {lp['proposed_realtime_factor']:.1f}x; "
                 f"lab alone (hold): {lp['lab_realtime_factor']:.1f}x")
    pr = b["predictor"]
    e, c = pr["esn-rls"], pr["mpc_step"]
    lines.append(f"per tick in the proposed run: esn-rls update + forecast (N = {pr['horizon']}) "
                 f"{e['median_us']:.0f} us median, {e['p99_us']:.0f} us p99; mpc step {c['median_us']:.0f} / "
                 f"{c['p99_us']:.0f} us")
    lines.append(f"{'stack':9s} {'tick us':>8s} {'p99 us':>8s} {'physics':>8s} {'ratio':>6s} {'pred':>5s} {'ctrl':>5s}"
                 f" {'cpu ratio':>9s}")
    for name, s in b["stacks"].items():
        lines.append(f"{name:9s} {s['tick_us']['median_us']:8.1f} {s['tick_us']['p99_us']:8.1f} "
                     f"{s['physics_us']['median_us']:8.1f} {s['tick_over_physics']:6.2f} "
                     f"{100 * s['predictor_share']:4.0f}% {100 * s['controller_share']:4.0f}% "
                     f"{s['cpu']['tick_over_physics']:9.2f}")
    for key, t in b["targets"].items():
        bound = f"<= {t['max']:g}" if "max" in t else f">= {t['min']:g}"
        lines.append(f"target {key}: {t['value']:.2f} ({bound}) {'met' if t['met'] else 'NOT met'}")
    return "\n".join(lines)
