"""Sensors as the hardware has them (paper Section V-B):

- motion capture (OptiTrack): pose of the marker frame, sub-millimetre and sub-0.1-degree noise.
  The autopilot uses its position and yaw only (paper Section V-B); the companion computer gets
  the whole pose from the ground station;
- IMU (MPU-9250 on an STM32F4): gyro with a constant per-run bias and white noise, accelerometer
  with white noise; roll and pitch come from a complementary filter fusing the two;
- joint encoders (DYNAMIXEL XM430): position quantised to 0.088 deg, velocity to 0.229 rpm.

All noise is drawn from one seeded generator in blocks, so a run is reproducible bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from amc.sim.config import SensorConfig

__all__ = ["Readings", "SensorSuite", "quat_to_euler"]


@dataclass(frozen=True, slots=True, init=False)
class Readings:
    """One sample of every sensor, at the control rate. World frame is MuJoCo's (z up), body
    frame FLU; see control/frames.py for the conventions."""

    t: float
    """Sample time [s]."""
    mocap_pos: np.ndarray
    """Marker-frame position in the world frame [m], shape (3,)."""
    mocap_quat: np.ndarray
    """Marker-frame attitude from motion capture, world-from-body (w, x, y, z), shape (4,)."""
    mocap_yaw: float
    """Yaw of mocap_quat [rad]."""
    roll: float
    """Roll from the complementary filter [rad]."""
    pitch: float
    """Pitch from the complementary filter [rad]."""
    gyro: np.ndarray
    """Body angular rate [rad/s], shape (3,)."""
    accel: np.ndarray
    """Specific force in the body frame [m/s^2], shape (3,)."""
    q: np.ndarray
    """Joint positions from the encoders [rad], shape (4,)."""
    qd: np.ndarray
    """Joint velocities from the encoders [rad/s], shape (4,)."""
    gripper: float
    """Gripper opening, finger to finger [m]."""

    def __init__(self, t: float, mocap_pos: np.ndarray, mocap_quat: np.ndarray, mocap_yaw: float, roll: float,
                 pitch: float, gyro: np.ndarray, accel: np.ndarray, q: np.ndarray, qd: np.ndarray,
                 gripper: float) -> None:
        # made every tick: each field through its slot's setter (_READINGS_SET, below the class), not
        # dataclass's object.__setattr__(self, name, value) per field; still frozen
        s = _READINGS_SET
        s[0](self, t); s[1](self, mocap_pos); s[2](self, mocap_quat); s[3](self, mocap_yaw)  # noqa: E702
        s[4](self, roll); s[5](self, pitch); s[6](self, gyro); s[7](self, accel)  # noqa: E702
        s[8](self, q); s[9](self, qd); s[10](self, gripper)  # noqa: E702


_READINGS_SET = tuple(Readings.__dict__[f.name].__set__ for f in fields(Readings))


def quat_to_euler(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """ZYX Euler angles (roll, pitch, yaw) [rad] of a world-from-body quaternion (w, x, y, z)."""
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    pitch = math.asin(1.0 if s > 1.0 else (-1.0 if s < -1.0 else s))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


class SensorSuite:
    """Turns the true state into what the robot measures.

    Args:
        cfg: sensor configuration.
        rng: the sensors' own generator.
        dt: sample period [s].
    """

    _CHANNELS = 12  # 3 mocap position, 3 mocap attitude, 3 gyro, 3 accelerometer

    def __init__(self, cfg: SensorConfig, rng: np.random.Generator, dt: float) -> None:
        self.cfg = cfg
        self.rng = rng
        self.dt = dt
        self._on = bool(cfg.enabled)
        on = 1.0 if cfg.enabled else 0.0
        self._scale = on * np.array(
            [cfg.mocap_pos_noise] * 3 + [cfg.mocap_att_noise] * 3 + [cfg.gyro_noise] * 3 + [cfg.accel_noise] * 3
        )
        self.gyro_bias = on * rng.normal(0.0, cfg.gyro_bias, 3) if cfg.gyro_bias > 0 else np.zeros(3)
        self._bias = tuple(self.gyro_bias.tolist())
        self._alpha = cfg.complementary_tau / (cfg.complementary_tau + dt)
        self._q_step = cfg.encoder_resolution if cfg.enabled else 0.0
        self._qd_step = cfg.encoder_velocity_resolution if cfg.enabled else 0.0
        self.block = np.empty((0, self._CHANNELS))
        """The scaled noise samples being used, (1000, 12) (`next_row` gives this tick's row)."""
        self._k = 0
        self.params = np.array([self._alpha, dt, self._q_step, self._qd_step, *self._bias], float)
        """The compiled sample's parameters (sim/sensors_kernel.py: alpha, dt, q_step, qd_step, gyro bias x 3)."""
        self.roll = 0.0
        self.pitch = 0.0
        self.initialised = False
        """Whether the complementary filter has had its levelling sample."""
        _load()

    def with_config(self, cfg: SensorConfig) -> "SensorSuite":
        """A suite with another configuration that keeps this one's generator and the attitude
        filter's state (no jump in roll and pitch when noise is switched in flight)."""
        new = SensorSuite(cfg, self.rng, self.dt)
        new.roll, new.pitch = self.roll, self.pitch
        new.initialised = self.initialised
        return new

    def next_row(self) -> int:
        """The block's row of this tick's 12 noise samples (a new block drawn when one is used up)."""
        if self._k >= len(self.block):
            self.block = self.rng.standard_normal((1000, self._CHANNELS)) * self._scale
            self._k = 0
        k = self._k
        self._k = k + 1
        return k

    def sample(self, t: float, pos: np.ndarray, quat: np.ndarray, gyro: np.ndarray, accel: np.ndarray,
               q: np.ndarray, qd: np.ndarray, gripper: float) -> Readings:
        """Measure the true state: marker position [m], world-from-body quaternion (w, x, y, z),
        true body rate [rad/s], true specific force [m/s^2], joint positions [rad] and velocities
        [rad/s], gripper opening [m]; float64 arrays.

        One compiled loop (sim/sensors_kernel.py) with the bits of its scalar Python form (kept in
        tests/sim/test_kernels.py, `_sample_python`); the readings'
        arrays are views of one new array. The filter's one hypot is CPython's, here. (The ideal
        lab's tick does all this in sim/lab_kernel.py `sense`, the same loop.)"""
        k = self.next_row()
        block = self.block
        if not self._on:
            mode, h = _K.DISABLED, 0.0
        elif not self.initialised:
            mode, h = _K.LEVELLING, math.hypot(accel.item(1), accel.item(2))
        else:
            mode, h = _K.FILTERING, math.hypot(accel.item(1) + block.item(k, 10), accel.item(2) + block.item(k, 11))
        out = np.empty(13 + len(q) + len(qd))
        roll, pitch, yaw = _K.sample(pos, quat, gyro, accel, q, qd, block, k, self.params, self.roll, self.pitch, mode, h,
                                     out)
        self.roll, self.pitch = roll, pitch
        self.initialised = True
        e = 13 + len(q)
        return Readings(t, out[0:3], out[3:7], yaw, roll, pitch, out[7:10], out[10:13], out[13:e], out[e:], gripper)

    def mode(self) -> int:
        """The compiled sample's `mode` for the next sample (sim/sensors_kernel.py: noise off, the
        filter's levelling sample, the filter running)."""
        if not self._on:
            return _K.DISABLED
        return _K.FILTERING if self.initialised else _K.LEVELLING


_K: Any = None
"""sim/sensors_kernel.py once `_load` has imported it: it loads numba, so the first sensor suite
does, not `amc`'s import."""


def _load() -> None:
    """Import the compiled sample and load it (from numba's cache after the first install)."""
    global _K
    if _K is None:
        from amc.sim import sensors_kernel as k

        z3, z4 = np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0])
        k.sample(z3, z4, z3, np.array([0.0, 0.0, 9.81]), np.zeros(4), np.zeros(4), np.zeros((1, 12)), 0,
                 np.zeros(7), 0.0, 0.0, k.FILTERING, 1.0, np.empty(21))
        _K = k
