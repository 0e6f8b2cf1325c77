"""The status text and the live plots, refreshed by the render loop from the session's published
Status and PlotData. The plots mark the operator's events (a controller or predictor switch, a fan
switched on or off) with a point at the time and the label in the plot's caption."""

from __future__ import annotations

import math

import numpy as np

from amc.console.web.context import PanelContext

__all__ = ["StatusPanel", "fmt"]

STATES = {"running": "running", "paused": "paused: press **Start**", "finished": "finished",
          "aborted": "ABORTED", "error": "ERROR"}
"""How the status text shows each session state."""


def fmt(v: float | None, digits: int = 1) -> str:
    """A number for the status table; '-' for None or a non-finite one."""
    return "-" if v is None or not math.isfinite(v) else f"{v:.{digits}f}"


class StatusPanel:
    """The status text and the three live plots (handles: status, plot_ee, plot_uav, plot_solve)."""

    def __init__(self, ctx: PanelContext) -> None:
        self.ctx = ctx

    def build_status(self) -> None:
        """Create the status folder in the current GUI container."""
        gui = self.ctx.server.gui
        with gui.add_folder("Status"):
            self.ctx.handles["status"] = gui.add_markdown("starting ...")

    def build_plots(self) -> None:
        """Create the live plots' folder in the current GUI container."""
        gui, h = self.ctx.server.gui, self.ctx.handles
        with gui.add_folder("Live plots (last 15 s)"):
            for key, label, colour, title in (
                    ("plot_ee", "EE error [mm]", "#1f5bd8", "end-effector error [mm] vs sim time [s]"),
                    ("plot_uav", "UAV error [mm]", "#d8401f", "UAV error [mm] vs sim time [s]"),
                    ("plot_solve", "solve [us]", "#2a9a3a", "QP solve / controller time [us] vs sim time [s]")):
                # legend without live values: no "--" rows when the cursor is off the plot
                # markers on a scale of their own (0 to 1, drawn near the top): the curve's scale
                # is ranged on its data alone
                h[key] = gui.add_uplot(data=(np.zeros(2), np.zeros(2), np.full(2, np.nan)),
                                       series=({"label": "sim time [s]"},
                                               {"label": label, "stroke": colour, "width": 1.5},
                                               {"label": "event (see below)", "stroke": "#222222", "width": 0,
                                                "scale": "event",
                                                "points": {"show": True, "size": 10, "fill": "#ffb000",
                                                           "stroke": "#222222", "width": 1.5}}),
                                       title=title, height=105,
                                       scales={"x": {"time": False}, "event": {"auto": False, "range": [0.0, 1.0]}},
                                       axes=({}, {"size": 52}),
                                       legend={"show": True, "live": False})
            h["plot_events"] = gui.add_markdown("")

    def update_status(self) -> None:
        """Refresh the status text."""
        s = self.ctx.session.status
        state = STATES.get(s.state, s.state)
        rtf = f"{s.rtf:.2f}x" if math.isfinite(s.rtf) else "-"
        e, u = s.ee_stats, s.uav_stats
        qp = f"QP {s.qp_status}, {fmt(s.solve_us, 0)} us" if s.qp_status != "-" else "no QP"
        missed = (f"missed ticks {s.missed_ticks} (skipped: the machine fell behind real time; lower the speed)"
                  if s.missed_ticks else "missed ticks 0 (none skipped to keep real time)")
        text = (
            f"**sim time {s.t:.2f} s** of {s.duration:g} s &nbsp; {state}  \n"
            + (f"**task {s.task}**  \n" if s.task else "")
            + (f"**{s.recording}**  \n" if s.recording else "")
            + f"real-time factor {rtf}; {missed}  \n"
            f"phase: {s.phase} &nbsp; lab realism **{s.realism}**  \n\n"
            f"| [mm] | now | kappa | mu | sigma |\n|---|---|---|---|---|\n"
            f"| EE | {fmt(s.ee_err_mm)} | {fmt(e['kappa'])} | {fmt(e['mu'])} | {fmt(e['sigma'])} |\n"
            f"| UAV | {fmt(s.uav_err_mm)} | {fmt(u['kappa'])} | {fmt(u['mu'])} | {fmt(u['sigma'])} |\n\n"
            f"controller **{s.controller}** ({qp}) &nbsp; predictor **{s.predictor}**, "
            f"20-step prediction error {fmt(s.pred_err_mm)} mm"
        )
        if s.reason:
            text += f"  \n**{s.reason}**"
        self.ctx.handles["status"].content = text
        resume = self.ctx.handles.get("resume_arm")     # shown only while there is an arm to resume
        if resume is not None and resume.visible != s.arm_held:
            resume.visible = s.arm_held

    def update_plots(self) -> None:
        """Refresh the live plots and their event markers."""
        p = self.ctx.session.plots
        if len(p.t) < 2:
            return
        t = p.t.astype(np.float64)
        h = self.ctx.handles
        events = [(te, label) for te, label in list(self.ctx.session.events) if t[0] <= te <= t[-1] + 0.05]
        marks = event_series(t, events)
        for key, y in (("plot_ee", p.ee_err_mm), ("plot_uav", p.uav_err_mm), ("plot_solve", p.solve_us)):
            h[key].data = (t, np.nan_to_num(np.asarray(y, np.float64)), marks)
        text = "; ".join(f"{te:.1f} s {label}" for te, label in events)
        caption = f"Markers (orange points): {text}" if text else ""
        if h["plot_events"].content != caption:      # unchanged: nothing sent to the browsers
            h["plot_events"].content = caption


EVENT_LEVEL = 0.92
"""Height of the event markers on their own 0..1 scale [-] (near the top of the plot)."""


def event_series(t: np.ndarray, events: list[tuple[float, str]]) -> np.ndarray:
    """The markers' series: NaN (nothing drawn) except at the sample nearest each event's time,
    where it is EVENT_LEVEL; `t` sorted [s]."""
    out = np.full(len(t), np.nan)
    for te, _ in events:
        out[int(np.clip(np.searchsorted(t, te), 0, len(t) - 1))] = EVENT_LEVEL
    return out
