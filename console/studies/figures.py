"""Figures 6, 7(d) (and 9(c)) and 8 of the paper from the experiments' telemetry, each as PNG and
SVG (console/plotting.py), with the paper's numbers drawn beside ours where the paper gives them.

The paper's panels are images this project does not have (its text holds only their captions), so
what is drawn "next to the paper" is its numbers: Table V's forecast errors at i = 10 for Fig. 6
(they are of a circle-flight stage, said so in the figure), Table VI's end-effector kappa and mu
per method for Figs. 7(d), 9(c) and 8, and Table VII's phase I (the nominal hover) for the UAV in
Fig. 7(d).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from amc.console.studies.paper import HORIZONS, PAPER_TABLE5, PAPER_TABLE6_CM, PAPER_TABLE7_CM, T6_ROWS

__all__ = ["fig6_forecast", "fig7d_errors", "fig8_ellipse"]

SHORT = {"proposed": "Proposed", "baseline1": "Baseline I", "baseline2": "Baseline II", "mpc-none": "MPC + none",
         "mpc-oracle": "MPC + oracle*"}
"""Short names of the T6_ROWS methods, for axes and legends."""


def _window(tel: dict[str, np.ndarray]) -> np.ndarray:
    """The ticks of the metrics window, bool shape (T,)."""
    return (tel["t"] >= tel["window"][0]) & (tel["t"] <= tel["window"][1] + 1e-9)


def _ee_error_mm(tel: dict[str, np.ndarray]) -> np.ndarray:
    """||desired - actual|| of the end-effector per tick [mm], shape (T,)."""
    return np.linalg.norm(tel["ee_ref"] - tel["ee_pos"], axis=1) * 1000.0


def _uav_error_mm(tel: dict[str, np.ndarray]) -> np.ndarray:
    """||position - hover setpoint|| of the UAV per tick [mm], shape (T,)."""
    return np.linalg.norm(tel["uav_pos"] - tel["hover"], axis=1) * 1000.0


def fig6_forecast(tel: dict[str, np.ndarray], path: Path, seconds: float) -> tuple[Path, Path]:
    """UAV position forecast 10 ticks ahead vs the true position, x/y/z, over `seconds` from the
    start of the metrics window of the setpoint mission (paper Fig. 6), and the forecast error;
    the held pose (predictor `none`) for comparison. Writes `path` as .png and .svg; returns both."""
    from amc.console.plotting import COLOURS, PAPER, Plot, label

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
    paper = PAPER_TABLE5[h]
    with Plot(path, rows=4, size=(10.0, 8.5), sharex=True,
              gridspec_kw={"height_ratios": [1, 1, 1, 0.9]},
              title="Fig. 6: online prediction of the UAV motion at i = 10 ahead, Experiment I (setpoint), "
                    "MPC + ESN-RLS",
              note=f"the true UAV position and the ESN-RLS forecast made 10 ticks (20 ms) earlier, both minus "
                   f"the hover setpoint; {seconds:g} s from the start of the metrics window. Beside each axis its "
                   f"mean absolute forecast error here and the paper's Table V at i = 10 (measured on its "
                   f"1.5 rad/s circle stage, not on this hover: the nearest number the paper gives)") as p:
        for k, axis in enumerate("xyz"):
            ax = p.axes[k, 0]
            ax.plot(t[sel], held[:, k], color=COLOURS["held"], linestyle="--", label="held pose (predictor none)")
            ax.plot(t[sel], truth[:, k], color=COLOURS["truth"], linewidth=1.8, label="truth")
            ax.plot(t[sel], pred[:, k], color=COLOURS["forecast"], linewidth=1.2, label="ESN-RLS forecast")
            mae = float(np.mean(np.abs(pred[:, k] - truth[:, k])))
            label(ax, ylabel=f"{axis} - hover {axis} [mm]",
                  title=f"UAV {axis}: forecast MAE {mae:.3f} mm here; paper (Table V, i = 10) {paper[k]:.2f} mm")
        p.axes[0, 0].legend(loc="upper right")
        ax = p.axes[3, 0]
        ax.plot(t[sel], err_hold, color=COLOURS["held"], label=f"held pose (none): mean {err_hold.mean():.3f} mm")
        ax.plot(t[sel], err, color=COLOURS["forecast"], label=f"ESN-RLS: mean {err.mean():.3f} mm")
        ax.axhline(float(np.linalg.norm(paper[:3])), label=f"paper's per-axis MAE as a norm, "
                   f"{np.linalg.norm(paper[:3]):.2f} mm (Table V, i = 10)", **PAPER)
        ax.set_ylim(0.0, max(float(np.percentile(err_hold, 99)), float(np.linalg.norm(paper[:3]))) * 1.15)
        label(ax, "simulated time t [s]", "||forecast - truth|| [mm]", "forecast error")
        ax.legend(loc="upper right")
    return p.files


def fig7d_errors(tels: dict[str, dict[str, np.ndarray]], path: Path, mission: str,
                 mission_title: str) -> tuple[Path, Path]:
    """Violin plots of the UAV and end-effector error norms per method over the metrics window,
    first seed (paper Fig. 7(d); Fig. 9(c) for the wind), with the paper's kappa and mu where it
    gives them: Table VI for the end-effector of `mission` ("setpoint", "wind"), Table VII phase I
    for the UAV of the proposed scheme on the setpoint. Writes `path` as .png and .svg."""
    from amc.console.plotting import COLOURS, PAPER, Plot, label

    order = [k for k, *_ in T6_ROWS if k in tels]
    ee = [_ee_error_mm(tels[k])[_window(tels[k])] for k in order]
    uav = [_uav_error_mm(tels[k])[_window(tels[k])] for k in order]
    paper_ee = {k: (10.0 * v[0], 10.0 * v[1]) for k, v in PAPER_TABLE6_CM.get(mission, {}).items()}
    paper_uav = ({"proposed": (10.0 * PAPER_TABLE7_CM["I"][0][0], 10.0 * PAPER_TABLE7_CM["I"][0][1])}
                 if mission == "setpoint" else {})
    with Plot(path, cols=2, size=(12.0, 5.2), title=f"Fig. {'9(c)' if mission == 'wind' else '7(d)'}: "
              f"tracking error distributions, {mission_title}, first seed",
              note="violin: the distribution of ||error|| over the metrics window (kernel density), bar: median, "
                   "ends: extremes; the number: our mu (mean). Red: the paper's mu (diamond) and kappa (triangle) "
                   "where it prints them (end-effector: Table VI" + ("; UAV: Table VII phase I, the nominal hover, "
                                                                     "for the proposed scheme" if paper_uav else "")
                   + "). *oracle: non-causal") as p:
        for ax, data, paper, what in ((p.axes[0, 0], uav, paper_uav, "UAV platform: distance from the hover setpoint"),
                                      (p.axes[0, 1], ee, paper_ee, "end-effector: distance from its reference")):
            pos = np.arange(1, len(order) + 1)
            ok = [i for i, d in enumerate(data) if len(d) > 1]
            if ok:
                parts = ax.violinplot([data[i] for i in ok], positions=pos[ok], widths=0.8, showmedians=True,
                                      showextrema=True)
                for i, body in zip(ok, parts["bodies"]):
                    body.set_facecolor(COLOURS[order[i]])
                    body.set_edgecolor(COLOURS[order[i]])
                    body.set_alpha(0.45)
                for key in ("cmedians", "cmins", "cmaxes", "cbars"):
                    parts[key].set_color("#333333")
                    parts[key].set_linewidth(1.0)
            for i, d in enumerate(data):
                if len(d):
                    ax.plot(pos[i], d.mean(), marker="o", color="white", markeredgecolor="#333333", markersize=5,
                            label="our mu" if i == 0 else None)
                    ax.annotate(f"{d.mean():.1f}", (pos[i] + 0.12, d.mean()), fontsize=8, va="center")
            first = True
            for i, k in enumerate(order):
                if k in paper:
                    kappa, mu = paper[k]
                    ax.plot(pos[i] - 0.3, mu, marker="D", color=PAPER["color"], markersize=5, linestyle="none",
                            label="paper mu" if first else None)
                    ax.plot(pos[i] - 0.3, kappa, marker="v", color=PAPER["color"], markersize=6, linestyle="none",
                            label="paper kappa" if first else None)
                    first = False
            ax.set_xticks(pos, [SHORT[k] for k in order])
            ax.set_xlim(0.4, len(order) + 0.6)
            ax.set_ylim(bottom=0.0)
            ax.grid(axis="x", visible=False)
            label(ax, ylabel="||error|| [mm]", title=what)
        p.legend_below(p.axes[0, 1])
    return p.files


def fig8_ellipse(tels: dict[str, dict[str, np.ndarray]], path: Path, seconds: float) -> tuple[Path, Path]:
    """Ellipse mission, last `seconds` of the run, first seed (paper Fig. 8): the end-effector's
    desired and actual position per axis, its error per axis and the UAV's displacement from its
    hover setpoint, for the three methods of the paper; the legend gives each method's mu over the
    metrics window beside the paper's (Table VI). Writes `path` as .png and .svg."""
    from amc.console.plotting import COLOURS, Plot, label

    order = [k for k, *_ in T6_ROWS[:3] if k in tels]
    ref_tel = tels[order[0]]
    t = ref_tel["t"]
    end = float(ref_tel["window"][1])
    sel = (t >= end - seconds - 1e-9) & (t <= end + 1e-9)
    paper = PAPER_TABLE6_CM["ellipse"]
    with Plot(path, rows=3, cols=3, size=(13.0, 8.5), sharex=True,
              title="Fig. 8: tracking performance on the ellipse (Experiment I), first seed",
              note=f"last {seconds:g} s of the run. Top: the end-effector's desired (black) and actual position, "
                   "world frame [mm]; middle: actual - desired [mm]; bottom: the UAV's displacement from its hover "
                   "setpoint [mm]. The legend: mu over the metrics window here and the paper's (Table VI, its "
                   "ellipse of the same R = 0.06 m and 1.5 rad/s, centred 3 cm further ahead and 3 cm lower)") as p:
        tt = t[sel]
        for k, axis in enumerate("xyz"):
            top, mid, bot = p.axes[0, k], p.axes[1, k], p.axes[2, k]
            top.plot(tt, ref_tel["ee_ref"][sel, k] * 1000.0, color=COLOURS["truth"], linewidth=2.2, label="desired")
            for key in order:
                tel = tels[key]
                mu = float(_ee_error_mm(tel)[_window(tel)].mean())
                what = f"{SHORT[key]}: mu {mu:.1f} mm (paper {10.0 * paper[key][1]:.1f} mm)" if key in paper else key
                top.plot(tt, tel["ee_pos"][sel, k] * 1000.0, color=COLOURS[key], label=what)
                mid.plot(tt, (tel["ee_pos"][sel, k] - tel["ee_ref"][sel, k]) * 1000.0, color=COLOURS[key])
                bot.plot(tt, (tel["uav_pos"][sel, k] - tel["hover"][k]) * 1000.0, color=COLOURS[key])
            mid.axhline(0.0, color=COLOURS["truth"], linewidth=0.8)
            label(top, ylabel=f"end-effector {axis} [mm]", title=f"end-effector {axis}")
            label(mid, ylabel=f"error {axis} [mm]", title=f"end-effector error in {axis}")
            label(bot, "simulated time t [s]", f"UAV {axis} - hover {axis} [mm]", f"UAV {axis}")
        p.legend_below(p.axes[0, 0])
    return p.files
