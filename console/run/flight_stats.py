"""The run's metrics as streaming statistics: every telemetry block is folded in once, when it is
full, so metrics.json and the console's status cost the same at 10 s and at 10 h of flight and
need none of the old rows.

What is folded: the paper's kappa/mu/sigma (Section V-C) of the end-effector and UAV errors over
the mission's metrics window, the UAV's tilt, the forecast errors against the true future pose
(a forecast made at row i for step h is scored at row i + h, so a block carries the last rows of
the one before it), and the wall-time percentiles of the tick, the controller and the predictor
(a log-spaced histogram, 400 bins per decade: a percentile is exact to +-0.3 %).
"""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np

from amc.console.mission.schema import Mission
from amc.console.run.telemetry import PREDICTION_HORIZONS
from amc.control.frames import mats_to_euler, quats_to_euler
from amc.control.metrics import RunningErrorStats, tilt_deg

__all__ = ["FlightStats", "LogHistogram"]

TIMED = ("tick", "controller", "predictor")
"""The wall times whose percentiles metrics.json reports (telemetry columns `<name>_us`)."""


class LogHistogram:
    """Counts of positive values in log-spaced bins from `lo` to `hi` (values outside fall in the
    end bins); percentiles to within half a bin (a factor 10^(0.5 / bins_per_decade))."""

    def __init__(self, lo: float = 1e-2, hi: float = 1e9, bins_per_decade: int = 400) -> None:
        self.lo_log = math.log10(lo)
        self.per_decade = bins_per_decade
        self.counts = np.zeros(int(round((math.log10(hi) - self.lo_log) * bins_per_decade)), dtype=np.int64)

    def add(self, x: np.ndarray) -> None:
        """Fold in the finite values of x (others are ignored)."""
        x = np.asarray(x, dtype=float)
        x = x[np.isfinite(x)]
        if len(x) == 0:
            return
        with np.errstate(divide="ignore"):
            i = np.floor((np.log10(np.maximum(x, 0.0)) - self.lo_log) * self.per_decade)
        i = np.clip(np.nan_to_num(i, neginf=0.0), 0, len(self.counts) - 1).astype(np.int64)
        self.counts += np.bincount(i, minlength=len(self.counts))

    def percentile(self, q: float) -> float:
        """The q-th percentile [same unit as the values] (the middle of its bin); NaN when empty."""
        n = int(self.counts.sum())
        if n == 0:
            return math.nan
        rank = max(1, math.ceil(q / 100.0 * n))
        i = int(np.searchsorted(np.cumsum(self.counts), rank))
        return 10.0 ** (self.lo_log + (i + 0.5) / self.per_decade)


