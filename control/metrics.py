"""The paper's evaluation indices (Section V-C): maximum error kappa, mean absolute error mu and
standard deviation sigma of the Euclidean tracking error."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["error_stats", "tilt_deg"]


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
