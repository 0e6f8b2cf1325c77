"""The tick's scalar forms of small numpy operations give numpy's bits, NaN and signed zeros included
(control/mpc/controller.py's _peak and _clip, control/types.py's quick_init), and the compiled
measurement adapter and held forecast (control/estimation_kernel.py) the Python forms' they
replaced (kept here as the oracles)."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
from types import SimpleNamespace

import numba
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from amc.control.estimation import MeasurementAdapter
from amc.control.estimation_kernel import py_atan2
from amc.control.frames import euler_to_quat, quat_to_mat
from amc.control.mpc.controller import _clip, _peak
from amc.control.predict.base import MAX_HORIZON, HoldConfig, HoldPose, PredictorContext
from amc.control.types import ArmCommand, Forecast, Measurement, quick_init

_floats = st.floats(allow_nan=True, allow_infinity=True, width=64)


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or (a == b and math.copysign(1, a) == math.copysign(1, b))


@given(st.lists(_floats, min_size=1, max_size=6))
def test_peak_is_numpys_max_abs(xs):
    assert _same(_peak(xs), float(np.max(np.abs(np.array(xs)))))


@given(_floats, st.floats(-10, 0, width=64), st.floats(0, 10, width=64))
def test_clip_is_numpys_minimum_of_maximum(x, lo, hi):
    want = float(np.minimum(np.maximum(np.float64(x), lo), hi))
    got = _clip(x, lo, hi)
    assert math.isnan(want) == math.isnan(got)
    assert math.isnan(got) or got == want      # -0 against +0 at a bound of 0 is the same value


def test_quick_init_keeps_signature_defaults_and_frozenness():
    cmd = ArmCommand(q=np.zeros(4))
    assert cmd.gripper == ArmCommand.__dataclass_fields__["gripper"].default
    with pytest.raises(dataclasses.FrozenInstanceError):
        cmd.gripper = 0.01       # type: ignore[misc]
    f = Forecast(0.5, 0.01, np.zeros((2, 3)), np.zeros((2, 3, 3)))
    assert (f.t0, f.dt, f.pos.shape, f.rot.shape) == (0.5, 0.01, (2, 3), (2, 3, 3))
    names = [p.name for p in dataclasses.fields(Measurement)]
    assert list(Measurement.__init__.__code__.co_varnames[1:len(names) + 1]) == names


def test_quick_init_refuses_what_it_cannot_honour():
    @dataclasses.dataclass
    class Loose:
        x: float
    with pytest.raises(TypeError, match="frozen, slotted"):
        quick_init(Loose)

    @dataclasses.dataclass(frozen=True, slots=True)
    class WithFactory:
        xs: list = dataclasses.field(default_factory=list)
    with pytest.raises(TypeError, match="default factory"):
        quick_init(WithFactory)


# ------------------------------------------------ the measurement adapter and the held forecast, compiled
class _AdapterPython:
    """control/estimation.py's MeasurementAdapter.__call__ as it was before its compiled loop
    (control/estimation_kernel.py `measure`): the oracle."""

    def __init__(self, dt: float, corner_hz: float = 25.0) -> None:
        self.dt = dt
        self.alpha = 1.0 - math.exp(-2.0 * math.pi * corner_hz * dt)
        self._prev: list[float] | None = None
        self._vel = [0.0, 0.0, 0.0]

    def __call__(self, r):
        p = r.mocap_pos
        pl = p.tolist()
        if self._prev is not None:
            dt, al, prev, vel = self.dt, self.alpha, self._prev, self._vel
            self._vel = [vel[0] + ((pl[0] - prev[0]) / dt - vel[0]) * al, vel[1] + ((pl[1] - prev[1]) / dt - vel[1]) * al,
                         vel[2] + ((pl[2] - prev[2]) / dt - vel[2]) * al]
        self._prev = pl
        rot = quat_to_mat(r.mocap_quat)
        r20, r21, r22 = rot[2].tolist()
        pitch = math.asin(max(-1.0, min(1.0, -r20)))
        roll = math.atan2(r21, r22)
        return Measurement(
            t=r.t, uav_pos=p, uav_vel=np.array(self._vel), uav_rot=rot, uav_rpy=np.array((roll, pitch, r.mocap_yaw)),
            uav_omega=r.gyro, q=r.q, qd=r.qd, gripper=r.gripper,
        )


def _hold_forecast_python(m: Measurement, dt: float, n: int) -> Forecast:
    """control/predict/base.py's HoldPose.forecast before its compiled copy: the oracle."""
    return Forecast(t0=m.t, dt=dt, pos=m.uav_pos[None].repeat(n, axis=0), rot=m.uav_rot[None].repeat(n, axis=0))


