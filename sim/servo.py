"""The arm's servo chain between the companion computer and MuJoCo's position actuators:
the 500 Hz DYNAMIXEL bus (a command arrives `bus_latency_ticks` late), the servo's profile
generator (joint speed limit) and the firmware's integral action on its own encoder error
(4096 counts per turn). The P and D parts of the XM430 position loop and its 4.1 N.m torque
limit are the MJCF's position actuators (class "servo"), so MuJoCo integrates them implicitly.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from amc.sim.config import ServoConfig

__all__ = ["ServoBus", "COUNTS_PER_RAD"]

COUNTS_PER_RAD = 4096.0 / (2.0 * math.pi)
"""XM430 encoder counts per radian."""
_RAD_PER_COUNT = 1.0 / COUNTS_PER_RAD


class ServoBus:
    """Turns joint commands into position-actuator targets, one control tick at a time.

    Args:
        cfg: bus and firmware settings.
        q0: initial joint positions [rad], shape (n,).
        dt: control tick [s].
    """

    def __init__(self, cfg: ServoConfig, q0: np.ndarray, dt: float) -> None:
        q0 = np.array([float(v) for v in q0])
        latency = cfg.bus_latency_ticks
        self.state = np.vstack([np.tile(q0, (latency, 1)), q0, np.zeros(len(q0))])
        """The bus's and the firmware's state [rad], (latency + 2, n), stepped in place by the compiled
        step (sim/servo_kernel.py): the commands on the bus (rows 0 to latency - 1, the oldest at
        `slot`, it arrives next), where the profile generator is (row latency) and the integrator's
        offset on it (the last row)."""
        self.slot = 0
        self.max_step = cfg.profile_velocity * dt
        """The profile's largest step in a tick [rad]."""
        self.ki_dt = cfg.integral_rate * dt
        """The firmware integrator's gain times the tick [-]."""
        _load()

    @property
    def target(self) -> np.ndarray:
        """Where the profile generator currently is [rad], shape (n,) (a new array)."""
        return self.state[-2].copy()

    @property
    def integral(self) -> np.ndarray:
        """The firmware integrator's offset on the target [rad], shape (n,) (a new array)."""
        return self.state[-1].copy()

    def step(self, q_cmd: np.ndarray, q_true: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Send q_cmd [rad]; return the actuator targets [rad] for this tick given the true
        joint positions q_true [rad] (read through the servo's own encoder), written into `out`
        when given (e.g. MjData.ctrl's servo entries; float64), else a new array.

        One compiled loop on the n = 4 joints (sim/servo_kernel.py), element by element the
        operations of the array form: step clipped to the profile's, the encoder's rint(q counts) /
        counts, the integral clipped to +-0.3 rad."""
        if type(q_cmd) is not np.ndarray or q_cmd.dtype != np.float64:
            q_cmd = np.array([float(v) for v in q_cmd])
        if type(q_true) is not np.ndarray or q_true.dtype != np.float64:
            q_true = np.asarray(q_true, float)
        if out is None:
            out = np.empty(self.state.shape[1])
        self.slot = _K.step(q_cmd, q_true, self.state, self.slot, self.max_step, self.ki_dt, COUNTS_PER_RAD,
                            _RAD_PER_COUNT, out)
        return out


_K: Any = None
"""sim/servo_kernel.py once `_load` has imported it: it loads numba, so the first bus does, not
`amc`'s import."""


def _load() -> None:
    """Import the compiled step and load it (from numba's cache after the first install)."""
    global _K
    if _K is None:
        from amc.sim import servo_kernel as k

        z = np.zeros(4)
        k.step(z, z, np.zeros((3, 4)), 0, 0.1, 0.1, COUNTS_PER_RAD, _RAD_PER_COUNT, np.zeros(4))
        _K = k
