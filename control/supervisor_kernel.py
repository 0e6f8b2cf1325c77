"""The supervisor's tick on the flying path (control/supervisor.py `Supervisor._signals`) as one
compiled loop (numba): the end-effector error (the forward kinematics of the measured joints, then
P_b + R P_Delta + R S p - P_e^d), the oscillation detector's update on it, the largest joint
rate, the tilt and the distance from the hover point; and the detector's update alone
(`osc_update`, for arms that are not z-y-y-y, whose error stays in Python).

In Python the error is the z-y-y-y arm's product of exponentials in scalar code
(`ArmModel._poe_zyyy`) and two 3 x 3 BLAS products with their conversions, the detector and the
other signals some 3-4 us of scalar Python a tick. The loop makes the same IEEE operations in the
same order: the kinematics as `_poe_zyyy` writes them (libm's sin and cos), R v as OpenBLAS's
3 x 3 matrix-vector kernel forms it here, fma(r2, v2, fma(r0, v0, r1 v1)) per row
(control/predict/jit.py `fma`; tested), the detector and the norms as the scalar Python forms they
replaced (tests/control/test_supervisor_kernel.py keeps those as the oracle), the sums left to
right, libm's acos for the tilt; its own bits depend on no CPU feature.

The detector's state is one float64 array (`OSC_SIZE`), owned by `_OscillationDetector`:
its coefficients a_hp, a_lp, a_ms, dt, then whether it has seen an input (1.0) or not (0.0), the
last input x, the two high-pass stages, the band-passed y (three each), the mean squares of y and
of its rate.

Compiled once per install and CPU and cached on disk as the predictors' loops (control/predict/
jit.py); loaded and warmed when a supervisor is made, not by `amc` itself.
"""

from __future__ import annotations

import math

import numpy as np

from amc.control.predict.jit import compiled, fma

__all__ = ["fly_signals", "osc_update", "OSC_SIZE", "OSC_STATE", "GEOM_ROWS"]

OSC_SIZE = 19
"""Length of the detector's state array."""
OSC_STATE = 4
"""Index of its first state element (before it: a_hp, a_lp, a_ms, dt); a reset zeroes from here."""
GEOM_ROWS = 7
"""Rows of `fly_signals`' geometry array (7, 3): the arm's four joint points and its home point
(`_Cached.points_t`, `t0_t`), P_Delta^FLU, the hover setpoint."""

_RAD_TO_DEG = 180.0 / math.pi
"""CPython's math.degrees multiplies by this constant."""
_TWO_PI = 2.0 * math.pi


@compiled
def osc_update(st: np.ndarray, x0: float, x1: float, x2: float) -> tuple[float, float]:
    """The oscillation detector's update with the input (x0, x1, x2) [m], in place on its state
    st (`OSC_SIZE`,): (RMS of the band-passed input [m], its frequency [Hz], 0 before any energy)."""
    a_hp, a_lp, a_ms, dt = st[0], st[1], st[2], st[3]
    if st[4] == 0.0:         # the first input after a reset is its own predecessor
        p0, p1, p2 = x0, x1, x2
    else:
        p0, p1, p2 = st[5], st[6], st[7]
    h0, h1, h2 = st[8], st[9], st[10]
    g0, g1, g2 = st[11], st[12], st[13]
    y0, y1, y2 = st[14], st[15], st[16]
    n0, n1, n2 = a_hp * (h0 + x0 - p0), a_hp * (h1 + x1 - p1), a_hp * (h2 + x2 - p2)
    m0, m1, m2 = a_hp * (g0 + n0 - h0), a_hp * (g1 + n1 - h1), a_hp * (g2 + n2 - h2)
    z0, z1, z2 = y0 + a_lp * (m0 - y0), y1 + a_lp * (m1 - y1), y2 + a_lp * (m2 - y2)
    r0, r1, r2 = (z0 - y0) / dt, (z1 - y1) / dt, (z2 - y2) / dt
    ms = st[17] + a_ms * ((z0 * z0 + z1 * z1 + z2 * z2) - st[17])
    ms_rate = st[18] + a_ms * ((r0 * r0 + r1 * r1 + r2 * r2) - st[18])
    st[4] = 1.0
    st[5], st[6], st[7] = x0, x1, x2
    st[8], st[9], st[10] = n0, n1, n2
    st[11], st[12], st[13] = m0, m1, m2
    st[14], st[15], st[16] = z0, z1, z2
    st[17], st[18] = ms, ms_rate
    hz = math.sqrt(ms_rate / ms) / _TWO_PI if ms > 0.0 else 0.0
    return math.sqrt(ms), hz


