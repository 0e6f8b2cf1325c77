"""The supervisor's end-effector error (control/supervisor.py `Supervisor._signals`: the forward
kinematics of the measured joints, then P_b + R P_Delta + R S p - P_e^d) as one compiled loop
(numba).

In Python it is the z-y-y-y arm's product of exponentials in scalar code (`ArmModel._poe_zyyy`)
and two 3 x 3 BLAS products with their conversions (about 5 us a tick). The loop makes the same
IEEE operations in the same order: the kinematics as `_poe_zyyy` writes them (libm's sin and cos),
R v as OpenBLAS's 3 x 3 matrix-vector kernel forms it here, fma(r2, v2, fma(r0, v0, r1 v1)) per
row (control/predict/jit.py `fma`; tested), the sums left to right; its own bits depend on no CPU
feature.

Compiled once per install and CPU and cached on disk as the predictors' loops (control/predict/
jit.py); loaded when a supervisor is made, not by `amc` itself.
"""

from __future__ import annotations

import math

import numpy as np

from amc.control.predict.jit import compiled, fma

__all__ = ["ee_error"]


@compiled
def ee_error(q: np.ndarray, pts: np.ndarray, t0: np.ndarray, rot: np.ndarray, uav_pos: np.ndarray,
             p_delta: np.ndarray, ref: np.ndarray) -> tuple[float, float, float]:
    """P_b + R P_Delta + R S p - P_e^d [m] for the z-y-y-y arm at joints q (4,) [rad]: pts (4, 3),
    t0 (3,) its joint points and home point (`_Cached.points_t`, `t0_t`), rot R_FLU^W (3, 3),
    uav_pos P_b (3,), p_delta P_Delta^FLU (3,), ref P_e^d (3,); S = diag(1, -1, -1)."""
    # ArmModel._poe_zyyy without the moved axes, operation for operation
    th = q[0]
    sn, cs = math.sin(th), math.cos(th)
    a = pts[0, 2]
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = cs, -sn, 0.0, sn, cs, 0.0, 0.0, 0.0, cs + (1.0 - cs)
    px, py, pz = 0.0, 0.0, a - r22 * a
    for i in range(1, 4):
        bx, bz = pts[i, 0], pts[i, 2]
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
    x, y, z = t0[0], t0[1], t0[2]
    ex = r00 * x + r01 * y + r02 * z + px
    ey = r10 * x + r11 * y + r12 * z + py
    ez = r20 * x + r21 * y + r22 * z + pz
    v0, v1, v2 = ex, -ey, -ez
    p0, p1, p2 = p_delta[0], p_delta[1], p_delta[2]
    out0 = uav_pos[0] + fma(rot[0, 2], p2, fma(rot[0, 0], p0, rot[0, 1] * p1)) \
        + fma(rot[0, 2], v2, fma(rot[0, 0], v0, rot[0, 1] * v1)) - ref[0]
    out1 = uav_pos[1] + fma(rot[1, 2], p2, fma(rot[1, 0], p0, rot[1, 1] * p1)) \
        + fma(rot[1, 2], v2, fma(rot[1, 0], v0, rot[1, 1] * v1)) - ref[1]
    out2 = uav_pos[2] + fma(rot[2, 2], p2, fma(rot[2, 0], p0, rot[2, 1] * p1)) \
        + fma(rot[2, 2], v2, fma(rot[2, 0], v0, rot[2, 1] * v1)) - ref[2]
    return out0, out1, out2
