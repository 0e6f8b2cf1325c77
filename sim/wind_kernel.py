"""The fans' wind of the ideal lab (sim/disturbances.py `WindField.wind_at`: each fan's gusts'
`ColouredNoise.step`, then `Fan.velocity` and `Fan.mean_speed`, summed on the steady wind) as one
compiled loop (numba), the same IEEE operations in the same order as the numpy and Python forms it
replaces (tests/sim/test_kernels.py compares them, bit for bit):

- `rel @ axis` and `np.linalg.norm(d)` (`sqrt(d.dot(d))`) of two float64 3-vectors are numpy's
  DOUBLE_dot: a sum started at 0.0 (a zero's sign is +) to which OpenBLAS's ddot adds the products
  one by one, each rounded (no fused multiply-add: measured here, 0 of 200000 random pairs
  differ from that order, where a fused chain differs in a fifth of them);
- the arrays' arithmetic is element by element (`u * (((1 + g0) axis + g1 e1) + g2 e2)`);
- `(r / width) ** 2` is CPython's float power, which calls libm's `pow` (it differs from `x * x` in
  the last bit for about 1 argument in 1000): the loop calls `pow` with its exponent passed in at
  run time (`two`), because LLVM folds `pow(x, 2.0)` with a constant 2.0 into `x * x`; CPython's
  own answers for a NaN, an infinity, 0 and 1 are `pow`'s here;
- Python's `max(s, core)` keeps `s` unless `core > s`.

Where the Python form raises (`(r / width) ** 2` overflowing, a zero width), the loop stops after
that fan's gusts (the later fans' untouched, as there) and returns the fan's index, so its caller
can raise as the Python form does.

Its arguments are whole arrays (the fans' constants, their gusts' NoiseBank), one call for any
number of fans. Compiled once per install and CPU and cached on disk (sim/jit.py); loaded when a
wind field with steady fans is made, not in a flight's first tick.
"""

from __future__ import annotations

import math

import numpy as np

from amc.sim.jit import compiled

__all__ = ["wind", "ORIGIN", "AXIS", "E1", "E2", "S_TARGET", "CORE", "RADIUS", "SPEED", "ENABLED", "GUST_A", "FAN"]

# a fan's row of the field's `bank` (float64): its jet's origin, unit axis and the two unit vectors
# across it (3 each), the distance from origin to target, the potential core's length, the fan's
# radius, its speed, 1.0 if it is on (else 0.0), the gusts' pole
ORIGIN, AXIS, E1, E2 = 0, 3, 6, 9
S_TARGET, CORE, RADIUS, SPEED, ENABLED, GUST_A = range(12, 18)
FAN = 18


@compiled
def wind(steady: np.ndarray, p: np.ndarray, bank: np.ndarray, gusts: np.ndarray, scaled: np.ndarray, row: np.ndarray,
         rows: np.ndarray, two: float, out: np.ndarray) -> int:
    """The wind at world point `p` (3,) into `out` (3,): `steady` plus each fan's jet at its gusts'
    next sample. Fan i's constants and switches are `bank[i]`; its gusts (sim/noise.py NoiseBank)
    are `gusts[i]` (3,), advanced in place by `scaled[i, row[i]]` (ColouredNoise.step), `row[i]`
    then moved on (`rows[i]` is its block's length). `two` is 2.0. Returns -1; or -2, having changed
    nothing, when a fan's block is used up (its caller draws the next and calls again); or the
    index of the fan whose mean speed the Python form cannot compute (it raises there)."""
    for i in range(len(row)):
        if row[i] >= rows[i]:
            return -2
    w0, w1, w2 = steady[0], steady[1], steady[2]
    p0, p1, p2 = p[0], p[1], p[2]
    for i in range(len(row)):
        f = bank[i]
        v, k, a = gusts[i], row[i], f[GUST_A]
        row[i] = k + 1
        g0 = v[0] * a                  # value = value * a, then += scaled[k]
        g0 += scaled[i, k, 0]
        g1 = v[1] * a
        g1 += scaled[i, k, 1]
        g2 = v[2] * a
        g2 += scaled[i, k, 2]
        v[0], v[1], v[2] = g0, g1, g2
        if f[ENABLED] == 0.0 or f[SPEED] <= 0.0:
            w0 += 0.0                  # += np.zeros(3)
            w1 += 0.0
            w2 += 0.0
            continue
        ax, ay, az = f[AXIS], f[AXIS + 1], f[AXIS + 2]
        rx, ry, rz = p0 - f[ORIGIN], p1 - f[ORIGIN + 1], p2 - f[ORIGIN + 2]
        s = 0.0 + rx * ax              # rel @ axis
        s += ry * ay
        s += rz * az
        if s <= 0.0:
            u = 0.0
        else:
            dx, dy, dz = rx - s * ax, ry - s * ay, rz - s * az
            n = 0.0 + dx * dx          # np.linalg.norm(rel - s * axis)
            n += dy * dy
            n += dz * dz
            r = math.sqrt(n)
            m = s                      # max(s, core)
            if f[CORE] > s:
                m = f[CORE]
            centre = f[SPEED] * f[S_TARGET] / m
            width = f[RADIUS] + 0.12 * s
            if width == 0.0:
                return i               # ZeroDivisionError
            q = r / width
            qq = q ** two              # libm's pow, as CPython's float power
            if math.isinf(qq) and not math.isinf(q):
                return i               # OverflowError
            u = centre * math.exp(-qq)
        c = 1.0 + g0
        w0 += u * ((c * ax + g1 * f[E1]) + g2 * f[E2])
        w1 += u * ((c * ay + g1 * f[E1 + 1]) + g2 * f[E2 + 1])
        w2 += u * ((c * az + g1 * f[E1 + 2]) + g2 * f[E2 + 2])
    out[0], out[1], out[2] = w0, w1, w2
    return -1
