"""Types that cross the control/ boundary: what the companion computer measures and commands.

All world-frame quantities are in MuJoCo's z-up world frame; see control/frames.py.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["SafeRegion", "Measurement", "ArmCommand", "Forecast", "ReferenceWindow"]

@dataclass(frozen=True, slots=True)
class Measurement:
    """What the robot measures at one control tick."""

    t: float
    """Time [s]."""
    uav_pos: np.ndarray
    """UAV reference point P_b, world frame [m], shape (3,) (motion capture)."""
    uav_vel: np.ndarray
    """UAV velocity, world frame [m/s], shape (3,) (differenced motion capture)."""
    uav_rot: np.ndarray
    """R_FLU^W, shape (3, 3): roll/pitch from the IMU filter, yaw from motion capture."""
    uav_rpy: np.ndarray
    """The same attitude as ZYX Euler angles (roll, pitch, yaw) [rad], shape (3,)."""
    uav_omega: np.ndarray
    """Body angular rate (FLU) [rad/s], shape (3,) (gyro)."""
    q: np.ndarray
    """Joint positions [rad], shape (4,) (encoders)."""
    qd: np.ndarray
    """Joint velocities [rad/s], shape (4,) (encoders)."""
    gripper: float
    """Gripper opening, finger to finger [m]."""
    ee_mocap: np.ndarray | None = None
    """The end-effector's marker cluster as motion capture streams it through the ground station:
    its site position [m] then frame (row-major R, tool x along the pen), shape (12,), as of the
    last frame received; None where the end-effector carries no markers (the ideal lab)."""


@dataclass(frozen=True, slots=True)
class ArmCommand:
    """What the companion computer sends to the arm's servos."""

    q: np.ndarray
    """Joint position command [rad], shape (4,)."""
    gripper: float = 0.02
    """Gripper opening command, finger to finger [m]."""


@dataclass(frozen=True)
class Forecast:
    """Predicted UAV poses at steps 1..N ahead of the measurement time."""

    t0: float
    """Time of the measurement the forecast starts from [s]."""
    dt: float
    """Step between forecast samples [s]."""
    pos: np.ndarray
    """Predicted P_b, world frame [m], shape (N, 3)."""
    rot: np.ndarray
    """Predicted R_FLU^W, shape (N, 3, 3)."""


@dataclass(frozen=True, slots=True)
class ReferenceWindow:
    """The desired end-effector trajectory over the horizon, world frame.

    Row 0 is the current time t, row i is t + i dt (i = 0..N).
    """

    t: float
    """Time of row 0 [s]."""
    dt: float
    """Step between rows [s]."""
    pos: np.ndarray
    """Desired end-effector position P_e^d [m], shape (N + 1, 3)."""
    vel: np.ndarray
    """Desired end-effector velocity [m/s], shape (N + 1, 3)."""
    gripper: float = 0.02
    """Desired gripper opening [m]."""
    tool: tuple[float, float, float] | None = None
    """The point whose path `pos` and `vel` describe, as an offset from the end-effector point in
    the tool frame [m] (e.g. the tip of a held pen: `ArmModel.tool`); None: the end-effector point."""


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
