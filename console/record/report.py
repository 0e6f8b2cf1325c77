"""`amc report SESSION`: PNG plots and a Markdown summary of a recorded session.

Plots (Pillow only: matplotlib is not a dependency), written to SESSION/report/ by default:

    errors.png      end-effector error and UAV distance from its hover setpoint over time [mm]
    histogram.png   distribution of both errors over the metrics window [mm]
    forecast.png    the predictor's 20-step forecast of the UAV position against the truth [mm]
    solve_times.png controller wall time and the MPC's QP solve time per tick [us]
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
from typing import Any, Sequence

import numpy as np

from amc.console.paths import prepare_output
from amc.control.metrics import error_stats

__all__ = ["write_report", "line_plot", "histogram_plot"]

_COLOURS = [(30, 90, 220), (220, 40, 40), (20, 150, 60), (230, 140, 0), (120, 60, 170)]
W, H = 900, 300
"""Size of one plot panel [px]."""


def _nice_ticks(lo: float, hi: float, n: int = 5) -> list[float]:
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        return [lo] if math.isfinite(lo) else []
    raw = (hi - lo) / n
    mag = 10 ** math.floor(math.log10(raw))
    step = min((m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw), default=raw)
    first = math.ceil(lo / step) * step
    return [first + i * step for i in range(int((hi - first) / step + 1e-9) + 1)]


def _fmt(v: float) -> str:
    return f"{v:.0f}" if abs(v) >= 100 or v == int(v) else f"{v:.3g}"


def _panel(draw: Any, box: tuple[int, int, int, int], xr: tuple[float, float], yr: tuple[float, float],
           xlabel: str, ylabel: str, title: str, font: Any) -> Any:
    x0, y0, x1, y1 = box
    draw.rectangle(box, outline="black")
    for t in _nice_ticks(*xr):
        gx = x0 + (t - xr[0]) / (xr[1] - xr[0]) * (x1 - x0)
        draw.line([gx, y0, gx, y1], fill=(230, 230, 230))
        draw.text((gx - 8, y1 + 4), _fmt(t), fill="black", font=font)
    for t in _nice_ticks(*yr):
        gy = y1 - (t - yr[0]) / (yr[1] - yr[0]) * (y1 - y0)
        draw.line([x0, gy, x1, gy], fill=(230, 230, 230))
        draw.text((x0 - 44, gy - 6), _fmt(t).rjust(7), fill="black", font=font)
    draw.text((x0, y0 - 16), title, fill="black", font=font)
    draw.text(((x0 + x1) / 2 - 3 * len(xlabel), y1 + 18), xlabel, fill="black", font=font)
    draw.text((x0 + 4, y0 + 4), ylabel, fill="black", font=font)

    def to_px(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return (x0 + (x - xr[0]) / (xr[1] - xr[0]) * (x1 - x0), y1 - (y - yr[0]) / (yr[1] - yr[0]) * (y1 - y0))

    return to_px


def _range(vals: Sequence[np.ndarray], pad: float = 0.05, zero: bool = False) -> tuple[float, float]:
    v = np.concatenate([np.asarray(a, float).ravel() for a in vals]) if vals else np.zeros(0)
    v = v[np.isfinite(v)]
    if len(v) == 0:
        return (0.0, 1.0)
    lo, hi = float(v.min()), float(v.max())
    if zero:
        lo = min(lo, 0.0)
    if hi - lo < 1e-12:
        lo, hi = lo - 0.5, hi + 0.5
    d = hi - lo
    return (lo - pad * d if not (zero and lo == 0.0) else 0.0, hi + pad * d)


def _decimate(x: np.ndarray, y: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Min/max per pixel column, so spikes survive the decimation."""
    n = len(x)
    if n <= 2 * width:
        return x, y
    idx = np.linspace(0, n, width + 1).astype(int)
    xs, ys = [], []
    for a, b in zip(idx[:-1], idx[1:]):
        seg = y[a:b]
        ok = np.isfinite(seg)
        if not ok.any():
            continue
        i, j = a + int(np.nanargmin(seg)), a + int(np.nanargmax(seg))
        for k in sorted((i, j)):
            xs.append(x[k])
            ys.append(y[k])
    return np.asarray(xs), np.asarray(ys)


