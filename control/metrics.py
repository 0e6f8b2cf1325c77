"""The paper's evaluation indices (Section V-C): maximum error kappa, mean absolute error mu and
standard deviation sigma of the Euclidean tracking error."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["RunningErrorStats", "error_stats", "tilt_deg"]


def error_stats(desired: np.ndarray, actual: np.ndarray, scale: float = 1000.0) -> dict[str, float]:
    """kappa, mu and sigma of ||desired_i - actual_i|| over the rows, times `scale` (default: m -> mm).

    Args:
        desired: shape (K, 3).
        actual: shape (K, 3).
    Returns:
        {"kappa": max, "mu": mean, "sigma": sample standard deviation (N - 1)}; NaN for no rows.
    """
    e = np.linalg.norm(np.asarray(desired) - np.asarray(actual), axis=1) * scale
    if len(e) == 0:
        return {"kappa": math.nan, "mu": math.nan, "sigma": math.nan}
    sigma = float(np.std(e, ddof=1)) if len(e) > 1 else 0.0
    return {"kappa": float(e.max()), "mu": float(e.mean()), "sigma": sigma}


def tilt_deg(quat: np.ndarray) -> np.ndarray:
    """Tilt of the body z axis from the vertical [deg] for world-from-body quaternions (K, 4)."""
    q = np.asarray(quat)
    cos_tilt = 1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2)
    return np.degrees(np.arccos(np.clip(cos_tilt, -1.0, 1.0)))


class RunningErrorStats:
    """kappa, mu and sigma of error norms that arrive in batches, in memory that does not grow
    with their number (Chan et al.'s pairwise combination of counts, means and squared
    deviations). One batch gives exactly `error_stats`'s figures; several agree with it to
    rounding."""

    def __init__(self) -> None:
        self.n = 0
        self.mean = 0.0
        self.m2 = 0.0
        self.max = -math.inf

    def add(self, e: np.ndarray) -> None:
        """Fold in the error norms e, shape (K,) (already scaled, e.g. [mm])."""
        e = np.asarray(e, dtype=float)
        m = len(e)
        if m == 0:
            return
        mean_b = float(e.mean())
        m2_b = float(np.sum((e - mean_b) ** 2))
        n = self.n + m
        delta = mean_b - self.mean
        self.mean = mean_b if self.n == 0 else self.mean + delta * m / n
        self.m2 = m2_b if self.n == 0 else self.m2 + m2_b + delta * delta * self.n * m / n
        self.max = max(self.max, float(e.max()))
        self.n = n

    def add_pairs(self, desired: np.ndarray, actual: np.ndarray, scale: float = 1000.0) -> None:
        """Fold in the rows' errors ||desired_i - actual_i|| * scale, both shape (K, 3)."""
        self.add(np.linalg.norm(np.asarray(desired) - np.asarray(actual), axis=1) * scale)

    def result(self) -> dict[str, float]:
        """{"kappa", "mu", "sigma"} as `error_stats` gives them; NaN before any error."""
        if self.n == 0:
            return {"kappa": math.nan, "mu": math.nan, "sigma": math.nan}
        sigma = math.sqrt(self.m2 / (self.n - 1)) if self.n > 1 else 0.0
        return {"kappa": self.max, "mu": self.mean, "sigma": sigma}
