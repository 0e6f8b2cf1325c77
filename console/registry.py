"""The console's registries of controllers and predictors: control's, plus the console's own
non-causal analysis predictor, the oracle (it needs the simulator, which control/ never sees).
Every part of the console picks controllers and predictors by name from here."""

from __future__ import annotations

from typing import Any, Mapping

from amc.console.oracle import ORACLE
from amc.control.controllers.registry import CONTROLLERS, controller_names, make_controller
from amc.control.predict.base import Predictor, PredictorContext, PredictorInfo
from amc.control.predict.registry import PREDICTORS as CONTROL_PREDICTORS
from amc.control.predict.registry import make_predictor as _make_predictor
from amc.control.predict.registry import predictor_names as _predictor_names

__all__ = ["CONTROLLERS", "PREDICTORS", "controller_names", "make_controller", "make_predictor", "predictor_names"]

PREDICTORS: dict[str, PredictorInfo] = {**CONTROL_PREDICTORS, "oracle": ORACLE}


def predictor_names(causal_only: bool = False) -> list[str]:
    """The console's predictor names (optionally only the causal ones)."""
    return _predictor_names(causal_only, PREDICTORS)


def make_predictor(name: str, params: Mapping[str, Any], ctx: PredictorContext) -> Predictor:
    """Build one of the console's predictors by name (control's `make_predictor` on `PREDICTORS`)."""
    return _make_predictor(name, params, ctx, registry=PREDICTORS)
