"""The learned predictors' measured-state features (control/predict/features.py `StateFeatures.step`)
as one compiled loop (numba).

In numpy a tick's features are a dozen calls on 3- and 4-vectors and two BLAS products (the
heading rotation, 3 x 3 by 3, and the quadratic fit, 3 x W by W x 3), each costing more in its
call than in its numbers. The loop gives the bits of the numpy form through OpenBLAS here
(tested): the heading rotation of a transposed (Fortran-order) matrix as the plain sums
((r0 x0 + r1 x1) + r2 x2) that OpenBLAS's kernel for it forms, the fit as its chains of fused
multiply-adds over the window, oldest sample first (control/predict/jit.py `fma`), the angle
wrapped with Python's float modulo, the filters as written; its own bits depend on no CPU feature.
"""

from __future__ import annotations

import numpy as np

from amc.control.predict.jit import compiled, fma

__all__ = ["features_step"]


@compiled
def features_step(ref_rot_t: np.ndarray, ref_pos: np.ndarray, ref_yaw: float, fit: np.ndarray, alpha: float,
                  dt: float, fresh: bool, have_prev: bool, uav_pos: np.ndarray, uav_rpy: np.ndarray,
                  omega: np.ndarray, q: np.ndarray, qd: np.ndarray, hist: np.ndarray, est: np.ndarray,
                  filt: np.ndarray, pose: np.ndarray, x: np.ndarray) -> None:
    """One tick of `StateFeatures.step` in place: pose (6,), the history hist (W, 3), the fit est
    (3, 3), the filters filt (3, 4): rows qd_prev, f1, f2 (qd_prev read only if have_prev), x (30,)."""
    d0, d1, d2 = uav_pos[0] - ref_pos[0], uav_pos[1] - ref_pos[1], uav_pos[2] - ref_pos[2]
    for i in range(3):
        pose[i] = (ref_rot_t[i, 0] * d0 + ref_rot_t[i, 1] * d1) + ref_rot_t[i, 2] * d2
    pose[3] = uav_rpy[0]
    pose[4] = uav_rpy[1]
    pose[5] = (uav_rpy[2] - ref_yaw + np.pi) % (2.0 * np.pi) - np.pi
    w = hist.shape[0]
    if fresh:
        for k in range(w):
            for j in range(3):
                hist[k, j] = pose[j]
    else:
        for k in range(w - 1):
            for j in range(3):
                hist[k, j] = hist[k + 1, j]
        for j in range(3):
            hist[w - 1, j] = pose[j]
    for i in range(3):
        for j in range(3):
            acc = fit[i, 0] * hist[0, j]
            for k in range(1, w):
                acc = fma(fit[i, k], hist[k, j], acc)
            est[i, j] = acc
    if have_prev:
        for i in range(4):
            filt[1, i] += alpha * ((qd[i] - filt[0, i]) / dt - filt[1, i])
            filt[2, i] += alpha * (filt[1, i] - filt[2, i])
    for i in range(4):
        filt[0, i] = qd[i]
    for j in range(3):
        x[j] = pose[j]
        x[3 + j] = est[1, j]
        x[6 + j] = pose[3 + j]
        x[9 + j] = omega[j]
        x[24 + j] = est[0, j] - pose[j]
        x[27 + j] = est[2, j]
    for i in range(4):
        x[12 + i] = q[i]
        x[16 + i] = qd[i]
        x[20 + i] = filt[2, i]