def _bits(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


def _assert_same_bits(a, b, nan_bits: bool = True) -> None:
    """The same float64 bits, signed zeros included; NaN where the other has NaN, with its sign and
    payload too unless `nan_bits` is False: a NaN made of two NaNs (NaN + NaN, 0 inf + NaN) keeps
    one operand's, and which one is the compiler's choice of operand order (GCC's for CPython's
    float, LLVM's for the loop), not the source's."""
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape and a.dtype == b.dtype
    if not nan_bits:
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
        a, b = np.where(np.isnan(a), 0.0, a), np.where(np.isnan(b), 0.0, b)
    np.testing.assert_array_equal(_bits(a), _bits(b))


def _readings(t, pos, quat, yaw):
    return SimpleNamespace(t=t, mocap_pos=np.array(pos, float), mocap_quat=np.array(quat, float), mocap_yaw=yaw,
                           gyro=np.zeros(3), q=np.zeros(4), qd=np.zeros(4), gripper=0.02)


_special = st.sampled_from([0.0, -0.0, 1.0, -1.0, 0.5, 1e-300, -1e-300, 1e300, math.inf, -math.inf, math.nan,
                            -math.nan, 5e-324, 0.7071067811865476])
_any = st.one_of(_floats, _special)
_unitish = st.floats(-1.0, 1.0, width=64)
_quat = st.one_of(st.lists(_any, min_size=4, max_size=4),
                  st.lists(_unitish, min_size=4, max_size=4),
                  st.lists(_unitish, min_size=4, max_size=4).map(
                      lambda q: (np.array(q) / (np.linalg.norm(q) or 1.0)).tolist()))
_pos = st.one_of(st.lists(_any, min_size=3, max_size=3), st.lists(st.floats(-5.0, 5.0, width=64), min_size=3, max_size=3))


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(_pos, _quat, _any), min_size=1, max_size=6),
       st.sampled_from([0.002, 0.01, 1.0 / 300.0, 0.0025]), st.sampled_from([25.0, 10.0, 80.0]))
def test_the_compiled_adapter_is_the_python_one(ticks, dt, corner):
    """MeasurementAdapter's compiled tick gives the old Python form's bits, tick after tick (its
    filter state carried), for any quaternion: non-unit, NaN, infinite, signed zeros (a NaN's sign
    and payload aside, see `_assert_same_bits`)."""
    new, old = MeasurementAdapter(dt, corner), _AdapterPython(dt, corner)
    assert new.alpha == old.alpha
    for k, (pos, quat, yaw) in enumerate(ticks):
        r = _readings(k * dt, pos, quat, yaw)
        a, b = new(r), old(r)
        assert a.t == b.t and a.gripper == b.gripper
        for name in ("uav_pos", "uav_vel", "uav_rot", "uav_rpy", "uav_omega", "q", "qd"):
            _assert_same_bits(getattr(a, name), getattr(b, name), nan_bits=False)
        _assert_same_bits(a.uav_rot, quat_to_mat(r.mocap_quat), nan_bits=False)
        if np.isfinite(r.mocap_quat).all() and np.isfinite(r.mocap_pos).all():     # no NaN can arise
            _assert_same_bits(a.uav_rot, b.uav_rot)
            _assert_same_bits(a.uav_rpy, b.uav_rpy)
        assert a.uav_pos is r.mocap_pos and a.uav_omega is r.gyro and a.q is r.q and a.qd is r.qd
        assert a.ee_mocap is None


def test_the_compiled_adapter_reads_other_dtypes_as_tolist_does():
    """Single-precision readings (no flight's) are widened before any arithmetic, as `tolist`
    widened them: the old bits (the loop compiles once more for them)."""
    new, old = MeasurementAdapter(0.002), _AdapterPython(0.002)
    for k in range(3):
        r = _readings(k * 0.002, [0.1 * k, -0.3, 1.0], euler_to_quat(0.1 * k, -0.2, 0.3), 0.3)
        r.mocap_pos, r.mocap_quat = r.mocap_pos.astype(np.float32), r.mocap_quat.astype(np.float32)
        a, b = new(r), old(r)
        for name in ("uav_vel", "uav_rot", "uav_rpy"):
            _assert_same_bits(getattr(a, name), getattr(b, name))


@given(_any, _any)
def test_the_compiled_atan2_is_cpythons(y, x):
    _assert_same_bits(py_atan2(y, x), math.atan2(y, x))


def test_each_measurement_owns_new_arrays_of_the_old_types():
    """Every tick hands out new arrays (kept measurements never change), of the numba types the
    old form's had (so no kernel downstream compiles anew)."""
    ad, old = MeasurementAdapter(0.002), _AdapterPython(0.002)
    q = euler_to_quat(0.1, -0.2, 0.3)
    kept, kept_old, copies = [], [], []
    for k in range(5):
        r = _readings(k * 0.002, [0.001 * k, 0.0, 1.0], q, 0.3)
        m = ad(r)
        kept.append(m)
        kept_old.append(old(r))
        copies.append([m.uav_vel.copy(), m.uav_rot.copy(), m.uav_rpy.copy()])
    for m, o, c in zip(kept, kept_old, copies):
        for a, b, name in zip((m.uav_vel, m.uav_rot, m.uav_rpy), c, ("uav_vel", "uav_rot", "uav_rpy")):
            _assert_same_bits(a, b)
            assert numba.typeof(a) == numba.typeof(getattr(o, name))
            assert a.flags.writeable and a.flags.c_contiguous
    arrays = [a for m in kept for a in (m.uav_vel, m.uav_rot, m.uav_rpy)]
    assert not any(np.shares_memory(a, b) for i, a in enumerate(arrays) for b in arrays[i + 1:])


