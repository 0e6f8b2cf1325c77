"""What the companion computer derives from the raw sensor readings: the Measurement every
controller and predictor sees. The attitude is converted once per tick here (rotation matrix and
roll / pitch / yaw from the same motion-capture quaternion)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from amc.control.types import Measurement

__all__ = ["MeasurementAdapter", "estimation_kernel"]


class MeasurementAdapter:
    """Turns sim sensor readings into control's Measurement: what the companion computer
    derives from the raw sensors (velocity by differencing motion capture, low-passed at ~25 Hz;
    the attitude from motion capture, which the ground station streams to the companion computer;
    the IMU filter's roll/pitch is the autopilot's, recorded for comparison)."""

    def __init__(self, dt: float, corner_hz: float = 25.0) -> None:
        self.dt = dt
        self.alpha = 1.0 - math.exp(-2.0 * math.pi * corner_hz * dt)
        self._state = np.zeros(7)
        """The velocity filter: the last position [m], the filtered velocity [m/s], 1.0 once a
        position has been seen (control/estimation_kernel.py `measure`)."""
        # load the compiled tick now, not in the flight's first tick (numba), on scratch state
        estimation_kernel().measure(np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(7), 0.002, 0.5, 0.0,
                                    np.empty(3), np.empty((3, 3)), np.empty(3))

    def __call__(self, r: Any) -> Measurement:
        """One tick's measurement from the raw readings `r` (amc.sim.sensors.Readings: mocap_pos [m],
        mocap_quat (w, x, y, z), mocap_yaw [rad], gyro [rad/s], q [rad], qd [rad/s], gripper [m]).

        control/estimation_kernel.py's `measure`: vel += alpha ((p - prev) / dt - vel) element by
        element, the rotation matrix with control/frames.py `quat_to_mat`'s bits, roll and pitch from
        it (yaw is the reading's, of the same quaternion), written into three new arrays (the
        measurement owns them: runner, recorders and the sequencer keep measurements)."""
        p = r.mocap_pos
        vel, rot, rpy = _empty(3), _empty((3, 3)), _empty(3)
        estimation_kernel().measure(p, r.mocap_quat, self._state, self.dt, self.alpha, r.mocap_yaw, vel, rot, rpy)
        return Measurement(r.t, p, vel, rot, rpy, r.gyro, r.q, r.qd, r.gripper)


_empty = np.empty

_kernel: Any = None
"""control/estimation_kernel.py once `estimation_kernel` has loaded it."""


def estimation_kernel() -> Any:
    """control/estimation_kernel.py (the adapter's tick and predictor `none`'s held forecast),
    imported on first use (it loads numba), then kept."""
    global _kernel
    if _kernel is None:
        from amc.control import estimation_kernel as k

        _kernel = k
    return _kernel
