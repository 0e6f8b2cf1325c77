"""The autopilot's tick (sim/autopilot.py `Autopilot.tick`: the position loop every fifth tick, the
attitude loop, the mixer) as one compiled loop (numba).

Scalar Python, it was some 3 us a tick of attribute look-ups and float boxing. The loop makes the
same IEEE operations in the same order (libm's sin, cos and atan2, as CPython's math module), the
clamps as Python's `min` and `max` compare (a NaN passes through), the yaw wrap as Python's float
`%` (fmod, then the divisor's sign). tests/sim/test_kernels.py keeps the scalar Python form and
compares the two, bit for bit.

Compiled once per install and CPU and cached on disk (sim/jit.py); loaded when an autopilot is
made, not in a flight's first tick.
"""

from __future__ import annotations

import math

import numpy as np

from amc.sim.jit import compiled

__all__ = ["tick", "STATE", "PARAMS", "HAS_PREV", "PREV", "VEL", "INT_POS", "INT_ATT", "THRUST", "ROLL_SP",
           "PITCH_SP", "AZ", "ROTOR_CMD", "DT_ATT", "DT_POS", "SETPOINT", "YAW_SP", "TS", "RS", "GAINS",
           "MAX_TILT", "INERTIA", "MASS", "FMAX", "MIX"]

GRAVITY = 9.81
# the state vector's entries
HAS_PREV, PREV, VEL, INT_POS, INT_ATT, THRUST, ROLL_SP, PITCH_SP, AZ, ROTOR_CMD = 0, 1, 4, 7, 10, 13, 14, 15, 16, 17
STATE = 21
# the parameter vector's entries; GAINS: kp_xy, kd_xy, ki_xy, kp_z, kd_z, ki_z, kp_att, kd_att, ki_att,
# kp_yaw, kd_yaw, ki_yaw
DT_ATT, DT_POS, SETPOINT, YAW_SP, TS, RS, GAINS, MAX_TILT, INERTIA, MASS, FMAX, MIX = 0, 1, 2, 5, 6, 7, 8, 20, 21, 24, 25, 26
PARAMS = 42


@compiled
def _clamp(v: float, lo: float, hi: float) -> float:
    """min(max(v, lo), hi) as Python's builtins give it (the first argument kept on a tie or a NaN)."""
    if lo > v:
        v = lo
    if hi < v:
        v = hi
    return v


@compiled
def _position_loop(st: np.ndarray, par: np.ndarray, pos: np.ndarray) -> None:
    if st[HAS_PREV] == 0.0:
        st[PREV], st[PREV + 1], st[PREV + 2] = pos[0], pos[1], pos[2]
        st[HAS_PREV] = 1.0
    dt = par[DT_POS]
    for i in range(3):
        raw = (pos[i] - st[PREV + i]) / dt
        st[VEL + i] += 0.5 * (raw - st[VEL + i])
        st[PREV + i] = pos[i]
    ex = par[SETPOINT] - pos[0]
    ey = par[SETPOINT + 1] - pos[1]
    ez = par[SETPOINT + 2] - pos[2]
    st[INT_POS] = _clamp(st[INT_POS] + ex * dt, -0.5, 0.5)
    st[INT_POS + 1] = _clamp(st[INT_POS + 1] + ey * dt, -0.5, 0.5)
    st[INT_POS + 2] = _clamp(st[INT_POS + 2] + ez * dt, -1.0, 1.0)
    vx, vy, vz = st[VEL], st[VEL + 1], st[VEL + 2]
    ts = par[TS]
    g = GAINS
    ax = ts * (par[g] * ex - par[g + 1] * vx + par[g + 2] * st[INT_POS])
    ay = ts * (par[g] * ey - par[g + 1] * vy + par[g + 2] * st[INT_POS + 1])
    az = GRAVITY + ts * (par[g + 3] * ez - par[g + 4] * vz + par[g + 5] * st[INT_POS + 2])
    low = 0.3 * GRAVITY
    if low > az:
        az = low
    cy, sy = math.cos(par[YAW_SP]), math.sin(par[YAW_SP])
    ax_h = cy * ax + sy * ay
    ay_h = -sy * ax + cy * ay
    pitch = math.atan2(ax_h, az)
    roll = math.atan2(-ay_h * math.cos(pitch), az)
    lim = par[MAX_TILT]
    st[PITCH_SP] = _clamp(pitch, -lim, lim)
    st[ROLL_SP] = _clamp(roll, -lim, lim)
    st[AZ] = az


@compiled
def tick(st: np.ndarray, par: np.ndarray, position: bool, pos: np.ndarray, roll: float, pitch: float, yaw: float,
         rates: np.ndarray) -> None:
    """One attitude-loop step (after the position loop when `position`) on the state `st` (STATE,) in
    place, from the parameters `par` (PARAMS,); the rotor commands land in st[ROTOR_CMD:]."""
    if position:
        _position_loop(st, par, pos)
    er = st[ROLL_SP] - roll
    ep = st[PITCH_SP] - pitch
    ey = par[YAW_SP] - yaw
    two_pi = 2.0 * math.pi
    m = np.fmod(ey + math.pi, two_pi)           # Python's float %: fmod (exact), then the divisor's sign
    if m != 0.0:
        if m < 0.0:
            m += two_pi
    else:
        m = 0.0
    ey = m - math.pi
    dt = par[DT_ATT]
    st[INT_ATT] = _clamp(st[INT_ATT] + er * dt, -0.2, 0.2)
    st[INT_ATT + 1] = _clamp(st[INT_ATT + 1] + ep * dt, -0.2, 0.2)
    st[INT_ATT + 2] = _clamp(st[INT_ATT + 2] + ey * dt, -0.3, 0.3)
    p, q, r = rates[0], rates[1], rates[2]
    rs = par[RS]
    g = GAINS
    tx = par[INERTIA] * rs * (par[g + 6] * er + par[g + 8] * st[INT_ATT] - par[g + 7] * p)
    ty = par[INERTIA + 1] * rs * (par[g + 6] * ep + par[g + 8] * st[INT_ATT + 1] - par[g + 7] * q)
    tz = par[INERTIA + 2] * rs * (par[g + 9] * ey + par[g + 11] * st[INT_ATT + 2] - par[g + 10] * r)
    tilt = math.cos(roll) * math.cos(pitch)
    if 0.5 > tilt:
        tilt = 0.5
    f = par[MASS] * st[AZ] / tilt
    st[THRUST] = f
    fmax = par[FMAX]
    for i in range(4):
        k = MIX + 4 * i
        v = par[k] * f + par[k + 1] * tx + par[k + 2] * ty + par[k + 3] * tz
        st[ROTOR_CMD + i] = 0.0 if v < 0.0 else (fmax if v > fmax else v)
