"""The damped pseudo-inverse of a 3 x 4 Jacobian (control/arm/kinematics.py `damped_pinv`, the
MPC's and the baselines' tick) as one compiled loop (numba).

In numpy it is two BLAS products (J J^T and J^T (J J^T + d^2 I)^-1), a dozen scalar operations
in Python for the 3 x 3 adjugate and an array built from nine floats: 4 us, most of it calls. The
loop gives the bits of that form through OpenBLAS here (tested): both products as its chains of
fused multiply-adds (control/predict/jit.py `fma`), the adjugate as written.

Compiled once per install and CPU and cached on disk as the predictors' loops (control/predict/
jit.py); imported by `damped_pinv`'s first call on a 3 x 4 Jacobian, not by `amc` itself.
"""

from __future__ import annotations

import numpy as np

from amc.control.predict.jit import compiled, fma

__all__ = ["damped_pinv_3x4"]


@compiled
def damped_pinv_3x4(j: np.ndarray, damping: float, out: np.ndarray) -> None:
    """out (4, 3) = J^T (J J^T + damping^2 I)^-1 for J (3, 4)."""
    g = np.empty((3, 3))
    for a in range(3):
        for b in range(a, 3):
            acc = j[a, 0] * j[b, 0]
            for k in range(1, 4):
                acc = fma(j[a, k], j[b, k], acc)
            g[a, b] = acc
    d2 = damping * damping
    a, b, c = g[0, 0] + d2, g[0, 1], g[0, 2]
    e, f, i = g[1, 1] + d2, g[1, 2], g[2, 2] + d2
    c00, c01, c02 = e * i - f * f, c * f - b * i, b * f - c * e
    c11, c12, c22 = a * i - c * c, b * c - a * f, a * e - b * b
    r = 1.0 / (a * c00 + b * c01 + c * c02)
    inv = np.empty((3, 3))
    inv[0, 0], inv[0, 1], inv[0, 2] = c00 * r, c01 * r, c02 * r
    inv[1, 0], inv[1, 1], inv[1, 2] = c01 * r, c11 * r, c12 * r
    inv[2, 0], inv[2, 1], inv[2, 2] = c02 * r, c12 * r, c22 * r
    for k in range(4):
        for col in range(3):
            out[k, col] = fma(j[2, k], inv[2, col], fma(j[1, k], inv[1, col], j[0, k] * inv[0, col]))
