"""Figures 6, 7(d) and 8 of the paper from the experiments' telemetry (PNG)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from amc.console.studies.paper import HORIZONS, T6_ROWS


# ---------------------------------------------------------------------------- figures
def fig6_forecast(tel: dict[str, np.ndarray], path: Path, seconds: float) -> Path:
    """UAV position forecast 10 ticks ahead vs the true position, x/y/z, over `seconds` of the
    setpoint mission (paper Fig. 6)."""
    from amc.console.studies.plots import COLOURS, Canvas, auto_limits

    h, j = 10, HORIZONS.index(10)
    t, pos, fc = tel["t"], tel["uav_pos"], tel["forecast_pos"][:, 3 * j: 3 * j + 3]
    start = float(tel["window"][0])
    sel = np.nonzero((t >= start) & (t <= start + seconds))[0]
    sel = sel[sel >= h]
    hover = tel["hover"]
    truth = (pos[sel] - hover) * 1000.0
    pred = (fc[sel - h] - hover) * 1000.0  # the forecast made h ticks earlier for this tick
    held = (pos[sel - h] - hover) * 1000.0  # what 'none' would have said
    err = np.linalg.norm(pred - truth, axis=1)
    err_hold = np.linalg.norm(held - truth, axis=1)
    cv = Canvas(1000, 700, "Fig. 6: online prediction of the UAV motion at i = 10 ahead, Experiment I (setpoint), "
                "MPC + ESN-RLS",
                f"true UAV position vs the forecast made 10 ticks (20 ms) earlier, minus the hover setpoint; mean "
                f"|error| over the window: ESN-RLS {err.mean():.3f} mm, pose held (none) {err_hold.mean():.3f} mm")
    xlim = (float(t[sel[0]]), float(t[sel[-1]]))
    for k, axis in enumerate("xyz"):
        p = cv.panel(70, 60 + k * 165, 900, 130, ylabel=f"{axis} [mm]")
        p.xlim = xlim
        p.ylim = auto_limits([truth[:, k], pred[:, k]], 0.08)
        p.frame()
        p.line(t[sel], held[:, k], COLOURS["grey"], 1, "held pose (none)", dashed=True)
        p.line(t[sel], truth[:, k], COLOURS["black"], 2, "truth")
        p.line(t[sel], pred[:, k], COLOURS["orange"], 1, "ESN-RLS forecast")
        if k == 0:
            p.draw_legend()
    p = cv.panel(70, 60 + 3 * 165, 900, 110, ylabel="||forecast - truth|| [mm]", xlabel="t [s]")
    p.xlim = xlim
    p.ylim = (0.0, float(max(np.percentile(err_hold, 99), np.percentile(err, 99))) * 1.1)
    p.frame()
    p.line(t[sel], err_hold, COLOURS["grey"], 1, "held pose (none)")
    p.line(t[sel], err, COLOURS["orange"], 1, "ESN-RLS")
    p.draw_legend()
    return cv.save(path)


def fig7d_errors(tels: dict[str, dict[str, np.ndarray]], path: Path, mission_title: str) -> Path:
    """Violin plots of the EE and UAV error norms per controller over the metrics window (Fig. 7(d))."""
    from amc.console.studies.plots import COLOURS, Canvas

    order = [(k, lab) for k, lab, *_ in T6_ROWS if k in tels]
    short = {"proposed": "Proposed", "baseline1": "Baseline I", "baseline2": "Baseline II", "mpc-none": "MPC+none",
             "mpc-oracle": "MPC+oracle*"}
    colours = [COLOURS[c] for c in ("orange", "blue", "green", "purple", "grey")]
    ee, uav = [], []
    for k, _ in order:
        tel = tels[k]
        w = (tel["t"] >= tel["window"][0]) & (tel["t"] <= tel["window"][1] + 1e-9)
        ee.append(np.linalg.norm(tel["ee_ref"][w] - tel["ee_pos"][w], axis=1) * 1000.0)
        uav.append(np.linalg.norm(tel["uav_pos"][w] - tel["hover"], axis=1) * 1000.0)
    cv = Canvas(1100, 520, f"Fig. 7(d): tracking error distributions, {mission_title}, first seed",
                "violin: kernel density of ||error|| over the metrics window; box: quartiles; line: 1st-99th "
                "percentile; dot and number: median [mm]. *oracle: non-causal")
    for i, (title, data) in enumerate((("UAV platform: distance from the hover setpoint [mm]", uav),
                                       ("end-effector: distance from its reference [mm]", ee))):
        p = cv.panel(70 + i * 530, 70, 480, 400, title=title)
        top = max(float(np.percentile(d, 99.5)) for d in data) if data else 1.0
        p.ylim = (0.0, top * 1.05)
        p.xlim = (0.0, float(max(1, len(data))))
        p.frame(xticks=False)
        p.violins(data, [short[k] for k, _ in order], colours[: len(order)])
    return cv.save(path)


def fig8_ellipse(tels: dict[str, dict[str, np.ndarray]], path: Path, seconds: float) -> Path:
    """Ellipse mission: desired vs actual EE per axis and the UAV's motion, for the three methods
    (Fig. 8)."""
    from amc.console.studies.plots import COLOURS, Canvas, auto_limits

    order = [(k, lab, c) for (k, lab, *_), c in zip(T6_ROWS[:3], ("orange", "blue", "green")) if k in tels]
    ref_tel = tels[order[0][0]]
    t = ref_tel["t"]
    end = float(ref_tel["window"][1])
    sel = (t >= end - seconds - 1e-9) & (t <= end + 1e-9)
    cv = Canvas(1200, 620, "Fig. 8: tracking performance on the ellipse (Experiment I), first seed",
                f"top: end-effector desired (black) vs actual per method [mm]; bottom: the UAV's displacement from "
                f"its hover setpoint [mm]; last {seconds:g} s of the run")
    for k, axis in enumerate("xyz"):
        top = cv.panel(70 + k * 380, 60, 330, 230, title=f"end-effector {axis}", xlabel="t [s]")
        bot = cv.panel(70 + k * 380, 360, 330, 230, title=f"UAV {axis}", xlabel="t [s]")
        series_ee = [ref_tel["ee_ref"][sel, k] * 1000.0] + [tels[key]["ee_pos"][sel, k] * 1000.0 for key, *_ in order]
        series_uav = [(tels[key]["uav_pos"][sel, k] - tels[key]["hover"][k]) * 1000.0 for key, *_ in order]
        for p, series in ((top, series_ee), (bot, series_uav)):
            p.xlim = (float(t[sel][0]), float(t[sel][-1]))
            p.ylim = auto_limits(series, 0.08)
            p.frame()
        top.line(t[sel], series_ee[0], COLOURS["black"], 2, "desired")
        for (key, lab, c), s_ee, s_uav in zip(order, series_ee[1:], series_uav):
            top.line(t[sel], s_ee, COLOURS[c], 1, lab)
            bot.line(t[sel], s_uav, COLOURS[c], 1, lab)
        if k == 0:
            top.draw_legend()
            bot.draw_legend()
    return cv.save(path)