class FlightStats:
    """The statistics of one run's telemetry blocks (`fold`, a `Telemetry.on_block` listener)."""

    def __init__(self, mission: Mission) -> None:
        self.mission = mission
        self.ee = RunningErrorStats()
        self.uav = RunningErrorStats()
        self.tilt_max = -math.inf
        self.tilt_sq = 0.0
        self.tilt_n = 0
        self.run_tilt_max = 0.0
        """Largest UAV tilt over every row, in the metrics window or not [deg]."""
        self.times = {name: LogHistogram() for name in TIMED}
        nh = len(PREDICTION_HORIZONS)
        self.pred_n = np.zeros(nh, dtype=np.int64)
        self.pred_norm = np.zeros(nh)
        self.pred_axis = np.zeros((nh, 3))
        self.pred_rpy = np.zeros((nh, 3))
        self._tail: dict[str, np.ndarray] | None = None   # the last rows' forecasts and window flags

    def fold(self, start: int, a: dict[str, np.ndarray]) -> None:
        """Fold in telemetry rows [start, start + len(a["t"])), the signals of one block."""
        m = self.mission
        if len(a["t"]):
            self.run_tilt_max = max(self.run_tilt_max, float(np.max(tilt_deg(a["uav_quat"]))))
        win = m.in_metrics_window(a["t"])
        nwin = int(win.sum())
        if nwin:
            self.ee.add_pairs(a["ee_ref"][win], a["ee_pos"][win])
            self.uav.add_pairs(np.broadcast_to(np.asarray(m.hover, dtype=float), (nwin, 3)), a["uav_pos"][win])
            tilt = tilt_deg(a["uav_quat"][win])
            self.tilt_max = max(self.tilt_max, float(tilt.max()))
            self.tilt_sq += float(np.sum(tilt**2))
            self.tilt_n += nwin
        for name in TIMED:
            self.times[name].add(a[f"{name}_us"])
        self._fold_forecasts(a, win)

    def _fold_forecasts(self, a: dict[str, np.ndarray], win: np.ndarray) -> None:
        """Score the forecasts made up to max(PREDICTION_HORIZONS) rows before this block's rows."""
        depth = max(PREDICTION_HORIZONS)
        tail = self._tail
        fpos = a["forecast_pos"] if tail is None else np.concatenate((tail["pos"], a["forecast_pos"]))
        frot = a["forecast_rot"] if tail is None else np.concatenate((tail["rot"], a["forecast_rot"]))
        fwin = win if tail is None else np.concatenate((tail["win"], win))
        back = len(fwin) - len(win)                     # rows carried from before this block
        m = len(win)
        if m:
            true_rpy = quats_to_euler(a["uav_quat"])
            for j, h in enumerate(PREDICTION_HORIZONS):
                tgt = np.arange(m)
                src = tgt + back - h
                ok = src >= 0
                ok[ok] = fwin[src[ok]]
                if not ok.any():
                    continue
                src, tgt = src[ok], tgt[ok]
                d = fpos[src, 3 * j: 3 * j + 3] - a["uav_pos"][tgt]
                dr = mats_to_euler(frot[src, 9 * j: 9 * j + 9].reshape(-1, 3, 3)) - true_rpy[tgt]
                dr = (dr + math.pi) % (2 * math.pi) - math.pi
                self.pred_n[j] += len(src)
                self.pred_norm[j] += float(np.sum(np.linalg.norm(d, axis=1)))
                self.pred_axis[j] += np.sum(np.abs(d), axis=0)
                self.pred_rpy[j] += np.sum(np.abs(dr), axis=0)
        self._tail = {"pos": fpos[-depth:].copy(), "rot": frot[-depth:].copy(), "win": fwin[-depth:].copy()}

    def with_pending(self, start: int, a: dict[str, np.ndarray]) -> "FlightStats":
        """A copy with the rows not yet folded (`Telemetry.pending`) folded in; self is unchanged."""
        out = copy.deepcopy(self)
        if len(a["t"]):
            out.fold(start, a)
        return out

    def errors_with_pending(self, start: int, a: dict[str, np.ndarray]) -> tuple[dict[str, float], dict[str, float]]:
        """(ee_mm, uav_mm) with the rows not yet folded in: the console's status, cheaper than
        `with_pending` (no forecasts, no timings); self is unchanged."""
        ee, uav = copy.copy(self.ee), copy.copy(self.uav)
        win = self.mission.in_metrics_window(a["t"])
        nwin = int(win.sum())
        if nwin:
            ee.add_pairs(a["ee_ref"][win], a["ee_pos"][win])
            uav.add_pairs(np.broadcast_to(np.asarray(self.mission.hover, dtype=float), (nwin, 3)), a["uav_pos"][win])
        return ee.result(), uav.result()

    def summary(self) -> dict[str, Any]:
        """The metrics.json blocks: ee_mm, uav_mm, uav_tilt_deg, timing_us, prediction_mm,
        prediction_axis_mm, prediction_deg."""
        tilt = {"max": self.tilt_max if self.tilt_n else math.nan,
                "rms": math.sqrt(self.tilt_sq / self.tilt_n) if self.tilt_n else math.nan}
        timing = {name: {"median": h.percentile(50.0), "p99": h.percentile(99.0)} for name, h in self.times.items()}
        pos_e: dict[str, float] = {}
        axis_e: dict[str, list[float]] = {}
        deg_e: dict[str, list[float]] = {}
        for j, h in enumerate(PREDICTION_HORIZONS):
            n = int(self.pred_n[j])
            key = str(h)
            if n == 0:
                pos_e[key], axis_e[key], deg_e[key] = math.nan, [math.nan] * 3, [math.nan] * 3
                continue
            pos_e[key] = self.pred_norm[j] / n * 1000.0
            axis_e[key] = (self.pred_axis[j] / n * 1000.0).tolist()
            deg_e[key] = np.degrees(self.pred_rpy[j] / n).tolist()
        return {"ee_mm": self.ee.result(), "uav_mm": self.uav.result(), "uav_tilt_deg": tilt,
                "timing_us": timing, "prediction_mm": pos_e, "prediction_axis_mm": axis_e, "prediction_deg": deg_e}
