"""The arm's servo chain between the companion computer and MuJoCo's position actuators:
the 500 Hz DYNAMIXEL bus (a command arrives `bus_latency_ticks` late), the servo's profile
generator (joint speed limit) and the firmware's integral action on its own encoder error
(4096 counts per turn). The P and D parts of the XM430 position loop and its 4.1 N.m torque
limit are the MJCF's position actuators (class "servo"), so MuJoCo integrates them implicitly.
"""

from __future__ import annotations

import math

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
        self._ring = np.tile(q0, (cfg.bus_latency_ticks, 1))
        """Commands on the bus, the oldest at `_slot` (it arrives next) [rad], shape (latency, n)."""
        self._slot = 0
        self.target = q0.copy()
        """Where the profile generator currently is [rad]."""
        self.integral = np.zeros_like(q0)
        """The firmware integrator's offset on the target [rad]."""
        self._max_step = cfg.profile_velocity * dt
        self._ki_dt = cfg.integral_rate * dt
        self._step = np.empty_like(q0)
        self._enc = np.empty_like(q0)

    def step(self, q_cmd: np.ndarray, q_true: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Send q_cmd [rad]; return the actuator targets [rad] for this tick given the true
        joint positions q_true [rad] (read through the servo's own encoder), written into `out`
        when given (e.g. MjData.ctrl's servo entries), else a new array."""
        step = self._step
        ring = self._ring
        if len(ring):
            k = self._slot
            np.subtract(ring[k], self.target, out=step)     # the command sent `latency` ticks ago
            ring[k] = q_cmd
            self._slot = (k + 1) % len(ring)
        else:
            np.subtract(q_cmd, self.target, out=step)
        # (np.minimum/np.maximum: np.clip's Python wrapper costs more than the work on 4 numbers)
        self.target += np.minimum(np.maximum(step, -self._max_step, out=step), self._max_step, out=step)
        enc = np.multiply(q_true, COUNTS_PER_RAD, out=self._enc)
        np.rint(enc, out=enc)
        enc *= 1.0 / COUNTS_PER_RAD
        np.subtract(self.target, enc, out=enc)
        enc *= self._ki_dt
        self.integral += enc
        np.minimum(np.maximum(self.integral, -0.3, out=self.integral), 0.3, out=self.integral)
        return np.add(self.target, self.integral, out=out)
