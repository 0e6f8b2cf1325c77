"""console/plotting.py: the one plotting path (PNG + SVG, matplotlib imported only when drawing)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from amc.console.plotting import Plot, decimate, label, log_axis, shade_window
from tests.figure_checks import check_figure


def test_a_plot_writes_a_png_and_an_svg_with_its_labels(tmp_path) -> None:
    t = np.linspace(0.0, 10.0, 501)
    with Plot(tmp_path / "sub" / "demo.png", rows=2, title="demo figure", note="what is drawn") as p:
        p.axes[0, 0].plot(t, np.sin(t), label="sine")
        shade_window(p.axes[0, 0], 2.0, 8.0)
        label(p.axes[0, 0], "t [s]", "y [mm]", "a panel")
        p.axes[1, 0].plot(t, 10.0 ** t)
        log_axis(p.axes[1, 0])
    assert p.files == (tmp_path / "sub" / "demo.png", tmp_path / "sub" / "demo.svg")
    check_figure(tmp_path / "sub" / "demo", "t [s]", "y [mm]", "a panel", "demo figure", "what is drawn")


def test_the_same_figure_writes_the_same_svg(tmp_path) -> None:
    for name in ("a", "b"):
        with Plot(tmp_path / name) as p:
            p.axes[0, 0].plot([0, 1], [1, 0])
    assert (tmp_path / "a.svg").read_bytes() == (tmp_path / "b.svg").read_bytes()


def test_nothing_is_written_when_drawing_fails(tmp_path) -> None:
    with pytest.raises(ZeroDivisionError):
        with Plot(tmp_path / "broken"):
            1 / 0
    assert list(tmp_path.iterdir()) == []


def test_decimate_keeps_spikes_order_and_gaps() -> None:
    x = np.arange(100_000, dtype=float)
    y = np.zeros_like(x)
    y[12_345] = 50.0
    y[70_000] = -3.0
    y[90_000:90_010] = np.nan
    xd, yd = decimate(x, y, width=500)
    assert len(xd) <= 1000 and np.all(np.diff(xd) >= 0)
    assert 50.0 in yd and -3.0 in yd
    short = np.arange(10.0)
    assert len(decimate(short, short)[0]) == 10
    # a run of NaN alone stays a gap
    y2 = np.full(1000, np.nan)
    y2[:10] = 1.0
    _, yd2 = decimate(np.arange(1000.0), y2, width=100)
    assert np.isnan(yd2).any() and np.nanmax(yd2) == 1.0


def test_amc_starts_without_matplotlib() -> None:
    """The CLI and the console's modules import matplotlib only when a figure is drawn."""
    code = ("import sys, amc.console.cli, amc.console.record.report, amc.console.studies.figures, "
            "amc.console.studies.analysis, amc.console.studies.experiments\n"
            "print('matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip() == "False"
