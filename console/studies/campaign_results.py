"""A campaign's results, per condition, from its index (console/studies/campaign.py):

- successes of the trials flown, with the Wilson 95 % interval of the success rate;
- kappa/mu/sigma of the end-effector's and the UAV's errors [mm]: the mean over the condition's
  trials of each trial's figure, with a percentile bootstrap 95 % interval of that mean (resampling
  the trials; seeded by the campaign's bootstrap seed and the condition's place, so the same
  trials give the same intervals on any machine and executor);
- the failure reasons counted; trials lost (crashed or timed out on every try) are listed apart,
  out of the statistics.

Written into the campaign folder: summary.json (everything, `complete` false for a stopped
campaign), table.md and table.csv (one row per condition), and through console/plotting.py one
figure per swept grid key with more than one value, `plot_<key>.png/svg`: the success rate with
its Wilson interval and the end-effector's mu with its bootstrap interval against the swept
value, one line per mission, variant and the other keys' values.
"""

from __future__ import annotations

import csv
import json
import math
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from amc.console.run.runner import json_safe
from amc.console.studies.campaign_file import Campaign, Condition
from amc.console.studies.trials import wilson95

__all__ = ["bootstrap_mean", "condition_stats", "final_rows", "summarise_campaign", "write_results", "format_table"]

INDICES = ("kappa", "mu", "sigma")
BODIES = (("ee", "ee_mm", "end-effector"), ("uav", "uav_mm", "UAV"))


def bootstrap_mean(values: list[float], resamples: int, rng: np.random.Generator) -> dict[str, Any]:
    """{mean, ci95: [low, high], n} of the finite values; the interval is the 2.5 and 97.5
    percentiles of the means of `resamples` resamples with replacement (NaN for no value; a
    single value is its own interval)."""
    v = np.array([x for x in values if x is not None and math.isfinite(x)], float)
    if len(v) == 0:
        return {"mean": math.nan, "ci95": [math.nan, math.nan], "n": 0}
    means = v[rng.integers(0, len(v), size=(resamples, len(v)))].mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return {"mean": float(v.mean()), "ci95": [float(lo), float(hi)], "n": int(len(v))}


