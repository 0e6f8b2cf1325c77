"""The one plotting path of the console: every figure it writes (session reports, `amc analyze`,
the experiments' figures) is drawn here with matplotlib's Agg backend and saved as PNG and SVG.

    with Plot(out / "errors", rows=2, size=(10, 6), title="setpoint: errors") as p:
        ax = p.axes[0, 0]
        ax.plot(*decimate(t, err), color=COLOURS["ee"], label="end-effector")
        shade_window(ax, 10.0, 20.0)
        label(ax, "t [s]", "error [mm]")
    p.files   # (errors.png, errors.svg)

matplotlib is imported inside `Plot` only, so `amc` and the console start without it. The figure
is a plain `matplotlib.figure.Figure` on an Agg canvas (pyplot is never imported: no global figure
state, no GUI backend chosen), drawn under one style (`STYLE`). SVG keeps its text as text (axis
labels can be searched and edited) and carries no date, so the same data writes the same file.
"""

from __future__ import annotations

import textwrap
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

__all__ = ["COLOURS", "PAPER", "STYLE", "Plot", "decimate", "label", "legend", "log_axis", "shade_window"]

COLOURS = {
    # roles, the same in every figure
    "uav": "#1f77b4",          # the UAV platform (blue, as the paper's Fig. 7 shades it)
    "ee": "#ff7f0e",           # the end-effector (orange, as the paper's)
    "truth": "#222222",        # the true or desired signal
    "forecast": "#ff7f0e",
    "held": "#8c8c8c",         # the held pose: what `none` forecasts
    "qp": "#d62728",
    "controller": "#1f77b4",
    "tick": "#2ca02c",
    "sampled": "#1f77b4",
    "paper": "#d62728",        # the paper's own figures, wherever they are drawn for reference
    # controllers, as the experiments name them (console/studies/paper.py T6_ROWS)
    "proposed": "#ff7f0e",
    "baseline1": "#1f77b4",
    "baseline2": "#2ca02c",
    "mpc-none": "#9467bd",
    "mpc-oracle": "#7f7f7f",
}
"""Colour of each role and each controller [hex RGB]."""

PAPER = {"color": COLOURS["paper"], "linestyle": "--", "linewidth": 1.2}
"""Line style of the paper's reference values."""

WINDOW_COLOUR = "#e8e3d0"
"""Fill of the metrics window."""

STYLE: dict[str, Any] = {
    "font.size": 9.0,
    "axes.titlesize": 10.0,
    "axes.labelsize": 9.0,
    "figure.titlesize": 11.0,
    "legend.fontsize": 8.0,
    "xtick.labelsize": 8.0,
    "ytick.labelsize": 8.0,
    "axes.grid": True,
    "grid.color": "#dddddd",
    "grid.linewidth": 0.6,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.titlelocation": "left",
    "lines.linewidth": 1.0,
    "legend.framealpha": 0.9,
    "legend.edgecolor": "#cccccc",
    "savefig.dpi": 110,
    "svg.fonttype": "none",     # text stays <text> in the SVG
    "svg.hashsalt": "amc",      # stable element ids: the same figure writes the same SVG
}
"""matplotlib rcParams of every figure."""


