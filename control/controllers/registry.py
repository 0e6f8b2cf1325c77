"""Arm controllers picked by name from one registry, filled here explicitly. Adding one is one
class plus one line in `CONTROLLERS`."""

from __future__ import annotations

from typing import Any, Mapping

from amc.control.controllers.base import ControlContext, Controller, ControllerInfo, HoldConfig, JointHold
from amc.control.controllers.baselines import Baseline1Config, Baseline2Config, BaselineI, BaselineII
from amc.control.mpc.controller import MPCConfig, MPCController
from amc.control.registry import build_registered

__all__ = ["CONTROLLERS", "make_controller", "controller_names"]


CONTROLLERS: dict[str, ControllerInfo] = {
    "hold": ControllerInfo("hold", "joint hold at the nominal-hover IK pose (no compensation)", HoldConfig,
                           JointHold),
    "mpc": ControllerInfo("mpc", "constrained MPC on end-effector acceleration (paper eqs. 20-30)", MPCConfig,
                          MPCController),
    "baseline1": ControllerInfo("baseline1", "Baseline I: end-effector error feedback (paper eq. 31)",
                                Baseline1Config, BaselineI),
    "baseline2": ControllerInfo("baseline2", "Baseline II: potential field + saturated feedback (eqs. 32-33)",
                                Baseline2Config, BaselineII),
}


def controller_names() -> list[str]:
    """Registered controller names."""
    return list(CONTROLLERS)


def make_controller(name: str, params: Mapping[str, Any], ctx: ControlContext) -> Controller:
    """Build a registered controller from its parameters (validated by its config type)."""
    return build_registered("controller", CONTROLLERS, name, params, ctx)
