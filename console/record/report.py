"""`amc report SESSION`: plots (PNG and SVG, console/plotting.py) and a Markdown summary of a
recorded session, written to SESSION/report/ by default:

    errors          end-effector error and UAV distance from its hover setpoint over time [mm],
                    the metrics window shaded, its mean drawn
    histogram       distribution of both errors over the metrics window [mm]
    forecast        the predictor's 20-step forecast of the UAV position against the truth, minus
                    the hover setpoint [mm], and its error [mm]
    solve_times     QP solve, controller and whole-tick wall time per tick [us] (log scale) and
                    their distributions
    summary.md      mission, controller, kappa/mu/sigma (paper Table VI's statistics), forecast
                    errors, QP statistics, events, links to the plots

Everything comes from telemetry.mcap (console/record/recorder.py's topics; a file cut short by a crash
reports what it holds) and metrics.json / mission.toml when present.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from amc.console.paths import prepare_output
from amc.control.metrics import error_stats

__all__ = ["write_report"]


def _stats_line(s: dict[str, float]) -> str:
    return " / ".join("-" if not isinstance(s.get(k), (int, float)) or not math.isfinite(s[k]) else f"{s[k]:.2f}"
                      for k in ("kappa", "mu", "sigma"))


@dataclass
class _Session:
    """What the plots and the summary of one session are drawn from."""

    folder: Path
    d: dict[str, Any]
    """read_telemetry's columns and metadata."""
    t: np.ndarray
    """Tick times, shape (T,) [s]."""
    metrics: dict[str, Any]
    """metrics.json, or {} without one."""
    hover: np.ndarray
    """The hover setpoint (the mission's, else the first UAV position), shape (3,) [m]."""
    start: float
    """Start of the metrics window [s]."""
    end: float
    """End of the metrics window (no later than the last tick) [s]."""
    win: np.ndarray
    """Ticks in the metrics window (all of them if none is), bool (T,)."""
    ee_err: np.ndarray
    """End-effector |desired - actual| per tick, shape (T,) [mm]."""
    uav_err: np.ndarray
    """UAV |position - hover| per tick, shape (T,) [mm]."""
    name: str
    """The mission's name."""


def _load_mission(folder: Path) -> Any:
    """The session's mission.toml, or None when it is missing or invalid."""
    if not (folder / "mission.toml").is_file():
        return None
    from amc.console.mission.schema import MissionError, load_mission

    try:
        return load_mission(folder / "mission.toml")
    except MissionError:
        return None


def _read_session(folder: Path, mcap: Path) -> _Session:
    """Telemetry, metrics.json and mission.toml of a session folder, with the metrics window and
    the per-tick errors. Raises ValueError if telemetry.mcap holds no ticks."""
    from amc.console.record.session_files import read_telemetry

    d = read_telemetry(mcap)
    t = np.asarray(d["t"], float)
    if len(t) == 0:
        raise ValueError(f"{mcap}: no control ticks recorded")
    metrics: dict[str, Any] = {}
    if (folder / "metrics.json").is_file():
        metrics = json.loads((folder / "metrics.json").read_text())
    mission = _load_mission(folder)
    hover = np.asarray(mission.hover, float) if mission is not None else np.asarray(d["uav_pos"][0], float)
    start = mission.metrics.start if mission is not None else float(t[0])
    end = min(mission.metrics_end, float(t[-1])) if mission is not None else float(t[-1])
    win = mission.in_metrics_window(t) if mission is not None else np.ones_like(t, bool)
    if not win.any():
        win = np.ones_like(t, bool)
    ee_err = np.linalg.norm(d["ee_ref"] - d["ee_pos"], axis=1) * 1000.0
    uav_err = np.linalg.norm(d["uav_pos"] - hover, axis=1) * 1000.0
    name = (mission.name if mission is not None else d["metadata"].get("session", {}).get("mission", folder.name))
    return _Session(folder, d, t, metrics, hover, start, end, win, ee_err, uav_err, name)


