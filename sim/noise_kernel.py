"""The rotors' noisy thrust (sim/lab.py `Lab.step`: ColouredNoise.step, then each rotor's command plus
its noise clamped to [0, rotor_max]) as one compiled loop (numba), the same IEEE operations in the
same order as the Python forms it replaced (tests/sim/test_kernels.py compares them, bit for bit).

Compiled once per install and CPU and cached on disk (sim/jit.py); loaded when a noise source is made.
"""

from __future__ import annotations

import numpy as np

from amc.sim.jit import compiled

__all__ = ["add_clamped"]


@compiled
def add_clamped(value: np.ndarray, a: float, scaled: np.ndarray, k: int, base: np.ndarray, top: float,
                out: np.ndarray) -> None:
    """value = a value + scaled[k] in place (the noise's step), then out = base + value clamped to
    [0, top] as `0.0 if v <= 0.0 else v`, then `top if v > top else v` (a NaN passes through)."""
    for i in range(len(value)):
        v = value[i] * a
        v += scaled[k, i]
        value[i] = v
        f = base[i] + v
        f = 0.0 if f <= 0.0 else f
        out[i] = top if f > top else f
