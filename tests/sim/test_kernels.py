"""The lab's compiled loops against the Python forms they replace, bit for bit (hypothesis), NaN and
infinity included where the Python form goes on with them (where it raises, on a diverged state, the
loop's answer is not compared)."""

from __future__ import annotations

import copy

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from amc.sim.config import SensorConfig
from amc.sim.sensors import SensorSuite

_PLAIN = st.floats(-20.0, 20.0, allow_nan=False, width=64)
_ANY = st.one_of(_PLAIN, _PLAIN, _PLAIN, st.floats(allow_nan=True, allow_infinity=True, width=64),
                 st.sampled_from([0.0, -0.0, 0.5, -0.5, 1.5, 2.5, float("nan"), float("inf"), -float("inf")]))


def _bits(x: object) -> bytes:
    """The float64 bits of x, a NaN's as one canonical NaN (CPython's math.atan2 returns its own NaN
    for a NaN input, libm the input's, sign included: the same NaN to every later operation)."""
    a = np.array(x, float).ravel()
    a[np.isnan(a)] = np.nan
    return a.tobytes()


def _vec(n: int, elems: st.SearchStrategy = _ANY) -> st.SearchStrategy:
    return st.lists(elems, min_size=n, max_size=n).map(lambda v: np.array(v, float))


@settings(max_examples=500, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), enabled=st.booleans(), start=st.booleans(),
       steps=st.sampled_from([(None, None), (0.0, 0.0), (1e-3, 0.5), (0.05, 0.02)]),
       ticks=st.lists(st.tuples(_vec(3), _vec(4), _vec(3), _vec(3), _vec(4), _vec(4)), min_size=1, max_size=4),
       scale=st.sampled_from([1.0, 50.0]))
def test_sensors_sample_matches_python(seed, enabled, start, steps, ticks, scale) -> None:
    """SensorSuite.sample (sim/sensors_kernel.py) gives sample_python's readings and filter state, bit
    for bit, over a few ticks: noise on and off, the filter's levelling sample and its running
    steps, the encoders' quanta (0: none), quaternions of any norm, halves for the half-to-even
    rounding, NaN and infinities."""
    q_step, qd_step = steps
    kw = {} if q_step is None else {"encoder_resolution": q_step, "encoder_velocity_resolution": qd_step}
    cfg = SensorConfig(enabled=enabled, accel_noise=0.05 * scale, gyro_noise=3e-3 * scale, **kw)
    a = SensorSuite(cfg, np.random.default_rng(seed), 0.002)
    if start:     # past the levelling sample, from a random attitude
        a._initialised, a.roll, a.pitch = True, float(ticks[0][0][0]) * 0.05, float(ticks[0][0][1]) * 0.05
    b = copy.deepcopy(a)
    with np.errstate(all="ignore"):
        _compare(a, b, ticks, scale)


def _compare(a: SensorSuite, b: SensorSuite, ticks: list, scale: float) -> None:
    for k, (pos, quat, gyro, accel, q, qd) in enumerate(ticks):
        try:
            want = b.sample_python(0.002 * k, pos, quat, gyro, accel, q * scale, qd, 0.02)
        except (ValueError, ZeroDivisionError, OverflowError):
            return    # a diverged state the Python form stopped on
        got = a.sample(0.002 * k, pos, quat, gyro, accel, q * scale, qd, 0.02)
        for f in ("t", "mocap_pos", "mocap_quat", "mocap_yaw", "roll", "pitch", "gyro", "accel", "q", "qd", "gripper"):
            assert _bits(getattr(got, f)) == _bits(getattr(want, f)), (k, f, getattr(got, f), getattr(want, f))
        assert _bits(a.roll) == _bits(b.roll) and _bits(a.pitch) == _bits(b.pitch)
        assert a._k == b._k


def test_sensors_sample_fresh_arrays() -> None:
    """Each tick's readings are new arrays (a reading kept from an earlier tick does not change)."""
    s = SensorSuite(SensorConfig(), np.random.default_rng(0), 0.002)
    z = np.zeros(3)
    r1 = s.sample(0.0, z, np.array([1.0, 0, 0, 0]), z, np.array([0, 0, 9.81]), np.zeros(4), np.zeros(4), 0.02)
    keep = r1.mocap_pos.copy()
    s.sample(0.002, z + 1.0, np.array([1.0, 0, 0, 0]), z, np.array([0, 0, 9.81]), np.zeros(4), np.zeros(4), 0.02)
    assert np.array_equal(r1.mocap_pos, keep)

