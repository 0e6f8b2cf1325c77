"""The sensors' sample (sim/sensors.py `SensorSuite.sample`; its scalar Python form, kept in
tests/sim/test_kernels.py as `_sample_python`: noise sums, the complementary filter, the attitude
noise's rotation, the encoders' quantisation, six small arrays) as one compiled loop (numba).

The loop makes the same IEEE operations in the same order as the Python form, with libm's atan2,
asin, sin, cos and tan (CPython's math module calls the same functions) and `np.rint` for the
encoders (round half to even, as Python's `round`; a zero keeps its sign). CPython's `math.hypot`
is its own algorithm, not libm's (they differ in the last bit in about 0.1 % of cases here), so the
one hypot of the tick comes in from Python (`h`). Where the Python form raises on a diverged state
(math.sin of an infinite roll), the loop gives NaN.

Compiled once per install and CPU and cached on disk (sim/jit.py); loaded when a sensor suite is
made (`SensorSuite.__init__`), not in a flight's first tick.
"""

from __future__ import annotations

import math

import numpy as np

from amc.sim.jit import compiled

__all__ = ["sample", "DISABLED", "LEVELLING", "FILTERING"]

DISABLED, LEVELLING, FILTERING = 0, 1, 2
"""`mode`: noise off (roll and pitch are the truth's), the filter's first sample, the filter running."""


@compiled
def _quantise(v: np.ndarray, step: float, out: np.ndarray, at: int) -> None:
    if step <= 0.0:
        for i in range(len(v)):
            out[at + i] = v[i]
        return
    inv = 1.0 / step
    for i in range(len(v)):
        x = v[i] * inv
        r = np.rint(x)
        out[at + i] = r * step if r != 0.0 else math.copysign(0.0, x)


@compiled
def sample(pos: np.ndarray, quat: np.ndarray, gyro: np.ndarray, accel: np.ndarray, q: np.ndarray,
           qd: np.ndarray, block: np.ndarray, k: int, par: np.ndarray, roll: float, pitch: float, mode: int,
           h: float, out: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw), the readings' arrays written into `out` end to end: mocap position (3),
    mocap quaternion (4), gyro (3), accelerometer (3), q (len q), qd (len qd) (`out` has 13 + len q +
    len qd entries); roll and pitch the filter's new state from its old (`roll`, `pitch`); yaw the
    mocap quaternion's. `block[k]` is the tick's 12 scaled noise samples, `par` (alpha, dt, q_step,
    qd_step, gyro bias x 3), `h` the hypot of the filter's accelerometer pair (`SensorSuite.sample`)."""
    nq = len(q)
    g0 = gyro[0] + par[4] + block[k, 6]
    g1 = gyro[1] + par[5] + block[k, 7]
    g2 = gyro[2] + par[6] + block[k, 8]
    a0, a1, a2 = accel[0], accel[1], accel[2]
    ax, ay, az = a0 + block[k, 9], a1 + block[k, 10], a2 + block[k, 11]
    w, x, y, z = quat[0], quat[1], quat[2], quat[3]
    if mode == DISABLED:
        roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
        s = 2.0 * (w * y - z * x)
        pitch = math.asin(1.0 if s > 1.0 else (-1.0 if s < -1.0 else s))
    elif mode == LEVELLING:
        roll = math.atan2(a1, a2)
        pitch = math.atan2(-a0, h)
    else:
        roll_acc = math.atan2(ay, az)
        pitch_acc = math.atan2(-ax, h)
        sr, cr = math.sin(roll), math.cos(roll)
        tp = math.tan(pitch)
        roll_rate = g0 + (sr * g1 + cr * g2) * tp
        pitch_rate = cr * g1 - sr * g2
        al, dt = par[0], par[1]
        roll = al * (roll + roll_rate * dt) + (1.0 - al) * roll_acc
        pitch = al * (pitch + pitch_rate * dt) + (1.0 - al) * pitch_acc
    hx, hy, hz = 0.5 * block[k, 3], 0.5 * block[k, 4], 0.5 * block[k, 5]
    qw, qx = w - x * hx - y * hy - z * hz, w * hx + x + y * hz - z * hy
    qy, qz = w * hy - x * hz + y + z * hx, w * hz + x * hy - y * hx + z
    inv = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    qw, qx, qy, qz = qw * inv, qx * inv, qy * inv, qz * inv
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    out[0], out[1], out[2] = pos[0] + block[k, 0], pos[1] + block[k, 1], pos[2] + block[k, 2]
    out[3], out[4], out[5], out[6] = qw, qx, qy, qz
    out[7], out[8], out[9] = g0, g1, g2
    out[10], out[11], out[12] = ax, ay, az
    _quantise(q, par[2], out, 13)
    _quantise(qd, par[3], out, 13 + nq)
    return roll, pitch, yaw
