"""The MPC's reference along the forecast (paper eq. 10 per forecast pose: control/frames.py
`world_to_arm_base_along`) as one compiled loop (numba).

In numpy the (N, 3, 3) stacks of poses go through `matmul` twice, and a stacked matmul makes one
BLAS call per pose: 2 N calls on 3 x 3 matrices (about 5 us at N = 20, against well under a
microsecond for the arithmetic); the element-wise numpy form (broadcast products and sums over the
stack) is no faster. The loop gives the bits of `world_to_arm_base_along` through OpenBLAS here
(tested): R_i P_Delta as OpenBLAS's matrix-vector kernel forms it, each entry a chain of fused
multiply-adds (control/predict/jit.py `fma`), then the plain sums (p_i - o_i) R_i (the
vector-matrix kernel's order: no fused operation) times S's signs. The loop's own bits depend on
no CPU feature (the fused operation is LLVM's, in software where the CPU has none).

Compiled once per install and CPU and cached on disk as the predictors' loops (control/predict/
jit.py); imported by the MPC controller when one is made, not by `amc` itself.
"""

from __future__ import annotations

import numpy as np

from amc.control.predict.jit import compiled, fma

__all__ = ["reference_along"]


@compiled
def reference_along(p_world: np.ndarray, uav_pos: np.ndarray, uav_rot: np.ndarray, p_delta: np.ndarray,
                    signs: np.ndarray, out: np.ndarray) -> None:
    """out[i] = ((p_i - (P_b,i + R_i p_delta)) R_i) * signs for p_world, uav_pos (N, 3) [m] and
    uav_rot (N, 3, 3), p_delta (3,) [m] (P_Delta^FLU) and signs (3,) (the diagonal of S =
    R_Delta^FLU), out (N, 3) [m]: `world_to_arm_base_along`."""
    p0, p1, p2 = p_delta[0], p_delta[1], p_delta[2]
    for i in range(p_world.shape[0]):
        r = uav_rot[i]
        ox = uav_pos[i, 0] + fma(r[0, 2], p2, fma(r[0, 1], p1, r[0, 0] * p0))
        oy = uav_pos[i, 1] + fma(r[1, 2], p2, fma(r[1, 1], p1, r[1, 0] * p0))
        oz = uav_pos[i, 2] + fma(r[2, 2], p2, fma(r[2, 1], p1, r[2, 0] * p0))
        dx, dy, dz = p_world[i, 0] - ox, p_world[i, 1] - oy, p_world[i, 2] - oz
        for k in range(3):
            out[i, k] = ((dx * r[0, k] + dy * r[1, k]) + dz * r[2, k]) * signs[k]
