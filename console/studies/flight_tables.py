"""Tables VI and VII of the paper in simulation: the end-effector and UAV errors of the flights."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from amc.console.progress import Progress, sim_progress
from amc.console.studies.paper import (
    PAPER_TABLE6_CM,
    PAPER_TABLE6_IMPROVEMENT,
    PAPER_TABLE7_CM,
    T6_MISSIONS,
    T6_ROWS,
    ExperimentConfig,
    Log,
    fmt,
    improvement,
    md_table,
    mean_spread,
    pm,
)
from amc.control.metrics import error_stats


# ---------------------------------------------------------------------------- Tables VI, VII
def _overrides(cfg: ExperimentConfig, seed: int, controller: str = "mpc") -> list[str]:
    out = [f"seed={seed}", *cfg.lab_overrides(controller)]
    if cfg.run_duration is not None:
        out += [f"duration={cfg.run_duration!r}", f"metrics.start={cfg.metrics_start!r}"]
    return out


def _fly(mission_name: str, overrides: list[str], controller: str, predictor: str) -> tuple[dict[str, Any], Any]:
    from amc.console.mission.schema import load_mission, resolve_mission
    from amc.console.run.runner import Runner

    mission = load_mission(resolve_mission(mission_name), overrides)
    runner = Runner(mission, controller=controller, predictor=predictor)
    result = runner.run()
    return result.metrics, runner


def _keep_telemetry(runner: Any) -> dict[str, np.ndarray]:
    a = runner.telemetry.trimmed()
    keep = ("t", "ee_ref", "ee_pos", "uav_pos", "forecast_pos")
    m = runner.mission
    out = {k: a[k].copy() for k in keep}
    out["hover"] = np.asarray(m.hover, float)
    out["window"] = np.array([m.metrics.start, m.metrics_end])
    return out


def _t6_flight(job: tuple[str, list[str], str, str, bool]) -> tuple[dict[str, Any], dict[str, np.ndarray] | None, float]:
    """One Table VI run (a worker's job): (kept metrics, telemetry if asked, wall seconds)."""
    mname, overrides, ctrl, pred, want_telemetry = job
    t0 = time.perf_counter()
    metrics, runner = _fly(mname, overrides, ctrl, pred)
    keep = {k: metrics[k] for k in ("status", "seed", "ee_mm", "uav_mm", "prediction_mm", "timing_us",
                                    "sim_time_s", "wall_time_s", "predictor_causal") if k in metrics}
    if "ee_mocap_mm" in metrics:   # the realism profile's OptiTrack-measured error: what the paper scored
        keep["ee_true_mm"], keep["ee_mm"] = metrics["ee_mm"], metrics["ee_mocap_mm"]
    if metrics["status"] != "ok":
        keep["reason"] = metrics.get("reason", "")
    return keep, (_keep_telemetry(runner) if want_telemetry else None), time.perf_counter() - t0


def table6_runs(cfg: ExperimentConfig, log: Log, executor: Any = None) -> dict[str, Any]:
    """Fly every Table VI cell through `executor` (console/studies/executor.py; default `cfg.workers`
    local processes); keep the first seed's telemetry for the figures."""
    from amc.console.studies.executor import LocalExecutor

    cells: list[tuple[str, str, str]] = []   # (mission, row key, label) per job
    jobs: list[tuple[str, list[str], str, str, bool]] = []
    for mname in cfg.missions:
        for key, label, ctrl, pred in T6_ROWS:
            for seed in (cfg.seeds[: cfg.oracle_seeds] if pred == "oracle" else cfg.seeds):
                cells.append((mname, key, label))
                jobs.append((mname, _overrides(cfg, seed, ctrl), ctrl, pred, seed == cfg.seeds[0]))
    # the slow oracle runs first, so that the two workers finish together
    order = sorted(range(len(jobs)), key=lambda i: jobs[i][3] != "oracle")
    done: dict[int, tuple[dict[str, Any], dict[str, np.ndarray] | None, float]] = {}

    def note(i: int, r: tuple[dict[str, Any], Any, float]) -> None:
        done[i] = r
        mname, _, label = cells[i]
        log(f"Table VI: {mname} {label} seed {r[0]['seed']}: {r[0]['status']}, EE mu {r[0]['ee_mm']['mu']:.2f} mm "
            f"({r[2]:.0f} s)")

    with Progress("Table VI", len(jobs), "flights", items=True) as bar:
        for j, r in (executor or LocalExecutor(cfg.workers)).map(_t6_flight, [jobs[i] for i in order]):
            note(order[j], r)   # logged as each run ends
            bar(len(done))
    runs: dict[str, dict[str, list[dict[str, Any]]]] = {}
    telemetry: dict[str, dict[str, dict[str, np.ndarray]]] = {}
    for i, (mname, key, _) in enumerate(cells):   # in the table's order, whatever the workers did
        keep, tel, _ = done[i]
        runs.setdefault(mname, {}).setdefault(key, []).append(keep)
        if tel is not None:
            telemetry.setdefault(mname, {})[key] = tel
    return {"runs": runs, "telemetry": telemetry}


def _cell(runs: list[dict[str, Any]], body: str, index: str) -> tuple[float, float]:
    return mean_spread([r[body][index] for r in runs if r["status"] == "ok"])


def table6(t6: dict[str, Any], cfg: ExperimentConfig) -> tuple[str, list[str], list[list[Any]], dict[str, Any]]:
    runs = t6["runs"]
    header = ["experiment", "method", "paper kappa [mm]", "ours kappa mean [mm]", "ours kappa spread [mm]",
              "paper mu [mm]", "ours mu mean [mm]", "ours mu spread [mm]", "paper sigma [mm]",
              "ours sigma mean [mm]", "ours sigma spread [mm]", "paper kappa/mu/sigma improvement [%]",
              "ours kappa/mu/sigma improvement [%]", "ours UAV mu mean [mm]", "seeds ok", "seeds"]
    rows: list[list[Any]] = []
    md_rows: list[list[str]] = []
    data: dict[str, Any] = {}
    titles = dict(T6_MISSIONS)
    for mname in cfg.missions:
        cells = runs.get(mname, {})
        paper = PAPER_TABLE6_CM.get(mname, {})
        stats = {key: {i: _cell(cells.get(key, []), "ee_mm", i) for i in ("kappa", "mu", "sigma")}
                 for key, *_ in T6_ROWS}
        for key, label, _, _ in T6_ROWS:
            rs = cells.get(key, [])
            if not rs:
                continue
            s = stats[key]
            p = tuple(10.0 * v for v in paper[key]) if key in paper else (math.nan,) * 3
            imp_paper = list(PAPER_TABLE6_IMPROVEMENT.get(mname, {}).get(key, ()))
            imp_ours = ([improvement(s[i][0], stats["proposed"][i][0]) for i in ("kappa", "mu", "sigma")]
                        if key.startswith("baseline") else [])
            uav = _cell(rs, "uav_mm", "mu")
            ok = sum(r["status"] == "ok" for r in rs)
            rows.append([titles[mname], label, p[0], *s["kappa"], p[1], *s["mu"], p[2], *s["sigma"],
                         "/".join(f"{v:.0f}" for v in imp_paper), "/".join(f"{v:.0f}" for v in imp_ours),
                         uav[0], ok, len(rs)])
            data.setdefault(mname, {})[key] = {"ee_mm": {i: {"mean": s[i][0], "spread": s[i][1]} for i in s},
                                               "uav_mu_mm": uav[0], "seeds_ok": ok, "seeds": len(rs),
                                               "improvement_pct": imp_ours, "paper_improvement_pct": imp_paper}

            def cell(j: int, idx: str) -> str:
                txt = pm(*s[idx])
                if imp_ours:
                    txt += f" ↑{imp_ours[j]:.0f}%"
                ptxt = fmt(p[j]) + (f" ↑{imp_paper[j]:.0f}%" if imp_paper else "")
                return f"{ptxt} · **{txt}**"

            md_rows.append([titles[mname] if key == "proposed" else "", label, cell(0, "kappa"), cell(1, "mu"),
                            cell(2, "sigma"), fmt(uav[0], 1), f"{ok}/{len(rs)}"])
    aborted = [f"- {titles[m]}, {k}, seed {r['seed']}: {r.get('reason', r['status'])}"
               for m, cells in runs.items() for k, rs in cells.items() for r in rs if r["status"] != "ok"]
    agree = _agreement(data, cfg)
    data["agreement"] = agree
    md = "\n".join([
        "## Table VI: end-effector tracking, Experiments I and II [mm]",
        "",
        "Each cell: paper (cm × 10) · **ours, mean ± spread (sample std) over the seeds**. ↑x% as the paper "
        "prints it: how much lower the proposed figure is than the baseline's, (baseline − proposed) / baseline, "
        "on the means. Baselines fly with predictor 'none' (they use no forecast). MPC + none and MPC + oracle "
        "are not in the paper: the first removes the prediction, the second is **non-causal** (it simulates the "
        "lab's future: an upper bound on what prediction can give, not a deployable method). UAV μ: the UAV's "
        "distance from its hover setpoint.",
        "",
        md_table(["experiment", "method", "κ", "μ", "σ", "UAV μ (ours)", "seeds ok"], md_rows),
        "",
        f"Lab realism **{cfg.realism}**"
        + (" (end-effector error as OptiTrack measures it, realism mechanism `ee_mocap`, as the paper scored "
           "it; metrics.json keeps the true error as `ee_mm`)" if cfg.realism != "ideal" else "")
        + f". Within ±35 % of the paper: **{agree['within']} of {agree['figures']}** "
        f"κ/μ/σ figures of the three methods; the paper's orderings of the three methods held: "
        f"**{agree['orderings_held']} of {agree['orderings']}**"
        + (f" (missed: {', '.join(agree['orderings_missed'])})." if agree["orderings_missed"] else "."),
        "",
        *(["Aborted runs (left out of the statistics):", *aborted] if aborted else []),
    ])
    return md, header, rows, data


_PAPER_METHODS = ("proposed", "baseline1", "baseline2")


def _agreement(data: dict[str, Any], cfg: ExperimentConfig) -> dict[str, Any]:
    """How close Table VI is to the paper's: the kappa/mu/sigma means within +-35 % of the paper's, and
    for each experiment and index the paper's order of every pair of its three methods."""
    within = figures = held = orderings = 0
    missed: list[str] = []
    for mname in cfg.missions:
        paper = PAPER_TABLE6_CM.get(mname, {})
        ours = data.get(mname, {})
        if not all(k in paper and k in ours for k in _PAPER_METHODS):
            continue
        for j, idx in enumerate(("kappa", "mu", "sigma")):
            for k in _PAPER_METHODS:
                v = ours[k]["ee_mm"][idx]["mean"]
                figures += 1
                within += bool(math.isfinite(v) and abs(v / (10.0 * paper[k][j]) - 1.0) <= 0.35)
            for a, b in (("proposed", "baseline1"), ("proposed", "baseline2"), ("baseline1", "baseline2")):
                orderings += 1
                if (paper[a][j] < paper[b][j]) == (ours[a]["ee_mm"][idx]["mean"] < ours[b]["ee_mm"][idx]["mean"]):
                    held += 1
                else:
                    missed.append(f"{mname} {idx} {a} vs {b}")
    return {"within": within, "figures": figures, "orderings_held": held, "orderings": orderings,
            "orderings_missed": missed}


def _phase_windows(m: Any) -> list[tuple[str, float, float, float, float]]:
    phases = sorted(m.gain_schedule, key=lambda p: p.start)
    out = []
    for i, p in enumerate(phases):
        end = phases[i + 1].start if i + 1 < len(phases) else m.duration
        out.append((p.label or str(i + 1), p.start, end, p.translational, p.rotational))
    return out


def table7_runs(cfg: ExperimentConfig, log: Log) -> dict[str, Any]:
    from amc.console.mission.schema import load_mission, resolve_mission
    from amc.console.run.runner import Runner

    base = load_mission(resolve_mission("gain-schedule"))
    n = len(base.gain_schedule)
    out: dict[str, Any] = {"segments": [], "runs": []}
    for seed in cfg.seeds:
        ov = [f"seed={seed}", *cfg.lab_overrides()]
        if cfg.phase_seconds != 10.0 or cfg.phase_settle != 10.0:
            ov += [f"gain_schedule.{i}.start={cfg.phase_settle + i * cfg.phase_seconds!r}" for i in range(n)]
            ov += [f"duration={cfg.phase_settle + n * cfg.phase_seconds!r}", f"metrics.start={cfg.phase_settle!r}"]
        mission = load_mission(resolve_mission("gain-schedule"), ov)
        t0 = time.perf_counter()
        runner = Runner(mission, controller="mpc", predictor="esn-rls")
        res = runner.run(sim_progress(f"Table VII seed {seed}", mission.duration))
        a = runner.telemetry.trimmed()
        t = a["t"]
        hover = np.asarray(mission.hover, float)
        segs = []
        for label, start, end, tr, rot in _phase_windows(mission):
            w = (t >= start) & (t < end)
            segs.append({"label": label, "start": start, "end": end, "translational": tr, "rotational": rot,
                         "ee_err": (np.linalg.norm(a["ee_ref"][w] - a["ee_pos"][w], axis=1)
                                    if runner.ee_mocap_err is None else np.asarray(runner.ee_mocap_err)[: len(t)][w] / 1000.0),
                         "uav_err": np.linalg.norm(a["uav_pos"][w] - hover, axis=1)})
        out["runs"].append({"seed": seed, "status": res.metrics["status"], "segments": segs,
                            "reason": res.metrics.get("reason", "")})
        log(f"Table VII: gain schedule seed {seed}: {res.metrics['status']} ({time.perf_counter() - t0:.0f} s)")
    return out


def _stats_of_norms(e: np.ndarray) -> dict[str, float]:
    z = np.zeros((len(e), 1))
    return error_stats(z, e[:, None], scale=1.0)  # the norms themselves (already in mm): ||0 - e|| = e


def table7(t7: dict[str, Any], cfg: ExperimentConfig) -> tuple[str, list[str], list[list[Any]], dict[str, Any]]:
    header = ["phase", "translational gain scale", "rotational gain scale", "body", "paper kappa [mm]",
              "ours kappa [mm]", "ours kappa spread [mm]", "paper mu [mm]", "ours mu [mm]", "ours mu spread [mm]",
              "paper sigma [mm]", "ours sigma [mm]", "ours sigma spread [mm]", "seconds per seed", "seeds"]
    ok_runs = [r for r in t7["runs"] if r["status"] == "ok"]
    labels: list[str] = []
    gains: dict[str, tuple[float, float]] = {}
    for r in ok_runs[:1]:
        for s in r["segments"]:
            if s["label"] not in labels:
                labels.append(s["label"])
                gains[s["label"]] = (s["translational"], s["rotational"])
    rows, md_rows, data = [], [], {}
    for label in labels:
        for body, bkey, pj in (("The UAV", "uav_err", 0), ("The end-effector", "ee_err", 1)):
            per_seed = []
            secs = 0.0
            for r in ok_runs:
                e = np.concatenate([s[bkey] for s in r["segments"] if s["label"] == label]) * 1000.0
                secs = sum(s["end"] - s["start"] for s in r["segments"] if s["label"] == label)
                per_seed.append(_stats_of_norms(e))
            st = {i: mean_spread([p[i] for p in per_seed]) for i in ("kappa", "mu", "sigma")}
            paper = PAPER_TABLE7_CM.get(label)
            p = tuple(10.0 * v for v in paper[pj]) if paper else (math.nan,) * 3
            tr, rot = gains[label]
            rows.append([label, tr, rot, body, p[0], *st["kappa"], p[1], *st["mu"], p[2], *st["sigma"], secs,
                         len(ok_runs)])
            data.setdefault(label, {})[bkey[:-4]] = {i: {"mean": st[i][0], "spread": st[i][1]} for i in st}
            md_rows.append([f"{label} ({tr - 1:+.0%}, {rot - 1:+.1%})" if pj == 0 else "", body,
                            *[f"{fmt(p[j])} · **{pm(*st[i])}**" for j, i in enumerate(("kappa", "mu", "sigma"))]])
    # each segment of the schedule, the first seed
    seg_rows = []
    if ok_runs:
        for s in ok_runs[0]["segments"]:
            u = _stats_of_norms(s["uav_err"] * 1000.0)
            e = _stats_of_norms(s["ee_err"] * 1000.0)
            seg_rows.append([s["label"], f"{s['start']:g}-{s['end']:g}", f"{fmt(u['kappa'], 1)}/{fmt(u['mu'], 1)}/"
                             f"{fmt(u['sigma'], 1)}", f"{fmt(e['kappa'], 1)}/{fmt(e['mu'], 1)}/{fmt(e['sigma'], 1)}"])
    aborted = [f"- seed {r['seed']}: {r['reason']}" for r in t7["runs"] if r["status"] != "ok"]
    md = "\n".join([
        "## Table VII: UAV and end-effector per gain-schedule phase, Experiment III [mm]",
        "",
        "Proposed stack (MPC + ESN-RLS). The autopilot's gains are rescaled in flight, phases I → II → III → IV → "
        "III → II → I → V → VI → VII (the label gives the translational, rotational scale change); a phase that "
        "occurs twice pools both of its windows. Statistics computed per phase from the telemetry (not the run's "
        "global metrics window), with control.metrics.error_stats: UAV distance from the hover setpoint, EE "
        "distance from its reference. Each cell: paper (cm × 10) · **ours, mean ± spread over the seeds**. The "
        "paper's extracted Table VII has garbled row labels; its 14 rows are read as UAV / end-effector pairs of "
        f"phases I..VII in order. Phases here last {cfg.phase_seconds:g} s (the paper's: 10 s).",
        "",
        md_table(["phase (gains)", "body", "κ", "μ", "σ"], md_rows),
        "",
        "Each segment, first seed, κ/μ/σ [mm]:",
        "",
        md_table(["phase", "t [s]", "UAV", "end-effector"], seg_rows),
        "",
        *(["Aborted runs:", *aborted] if aborted else []),
    ])
    return md, header, rows, data