def line_plot(path: Path, panels: list[dict[str, Any]], title: str) -> Path:
    """Stacked time-series panels. Each panel: {'series': [(label, x, y)], 'xlabel', 'ylabel',
    'title', 'zero': bool}."""
    from PIL import Image, ImageDraw, ImageFont

    pad_l, pad_r, pad_t, gap = 70, 20, 40, 64
    img = Image.new("RGB", (W + pad_l + pad_r, pad_t + len(panels) * (H + gap)), "white")
    draw = ImageDraw.Draw(img)
    font = ImageFont.load_default()
    draw.text((pad_l, 10), title, fill="black", font=font)
    for k, p in enumerate(panels):
        y0 = pad_t + k * (H + gap) + 16
        box = (pad_l, y0, pad_l + W, y0 + H)
        series = p["series"]
        xr = _range([s[1] for s in series], pad=0.0)
        yr = _range([s[2] for s in series], zero=p.get("zero", False))
        to_px = _panel(draw, box, xr, yr, p.get("xlabel", ""), p.get("ylabel", ""), p.get("title", ""), font)
        for c, (label, x, y) in enumerate(series):
            colour = _COLOURS[c % len(_COLOURS)]
            xd, yd = _decimate(np.asarray(x, float), np.asarray(y, float), W)
            ok = np.isfinite(xd) & np.isfinite(yd)
            px, py = to_px(xd[ok], yd[ok])
            if len(px) >= 2:
                draw.line(list(zip(px.tolist(), py.tolist())), fill=colour, width=1)
            elif len(px) == 1:
                draw.ellipse([px[0] - 2, py[0] - 2, px[0] + 2, py[0] + 2], fill=colour)
            draw.text((box[2] - 240, y0 + 6 + 14 * c), label, fill=colour, font=font)
    path.parent.mkdir(parents=True, exist_ok=True)
    img.save(path, format="PNG")
    return path


def histogram_plot(path: Path, series: list[tuple[str, np.ndarray]], xlabel: str, title: str, bins: int = 60) -> Path:
    """Overlaid histograms (outlines) of each series, normalised to fractions."""
    from PIL import Image, ImageDraw, ImageFont

    pad_l, pad_t = 70, 40
    img = Image.new("RGB", (W + pad_l + 20, pad_t + H + 70), "white")
    draw = ImageDraw.Draw(img)
    font = ImageFont.load_default()
    draw.text((pad_l, 10), title, fill="black", font=font)
    vals = [np.asarray(v, float)[np.isfinite(v)] for _, v in series]
    lo, hi = _range(vals, zero=True)
    edges = np.linspace(lo, hi, bins + 1)
    hists = [np.histogram(v, edges)[0] / max(1, len(v)) for v in vals]
    top = max((float(h.max()) for h in hists if len(h)), default=1.0) * 1.1 or 1.0
    box = (pad_l, pad_t + 16, pad_l + W, pad_t + 16 + H)
    to_px = _panel(draw, box, (lo, hi), (0.0, top), xlabel, "fraction of ticks", "", font)
    for c, ((label, _), h) in enumerate(zip(series, hists)):
        colour = _COLOURS[c % len(_COLOURS)]
        xs = np.repeat(edges, 2)[1:-1]
        ys = np.repeat(h, 2)
        px, py = to_px(xs, ys)
        draw.line(list(zip(px.tolist(), py.tolist())), fill=colour, width=2)
        draw.text((box[2] - 300, box[1] + 6 + 14 * c), label, fill=colour, font=font)
    img.save(path, format="PNG")
    return path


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


