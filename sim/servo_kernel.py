"""The servo bus's tick (sim/servo.py `ServoBus.step`: the bus latency's ring, the profile's step
limit, the encoder's rint(counts) / counts, the firmware integral clipped to +-0.3 rad) as one
compiled loop (numba), the same IEEE operations in the same order as the scalar Python form it
replaced (tests/sim/test_kernels.py keeps that form and compares, bit for bit): `np.rint` rounds half
to even as Python's `round`, and a zero count keeps the sign of its encoder reading.

Compiled once per install and CPU and cached on disk (sim/jit.py); loaded when a bus is made.
"""

from __future__ import annotations

import math

import numpy as np

from amc.sim.jit import compiled

__all__ = ["step"]


@compiled
def step(q_cmd: np.ndarray, q_true: np.ndarray, state: np.ndarray, slot: int, max_step: float, ki_dt: float,
         counts_per_rad: float, rad_per_count: float, out: np.ndarray) -> int:
    """Write this tick's actuator targets into `out` (n,), stepping `state` (latency + 2, n: the bus's
    ring of commands, the oldest at `slot`, then the profile's target, then the integral) in place;
    returns the ring's next slot."""
    latency = state.shape[0] - 2
    n = state.shape[1]
    hi = max_step
    lo = -hi
    for i in range(n):
        if latency:
            sent = state[slot, i]                  # the command sent `latency` ticks ago
            state[slot, i] = q_cmd[i]
        else:
            sent = q_cmd[i]
        s = sent - state[latency, i]
        t = state[latency, i] + (hi if s > hi else (lo if s < lo else s))
        state[latency, i] = t
        counts = q_true[i] * counts_per_rad
        r = np.rint(counts)
        enc = r * rad_per_count if r != 0.0 else math.copysign(0.0, counts)
        v = state[latency + 1, i] + (t - enc) * ki_dt
        v = 0.3 if v > 0.3 else (-0.3 if v < -0.3 else v)
        state[latency + 1, i] = v
        out[i] = t + v
    return (slot + 1) % latency if latency else 0