def _plot_errors(s: _Session, out: Path) -> list[Path]:
    """errors.png/.svg (both errors over time, the metrics window shaded, its mean drawn) and
    histogram.png/.svg (their distribution in the window). Returns the files written."""
    from amc.console.plotting import COLOURS, Plot, decimate, label, legend, shade_window

    t = s.t
    with Plot(out / "errors", rows=2, size=(10, 6), sharex=True, title=f"{s.name}: errors over time",
              note=f"metrics window {s.start:.4g}-{s.end:.4g} s shaded; dashed: the window's mean (mu)") as p:
        for ax, err, colour, what in ((p.axes[0, 0], s.ee_err, COLOURS["ee"], "end-effector |desired - actual|"),
                                      (p.axes[1, 0], s.uav_err, COLOURS["uav"], "UAV |position - hover setpoint|")):
            shade_window(ax, s.start, s.end)
            ax.plot(*decimate(t, err), color=colour, label=what)
            w = err[s.win]
            if len(w):
                ax.axhline(float(w.mean()), color=colour, linestyle="--", linewidth=1.0,
                           label=f"window: mu {w.mean():.2f} mm, kappa {w.max():.2f} mm")
            ax.set_ylim(bottom=0.0)
            label(ax, ylabel="error [mm]", title=what)
            legend(ax)
        label(p.axes[1, 0], xlabel="simulated time t [s]")
    files = list(p.files)
    with Plot(out / "histogram", size=(10, 4), title=f"{s.name}: error distribution over the metrics window",
              note=f"{int(s.win.sum())} control ticks, {s.start:.4g}-{s.end:.4g} s; dashed: mean (mu)") as p:
        ax = p.axes[0, 0]
        vals = [(what, err[s.win], colour) for what, err, colour in
                (("end-effector", s.ee_err, COLOURS["ee"]), ("UAV from hover", s.uav_err, COLOURS["uav"]))]
        finite = np.concatenate([v[np.isfinite(v)] for _, v, _ in vals])
        edges = np.linspace(0.0, float(finite.max()) * 1.02 if len(finite) else 1.0, 81)
        for what, v, colour in vals:
            v = v[np.isfinite(v)]
            if not len(v):
                continue
            ax.hist(v, bins=edges, weights=np.full(len(v), 1.0 / len(v)), histtype="stepfilled", alpha=0.25,
                    color=colour)
            ax.hist(v, bins=edges, weights=np.full(len(v), 1.0 / len(v)), histtype="step", color=colour,
                    linewidth=1.4, label=f"{what}: mu {v.mean():.2f} mm, sigma {v.std(ddof=1) if len(v) > 1 else 0:.2f} mm")
            ax.axvline(float(v.mean()), color=colour, linestyle="--", linewidth=1.0)
        label(ax, "error [mm]", "fraction of ticks")
        legend(ax)
    return files + list(p.files)


def _plot_forecast(s: _Session, out: Path) -> tuple[int, np.ndarray, list[Path]]:
    """forecast.png/.svg, when the recording has forecasts longer than the longest horizon h.

    Returns h [steps], the forecast error at h steps per tick, shape (T,) [mm] (NaN where there
    is none), and the files written (none without forecasts)."""
    from amc.console.plotting import COLOURS, Plot, decimate, label, legend, shade_window

    d, t = s.d, s.t
    horizons = [int(h) for h in d["metadata"].get("session", {}).get("prediction_horizons", "5,10,15,20").split(",")]
    h = horizons[-1]
    fc = np.asarray(d["forecast_pos"], float)
    fc_err = np.full(len(t), np.nan)
    if not (fc.ndim == 3 and len(t) > h):
        return h, fc_err, []
    pred = fc[:-h, -1, :]           # made at t, for t + h dt
    truth = d["uav_pos"][h:]
    tt = t[h:]
    fc_err[h:] = np.linalg.norm(pred - truth, axis=1) * 1000.0
    dt_ms = float(np.median(np.diff(t))) * 1000.0 if len(t) > 1 else 2.0
    predictor = d["predictor"][0] if len(d["predictor"]) else "?"
    with Plot(out / "forecast", rows=4, size=(10, 9), sharex=True, title=f"{s.name}: predictor {predictor}",
              note=f"the UAV position forecast {h} steps ({h * dt_ms:g} ms) ahead, drawn at the time it is for, "
                   f"against the true position; both minus the hover setpoint") as p:
        for i, axis in enumerate("xyz"):
            ax = p.axes[i, 0]
            shade_window(ax, s.start, s.end)
            ax.plot(*decimate(tt, (truth[:, i] - s.hover[i]) * 1000.0), color=COLOURS["truth"], linewidth=1.4,
                    label="true")
            ax.plot(*decimate(tt, (pred[:, i] - s.hover[i]) * 1000.0), color=COLOURS["forecast"],
                    label=f"forecast made {h} steps earlier")
            label(ax, ylabel=f"{axis} - hover {axis} [mm]", title=f"UAV {axis}")
            if i == 0:
                legend(ax)
        ax = p.axes[3, 0]
        shade_window(ax, s.start, s.end)
        ax.plot(*decimate(tt, fc_err[h:]), color=COLOURS["forecast"], label=f"|forecast - truth| at {h} steps")
        ax.set_ylim(bottom=0.0)
        label(ax, "simulated time t [s]", "error [mm]", "forecast error")
        legend(ax)
    return h, fc_err, list(p.files)


