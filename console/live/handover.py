"""Switching a controller or a predictor in flight: the wrappers that hand over without a jump,
the switches and the MPC retune applied to a runner, and the settings the panels show of the ones
flying."""

from __future__ import annotations

from dataclasses import fields, replace
from typing import Any

from amc.console.live.commands import CommandError
from amc.console.mission.schema import ControllerSpec, Mission, PredictorSpec
from amc.console.registry import CONTROLLERS, PREDICTORS, make_controller, make_predictor
from amc.control.mpc.controller import MPCConfig
from amc.control.predict.base import PredictorContext

__all__ = ["flyable_predictors", "ControllerHandover", "PredictorHandover", "PREDICTOR_FLAGS", "predictor_flags", "mpc_params",
           "switch_controller", "switch_predictor", "mpc_config_with", "apply_mpc_config"]

class ControllerHandover:
    """A controller switched in flight: its first step resets it with that tick's measurement
    and reference (Controller.reset: no jump in the command), then it runs on its own."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.name = inner.name

    def reset(self, meas: Any, ref: Any) -> None:
        self.inner.reset(meas, ref)

    def step(self, meas: Any, ref: Any, forecast: Any) -> Any:
        self.inner.reset(meas, ref)
        return self.inner.step(meas, ref, forecast)

    def stats(self) -> dict[str, Any]:
        return self.inner.stats()


class PredictorHandover:
    """A predictor switched in flight: reset from the first measurement it is given."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.name = inner.name
        self.causal = getattr(inner, "causal", True)

    def reset(self, meas: Any) -> None:
        self.inner.reset(meas)

    def update(self, meas: Any) -> None:
        self.inner.reset(meas)
        self.inner.update(meas)

    def forecast(self, n: int) -> Any:
        return self.inner.forecast(n)

    def stats(self) -> dict[str, Any]:
        return self.inner.stats()


PREDICTOR_FLAGS = ("rls_enabled",)
"""Boolean predictor attributes the console offers as switches, when a predictor has them."""


def predictor_flags(pred: Any) -> dict[str, bool]:
    return {k: bool(getattr(pred, k)) for k in PREDICTOR_FLAGS if isinstance(getattr(pred, k, None), bool)}


def mpc_params(cfg: MPCConfig) -> dict[str, Any]:
    """The fields of cfg that differ from the defaults (what a mission file needs)."""
    default = MPCConfig()
    return {f.name: getattr(cfg, f.name) for f in fields(MPCConfig) if getattr(cfg, f.name) != getattr(default, f.name)}


def switch_controller(runner: Any, mission: Mission, name: str, params: dict[str, Any]) -> Mission:
    """Fly `runner` on with controller `name` built from `params` (handed over from the current
    measurement once the run has started). Returns the mission that names it. Raises CommandError."""
    if name not in CONTROLLERS:
        raise CommandError("controller", name, f"must be one of {', '.join(CONTROLLERS)}")
    ctrl = make_controller(name, params, runner.context)
    runner.controller = ctrl if runner.telemetry.k == 0 else ControllerHandover(ctrl)
    runner.controller_name = name
    return replace(mission, controller=ControllerSpec(name, dict(params)))


def switch_predictor(runner: Any, mission: Mission, name: str) -> Mission:
    """Predict with `name` (the mission's parameters if it is the mission's predictor, else its
    defaults), handed over once the run has started. Returns the mission that names it. Raises
    CommandError."""
    if name not in PREDICTORS:
        raise CommandError("predictor", name, f"must be one of {', '.join(PREDICTORS)}")
    params = mission.predictor.params if name == mission.predictor.name else {}
    pred = make_predictor(name, params, PredictorContext(dt=runner.dt))
    runner.predictor = pred if runner.telemetry.k == 0 else PredictorHandover(pred)
    runner.predictor_name = name
    return replace(mission, predictor=PredictorSpec(name, dict(params)))


def mpc_config_with(cfg: MPCConfig, changes: dict[str, Any]) -> MPCConfig:
    """`cfg` with `changes` (MPCConfig field names and values). Raises CommandError for an unknown
    field, ControlConfigError naming mpc.<field> for a value out of range."""
    names = {f.name for f in fields(MPCConfig)}
    for k in changes:
        if k not in names:
            raise CommandError(f"mpc.{k}", changes[k], f"unknown MPC field; allowed: {', '.join(sorted(names))}")
    return replace(cfg, **changes)   # validates: ControlConfigError names mpc.<field>


def apply_mpc_config(runner: Any, mission: Mission, cfg: MPCConfig) -> Mission:
    """Give `cfg` to the flying MPC (used from its next tick). Returns the mission, whose controller
    spec carries `cfg` when the mission's controller is the MPC."""
    ctrl = getattr(runner.controller, "inner", runner.controller)
    if hasattr(ctrl, "update_config") and runner.controller_name == "mpc":
        ctrl.update_config(cfg)
    if mission.controller.name == "mpc":
        mission = replace(mission, controller=ControllerSpec("mpc", mpc_params(cfg)))
    return mission


def flyable_predictors(mission: Mission, dt: float) -> dict[str, str]:
    """The registered predictors that can fly now, built with the mission's parameters (its own
    predictor) or their defaults: name -> '' for those that build, and for those that cannot the
    reason in words (e.g. a fitted model file is needed)."""
    out: dict[str, str] = {}
    for name in PREDICTORS:
        params = mission.predictor.params if name == mission.predictor.name else {}
        try:
            make_predictor(name, params, PredictorContext(dt=dt))
            out[name] = ""
        except (ValueError, OSError, ImportError) as exc:
            out[name] = str(exc)
    return out
