"""Switching a controller or a predictor in flight: the wrappers that hand over without a jump,
and the settings the panels show of the ones flying."""

from __future__ import annotations

from dataclasses import fields
from typing import Any

from amc.control.mpc.controller import MPCConfig

__all__ = ["ControllerHandover", "PredictorHandover", "PREDICTOR_FLAGS", "predictor_flags", "mpc_params"]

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


# ------------------------------------------------------------------------------ the session