def _binned(t: np.ndarray, y: np.ndarray, seconds: float) -> tuple[np.ndarray, np.ndarray]:
    """The median of y in runs of `seconds` of t (NaN ignored): centre times [s] and medians."""
    ok = np.isfinite(t) & np.isfinite(y)
    t, y = t[ok], y[ok]
    if not len(t):
        return t, y
    k = np.floor((t - t[0]) / seconds).astype(int)
    cuts = np.flatnonzero(np.diff(k)) + 1
    return (np.array([seg.mean() for seg in np.split(t, cuts)]),
            np.array([np.median(seg) for seg in np.split(y, cuts)]))


def _plot_timing(s: _Session, out: Path) -> list[Path]:
    """solve_times.png/.svg: the QP solve, the controller and the whole tick's wall time per tick
    [us], on a log axis (the QP takes tens of us, a descheduled tick milliseconds), and their
    distributions. Returns the files written."""
    from amc.console.plotting import COLOURS, Plot, decimate, label, legend, log_axis, shade_window

    d, t = s.d, s.t
    series = [(what, np.asarray(d[key], float), COLOURS[c]) for what, key, c in
              (("QP solve", "solve_us", "qp"), ("controller (QP included)", "controller_us", "controller"),
               ("whole control tick", "tick_us", "tick"))]
    series = [(w, v, c) for w, v, c in series if np.isfinite(v).any() and np.nanmax(v) > 0]
    with Plot(out / "solve_times", rows=2, size=(10, 7.5), title=f"{s.name}: wall time per control tick",
              note="log scale; thin: every tick (min and max per pixel), thick: the median of each 0.2 s; "
                   "the spikes are the machine's (scheduling, other processes), the medians the code's",
              gridspec_kw={"height_ratios": [3, 2]}) as p:
        ax = p.axes[0, 0]
        shade_window(ax, s.start, s.end)
        for what, v, colour in series:
            pos = np.where(v > 0, v, np.nan)
            ax.plot(*decimate(t, pos), color=colour, linewidth=0.5, alpha=0.35)
            ax.plot(*_binned(t, pos, 0.2), color=colour, linewidth=1.6, label=what)
        log_axis(ax)
        top = max((float(np.nanmax(v)) for _, v, _ in series), default=1.0)
        ax.set_ylim(top=top * 12.0)      # room for the legend above the spikes
        label(ax, "simulated time t [s]", "wall time [us]", "per tick")
        legend(ax, loc="upper left", ncols=4)
        ax = p.axes[1, 0]
        vals = [(w, v[np.isfinite(v) & (v > 0)], c) for w, v, c in series]
        allv = np.concatenate([v for _, v, _ in vals]) if vals else np.ones(1)
        edges = np.geomspace(max(float(allv.min()), 1e-3), float(allv.max()) * 1.01 + 1e-3, 100)
        for what, v, colour in vals:
            if not len(v):
                continue
            med, p99 = np.percentile(v, [50, 99])
            ax.hist(v, bins=edges, weights=np.full(len(v), 1.0 / len(v)), histtype="step", color=colour,
                    linewidth=1.4, label=f"{what}: median {med:.0f} us, p99 {p99:.0f} us")
            ax.axvline(med, color=colour, linestyle="--", linewidth=1.0)
        log_axis(ax, "x")
        label(ax, "wall time [us]", "fraction of ticks", "distribution over the whole recording (dashed: median)")
        legend(ax)
    return list(p.files)


