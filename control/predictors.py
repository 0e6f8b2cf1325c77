"""UAV motion predictors behind one interface (paper Section IV-A), picked by name from one
registry. A predictor sees each tick's Measurement (`update`) and forecasts the UAV pose at steps
1..N ahead (`forecast`); the MPC transforms its reference with those poses (eq. 10, Algorithm 3).
Adding one is one class plus one registry line.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping, Protocol

import numpy as np

from control.registry import build_registered
from control.types import Forecast, Measurement

__all__ = ["Predictor", "PredictorContext", "PredictorInfo", "HoldPose", "PREDICTORS", "make_predictor",
           "predictor_names", "MAX_HORIZON"]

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

    def reset(self, meas: Measurement) -> None:
        self._meas = meas

    def update(self, meas: Measurement) -> None:
        self._meas = meas

    def forecast(self, n: int) -> Forecast:
        m = self._meas
        if m is None:
            raise RuntimeError("forecast before the first update")
        return Forecast(t0=m.t, dt=self.dt, pos=np.repeat(m.uav_pos[None], n, axis=0),
                        rot=np.repeat(m.uav_rot[None], n, axis=0))

    def stats(self) -> dict[str, Any]:
        return {}


@dataclass(frozen=True)
class PredictorInfo:
    """A registry entry."""

    name: str
    description: str
    config_type: type
    build: Callable[[Any, PredictorContext], Predictor]
    """Called as build(config, context)."""
    causal: bool = True


PREDICTORS: dict[str, PredictorInfo] = {
    "none": PredictorInfo("none", "current pose held over the horizon (no prediction)", HoldConfig, HoldPose),
}


def predictor_names(causal_only: bool = False) -> list[str]:
    """Registered predictor names (optionally only the causal ones)."""
    return [n for n, p in PREDICTORS.items() if p.causal or not causal_only]


def make_predictor(name: str, params: Mapping[str, Any], ctx: PredictorContext) -> Predictor:
    """Build a registered predictor from its parameters (validated by its config type). A GPR /
    SVR name without scikit-learn installed: MissingDependencyError naming the package and extra."""
    if name not in PREDICTORS and name in LEARNED_PREDICTORS:
        require_sklearn(name)
    return build_registered("predictor", PREDICTORS, name, params, ctx)


# Learned and comparison predictors (imported here, after the registry exists, so that their
# modules need not import this one).
from control.esn import ESNConfig, ESNPredictor, ESNRLSConfig, ESNRLSPredictor  # noqa: E402
from control.predictors_extra import ARConfig, ARPredictor, LinearizedConfig, LinearizedPredictor  # noqa: E402

PREDICTORS.update({
    "esn": PredictorInfo("esn", "echo state network, offline readout (Algorithm 1)", ESNConfig, ESNPredictor),
    "esn-rls": PredictorInfo("esn-rls", "echo state network with online RLS on the readout (Algorithm 2)",
                             ESNRLSConfig, ESNRLSPredictor),
    "ar": PredictorInfo("ar", "autoregression on the UAV's own pose history", ARConfig, ARPredictor),
    "linearized": PredictorInfo("linearized", "linearised hover dynamics with the nominal autopilot loops",
                                LinearizedConfig, LinearizedPredictor),
})

# GPR / SVR (paper Table III): registered only when the optional scikit-learn is installed.
from control.predictors_learn import LEARNED_PREDICTORS, registry_entries, require_sklearn  # noqa: E402

PREDICTORS.update({n: PredictorInfo(n, d, c, b) for n, (d, c, b) in registry_entries().items()})
