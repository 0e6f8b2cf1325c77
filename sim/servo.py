"""The arm's servo chain between the companion computer and MuJoCo's position actuators:
the 500 Hz DYNAMIXEL bus (a command arrives `bus_latency_ticks` late), the servo's profile
generator (joint speed limit) and the firmware's integral action on its own encoder error
(4096 counts per turn). The P and D parts of the XM430 position loop and its 4.1 N.m torque
limit are the MJCF's position actuators (class "servo"), so MuJoCo integrates them implicitly.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from amc.sim.config import ServoConfig

__all__ = ["ServoBus", "COUNTS_PER_RAD"]

COUNTS_PER_RAD = 4096.0 / (2.0 * math.pi)
"""XM430 encoder counts per radian."""


class ServoBus:
    """Turns joint commands into position-actuator targets, one control tick at a time.

    Args:
        cfg: bus and firmware settings.
        q0: initial joint positions [rad], shape (n,).
        dt: control tick [s].
    """

    def __init__(self, cfg: ServoConfig, q0: np.ndarray, dt: float) -> None:
        q0 = np.array(q0, float)
        self._queue: deque[np.ndarray] = deque([q0.copy() for _ in range(cfg.bus_latency_ticks)])
        self.target = q0.copy()
        """Where the profile generator currently is [rad]."""
        self.integral = np.zeros_like(q0)
        """The firmware integrator's offset on the target [rad]."""
        self._max_step = cfg.profile_velocity * dt
        self._ki_dt = cfg.integral_rate * dt

    def step(self, q_cmd: np.ndarray, q_true: np.ndarray) -> np.ndarray:
        """Send q_cmd [rad]; return the actuator targets [rad] for this tick given the true
        joint positions q_true [rad] (read through the servo's own encoder)."""
        if self._queue:
            self._queue.append(np.array(q_cmd, float))
            arrived = self._queue.popleft()
        else:
            arrived = np.asarray(q_cmd, float)
        # (np.minimum/np.maximum: np.clip's Python wrapper costs more than the work on 4 numbers)
        step = arrived - self.target
        self.target += np.minimum(np.maximum(step, -self._max_step, out=step), self._max_step, out=step)
        enc = np.rint(q_true * COUNTS_PER_RAD) * (1.0 / COUNTS_PER_RAD)
        self.integral += self._ki_dt * (self.target - enc)
        np.minimum(np.maximum(self.integral, -0.3, out=self.integral), 0.3, out=self.integral)
        return self.target + self.integral
