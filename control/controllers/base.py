"""The interface every arm controller implements, what it may know, and the joint hold.

A controller turns a measurement and the world-frame reference window (plus, optionally, a
forecast of the UAV pose) into a joint command.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Protocol

import numpy as np

from amc.control.arm.kinematics import ARM, ArmModel
from amc.control.frames import world_to_arm_base
from amc.control.types import ArmCommand, Forecast, Measurement, ReferenceWindow, SafeRegion

__all__ = ["Controller", "ControlContext", "ControllerInfo", "HoldConfig", "JointHold"]


@dataclass(frozen=True)
class ControlContext:
    """What every controller may know at construction: the control period, the nominal hover
    pose, the arm model and the safe workspace."""

    dt: float
    """Control period [s]."""
    hover_pos: np.ndarray
    """Nominal UAV hover position, world frame [m], shape (3,)."""
    hover_yaw: float
    """Nominal hover yaw [rad]."""
    arm: ArmModel = ARM
    safe_region: SafeRegion | None = None
    """Safe workspace in F_Delta (None: unconstrained, for tests)."""


class Controller(Protocol):
    """The interface every arm controller implements."""

    name: str

    def reset(self, meas: Measurement, ref: ReferenceWindow) -> None:
        """Start (or restart) from the current measurement, without a jump in the command."""

    def step(self, meas: Measurement, ref: ReferenceWindow, forecast: Forecast | None) -> ArmCommand:
        """One control tick."""

    def stats(self) -> dict[str, Any]:
        """Counters for metrics.json (solves, failures, ...); empty if none."""


@dataclass(frozen=True)
class HoldConfig:
    """Joint hold: no parameters beyond the nominal hover pose it solves for."""

    tool_pitch: float | None = None
    """Tool pitch q2+q3+q4 to solve for [rad]; None keeps the initial configuration's."""


class JointHold:
    """Holds the joint pose that puts the end-effector on the reference at *nominal* hover (the
    UAV exactly at its setpoint, level). No feedback on the floating base: it shows the paper's
    error amplification (Section III-C)."""

    name = "hold"

    def __init__(self, cfg: HoldConfig, ctx: ControlContext) -> None:
        self.cfg = cfg
        self.arm = ctx.arm
        self.hover_pos = np.asarray(ctx.hover_pos, float)
        c, s = np.cos(ctx.hover_yaw), np.sin(ctx.hover_yaw)
        self.hover_rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        self._q = np.zeros(4)
        self._target: np.ndarray | None = None

    def reset(self, meas: Measurement, ref: ReferenceWindow) -> None:
        # hold the joints where they are until the reference moves: no jump when switched to in
        # flight (at a mission's start they already are the nominal-hover pose)
        self._q = np.array(meas.q, float)
        self._target = np.array(ref.pos[0], float)

    def _solve(self, p_world: np.ndarray) -> np.ndarray:
        p_delta = world_to_arm_base(p_world, self.hover_pos, self.hover_rot)
        return self.arm.ik(p_delta, q_init=self._q, tool_pitch=self.cfg.tool_pitch)

    def step(self, meas: Measurement, ref: ReferenceWindow, forecast: Forecast | None) -> ArmCommand:
        target = ref.pos[0]
        if self._target is None or not (target[0] == self._target[0] and target[1] == self._target[1]
                                        and target[2] == self._target[2]):
            self._q = self._solve(target)
            self._target = target.copy()
        return ArmCommand(q=self._q.copy(), gripper=ref.gripper)

    def stats(self) -> dict[str, Any]:
        return {}


@dataclass(frozen=True)
class ControllerInfo:
    """A registry entry: how to build a controller and what its config type is."""

    name: str
    description: str
    config_type: type
    build: Callable[[Any, ControlContext], Controller]
    """Called as build(config, context)."""
