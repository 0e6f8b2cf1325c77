"""The run's telemetry: one row per control tick in one pre-allocated buffer, each signal a named
view with its unit (`Telemetry.UNITS`). A row is written as a `TelemetryRow`, whose fields are the
columns by name, in order."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple, Sequence

import numpy as np

from amc.console.paths import atomic_file

__all__ = ["PREDICTION_HORIZONS", "Telemetry", "TelemetryRow"]

PREDICTION_HORIZONS = (5, 10, 15, 20)
"""Forecast steps whose errors metrics.json reports."""

@dataclass
class Telemetry:
    """Time series of one run, one row per control tick, in one pre-allocated buffer; `arrays`
    holds a view per signal (shape (n,) or (n, width))."""

    n: int
    arrays: dict[str, np.ndarray] = field(default_factory=dict)
    k: int = 0

    SPEC = {
        "t": 1, "uav_pos": 3, "uav_quat": 4, "uav_vel": 3, "uav_pos_meas": 3, "uav_rpy_meas": 3,
        "imu_rp": 2, "ee_pos": 3, "ee_ref": 3, "q": 4, "qd": 4, "q_meas": 4, "q_cmd": 4, "servo_target": 4,
        "gripper": 1, "gripper_cmd": 1, "rotor_cmd": 4, "wind": 3, "drag": 3,
        "forecast_pos": 3 * len(PREDICTION_HORIZONS), "forecast_rot": 9 * len(PREDICTION_HORIZONS),
        "predictor_us": 1, "controller_us": 1, "tick_us": 1,
    }
    UNITS = {
        "t": "s", "uav_pos": "m world", "uav_quat": "wxyz world-from-body", "uav_vel": "m/s world",
        "uav_pos_meas": "m world (mocap)", "uav_rpy_meas": "rad (mocap attitude as the companion computer sees it)", "imu_rp": "rad roll, pitch from the autopilot's complementary filter",
        "ee_pos": "m world, true position of the controlled point (the end-effector, or the tool point the reference names: the held pen's tip)",
        "ee_ref": "m world, reference of that point", "q": "rad (true)", "qd": "rad/s (true)", "q_meas": "rad (encoders)",
        "q_cmd": "rad (controller command)", "servo_target": "rad (after bus latency and profile)",
        "gripper": "m opening", "gripper_cmd": "m opening", "rotor_cmd": "N (autopilot, before noise)",
        "wind": "m/s world at the vehicle", "drag": "N world",
        "forecast_pos": "m world, predicted P_b at steps 5, 10, 15, 20 ahead (x, y, z each)",
        "forecast_rot": "predicted R_FLU^W (row-major 3x3) at steps 5, 10, 15, 20 ahead",
        "predictor_us": "us wall time of predictor update + forecast", "controller_us": "us wall time of the controller",
        "tick_us": "us wall time of the whole tick",
    }

    def __post_init__(self) -> None:
        width = sum(self.SPEC.values())
        self.buffer = np.full((self.n, width), np.nan)
        c = 0
        for name, w in self.SPEC.items():
            self.arrays[name] = self.buffer[:, c] if w == 1 else self.buffer[:, c: c + w]
            c += w
        self._tick_col = c - 1

    def append(self, row: "TelemetryRow") -> None:
        """Record one tick's signals (tick_us follows with `set_tick_time`)."""
        np.concatenate(row, out=self.buffer[self.k, : self._tick_col])
        self.k += 1

    def set_tick_time(self, us: float) -> None:
        """Fill tick_us of the last recorded row [us]."""
        self.buffer[self.k - 1, self._tick_col] = us

    def trimmed(self) -> dict[str, np.ndarray]:
        """The rows recorded so far."""
        return {k: v[: self.k] for k, v in self.arrays.items()}

    def save(self, path: Path) -> None:
        """Write the recorded rows to an .npz file, complete or not at all."""
        with atomic_file(path) as f:
            np.savez_compressed(f, **self.trimmed())


class TelemetryRow(NamedTuple):
    """One control tick's signals, each an array or a 1-element sequence (units: Telemetry.UNITS);
    its fields are Telemetry.SPEC's columns but the last (tick_us, measured after the tick)."""

    t: Sequence[float]
    uav_pos: np.ndarray
    uav_quat: np.ndarray
    uav_vel: np.ndarray
    uav_pos_meas: np.ndarray
    uav_rpy_meas: np.ndarray
    imu_rp: Sequence[float]
    ee_pos: np.ndarray
    ee_ref: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    q_meas: np.ndarray
    q_cmd: np.ndarray
    servo_target: np.ndarray
    gripper: Sequence[float]
    gripper_cmd: Sequence[float]
    rotor_cmd: np.ndarray
    wind: np.ndarray
    drag: np.ndarray
    forecast_pos: np.ndarray
    forecast_rot: np.ndarray
    predictor_us: Sequence[float]
    controller_us: Sequence[float]


if TelemetryRow._fields != tuple(Telemetry.SPEC)[:-1]:   # one list of columns, checked at import
    raise RuntimeError("TelemetryRow's fields and Telemetry.SPEC disagree")