class Plot:
    """A figure of rows x cols axes, saved on leaving the `with` block as `<path>.png` and
    `<path>.svg` (a `.png` or `.svg` suffix of `path` is replaced; nothing is written if the
    block raised).

    Args:
        path: the files' path without (or with) the suffix.
        rows, cols: the grid of axes; `axes` is always a 2-D array, shape (rows, cols).
        size: figure size (width, height) [inch].
        title: the figure's title (top left).
        note: text under the title (what is drawn, where the numbers come from), wrapped to the
            figure's width.
        subplot_kw: passed to `Figure.subplots` (sharex, sharey, gridspec_kw, ...).
    """

    def __init__(self, path: Path | str, rows: int = 1, cols: int = 1, *, size: tuple[float, float] = (10.0, 4.0),
                 title: str = "", note: str = "", **subplot_kw: Any) -> None:
        path = Path(path)
        self.base = path.with_suffix("") if path.suffix in (".png", ".svg") else path
        self.files: tuple[Path, Path] = (self.base.with_name(self.base.name + ".png"),
                                         self.base.with_name(self.base.name + ".svg"))
        """The PNG and the SVG, written when the block ends."""
        self._shape = (rows, cols)
        self._size = size
        self._title = title
        self._note = note
        self._subplot_kw = subplot_kw
        self._rc: Any = None
        self.fig: Any = None
        """The matplotlib Figure."""
        self.axes: np.ndarray = np.empty((0, 0), object)
        """The Axes, shape (rows, cols)."""

    def __enter__(self) -> "Plot":
        import matplotlib
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self._rc = matplotlib.rc_context(STYLE)
        self._rc.__enter__()
        self.fig = Figure(figsize=self._size, layout="constrained")
        FigureCanvasAgg(self.fig)
        self.axes = self.fig.subplots(*self._shape, squeeze=False, **self._subplot_kw)
        if self._title or self._note:
            note = textwrap.fill(self._note, width=int(self._size[0] * 12.5)) if self._note else ""
            text = self._title + (("\n" + note) if note else "")
            self.fig.suptitle(text, x=0.01, ha="left", fontsize=STYLE["figure.titlesize"])
        return self

    def legend_below(self, ax: Any, ncols: int = 4, **kw: Any) -> None:
        """One legend for the whole figure, under the axes, from `ax`'s labelled artists (`kw`:
        Figure.legend's, e.g. markerscale)."""
        handles, labels = ax.get_legend_handles_labels()
        if handles:
            self.fig.legend(handles, labels, loc="outside lower center", ncols=ncols, **kw)

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        try:
            if exc_type is None:
                self.base.parent.mkdir(parents=True, exist_ok=True)
                self.fig.savefig(self.files[0], format="png", metadata={"Software": None})
                self.fig.savefig(self.files[1], format="svg", metadata={"Date": None, "Creator": None})
        finally:
            self._rc.__exit__(None, None, None)
            self.fig = None


def label(ax: Any, xlabel: str = "", ylabel: str = "", title: str = "") -> None:
    """Axis labels (with their units, `t [s]`) and the panel's title."""
    if xlabel:
        ax.set_xlabel(xlabel)
    if ylabel:
        ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title)


def legend(ax: Any, loc: str = "upper right", **kw: Any) -> None:
    """The panel's legend, if it has labelled artists."""
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        ax.legend(loc=loc, **kw)


def log_axis(ax: Any, which: str = "y") -> None:
    """A log scale on `which` axis ("x" or "y") with ticks written as plain numbers (10, 100, 1000)."""
    from matplotlib.ticker import FuncFormatter

    axis = ax.yaxis if which == "y" else ax.xaxis
    (ax.set_yscale if which == "y" else ax.set_xscale)("log")
    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))


def shade_window(ax: Any, start: float, end: float, text: str = "metrics window") -> None:
    """Shade the metrics window [start, end] [s] of a time axis (labelled once for the legend)."""
    if end > start:
        ax.axvspan(start, end, color=WINDOW_COLOUR, alpha=0.6, zorder=0, linewidth=0, label=text)


def decimate(x: np.ndarray, y: np.ndarray, width: int = 1500) -> tuple[np.ndarray, np.ndarray]:
    """The samples to draw of a long series: per each of `width` equal runs, its minimum and
    maximum in time order, so spikes survive and a one-hour run draws (and stores in the SVG) a few
    thousand points. NaN stays NaN (a gap). x, y: shape (n,); returns two arrays of at most
    2 * width points."""
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    n = len(x)
    if n <= 2 * width:
        return x, y
    edges = np.linspace(0, n, width + 1).astype(int)
    starts = edges[:-1]
    pad = np.full((width, int(np.diff(edges).max())), np.nan)
    cols = np.arange(pad.shape[1])
    take = starts[:, None] + cols[None, :]
    valid = take < edges[1:, None]
    pad[valid] = y[take[valid]]
    finite = np.isfinite(pad)
    lo = np.where(finite, pad, np.inf).argmin(axis=1)
    hi = np.where(finite, pad, -np.inf).argmax(axis=1)
    first = np.minimum(lo, hi)
    second = np.maximum(lo, hi)
    idx = np.column_stack([starts + first, starts + second]).ravel()
    return x[idx], y[idx]