def _summary_head(s: _Session) -> list[str]:
    """summary.md's title, session facts and the kappa/mu/sigma table of the metrics window."""
    d, t, win = s.d, s.t, s.win
    ee_s = error_stats(d["ee_ref"][win], d["ee_pos"][win])
    uav_s = error_stats(np.broadcast_to(s.hover, (int(win.sum()), 3)), d["uav_pos"][win])
    lines = [f"# Session report: {s.name}", ""]
    if d["truncated"]:
        lines += ["**The telemetry file was cut short** (the recording did not finish): the report covers "
                  f"the {len(t)} ticks up to its last flush.", ""]
    ctrl = sorted(set(str(c) for c in d["controller"]))
    pred = sorted(set(str(p) for p in d["predictor"]))
    lines += [f"- folder: `{s.folder}`", f"- controller: {', '.join(ctrl)}; predictor: {', '.join(pred)}",
              f"- recorded: {t[0]:.3f}-{t[-1]:.3f} s simulated, {len(t)} control ticks",
              f"- metrics window: {s.start:g}-{s.end:g} s", ""]
    lines += ["| error over the metrics window [mm] | kappa (max) | mu (mean) | sigma (std) |", "|---|---|---|---|"]
    lines += [f"| end-effector | {' | '.join(_stats_line(ee_s).split(' / '))} |",
              f"| UAV from hover | {' | '.join(_stats_line(uav_s).split(' / '))} |", ""]
    return lines


def _summary_rest(s: _Session, h: int, fc_err: np.ndarray, forecast_png: bool) -> list[str]:
    """summary.md after the table: metrics.json, forecast error at h steps ([mm], shape (T,)), QP
    statistics, events and the links to the plots."""
    d, metrics = s.d, s.metrics
    lines: list[str] = []
    if metrics:
        lines += [f"metrics.json (the whole run): end-effector {_stats_line(metrics.get('ee_mm', {}))} mm, UAV "
                  f"{_stats_line(metrics.get('uav_mm', {}))} mm (kappa / mu / sigma), status "
                  f"{metrics.get('status', '?')}" + (f" ({metrics['reason']})" if metrics.get("reason") else ""), ""]
    fe = fc_err[s.win & np.isfinite(fc_err)]
    if len(fe):
        lines += [f"- forecast error at {h} steps: mean {fe.mean():.2f} mm, max {fe.max():.2f} mm", ""]
    status = [str(st) for st in d["qp_status"]]
    n_fb = sum(1 for st in status if st == "fallback")
    solve = np.asarray(d["solve_us"], float)
    solve = solve[np.isfinite(solve)]
    if len(solve):
        lines += [f"- QP: {len(solve)} ticks with a QP, solve time median {np.median(solve):.1f} us, "
                  f"p99 {np.percentile(solve, 99):.1f} us; {n_fb} fallback ticks", ""]
    ev = [e for e in d["events"] if e.get("kind") not in ("start", "stop")]
    if ev:
        lines += ["## Events", ""] + [f"- t = {e['t']:.3f} s, {e['kind']}: {e['text']}" for e in ev] + [""]
    plots = [("errors", "errors"), ("distribution", "histogram")] + ([("forecast", "forecast")] if forecast_png else [])
    lines += ["## Plots", "", "Each as PNG and SVG.", ""]
    for alt, name in plots + [("timing", "solve_times")]:
        lines += [f"![{alt}]({name}.png) ([SVG]({name}.svg))", ""]
    return lines


def write_report(session: Path | str, out: Path | str | None = None) -> Path:
    """Write the plots and summary.md of a session folder; returns summary.md's path.
    Raises FileNotFoundError without telemetry.mcap, ValueError if it holds no ticks."""
    folder = Path(session)
    mcap = folder / "telemetry.mcap"
    if not mcap.is_file():
        raise FileNotFoundError(f"{folder}: no telemetry.mcap (not a session folder?)")
    out = prepare_output(out if out else folder / "report", "--out")
    s = _read_session(folder, mcap)
    _plot_errors(s, out)
    h, fc_err, forecast_files = _plot_forecast(s, out)
    _plot_timing(s, out)
    summary = out / "summary.md"
    summary.write_text("\n".join(_summary_head(s) + _summary_rest(s, h, fc_err, bool(forecast_files))))
    return summary
