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
_RAD_PER_COUNT = 1.0 / COUNTS_PER_RAD


class ServoBus:
    """Turns joint commands into position-actuator targets, one control tick at a time.

    Args:
        cfg: bus and firmware settings.
        q0: initial joint positions [rad], shape (n,).
        dt: control tick [s].
    """

    def __init__(self, cfg: ServoConfig, q0: np.ndarray, dt: float) -> None:
        q0 = [float(v) for v in q0]
        self._ring = [list(q0) for _ in range(cfg.bus_latency_ticks)]
        """Commands on the bus, the oldest at `_slot` (it arrives next) [rad], (latency) lists of n."""
        self._slot = 0
        self._target = list(q0)
        self._integral = [0.0] * len(q0)
        self._max_step = cfg.profile_velocity * dt
        self._ki_dt = cfg.integral_rate * dt

    @property
    def target(self) -> np.ndarray:
        """Where the profile generator currently is [rad], shape (n,) (a new array)."""
        return np.array(self._target)

    @property
    def integral(self) -> np.ndarray:
        """The firmware integrator's offset on the target [rad], shape (n,) (a new array)."""
        return np.array(self._integral)

    def step(self, q_cmd: np.ndarray, q_true: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Send q_cmd [rad]; return the actuator targets [rad] for this tick given the true
        joint positions q_true [rad] (read through the servo's own encoder), written into `out`
        when given (e.g. MjData.ctrl's servo entries), else a new array.

        Scalar Python on the n = 4 joints (numpy's per-call cost dominates on 4 numbers); element by
        element the operations of the array form: step clipped to the profile's, the encoder's
        rint(q counts) / counts, the integral clipped to +-0.3 rad."""
        cmd = q_cmd.tolist() if isinstance(q_cmd, np.ndarray) else [float(v) for v in q_cmd]
        ring = self._ring
        if ring:
            k = self._slot
            sent = ring[k]                  # the command sent `latency` ticks ago
            ring[k] = cmd
            self._slot = (k + 1) % len(ring)
        else:
            sent = cmd
        hi = self._max_step
        lo = -hi
        ki_dt = self._ki_dt
        target, integral = self._target, self._integral
        res = []
        for i, q in enumerate(q_true.tolist()):
            step = sent[i] - target[i]
            t = target[i] + (hi if step > hi else (lo if step < lo else step))
            target[i] = t
            counts = q * COUNTS_PER_RAD
            try:
                r = round(counts)                      # half to even, as np.rint
            except (ValueError, OverflowError):        # a diverged state: NaN / inf go on as in numpy
                r = counts
            enc = r * _RAD_PER_COUNT if r else math.copysign(0.0, counts)   # np.rint keeps a zero's sign
            v = integral[i] + (t - enc) * ki_dt
            v = 0.3 if v > 0.3 else (-0.3 if v < -0.3 else v)
            integral[i] = v
            res.append(t + v)
        if out is None:
            return np.array(res)
        out[:] = res
        return out