_meas_arrays = st.tuples(st.lists(_any, min_size=3, max_size=3), st.lists(_any, min_size=9, max_size=9))


@settings(deadline=None)      # float32's first example compiles its copy
@given(_meas_arrays, st.integers(0, MAX_HORIZON), st.sampled_from([np.float64, np.float32]))
def test_the_held_forecast_is_the_old_one(arrays, n, dtype):
    """HoldPose.forecast's compiled copy gives the two repeats' bits, shapes and dtypes, into new
    arrays that later forecasts do not touch."""
    with np.errstate(over="ignore"):       # float32: large doubles become infinities
        pos, rot = np.array(arrays[0], dtype), np.array(arrays[1], dtype).reshape(3, 3)
    m = Measurement(0.25, pos, np.zeros(3), rot, np.zeros(3), np.zeros(3), np.zeros(4), np.zeros(4), 0.02)
    hp = HoldPose(HoldConfig(), PredictorContext(dt=0.002))
    hp.update(m)
    a, b = hp.forecast(n), _hold_forecast_python(m, 0.002, n)
    assert (a.t0, a.dt) == (b.t0, b.dt)
    for x, y in ((a.pos, b.pos), (a.rot, b.rot)):
        assert x.shape == y.shape and x.dtype == y.dtype
        assert x.flags.c_contiguous and x.flags.writeable and x.flags.owndata
        np.testing.assert_array_equal(x.view(np.uint8), y.view(np.uint8))
        assert not np.shares_memory(x, pos) and not np.shares_memory(x, rot)
    kept = a.pos.copy(), a.rot.copy()
    hp.update(Measurement(0.5, pos + 1, np.zeros(3), rot + 1, np.zeros(3), np.zeros(3), np.zeros(4), np.zeros(4), 0.02))
    c = hp.forecast(n)
    np.testing.assert_array_equal(a.pos.view(np.uint8), kept[0].view(np.uint8))
    np.testing.assert_array_equal(a.rot.view(np.uint8), kept[1].view(np.uint8))
    assert not np.shares_memory(c.pos, a.pos) and not np.shares_memory(c.rot, a.rot)


def test_the_held_forecast_of_other_shapes_is_the_repeats():
    """Shapes other than (3,) and (3, 3) are left to the repeats, as before."""
    hp = HoldPose(HoldConfig(), PredictorContext(dt=0.002))
    for pos, rot in ((np.arange(4.0), np.eye(3)), (np.arange(3.0), np.arange(6.0).reshape(2, 3)),
                     (np.arange(3.0), np.arange(12.0).reshape(3, 4))):
        m = Measurement(0.0, pos, np.zeros(3), rot, np.zeros(3), np.zeros(3), np.zeros(4), np.zeros(4), 0.02)
        hp.update(m)
        a, b = hp.forecast(5), _hold_forecast_python(m, 0.002, 5)
        assert a.pos.shape == b.pos.shape and a.rot.shape == b.rot.shape
        assert np.array_equal(a.pos, b.pos) and np.array_equal(a.rot, b.rot)


_WARM_CHECK = """
from amc.console.mission.schema import load_mission, resolve_mission
from amc.console.run.runner import Runner
from amc.control import estimation_kernel as k
for name, extra in (("hold", []), ("setpoint", []), ("setpoint", ['lab.realism="paper"'])):
    r = Runner(load_mission(resolve_mission(name), ["duration=0.1", "metrics.start=0", 'predictor.name="none"'] + extra))
    made = k.measure.signatures[:], k.hold_poses.signatures[:]
    assert len(made[0]) == 1 and len(made[1]) == 1, made
    while r.tick():
        pass
    assert r.telemetry.k == 50, r.telemetry.k
    assert (k.measure.signatures, k.hold_poses.signatures) == made, (made, k.measure.signatures, k.hold_poses.signatures)
print("ok")
"""


def test_the_kernels_are_warmed_by_their_owners():
    """Building the adapter and HoldPose compiles (or loads) their loops for exactly the flight's
    types: in a fresh interpreter, one signature each after a runner is made, none added by its
    ticks (the hold mission, setpoint's MPC flight, and that under the paper's realism profile, whose
    motion capture arrives through the mocap link)."""
    out = subprocess.run([sys.executable, "-c", _WARM_CHECK], capture_output=True, text=True, timeout=240)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-3000:]