@compiled
def fly_signals(q: np.ndarray, qd: np.ndarray, rot: np.ndarray, uav_pos: np.ndarray, ref_pos: np.ndarray,
                geom: np.ndarray, st: np.ndarray) -> tuple[float, float, int, float, float, float, float]:
    """One tick's signals for the z-y-y-y arm at joints q (4,) [rad], joint rates qd (4,) [rad/s],
    attitude R_FLU^W rot (3, 3), UAV position P_b uav_pos (3,) [m], the reference window's
    positions ref_pos (n, 3) (P_e^d = ref_pos[0]), geometry geom (`GEOM_ROWS`, 3); the error
    e = P_b + R P_Delta + R S p - P_e^d (S = diag(1, -1, -1)) goes through the detector, whose state
    st it updates (and which keeps e as its last input, st[5:8]).

    Returns (|e| [m], the largest |qd| [rad/s], its joint 1-4 (the last of equal ones), the tilt
    [deg], |P_b - hover| [m], the band RMS [m], its frequency [Hz]): `SupervisorSignals`' fields."""
    # ArmModel._poe_zyyy without the moved axes, operation for operation
    th = q[0]
    sn, cs = math.sin(th), math.cos(th)
    a = geom[0, 2]
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = cs, -sn, 0.0, sn, cs, 0.0, 0.0, 0.0, cs + (1.0 - cs)
    px, py, pz = 0.0, 0.0, a - r22 * a
    for i in range(1, 4):
        bx, bz = geom[i, 0], geom[i, 2]
        th = q[i]
        sn, cs = math.sin(th), math.cos(th)
        ux, uz = bx - (cs * bx + sn * bz), bz - (cs * bz - sn * bx)
        px += r00 * ux + r02 * uz
        py += r10 * ux + r12 * uz
        pz += r20 * ux + r22 * uz
        k = cs + (1.0 - cs)
        r00, r01, r02 = r00 * cs - r02 * sn, r01 * k, r00 * sn + r02 * cs
        r10, r11, r12 = r10 * cs - r12 * sn, r11 * k, r10 * sn + r12 * cs
        r20, r21, r22 = r20 * cs - r22 * sn, r21 * k, r20 * sn + r22 * cs
    x, y, z = geom[4, 0], geom[4, 1], geom[4, 2]
    ex = r00 * x + r01 * y + r02 * z + px
    ey = r10 * x + r11 * y + r12 * z + py
    ez = r20 * x + r21 * y + r22 * z + pz
    v0, v1, v2 = ex, -ey, -ez
    p0, p1, p2 = geom[5, 0], geom[5, 1], geom[5, 2]
    u0, u1, u2 = uav_pos[0], uav_pos[1], uav_pos[2]
    e0 = u0 + fma(rot[0, 2], p2, fma(rot[0, 0], p0, rot[0, 1] * p1)) \
        + fma(rot[0, 2], v2, fma(rot[0, 0], v0, rot[0, 1] * v1)) - ref_pos[0, 0]
    e1 = u1 + fma(rot[1, 2], p2, fma(rot[1, 0], p0, rot[1, 1] * p1)) \
        + fma(rot[1, 2], v2, fma(rot[1, 0], v0, rot[1, 1] * v1)) - ref_pos[0, 1]
    e2 = u2 + fma(rot[2, 2], p2, fma(rot[2, 0], p0, rot[2, 1] * p1)) \
        + fma(rot[2, 2], v2, fma(rot[2, 0], v0, rot[2, 1] * v1)) - ref_pos[0, 2]
    # the largest |rate|, the last joint of equal ones (NaN never wins; all NaN: -1, joint 1)
    rate, j = -1.0, 0
    for i in range(qd.shape[0]):
        w = abs(qd[i])
        if w >= rate:
            rate, j = w, i
    # acos(max(-1, min(1, R_22))) as CPython's min and max take them (a NaN gives 1.0)
    c = rot[2, 2]
    m = c if c < 1.0 else 1.0
    m = m if m > -1.0 else -1.0
    tilt = math.acos(m) * _RAD_TO_DEG
    dx, dy, dz = u0 - geom[6, 0], u1 - geom[6, 1], u2 - geom[6, 2]
    rms, hz = osc_update(st, e0, e1, e2)
    # |v| as sqrt(v0^2 + v1^2 + v2^2), summed in order: the bits of sqrt(v @ v)
    return (math.sqrt(e0 * e0 + e1 * e1 + e2 * e2), rate, j + 1, tilt, math.sqrt(dx * dx + dy * dy + dz * dz),
            rms, hz)
