"""The reference trajectories' compiled window against their numpy form."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from amc.control.reference.trajectories import EllipseRef


def _ellipse_numpy(c: np.ndarray, r: float, w: float, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`_Ellipse.sample` as it was written in numpy before the compiled loop (its reference)."""
    k = len(t)
    ax = np.tile(np.array([1.0 / math.sqrt(1.25), 0.0, 0.0]), (k, 1))
    bx = np.tile(np.array([0.0, -1.0 / math.sqrt(5.0), 1.0]), (k, 1))
    wt = np.multiply.outer(t, np.full(3, w))
    s, co = np.sin(wt), np.cos(wt)
    pos = s * ax
    pos += co * bx
    pos *= r
    pos += np.tile(c, (k, 1))
    vel = co * ax
    vel -= s * bx
    vel *= r * w
    return pos, vel


@settings(max_examples=60, deadline=None)
@given(t0=st.floats(0.0, 3600.0), k=st.integers(1, 60), radius=st.floats(0.01, 0.2), rate=st.floats(0.05, 3.0),
       seed=st.integers(0, 2**32 - 1))
def test_ellipse_window_has_the_numpy_forms_bits(t0: float, k: int, radius: float, rate: float, seed: int) -> None:
    """control/reference/ellipse_kernel.py (libm's sin and cos, numpy's bits for float64 here, and
    the same products and sums) against the numpy form, bit for bit, for any window and time."""
    rng = np.random.default_rng(seed)
    centre = tuple(rng.uniform(-1.0, 1.0, 3).tolist())
    traj = EllipseRef(centre=centre, radius=radius, rate=rate).build()
    t = t0 + 0.002 * np.arange(k)
    pos, vel = traj.sample(t)
    ref_pos, ref_vel = _ellipse_numpy(np.asarray(centre, float), radius, rate, t)
    assert np.array_equal(pos.view(np.int64), ref_pos.view(np.int64))
    assert np.array_equal(vel.view(np.int64), ref_vel.view(np.int64))
