"""The status text above the tabs and the live plots below them, refreshed by the render loop from
the session's published Status and PlotData."""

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
                    ("plot_ee", "EE error [mm]", "#1f5bd8", "end-effector error [mm]"),
                    ("plot_uav", "UAV error [mm]", "#d8401f", "UAV error [mm]"),
                    ("plot_solve", "solve [us]", "#2a9a3a", "QP solve / controller time [us]")):
                h[key] = gui.add_uplot(data=(np.zeros(2), np.zeros(2)),
                                       series=({"label": "t [s]"}, {"label": label, "stroke": colour, "width": 1.5}),
                                       title=title, height=110, scales={"x": {"time": False}})

    def update_status(self) -> None:
        """Refresh the status text."""
        s = self.ctx.session.status
        state = STATES.get(s.state, s.state)
        rtf = f"{s.rtf:.2f}x" if math.isfinite(s.rtf) else "-"
        e, u = s.ee_stats, s.uav_stats
        qp = f"QP {s.qp_status}, {fmt(s.solve_us, 0)} us" if s.qp_status != "-" else "no QP"
        text = (
            f"**sim time {s.t:.2f} s** of {s.duration:g} s &nbsp; {state}  \n"
            f"real-time factor {rtf} &nbsp; missed ticks {s.missed_ticks}  \n"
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
        """Refresh the live plots."""
        p = self.ctx.session.plots
        if len(p.t) < 2:
            return
        t = p.t.astype(np.float64)
        h = self.ctx.handles
        h["plot_ee"].data = (t, p.ee_err_mm.astype(np.float64))
        h["plot_uav"].data = (t, p.uav_err_mm.astype(np.float64))
        h["plot_solve"].data = (t, np.nan_to_num(p.solve_us.astype(np.float64)))