def _plot_errors(s: _Session, out: Path) -> None:
    """errors.png (both errors over time) and histogram.png (their distribution in the window)."""
    t = s.t
    line_plot(out / "errors.png", [
        {"series": [("end-effector error [mm]", t, s.ee_err)], "xlabel": "t [s]", "ylabel": "[mm]", "zero": True,
         "title": f"end-effector |desired - actual| (metrics window {s.start:g}-{s.end:g} s)"},
        {"series": [("UAV distance from hover [mm]", t, s.uav_err)], "xlabel": "t [s]", "ylabel": "[mm]",
         "zero": True, "title": "UAV |position - hover setpoint|"},
    ], f"{s.name}: errors over time")
    histogram_plot(out / "histogram.png", [("end-effector error", s.ee_err[s.win]), ("UAV error", s.uav_err[s.win])],
                   "error [mm]", f"{s.name}: error distribution over the metrics window")


def _plot_forecast(s: _Session, out: Path) -> tuple[int, np.ndarray, bool]:
    """forecast.png, when the recording has forecasts longer than the longest horizon h.

    Returns h [steps], the forecast error at h steps per tick, shape (T,) [mm] (NaN where there
    is none), and whether forecast.png was written."""
    d, t = s.d, s.t
    horizons = [int(h) for h in d["metadata"].get("session", {}).get("prediction_horizons", "5,10,15,20").split(",")]
    h = horizons[-1]
    fc = np.asarray(d["forecast_pos"], float)
    fc_err = np.full(len(t), np.nan)
    if not (fc.ndim == 3 and len(t) > h):
        return h, fc_err, False
    pred = fc[:-h, -1, :]           # made at t, for t + h dt
    truth = d["uav_pos"][h:]
    tt = t[h:]
    fc_err[h:] = np.linalg.norm(pred - truth, axis=1) * 1000.0
    panels = []
    for i, ax in enumerate("xyz"):
        panels.append({"series": [(f"true {ax} [mm]", tt, truth[:, i] * 1000.0),
                                  (f"forecast {ax}, {h} steps earlier [mm]", tt, pred[:, i] * 1000.0)],
                       "xlabel": "t [s]", "ylabel": "[mm]", "title": f"UAV {ax}: forecast vs truth"})
    panels.append({"series": [(f"|forecast - truth| at {h} steps [mm]", tt, fc_err[h:])], "xlabel": "t [s]",
                   "ylabel": "[mm]", "zero": True, "title": "forecast error"})
    line_plot(out / "forecast.png", panels, f"{s.name}: predictor {d['predictor'][0] if len(d['predictor']) else ''}")
    return h, fc_err, True


def _plot_timing(s: _Session, out: Path) -> None:
    """solve_times.png: controller, QP and whole-tick wall time per tick [us]."""
    d, t = s.d, s.t
    line_plot(out / "solve_times.png", [
        {"series": [("controller wall time [us]", t, d["controller_us"]), ("QP solves [us]", t, d["solve_us"])],
         "xlabel": "t [s]", "ylabel": "[us]", "zero": True, "title": "controller and QP time per tick"},
        {"series": [("whole tick [us]", t, d["tick_us"])], "xlabel": "t [s]", "ylabel": "[us]", "zero": True,
         "title": "control tick wall time"},
    ], f"{s.name}: timing")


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
    lines += ["## Plots", "", "![errors](errors.png)", "", "![distribution](histogram.png)", ""]
    if forecast_png:
        lines += ["![forecast](forecast.png)", ""]
    lines += ["![timing](solve_times.png)", ""]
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
    h, fc_err, forecast_png = _plot_forecast(s, out)
    _plot_timing(s, out)
    summary = out / "summary.md"
    summary.write_text("\n".join(_summary_head(s) + _summary_rest(s, h, fc_err, forecast_png)))
    return summary
