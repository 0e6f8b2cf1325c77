"""UAV motion predictors picked by name from one registry, filled here explicitly. Adding one is
one class plus one line in `PREDICTORS`. An application may add its own entries (the console adds
its non-causal analysis oracle) by passing a larger mapping as `registry`."""

from __future__ import annotations

from typing import Any, Mapping

from amc.control.predict.base import MAX_HORIZON, HoldConfig, HoldPose, Predictor, PredictorContext, PredictorInfo
from amc.control.predict.classic import ARConfig, ARPredictor, LinearizedConfig, LinearizedPredictor
from amc.control.predict.esn import ESNConfig, ESNPredictor, ESNRLSConfig, ESNRLSPredictor
from amc.control.predict.learned import LEARNED_PREDICTORS, registry_entries, require_sklearn
from amc.control.registry import build_registered

__all__ = ["PREDICTORS", "make_predictor", "predictor_names", "MAX_HORIZON"]

PREDICTORS: dict[str, PredictorInfo] = {
    "none": PredictorInfo("none", "current pose held over the horizon (no prediction)", HoldConfig, HoldPose),
    "esn": PredictorInfo("esn", "echo state network, offline readout (Algorithm 1)", ESNConfig, ESNPredictor),
    "esn-rls": PredictorInfo("esn-rls", "echo state network with online RLS on the readout (Algorithm 2)",
                             ESNRLSConfig, ESNRLSPredictor),
    "ar": PredictorInfo("ar", "autoregression on the UAV's own pose history", ARConfig, ARPredictor),
    "linearized": PredictorInfo("linearized", "linearised hover dynamics with the nominal autopilot loops",
                                LinearizedConfig, LinearizedPredictor),
    # GPR / SVR (paper Table III): present only when the optional scikit-learn is installed
    **{n: PredictorInfo(n, d, c, b) for n, (d, c, b) in registry_entries().items()},
}


def predictor_names(causal_only: bool = False, registry: Mapping[str, PredictorInfo] | None = None) -> list[str]:
    """Registered predictor names (optionally only the causal ones)."""
    reg = PREDICTORS if registry is None else registry
    return [n for n, p in reg.items() if p.causal or not causal_only]


def make_predictor(name: str, params: Mapping[str, Any], ctx: PredictorContext,
                   registry: Mapping[str, PredictorInfo] | None = None) -> Predictor:
    """Build a registered predictor from its parameters (validated by its config type). A GPR /
    SVR name without scikit-learn installed: MissingDependencyError naming the package and extra."""
    reg = PREDICTORS if registry is None else registry
    if name not in reg and name in LEARNED_PREDICTORS:
        require_sklearn(name)
    return build_registered("predictor", reg, name, params, ctx)
