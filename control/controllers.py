"""Arm controllers behind one interface, picked by name from one registry.

A controller turns a measurement and the world-frame reference window (plus, optionally, a
forecast of the UAV pose) into a joint command. Adding one is one class plus one registry line.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping, Protocol

import numpy as np

from control.baselines import Baseline1Config, Baseline2Config, BaselineI, BaselineII
from control.frames import world_to_arm_base
from control.kinematics import ARM, ArmModel
from control.mpc import MPCConfig, MPCController
from control.registry import build_registered
from control.types import ArmCommand, Forecast, Measurement, ReferenceWindow

__all__ = ["Controller", "ControlContext", "ControllerInfo", "JointHold", "CONTROLLERS", "make_controller",
           "controller_names", "SafeRegion"]


@dataclass(frozen=True)
class SafeRegion:
    """The arm's safe workspace as a convex polytope in F_Delta: A p <= b [m] is inside.

    Each row of A is a unit outward normal, so b - A p is the distance [m] to that face.
    """

    A: np.ndarray
    """Outward unit normals, shape (m, 3)."""
    b: np.ndarray
    """Offsets [m], shape (m,)."""

    def distances(self, p: np.ndarray) -> np.ndarray:
        """Signed distance [m] of point(s) p (..., 3) to each face, shape (..., m): positive inside."""
        return self.b - np.asarray(p) @ self.A.T

    def contains(self, p: np.ndarray, margin: float = 0.0) -> bool:
        """True if p is inside with at least `margin` [m] to every face."""
        return bool(np.all(self.distances(p) >= margin))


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