def condition_stats(campaign: Campaign, k: int, cond: Condition, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The statistics of one condition from its trials' final index lines."""
    flown = sorted((r for r in rows if r.get("status") == "ok"), key=lambda r: r["seed"])
    lost = sorted((r for r in rows if r.get("status") != "ok"), key=lambda r: r["seed"])
    n = len(flown)
    wins = sum(1 for r in flown if r["success"])
    lo, hi = wilson95(wins, n)
    failures: dict[str, int] = {}
    for r in flown:
        if not r["success"]:
            failures[r["failure"]] = failures.get(r["failure"], 0) + 1
    out: dict[str, Any] = {
        "id": cond.id, "label": cond.label, "mission": cond.mission, "variant": cond.variant,
        "values": cond.values, "overrides": list(cond.overrides),
        "trials": n, "successes": wins, "success_rate": wins / n if n else math.nan, "wilson95": [lo, hi],
        "failures": dict(sorted(failures.items())),
        "lost": [{"id": r["id"], "status": r["status"], "error": r.get("error", "")} for r in lost],
    }
    rng = np.random.default_rng([campaign.bootstrap_seed, k])
    for key, field, _ in BODIES:
        out[key + "_mm"] = {i: bootstrap_mean([r[field][i] for r in flown], campaign.bootstrap_resamples, rng)
                            for i in INDICES}
    out["trial_ids"] = [r["id"] for r in flown]
    out["failed_trials"] = [{"id": r["id"], "seed": r["seed"], "failure": r["failure"], "detail": r.get("detail", ""),
                             "failure_t": r.get("failure_t"), "recording": r.get("recording", False),
                             "folder": r.get("folder")} for r in flown if not r["success"]]
    return out


def final_rows(rows: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Each trial's last say: its ok line if it has one, else its last attempt."""
    out: dict[str, dict[str, Any]] = {}
    for r in rows:
        if r.get("status") == "ok" or out.get(r["id"], {}).get("status") != "ok":
            out[r["id"]] = r
    return out


def summarise_campaign(campaign: Campaign, index: list[dict[str, Any]], run: dict[str, Any]) -> dict[str, Any]:
    """summary.json of a campaign from its index lines and how this run went (`run`: executor,
    workers, wall_s, trials_flown_now, stopped)."""
    last = final_rows(index)
    conds = []
    for k, c in enumerate(campaign.conditions):
        rows = [last[f"{c.id}-seed{s}"] for s in campaign.seeds if f"{c.id}-seed{s}" in last]
        conds.append(condition_stats(campaign, k, c, rows))
    done = sum(1 for r in last.values() if r.get("status") == "ok")
    flown_wall = sum(r.get("trial_wall_s", 0.0) for r in last.values() if r.get("status") == "ok")
    workers = max(1, int(run.get("workers", 1)))
    wall = float(run.get("wall_s", math.nan))
    now = int(run.get("trials_flown_now", 0))
    return {
        "campaign": campaign.name, "description": campaign.description, "file": campaign.source,
        "complete": done == campaign.trials, "trials_total": campaign.trials, "trials_done": done,
        "trials_lost": sum(len(c["lost"]) for c in conds),
        "seeds": [campaign.seeds[0], campaign.seeds[-1]], "record": campaign.record,
        "statistics": list(campaign.statistics), "grid": {k: list(v) for k, v in campaign.grid.items()},
        "variants": list(campaign.variants), "missions": list(campaign.missions),
        "conditions": conds,
        "run": {**run, "cpu_count": os.cpu_count(),
                "trials_per_core_minute": now / (wall * workers / 60.0) if now and wall > 0 else math.nan,
                "mean_trial_wall_s": flown_wall / done if done else math.nan},
    }


def _ci(s: dict[str, Any], digits: int = 2) -> str:
    if not math.isfinite(s["mean"]):
        return "-"
    lo, hi = s["ci95"]
    return f"{s['mean']:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def _grid_cell(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def _columns(summary: dict[str, Any]) -> tuple[list[str], list[list[Any]], list[list[str]]]:
    """(CSV header, CSV rows, Markdown rows) of the conditions."""
    keys = list(summary["grid"])
    stats = set(summary["statistics"])
    header = ["mission", "variant", *keys, "trials", "successes", "success rate", "wilson95 low", "wilson95 high"]
    md_head = ["mission", "variant", *keys, "successes", "success rate (Wilson 95 %)"]
    for key, _, name in BODIES:
        if key in stats:
            for i in INDICES:
                header += [f"{name} {i} [mm]", f"{name} {i} ci95 low [mm]", f"{name} {i} ci95 high [mm]"]
            md_head += [f"{name} κ [mm]", f"{name} μ [mm]", f"{name} σ [mm]"]
    if "failures" in stats:
        header.append("failures")
        md_head.append("failures")
    header.append("lost")
    md_head.append("lost")
    rows, md = [], [md_head]
    for c in summary["conditions"]:
        lo, hi = c["wilson95"]
        rate = c["success_rate"]
        row: list[Any] = [c["mission"], c["variant"], *[c["values"][k] for k in keys], c["trials"], c["successes"],
                          rate, lo, hi]
        mrow = [Path(c["mission"]).stem, c["variant"] or "-", *[_grid_cell(c["values"][k]) for k in keys],
                f"{c['successes']}/{c['trials']}",
                f"{rate:.2f} ({lo:.2f}-{hi:.2f})" if c["trials"] else "-"]
        for key, _, _ in BODIES:
            if key in stats:
                for i in INDICES:
                    s = c[key + "_mm"][i]
                    row += [s["mean"], *s["ci95"]]
                    mrow.append(_ci(s))
        fails = "; ".join(f"{k}: {v}" for k, v in c["failures"].items())
        if "failures" in stats:
            row.append(fails)
            mrow.append(fails or "none")
        row.append(len(c["lost"]))
        mrow.append(str(len(c["lost"])))
        rows.append(row)
        md.append(mrow)
    return header, rows, md


def format_table(summary: dict[str, Any]) -> str:
    """table.md: the campaign's conditions as a Markdown table, with its head."""
    _, _, md = _columns(summary)
    lines = [f"# Campaign {summary['campaign']}", ""]
    if summary["description"]:
        lines += [summary["description"], ""]
    state = "complete" if summary["complete"] else "INCOMPLETE (stopped or trials lost: `--resume` continues)"
    seeds = summary["seeds"]
    lines += [f"{summary['trials_done']} of {summary['trials_total']} trials ({state}); seeds {seeds[0]}-{seeds[1]} "
              f"per condition. Success rate with its Wilson 95 % interval; κ/μ/σ: the mean over the trials of each "
              f"trial's figure [mm], with a seeded bootstrap 95 % interval of that mean.", ""]
    lines.append("| " + " | ".join(md[0]) + " |")
    lines.append("|" + "---|" * len(md[0]))
    lines += ["| " + " | ".join(r) + " |" for r in md[1:]]
    return "\n".join(lines) + "\n"


def _slug(key: str) -> str:
    return re.sub(r"[^\w.-]+", "_", key.replace("*", "all")).strip("_")


def _axis_label(key: str) -> str:
    """A swept key with its unit from the mission's field list (docs/missions.md), e.g.
    `wind.fans.*.speed [m/s]`."""
    from amc.console.mission.describe import mission_fields

    path = re.sub(r"\.(\d+|\*)(?=\.|$)", "[]", key)
    units = {f.path: f.unit for f in mission_fields()}
    unit = units.get(path, "")
    return f"{key} [{unit}]" if unit and unit != "-" else key


def _plots(summary: dict[str, Any], out: Path) -> list[Path]:
    """plot_<key>.png/svg for each swept key with more than one value."""
    from amc.console.plotting import COLOURS, Plot, label, legend

    stats = set(summary["statistics"])
    panels = [p for p in (("success", "success rate [-]"), ("ee", "end-effector μ [mm]"), ("uav", "UAV μ [mm]"))
              if p[0] in stats]
    files: list[Path] = []
    keys = list(summary["grid"])
    palette = [COLOURS[k] for k in ("proposed", "baseline2", "baseline1", "mpc-none", "mpc-oracle", "uav")]
    for key in keys:
        xs_all = summary["grid"][key]
        if len(xs_all) < 2 or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in xs_all):
            continue
        lines: dict[str, list[dict[str, Any]]] = {}
        for c in summary["conditions"]:
            others = ", ".join(f"{k} = {_grid_cell(v)}" for k, v in c["values"].items() if k != key)
            mission = Path(c["mission"]).stem if len(summary["missions"]) > 1 else ""
            name = ", ".join(x for x in (mission, c["variant"], others) if x)
            lines.setdefault(name or c["mission"], []).append(c)
        xlabel = _axis_label(key)
        with Plot(out / f"plot_{_slug(key)}", rows=1, cols=len(panels), size=(4.2 * len(panels), 3.6),
                  title=f"{summary['campaign']}: against {key}",
                  note="bars: Wilson 95 % interval of the success rate; bootstrap 95 % interval of the mean μ") as p:
            for j, (what, ylabel) in enumerate(panels):
                ax = p.axes[0, j]
                for n, (name, cs) in enumerate(lines.items()):
                    cs = sorted(cs, key=lambda c: c["values"][key])
                    x = np.array([c["values"][key] for c in cs], float)
                    if what == "success":
                        y = np.array([c["success_rate"] for c in cs], float)
                        lo = np.array([c["wilson95"][0] for c in cs])
                        hi = np.array([c["wilson95"][1] for c in cs])
                    else:
                        s = [c[what + "_mm"]["mu"] for c in cs]
                        y = np.array([v["mean"] for v in s], float)
                        lo = np.array([v["ci95"][0] for v in s], float)
                        hi = np.array([v["ci95"][1] for v in s], float)
                    err = np.vstack([np.clip(y - lo, 0, None), np.clip(hi - y, 0, None)])
                    ax.errorbar(x + (n - (len(lines) - 1) / 2) * 0.02 * (x.max() - x.min() or 1.0), y, yerr=err,
                                marker="o", capsize=3, color=palette[n % len(palette)], label=name)
                if what == "success":
                    ax.set_ylim(-0.03, 1.03)
                label(ax, xlabel, ylabel)
                if j == 0:
                    legend(ax, loc="best")
        files.extend(p.files)
    return files


def write_results(campaign: Campaign, out: Path, index: list[dict[str, Any]], run: dict[str, Any]) -> dict[str, Any]:
    """summary.json, table.md, table.csv and the plots into `out`; returns the summary."""
    summary = summarise_campaign(campaign, index, run)
    header, rows, _ = _columns(summary)
    summary["plots"] = [str(f.name) for f in _plots(summary, out)]
    tmp = out / "summary.json.tmp"
    tmp.write_text(json.dumps(json_safe(summary), indent=1, allow_nan=False) + "\n")
    os.replace(tmp, out / "summary.json")
    (out / "table.md").write_text(format_table(summary))
    with open(out / "table.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)
    return summary
