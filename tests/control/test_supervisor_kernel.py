"""control/supervisor_kernel.py against the Python forms it replaced, bit for bit, NaN and
infinities included: the oscillation detector's update against its scalar Python form (kept here
as the oracle) over random sequences with resets; the whole flying tick's signals against the
supervisor's Python path (the one arms that are not z-y-y-y take); and no compilation left for a
flight's first tick once a supervisor is built."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from amc.control.arm.kinematics import ARM
from amc.control.frames import quat_to_mat
from amc.control.supervisor import Supervisor, SupervisorConfig, _kernel, _OscillationDetector
from amc.control.types import Measurement, ReferenceWindow

DT = 0.002
HOVER = np.array([0.0, 0.0, 1.0])


class OscillationDetectorPy:
    """The detector's scalar Python form before the compiled update (control/supervisor.py at
    6cba6db), verbatim but for the name: the oracle."""

    def __init__(self, cfg: SupervisorConfig, dt: float) -> None:
        rc_lo = 1.0 / (2.0 * math.pi * cfg.osc_low_hz)
        rc_hi = 1.0 / (2.0 * math.pi * cfg.osc_high_hz)
        self.a_hp = rc_lo / (rc_lo + dt)
        self.a_lp = dt / (rc_hi + dt)
        self.a_ms = 1.0 - math.exp(-dt / cfg.osc_tau)
        self.dt = dt
        self.reset(None)

    def reset(self, x: np.ndarray | None) -> None:
        self._x = None if x is None else [float(v) for v in x]
        self._hp = [0.0, 0.0, 0.0]
        self._hp2 = [0.0, 0.0, 0.0]
        self._y = [0.0, 0.0, 0.0]
        self._ms = 0.0
        self._ms_rate = 0.0

    def update(self, x: "np.ndarray | list[float]") -> tuple[float, float]:
        xs = x.tolist() if isinstance(x, np.ndarray) else (x if isinstance(x, list) else [float(v) for v in x])
        xp = xs if self._x is None else self._x
        a_hp, a_lp, dt = self.a_hp, self.a_lp, self.dt
        hp0, hp20, y0 = self._hp, self._hp2, self._y
        hp = [a_hp * (hp0[0] + xs[0] - xp[0]), a_hp * (hp0[1] + xs[1] - xp[1]), a_hp * (hp0[2] + xs[2] - xp[2])]
        hp2 = [a_hp * (hp20[0] + hp[0] - hp0[0]), a_hp * (hp20[1] + hp[1] - hp0[1]), a_hp * (hp20[2] + hp[2] - hp0[2])]
        y = [y0[0] + a_lp * (hp2[0] - y0[0]), y0[1] + a_lp * (hp2[1] - y0[1]), y0[2] + a_lp * (hp2[2] - y0[2])]
        r0, r1, r2 = (y[0] - y0[0]) / dt, (y[1] - y0[1]) / dt, (y[2] - y0[2]) / dt
        self._x, self._hp, self._hp2, self._y = xs, hp, hp2, y
        self._ms += self.a_ms * ((y[0] * y[0] + y[1] * y[1] + y[2] * y[2]) - self._ms)
        self._ms_rate += self.a_ms * ((r0 * r0 + r1 * r1 + r2 * r2) - self._ms_rate)
        hz = math.sqrt(self._ms_rate / self._ms) / (2.0 * math.pi) if self._ms > 0.0 else 0.0
        return math.sqrt(self._ms), hz


def _same(a: float, b: float) -> bool:
    """The same float: both NaN, or equal with the same sign (so -0.0 is not 0.0)."""
    return (math.isnan(a) and math.isnan(b)) or (a == b and math.copysign(1, a) == math.copysign(1, b))


_special = st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0, 1e308, -1e308, 5e-324])
_value = st.one_of(st.floats(-0.1, 0.1, width=64), st.floats(-5.0, 5.0, width=64), _special,
                   st.floats(allow_nan=True, allow_infinity=True, width=64))
_vec = st.tuples(_value, _value, _value)
_step = st.one_of(st.tuples(st.just("x"), _vec), st.tuples(st.just("x"), _vec), st.tuples(st.just("x"), _vec),
                  st.tuples(st.just("reset"), st.none()), st.tuples(st.just("reset"), _vec))


@settings(max_examples=300, deadline=None)
@given(steps=st.lists(_step, max_size=60), smooth=st.lists(st.floats(-0.05, 0.05, width=64), min_size=3,
                                                          max_size=90),
       lo=st.floats(0.05, 10.0), width=st.floats(0.5, 50.0), tau=st.floats(0.01, 10.0),
       dt=st.sampled_from([0.002, 0.001, 0.01, 0.0005]), as_array=st.booleans())
def test_oscillation_update_has_the_python_forms_bits(steps, smooth, lo, width, tau, dt, as_array) -> None:
    """The compiled update (on the detector's state array) against the scalar Python form, output
    by output, over a smooth stretch (energy in the band) then arbitrary inputs and resets."""
    cfg = SupervisorConfig(osc_low_hz=lo, osc_high_hz=min(lo + width, 200.0), osc_tau=tau)
    new, old = _OscillationDetector(cfg, dt), OscillationDetectorPy(cfg, dt)
    seq = [("x", tuple(smooth[i:i + 3])) for i in range(0, len(smooth) - 2, 3)] + steps
    for kind, v in seq:
        if kind == "reset":
            x = None if v is None else (np.array(v) if as_array else list(v))
            new.reset(x)
            old.reset(x)
            continue
        x = np.array(v) if as_array else list(v)
        got, want = new.update(x), old.update(x)
        assert all(type(g) is float for g in got)
        assert _same(got[0], want[0]) and _same(got[1], want[1]), (got, want)
        assert all(_same(a, b) for a, b in zip(new.last_input(), old._x))


def meas(q, qd, pos, rot) -> Measurement:
    return Measurement(t=0.0, uav_pos=np.asarray(pos, float), uav_vel=np.zeros(3), uav_rot=np.asarray(rot, float),
                       uav_rpy=np.zeros(3), uav_omega=np.zeros(3), q=np.asarray(q, float),
                       qd=np.asarray(qd, float), gripper=0.02)


_rate = st.one_of(st.floats(-6.0, 6.0, width=64), _special)


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 12),
       qd=st.lists(st.tuples(_rate, _rate, _rate, _rate), min_size=12, max_size=12),
       r22=st.lists(st.one_of(st.none(), st.none(), _special, st.floats(-1.5, 1.5, width=64)), min_size=12,
                    max_size=12),
       bad=st.lists(st.one_of(st.none(), st.none(), st.none(), st.tuples(st.integers(0, 2), _special)),
                    min_size=12, max_size=12),
       tool=st.sampled_from([None, (0.08, 0.0, 0.0), (0.05, 0.01, -0.02)]), readonly=st.booleans())
def test_flying_tick_has_the_python_paths_bits(seed, n, qd, r22, bad, tool, readonly) -> None:
    """`fly_signals` (the z-y-y-y arm's tick, one compiled call) against the supervisor's Python
    path over a few ticks: every signal (error, largest rate and its joint, tilt, distance, band RMS
    and frequency) and the error vector, with non-finite rates, attitudes whose R_22 is off [-1, 1]
    or not finite, and a non-finite error now and then."""
    rng = np.random.default_rng(seed)
    fast, slow = (Supervisor(SupervisorConfig(), DT, HOVER) for _ in range(2))
    for k in range(n):
        q = rng.uniform(ARM.q_min, ARM.q_max)
        w = rng.normal(size=4)
        rot = quat_to_mat(w / np.linalg.norm(w))
        if r22[k] is not None:
            rot[2, 2] = r22[k]
        pos = HOVER + 0.1 * rng.normal(size=3)
        p = np.tile(rng.normal(size=3), (4, 1))
        if bad[k] is not None:
            p[0, bad[k][0]] = bad[k][1]
        if readonly:
            p.flags.writeable = False
        r = ReferenceWindow(t=0.0, dt=DT, pos=p, vel=np.zeros((4, 3)), tool=tool)
        m = meas(q, qd[k], pos, rot)
        got = fast._raw(m, r)
        assert fast._fk[1] is not None                        # the compiled loop flew it
        slow._fk = (slow._tool_arm(r), None)                  # the Python path
        want = slow._raw(m, r)
        assert [type(v) for v in got] == [type(v) for v in want]
        assert all(_same(a, b) for a, b in zip(got, want)), (got, want)
        assert all(_same(a, b) for a, b in zip(fast._osc.last_input(), slow._osc.last_input()))


def test_a_built_supervisor_leaves_nothing_to_compile_for_a_flight() -> None:
    """Building a supervisor compiles (or loads) the kernels for the arrays a flight passes: the
    reference window's positions writeable or read-only (a trajectory's cached window)."""
    sup = Supervisor(SupervisorConfig(), DT, HOVER)
    k = _kernel()
    before = (len(k.fly_signals.signatures), len(k.osc_update.signatures))
    for readonly in (False, True):
        p = np.tile(np.array([0.3, 0.0, 0.9]), (21, 1))
        p.flags.writeable = not readonly
        r = ReferenceWindow(t=0.0, dt=DT, pos=p, vel=np.zeros((21, 3)))
        m = meas(np.zeros(4), np.zeros(4), HOVER, np.eye(3))
        sup.reset(m, r)
        assert sup.check(m, r, None) is None
        sup._fk = (sup.arm, None)       # and the Python path's detector update
        assert sup.check(m, r, None) is None
        sup._fk = (None, None)
    assert (len(k.fly_signals.signatures), len(k.osc_update.signatures)) == before
    assert sup.last is not None and sup.last.joint == 4
