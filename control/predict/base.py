"""The interface every UAV motion predictor implements (paper Section IV-A), what it may know,
and the 'none' predictor. A predictor sees each tick's Measurement (`update`) and forecasts the UAV
pose at steps 1..N ahead (`forecast`); the MPC transforms its reference with those poses (eq. 10,
Algorithm 3).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Protocol

import numpy as np

from amc.control.estimation import estimation_kernel
from amc.control.types import Forecast, Measurement
from amc.control.validate import ControlConfigError

__all__ = ["Predictor", "PredictorContext", "PredictorInfo", "HoldConfig", "HoldPose", "MAX_HORIZON", "forecast_origin"]

MAX_HORIZON = 20
"""Longest forecast any predictor must support [steps]."""


class Predictor(Protocol):
    """The interface every UAV motion predictor implements."""

    name: str
    causal: bool
    """False only for analysis tools that see the simulator's future (never a mission default)."""

    def reset(self, meas: Measurement) -> None:
        """Start from the current measurement (clears history, keeps learned weights)."""

    def update(self, meas: Measurement) -> None:
        """Take one tick's measurement (online learning happens here)."""

    def forecast(self, n: int) -> Forecast:
        """UAV poses at steps 1..n ahead of the last measurement, n <= MAX_HORIZON."""

    def stats(self) -> dict[str, Any]:
        """Counters for metrics.json; empty if none."""


@dataclass(frozen=True)
class PredictorContext:
    """What every predictor may know at construction."""

    dt: float
    """Control period, also the forecast step [s]."""


@dataclass(frozen=True)
class HoldConfig:
    """No parameters."""


class HoldPose:
    """`none`: no prediction, the current measured pose held over the horizon (the MPC then
    reacts to the floating base instead of anticipating it)."""

    name = "none"
    causal = True

    def __init__(self, cfg: HoldConfig, ctx: PredictorContext) -> None:
        self.dt = ctx.dt
        self._meas: Measurement | None = None
        # load the compiled copy now, not in the flight's first tick (numba)
        estimation_kernel().hold_poses(np.zeros(3), np.eye(3), np.empty((MAX_HORIZON, 3)), np.empty((MAX_HORIZON, 3, 3)))

    def reset(self, meas: Measurement) -> None:
        self._meas = meas

    def update(self, meas: Measurement) -> None:
        self._meas = meas

    def forecast(self, n: int) -> Forecast:
        m = self._meas
        if m is None:
            raise RuntimeError("forecast before the first update")
        pos, rot = m.uav_pos, m.uav_rot
        # the pose copied into two new arrays of its dtypes (the forecast owns them: consumers keep
        # it) by control/estimation_kernel.py's loop, which refuses shapes other than (3,), (3, 3)
        fpos, frot = _empty((n, 3), pos.dtype), _empty((n, 3, 3), rot.dtype)
        if not estimation_kernel().hold_poses(pos, rot, fpos, frot):
            fpos, frot = pos[None].repeat(n, axis=0), rot[None].repeat(n, axis=0)
        return Forecast(m.t, self.dt, fpos, frot)

    def stats(self) -> dict[str, Any]:
        return {}


_empty = np.empty

@dataclass(frozen=True)
class PredictorInfo:
    """A registry entry."""

    name: str
    description: str
    config_type: type
    build: Callable[[Any, PredictorContext], Predictor]
    """Called as build(config, context)."""
    causal: bool = True


def forecast_origin(meas: Measurement | None, n: int, horizon: int, limit: str = " (the model's horizon)") -> Measurement:
    """The measurement a forecast of n steps starts from: RuntimeError before the first update,
    ControlConfigError unless 1 <= n <= horizon (`limit` says why the horizon is what it is)."""
    if meas is None:
        raise RuntimeError("forecast before the first update")
    if not 1 <= n <= horizon:
        raise ControlConfigError("forecast n", n, f"must be in [1, {horizon}]{limit}")
    return meas
