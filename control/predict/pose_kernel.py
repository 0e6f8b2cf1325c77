"""The learned predictors' forecast poses (control/predict/features.py `forecast_from_increments`):
the position increments rotated from the heading frame and added to the measured position, and
roll / pitch / yaw increments added to the measured angles and turned into rotation matrices, as
one compiled loop (numba).

In numpy this is two dozen element-wise calls on (20, 3) arrays (`euler_to_mats`), each costing
more in its call than in its 20 numbers, and a (20, 3) x (3, 3) BLAS product; the loop does the
same IEEE operations in the same order (the angles' sum, libm's cos and sin, each entry's products
and one sum or difference, no `fastmath`, no fused multiply-add contraction), so its bits are
`euler_to_mats`'s (tested); the position is the BLAS product's order, each entry a chain of fused
multiply-adds (jit.fma, the bits OpenBLAS gives here: tested), then the sum with the position.

Compiled once per install and CPU and cached on disk as control/predict/rls_kernel.py's loops
(control/predict/jit.py); imported by
`forecast_from_increments` on its first call, not by `amc` itself.
"""

from __future__ import annotations

import math

import numpy as np

from amc.control.predict.jit import compiled, fma

__all__ = ["poses_from_increments"]


@compiled
def poses_from_increments(pos0: np.ndarray, heading: np.ndarray, rpy0: np.ndarray, inc: np.ndarray, pos: np.ndarray,
                          rpy: np.ndarray, rot: np.ndarray) -> None:
    """pos[k] = pos0 + heading inc[k, 0:3], rpy[k] = rpy0 + inc[k, 3:6] and rot[k] = Rz(yaw)
    Ry(pitch) Rx(roll) of it, in place.

    Args:
        pos0: the measured position [m], shape (3,).
        heading: heading frame -> world, shape (3, 3).
        rpy0: the measured roll, pitch, yaw [rad], shape (3,).
        inc: the pose increments (n, 6), columns 0-2 the heading-frame position's [m], 3-5 the
            angles' [rad].
        pos: out, the forecast positions [m], shape (n, 3) (the bits of pos0 + inc[:, 0:3] @
            heading.T with OpenBLAS's fused products).
        rpy: out, the forecast angles [rad], shape (n, 3).
        rot: out, their rotations, shape (n, 3, 3) (`euler_to_mats`'s formula and bits).
    """
    r0, p0, y0 = rpy0[0], rpy0[1], rpy0[2]
    for k in range(inc.shape[0]):
        x, y, z = inc[k, 0], inc[k, 1], inc[k, 2]
        for j in range(3):
            pos[k, j] = pos0[j] + fma(z, heading[j, 2], fma(y, heading[j, 1], x * heading[j, 0]))
        roll = r0 + inc[k, 3]
        pitch = p0 + inc[k, 4]
        yaw = y0 + inc[k, 5]
        rpy[k, 0] = roll
        rpy[k, 1] = pitch
        rpy[k, 2] = yaw
        cr, cp, cy = math.cos(roll), math.cos(pitch), math.cos(yaw)
        sr, sp, sy = math.sin(roll), math.sin(pitch), math.sin(yaw)
        cysp = cy * sp
        sysp = sy * sp
        rot[k, 0, 0] = cy * cp
        rot[k, 0, 1] = cysp * sr - sy * cr
        rot[k, 0, 2] = cysp * cr + sy * sr
        rot[k, 1, 0] = sy * cp
        rot[k, 1, 1] = sysp * sr + cy * cr
        rot[k, 1, 2] = sysp * cr - cy * sr
        rot[k, 2, 0] = -sp
        rot[k, 2, 1] = cp * sr
        rot[k, 2, 2] = cp * cr
