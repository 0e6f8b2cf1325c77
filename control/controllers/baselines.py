"""The paper's two comparison controllers (Appendix, eqs. 31-33), world frame.

Both compute a joint-rate command qdot_re from the end-effector tracking error
DeltaP_e = P_e - P_e^d [m] (world), where P_e is the forward kinematics of the *measured* UAV
pose and encoders (as the paper does), and integrate it: q_cmd <- q_cmd + dt qdot_re.

T2 = R_Delta^W J_v(q) maps joint rates to the world end-effector velocity [m/rad] (the arm's
part of the aerial manipulator Jacobian, eq. 9; the UAV's own motion is what the feedback rejects).
With DeltaP_e = P_e - P_e^d, -T2^T DeltaP_e and -T2^+ DeltaP_e both reduce the error:
d/dt DeltaP_e = T2 qdot = -beta T2 T2^T DeltaP_e, with T2 T2^T positive definite.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from amc.control.arm.kinematics import QDOT_MAX, damped_pinv, pinv_kernel
from amc.control.controllers.base import ControlContext
from amc.control.frames import arm_base_pose
from amc.control.types import ArmCommand, Forecast, Measurement, ReferenceWindow
from amc.control.validate import ControlConfigError, check_number

__all__ = ["QDOT_MAX", "Baseline1Config", "Baseline2Config", "BaselineI", "BaselineII", "end_effector_world", "sat"]


@dataclass(frozen=True)
class Baseline1Config:
    """Baseline I (eq. 31) gains.

    With the arm's J_v singular values 0.09..0.4 m/rad over its working poses, beta = 200 gives
    error decay rates beta sigma^2 of about 1.6..32 1/s: the fastest direction stays below the
    servos' ~7 Hz (44 rad/s) position bandwidth, the slowest is what Jacobian-transpose feedback
    gives.
    """

    beta: float = 200.0
    """Error feedback gain beta [rad/(m^2 s)]."""

    def __post_init__(self) -> None:
        check_number("baseline1.beta", self.beta, 0.0, 1e4)


@dataclass(frozen=True)
class Baseline2Config:
    """Baseline II (eqs. 32-33) gains, from two measurable figures of this vehicle:

    - k = 0.2 m/s, the largest correction speed of the sat term, covers the hovering UAV's peak
      speed (about 0.2 m/s at the calibrated 19 mm mean error; a smaller k saturates and falls
      behind the floating base: k = 0.1 m/s doubles the error);
    - a = 100 1/m saturates at 1 cm, so the linear loop gain k a = 20 1/s stays half the servos'
      ~44 rad/s (7 Hz) position bandwidth, as for Baseline I.
    The potential Pi = Kp max(0, |DeltaP|^2 - zeta)^L acts beyond sqrt(zeta) = 1 cm only; Kp = 1e6
    keeps its gradient moderate up to 5 cm (alpha T2^T grad Pi about 0.5 rad/s there); a
    larger Kp (L = 3 grows as |DeltaP|^5) destabilises the loop after a gust.
    Measured sensitivity (setpoint mission, seed 0): k a = 60 1/s (k = 0.3, a = 200) reaches
    1.8 mm mean error in this simulation, whose servos never chatter into a protective stop.
    """

    alpha: float = 1.0
    """Potential-gradient gain alpha [rad^2/s] (T2^T grad Pi is in 1/rad)."""
    k: float = 0.2
    """Saturated-feedback gain k [m/s]."""
    a: float = 100.0
    """Saturation slope a [1/m]: sat(a DeltaP) saturates at |DeltaP_i| = 1/a."""
    kp: float = 1e6
    """Potential constant Kp [1/m^(2L)] (Pi is dimensionless)."""
    zeta: float = 1e-4
    """Potential dead zone zeta [m^2]."""
    L: int = 3
    """Potential exponent L >= 3 [-]."""

    def __post_init__(self) -> None:
        check_number("baseline2.alpha", self.alpha, 0.0, 1e4)
        check_number("baseline2.k", self.k, 0.0, 10.0)
        check_number("baseline2.a", self.a, 1e-3, 1e6)
        check_number("baseline2.kp", self.kp, 0.0, 1e15)
        check_number("baseline2.zeta", self.zeta, 0.0, 1.0)
        if not isinstance(self.L, int) or isinstance(self.L, bool) or not 3 <= self.L <= 10:
            raise ControlConfigError("baseline2.L", self.L, "must be an integer in [3, 10]")


def sat(x: np.ndarray) -> np.ndarray:
    """Element-wise saturation to [-1, 1]."""
    return np.clip(x, -1.0, 1.0)


def end_effector_world(arm: Any, q: np.ndarray, uav_pos: np.ndarray, uav_rot: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """(P_e world [m] shape (3,), T2 = R_Delta^W J_v(q) [m/rad] shape (3, 4)) from the UAV pose
    (P_b [m], R_FLU^W) and joint positions q [rad] (eqs. 7-9)."""
    p, jv = arm.position_and_jacobian(q)
    origin, rot = arm_base_pose(uav_pos, uav_rot)
    return origin + rot @ p, rot @ jv


class _JointRateBaseline:
    """Shared state: integrate qdot_re into the joint command, starting from the measured joints."""

    name = ""

    def __init__(self, ctx: "ControlContext") -> None:
        pinv_kernel()       # loaded now, not in the flight's first tick
        self.dt = float(ctx.dt)
        self.arm = ctx.arm
        self._arm_tool: Any = None
        self._q_cmd = np.zeros(4)
        self.last_error = np.zeros(3)
        """DeltaP_e of the last tick, world [m], shape (3,)."""
        self.last_qdot = np.zeros(4)
        """qdot_re of the last tick [rad/s], shape (4,)."""

    def reset(self, meas: Measurement, ref: ReferenceWindow) -> None:
        self._q_cmd = np.array(meas.q, float)

    def _tool_arm(self, tool: tuple[float, float, float]) -> Any:
        if self._arm_tool is None or self._arm_tool.tool != tuple(tool):
            self._arm_tool = self.arm.with_tool(tool)
        return self._arm_tool

    def qdot(self, t2: np.ndarray, dp: np.ndarray, vd: np.ndarray) -> np.ndarray:
        """qdot_re [rad/s], shape (4,), from T2 (3, 4), DeltaP_e (3,) [m] and Pdot_e^d (3,) [m/s]."""
        raise NotImplementedError

    def step(self, meas: Measurement, ref: ReferenceWindow, forecast: Forecast | None) -> ArmCommand:
        arm = self.arm if ref.tool is None else self._tool_arm(ref.tool)   # the point the reference is for
        p_e, t2 = end_effector_world(arm, np.asarray(meas.q, float), meas.uav_pos, meas.uav_rot)
        dp = p_e - ref.pos[0]
        # the servos' speed and the joint limits bound what any command can do (XM430 46 rpm)
        qd = np.clip(self.qdot(t2, dp, ref.vel[0]), -QDOT_MAX, QDOT_MAX)
        self._q_cmd = np.clip(self._q_cmd + self.dt * qd, self.arm.q_min, self.arm.q_max)
        self.last_error, self.last_qdot = dp, qd
        return ArmCommand(q=self._q_cmd.copy(), gripper=ref.gripper)

    def stats(self) -> dict[str, Any]:
        return {}


class BaselineI(_JointRateBaseline):
    """Eq. 31: qdot_re = T2^+ Pdot_e^d - beta T2^T DeltaP_e (error feedback, [23])."""

    name = "baseline1"

    def __init__(self, cfg: Baseline1Config, ctx: "ControlContext") -> None:
        super().__init__(ctx)
        self.cfg = cfg

    def qdot(self, t2: np.ndarray, dp: np.ndarray, vd: np.ndarray) -> np.ndarray:
        return damped_pinv(t2) @ vd - self.cfg.beta * (t2.T @ dp)


class BaselineII(_JointRateBaseline):
    """Eqs. 32-33: qdot_re = T2^+ Pdot_e^d - alpha T2^T grad Pi - k T2^+ sat(a DeltaP_e),
    Pi = Kp max(0, |DeltaP_e|^2 - zeta)^L (potential field, [24])."""

    name = "baseline2"

    def __init__(self, cfg: Baseline2Config, ctx: "ControlContext") -> None:
        super().__init__(ctx)
        self.cfg = cfg

    def grad_potential(self, dp: np.ndarray) -> np.ndarray:
        """grad Pi = 2 L Kp max(0, |dp|^2 - zeta)^(L-1) dp, shape (3,)."""
        c = self.cfg
        excess = max(0.0, float(dp @ dp) - c.zeta)
        return 2.0 * c.L * c.kp * excess ** (c.L - 1) * dp

    def qdot(self, t2: np.ndarray, dp: np.ndarray, vd: np.ndarray) -> np.ndarray:
        c = self.cfg
        pinv = damped_pinv(t2)
        return pinv @ vd - c.alpha * (t2.T @ self.grad_potential(dp)) - c.k * (pinv @ sat(c.a * dp))
