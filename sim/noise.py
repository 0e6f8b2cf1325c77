"""Seeded coloured noise: white noise through a first-order low-pass (an Ornstein-Uhlenbeck
process sampled exactly), with a stationary standard deviation that does not depend on the rate."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["ColouredNoise", "NoiseBank"]


class ColouredNoise:
    """`n` independent first-order low-pass noise channels.

    Args:
        rng: the generator this channel draws from (one per noise source keeps runs reproducible
            when sources are switched on and off).
        n: number of channels.
        std: stationary standard deviation [unit of the signal].
        corner_hz: low-pass corner frequency [Hz].
        dt: sample period [s].
    """

    def __init__(self, rng: np.random.Generator, n: int, std: float, corner_hz: float, dt: float) -> None:
        self.rng = rng
        self.n = n
        self.std = float(std)
        self.a = math.exp(-2.0 * math.pi * corner_hz * dt)
        self.b = self.std * math.sqrt(1.0 - self.a * self.a)
        # start in the stationary distribution, so there is no warm-up transient
        self.value = rng.standard_normal(n) * self.std
        self._block = np.empty((0, n))
        """The block of white samples being used, shape (1000, n)."""
        self.scaled = np.empty((0, n))
        """b times it (the same products the step would form)."""
        self._k = 0
        _load()

    def set_std(self, std: float) -> None:
        """Change the stationary standard deviation in flight, scaling the current values with it
        (no jump in the process's statistics; 0 silences it)."""
        ratio = float(std) / self.std if self.std > 0 else 0.0
        self.std = float(std)
        self.b = self.std * math.sqrt(1.0 - self.a * self.a)
        self.value = self.value * ratio
        np.multiply(self._block, self.b, out=self.scaled)

    def step(self) -> np.ndarray:
        """Advance one sample and return the current values, shape (n,) (a new array)."""
        k = self.next_row()                             # first: it may draw a new block
        v = self.value = self.value * self.a       # value = a value + b w (b w formed per block)
        v += self.scaled[k]
        return v

    def next_row(self) -> int:
        """The row of b w for this sample; draws in blocks: one generator call per 1000 samples,
        not per tick."""
        if self._k >= len(self._block):
            self._refill()
        k = self._k
        self._k = k + 1
        return k

    def _refill(self) -> None:
        """Draw the next block of white samples (and b times it) and start at its first row."""
        self._block = self.rng.standard_normal((1000, self.n))
        self.scaled = self._block * self.b
        self._k = 0

    def add_clamped(self, base: np.ndarray, top: float, out: np.ndarray) -> None:
        """Advance one sample (as `step`, the values changed in place) and write base + values
        clamped to [0, top] into `out` (float64 arrays of n): the rotors' noisy thrust, one compiled
        loop (sim/noise_kernel.py) with the bits of step() and the clamp in scalar Python."""
        k = self.next_row()
        _K.add_clamped(self.value, self.a, self.scaled, k, base, top, out)


class NoiseBank:
    """The state of several sources of n channels each (ColouredNoise, one generator each) in stacked
    arrays, for a compiled loop that steps them all in one call (sim/wind_kernel.py: the fans'
    gusts). Each source keeps its methods and its generator; its `value`, `scaled` and row `_k` are
    its row of the bank's (it is a `_Banked` source from then on).

    Attributes:
        value: the sources' current values, shape (m, n).
        scaled: b times each source's block of white samples, shape (m, 1000, n).
        k: each source's next row of its block (int64, shape (m,)).
        rows: each source's block length (0 before its first draw; int64, shape (m,)).
    """

    def __init__(self, sources: list[ColouredNoise]) -> None:
        m, n = len(sources), sources[0].n
        self.value = np.array([s.value for s in sources], float).reshape(m, n)
        self.scaled = np.zeros((m, 1000, n))
        self.k = np.array([s._k for s in sources], np.int64)
        self.rows = np.zeros(m, np.int64)
        self.sources = tuple(sources)
        for i, s in enumerate(sources):
            if s.n != n:
                raise ValueError(f"a bank's sources have {n} channels, source {i} has {s.n}")
            scaled = s.scaled
            for name in ("value", "scaled", "_k"):
                delattr(s, name)
            s.__class__ = _Banked
            s._bank, s._i = self, i
            s.scaled = scaled

    def refill(self) -> None:
        """Draw a new block for each source at the end of its own (what `next_row` does first)."""
        for s in self.sources:
            if s._k >= len(s._block):
                s._refill()


class _Banked(ColouredNoise):
    """A ColouredNoise whose state is its row `_i` of a NoiseBank's arrays (same methods, same bits)."""

    _bank: NoiseBank
    _i: int

    @property  # type: ignore[override]
    def value(self) -> np.ndarray:
        return self._bank.value[self._i]

    @value.setter
    def value(self, v: np.ndarray) -> None:
        self._bank.value[self._i] = v

    @property  # type: ignore[override]
    def scaled(self) -> np.ndarray:
        b = self._bank
        return b.scaled[self._i, :b.rows[self._i]]

    @scaled.setter
    def scaled(self, v: np.ndarray) -> None:
        b = self._bank
        b.scaled[self._i, :len(v)] = v
        b.rows[self._i] = len(v)

    @property  # type: ignore[override]
    def _k(self) -> int:
        return int(self._bank.k[self._i])

    @_k.setter
    def _k(self, k: int) -> None:
        self._bank.k[self._i] = k

    def step(self) -> np.ndarray:
        """As ColouredNoise.step (a new array), the values written into the bank's row."""
        k = self.next_row()
        v = self.value * self.a
        v += self.scaled[k]
        self.value = v
        return v


_K: Any = None
"""sim/noise_kernel.py once `_load` has imported it: it loads numba, so the first noise source does,
not `amc`'s import."""


def _load() -> None:
    """Import the compiled loop and load it (from numba's cache after the first install)."""
    global _K
    if _K is None:
        from amc.sim import noise_kernel as k

        z = np.zeros(4)
        k.add_clamped(z.copy(), 0.5, np.zeros((1, 4)), 0, z, 1.0, z.copy())
        _K = k
