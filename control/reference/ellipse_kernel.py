"""The ellipse reference's window (control/reference/trajectories.py `_Ellipse.sample`) as one
compiled loop (numba).

A tick samples the reference at the N + 1 = 21 times of the MPC's horizon: in numpy a dozen calls
on (21, 3) arrays (7 us), each costing more in its call than in its numbers. The loop makes the
same IEEE operations on the same operands, element by element (w t, libm's sin and cos, which are
numpy's bits for float64 here: tested, then the products and sums in the numpy form's order, no
`fastmath`, no fused multiply-add contraction), and each sine and cosine once per time instead of
once per axis.

Compiled once per install and CPU and cached on disk as the predictors' loops (control/predict/
jit.py); imported by the ellipse's first sample, not by `amc` itself.
"""

from __future__ import annotations

import math

import numpy as np

from amc.control.predict.jit import compiled

__all__ = ["ellipse_window"]


@compiled
def ellipse_window(t: np.ndarray, c: np.ndarray, ax: np.ndarray, bx: np.ndarray, r: float, w: float, pos: np.ndarray,
                   vel: np.ndarray) -> None:
    """pos[i] = ((sin(w t_i) ax + cos(w t_i) bx) r) + c and vel[i] = (cos(w t_i) ax - sin(w t_i)
    bx) (r w), in place, for t (k,) [s], c, ax, bx (3,), pos and vel (k, 3)."""
    rw = r * w
    for i in range(t.shape[0]):
        wt = t[i] * w
        s, co = math.sin(wt), math.cos(wt)
        for j in range(3):
            pos[i, j] = (s * ax[j] + co * bx[j]) * r + c[j]
            vel[i, j] = (co * ax[j] - s * bx[j]) * rw
