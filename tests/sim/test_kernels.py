"""The lab's compiled loops against the Python forms they replace, bit for bit (hypothesis), NaN and
infinity included where the Python form goes on with them (where it raises, on a diverged state, the
loop's answer is not compared)."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from amc.sim.autopilot import GRAVITY, Autopilot, NominalVehicle, _invert4
from amc.sim.config import AutopilotGains, LabConfig, SensorConfig, ServoConfig
from amc.sim.lab import Lab
from amc.sim.noise import ColouredNoise
from amc.sim.sensors import Readings, SensorSuite, quat_to_euler
from amc.sim.servo import _RAD_PER_COUNT, COUNTS_PER_RAD, ServoBus

_PLAIN = st.floats(-20.0, 20.0, allow_nan=False, width=64)
_ANY = st.one_of(_PLAIN, _PLAIN, _PLAIN, st.floats(allow_nan=True, allow_infinity=True, width=64),
                 st.sampled_from([0.0, -0.0, 0.5, -0.5, 1.5, 2.5, float("nan"), float("inf"), -float("inf")]))


def _quantise(v: list[float], step: float) -> np.ndarray:
    """A new array: v rounded to multiples of step (v itself for step 0). Element by element the
    operations of rint(v / step) * step on arrays, the same bits."""
    if step <= 0.0:
        return np.array(v)
    inv = 1.0 / step
    out = []
    for x in v:
        x *= inv
        try:
            r = round(x)                      # half to even, as np.rint
        except (ValueError, OverflowError):   # NaN / inf go on as in numpy
            r = x
        out.append(r * step if r else math.copysign(0.0, x))   # np.rint keeps the sign of a zero
    return np.array(out)


def _add3(p: list[float], n: list[float]) -> tuple[float, float, float]:
    return p[0] + n[0], p[1] + n[1], p[2] + n[2]


def _sample_python(self: SensorSuite, t: float, pos: np.ndarray, quat: np.ndarray, gyro: np.ndarray,
                   accel: np.ndarray, q: np.ndarray, qd: np.ndarray, gripper: float) -> Readings:
    """SensorSuite.sample in scalar Python: the form its compiled loop (sim/sensors_kernel.py, and
    sim/lab_kernel.py `sense`) reproduces, kept here as their reference; `self` is the suite."""
    k = self.next_row()                 # first: it may draw a new block
    n = self.block[k].tolist()          # this tick's 12 noise samples
    # element by element the array sums gyro + bias + n[6:9], accel + n[9:12], pos + n[0:3]
    (g0, g1, g2), (b0, b1, b2) = gyro.tolist(), self._bias
    g = [g0 + b0 + n[6], g1 + b1 + n[7], g2 + b2 + n[8]]
    a0, a1, a2 = accel.tolist()
    ax, ay, az = a0 + n[9], a1 + n[10], a2 + n[11]
    roll_acc = math.atan2(ay, az)
    pitch_acc = math.atan2(-ax, math.hypot(ay, az))
    w, x, y, z = quat.tolist()
    if not self.cfg.enabled:
        self.roll, self.pitch, _ = quat_to_euler(w, x, y, z)
    elif not self.initialised:
        # levelled on the ground before take-off: the filter starts from the averaged gravity
        self.roll = math.atan2(a1, a2)
        self.pitch = math.atan2(-a0, math.hypot(a1, a2))
    else:
        p, qr, r = g
        sr, cr = math.sin(self.roll), math.cos(self.roll)
        tp = math.tan(self.pitch)
        roll_rate = p + (sr * qr + cr * r) * tp
        pitch_rate = cr * qr - sr * r
        al = self._alpha
        self.roll = al * (self.roll + roll_rate * self.dt) + (1.0 - al) * roll_acc
        self.pitch = al * (self.pitch + pitch_rate * self.dt) + (1.0 - al) * pitch_acc
    self.initialised = True
    # attitude noise as a small body-frame rotation: q (x) (1, n/2)
    n3, n4, n5 = n[3], n[4], n[5]
    hx, hy, hz = 0.5 * n3, 0.5 * n4, 0.5 * n5
    qw, qx = w - x * hx - y * hy - z * hz, w * hx + x + y * hz - z * hy
    qy, qz = w * hy - x * hz + y + z * hx, w * hz + x * hy - y * hx + z
    inv = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    qw, qx, qy, qz = qw * inv, qx * inv, qy * inv, qz * inv
    mq = np.array((qw, qx, qy, qz))
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return Readings(
        t=t,
        mocap_pos=np.array(_add3(pos.tolist(), n)),
        mocap_quat=mq,
        mocap_yaw=yaw,
        roll=self.roll,
        pitch=self.pitch,
        gyro=np.array(g),
        accel=np.array((ax, ay, az)),
        q=_quantise(q.tolist(), self._q_step),
        qd=_quantise(qd.tolist(), self._qd_step),
        gripper=gripper,
    )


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
    """SensorSuite.sample (sim/sensors_kernel.py) gives _sample_python's readings and filter state, bit
    for bit, over a few ticks: noise on and off, the filter's levelling sample and its running
    steps, the encoders' quanta (0: none), quaternions of any norm, halves for the half-to-even
    rounding, NaN and infinities."""
    q_step, qd_step = steps
    kw = {} if q_step is None else {"encoder_resolution": q_step, "encoder_velocity_resolution": qd_step}
    cfg = SensorConfig(enabled=enabled, accel_noise=0.05 * scale, gyro_noise=3e-3 * scale, **kw)
    a = SensorSuite(cfg, np.random.default_rng(seed), 0.002)
    if start:     # past the levelling sample, from a random attitude
        a.initialised, a.roll, a.pitch = True, float(ticks[0][0][0]) * 0.05, float(ticks[0][0][1]) * 0.05
    b = copy.deepcopy(a)
    with np.errstate(all="ignore"):
        _compare(a, b, ticks, scale)


def _compare(a: SensorSuite, b: SensorSuite, ticks: list, scale: float) -> None:
    for k, (pos, quat, gyro, accel, q, qd) in enumerate(ticks):
        try:
            want = _sample_python(b, 0.002 * k, pos, quat, gyro, accel, q * scale, qd, 0.02)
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


# ---------------------------------------------------------------------------------------------- autopilot
class PythonAutopilot:
    """The scalar Python autopilot sim/autopilot_kernel.py replaced, as it was (the reference). Cascaded PID flight controller. Call `tick` at the attitude rate; the position loop runs
    every `position_divider`-th tick."""

    def __init__(self, nominal: NominalVehicle, gains: AutopilotGains, attitude_rate: float = 500.0,
                 position_rate: float = 100.0) -> None:
        self.nominal = nominal
        self.gains = gains
        self.dt_att = 1.0 / attitude_rate
        self.position_divider = max(1, round(attitude_rate / position_rate))
        self.dt_pos = self.dt_att * self.position_divider
        rows = [[1.0] * 4, [y for _, y in nominal.rotor_xy], [-x for x, _ in nominal.rotor_xy], list(nominal.yaw_coeff)]
        self._mix = _invert4(rows)
        self.trans_scale = 1.0
        self.rot_scale = 1.0
        self.reset((0.0, 0.0, 1.0), 0.0)

    def reset(self, setpoint: tuple[float, float, float], yaw: float) -> None:
        """Clear the integrators and set the hover setpoint [m] and yaw [rad]."""
        self.setpoint = tuple(float(v) for v in setpoint)
        self.yaw_sp = float(yaw)
        self._count = 0
        self._int_pos = [0.0, 0.0, 0.0]
        self._int_att = [0.0, 0.0, 0.0]
        self._prev_pos: tuple[float, float, float] | None = None
        self._vel = [0.0, 0.0, 0.0]
        self.thrust = self.nominal.mass * GRAVITY
        self.roll_sp = 0.0
        self.pitch_sp = 0.0
        self.rotor_cmd = [self.thrust / 4.0] * 4
        self._az = GRAVITY

    def set_gain_scale(self, translational: float, rotational: float) -> None:
        """Scale the loops' gains (a ground-station retune in flight, paper Experiment III)."""
        self.trans_scale = float(translational)
        self.rot_scale = float(rotational)

    def _position_loop(self, pos: tuple[float, float, float]) -> None:
        g = self.gains
        ts = self.trans_scale
        if self._prev_pos is None:
            self._prev_pos = pos
        # velocity from mocap differences at 100 Hz, low-passed (corner about 16 Hz)
        alpha = 0.5
        for i in range(3):
            raw = (pos[i] - self._prev_pos[i]) / self.dt_pos
            self._vel[i] += alpha * (raw - self._vel[i])
        self._prev_pos = pos
        ex = self.setpoint[0] - pos[0]
        ey = self.setpoint[1] - pos[1]
        ez = self.setpoint[2] - pos[2]
        ip = self._int_pos
        ip[0] = min(max(ip[0] + ex * self.dt_pos, -0.5), 0.5)
        ip[1] = min(max(ip[1] + ey * self.dt_pos, -0.5), 0.5)
        ip[2] = min(max(ip[2] + ez * self.dt_pos, -1.0), 1.0)
        vx, vy, vz = self._vel
        ax = ts * (g.kp_xy * ex - g.kd_xy * vx + g.ki_xy * ip[0])
        ay = ts * (g.kp_xy * ey - g.kd_xy * vy + g.ki_xy * ip[1])
        az = GRAVITY + ts * (g.kp_z * ez - g.kd_z * vz + g.ki_z * ip[2])
        az = max(az, 0.3 * GRAVITY)
        cy, sy = math.cos(self.yaw_sp), math.sin(self.yaw_sp)
        ax_h = cy * ax + sy * ay
        ay_h = -sy * ax + cy * ay
        pitch = math.atan2(ax_h, az)
        roll = math.atan2(-ay_h * math.cos(pitch), az)
        lim = g.max_tilt
        self.pitch_sp = min(max(pitch, -lim), lim)
        self.roll_sp = min(max(roll, -lim), lim)
        self._az = az

    def tick(self, pos: tuple[float, float, float], roll: float, pitch: float, yaw: float,
             rates: tuple[float, float, float]) -> list[float]:
        """One attitude-loop step from the estimates: position [m], roll/pitch/yaw [rad], body rates
        [rad/s]. Returns the four rotor thrust commands [N] (fr, fl, rl, rr)."""
        if self._count % self.position_divider == 0:
            self._position_loop(pos)
        self._count += 1
        g = self.gains
        rs = self.rot_scale
        n = self.nominal
        er = self.roll_sp - roll
        ep = self.pitch_sp - pitch
        ey = self.yaw_sp - yaw
        ey = (ey + math.pi) % (2.0 * math.pi) - math.pi
        ia = self._int_att
        dt = self.dt_att
        ia[0] = min(max(ia[0] + er * dt, -0.2), 0.2)
        ia[1] = min(max(ia[1] + ep * dt, -0.2), 0.2)
        ia[2] = min(max(ia[2] + ey * dt, -0.3), 0.3)
        p, q, r = rates
        tx = n.inertia[0] * rs * (g.kp_att * er + g.ki_att * ia[0] - g.kd_att * p)
        ty = n.inertia[1] * rs * (g.kp_att * ep + g.ki_att * ia[1] - g.kd_att * q)
        tz = n.inertia[2] * rs * (g.kp_yaw * ey + g.ki_yaw * ia[2] - g.kd_yaw * r)
        tilt = max(math.cos(roll) * math.cos(pitch), 0.5)
        f = n.mass * self._az / tilt
        self.thrust = f
        w = (f, tx, ty, tz)
        fmax = n.max_thrust
        out = self.rotor_cmd
        for i in range(4):
            row = self._mix[i]
            v = row[0] * w[0] + row[1] * w[1] + row[2] * w[2] + row[3] * w[3]
            out[i] = 0.0 if v < 0.0 else (fmax if v > fmax else v)
        return out


_NOMINAL = NominalVehicle(mass=2.31, inertia=(0.031, 0.029, 0.052),
                          rotor_xy=((0.16, -0.16), (0.16, 0.16), (-0.16, 0.16), (-0.16, -0.16)),
                          yaw_coeff=(0.016, -0.016, 0.016, -0.016), max_thrust=14.0)
_ANGLE = st.one_of(st.floats(-0.6, 0.6, width=64), st.floats(-10.0, 10.0, width=64), _ANY)


@settings(max_examples=400, deadline=None)
@given(gains=st.fixed_dictionaries({k: st.floats(1e-3, 400.0) for k in (
           "kp_xy", "kd_xy", "ki_xy", "kp_z", "kd_z", "ki_z", "kp_att", "kd_att", "ki_att", "kp_yaw", "kd_yaw", "ki_yaw")}),
       max_tilt=st.floats(0.05, 0.8), scales=st.tuples(st.floats(0.0, 3.0), st.floats(0.0, 3.0)),
       setpoint=st.tuples(_PLAIN, _PLAIN, _PLAIN), yaw_sp=st.floats(-4.0, 4.0),
       ticks=st.lists(st.tuples(_vec(3), _ANGLE, _ANGLE, _ANGLE, _vec(3)), min_size=1, max_size=12),
       arrays=st.booleans())
def test_autopilot_tick_matches_python(gains, max_tilt, scales, setpoint, yaw_sp, ticks, arrays) -> None:
    """Autopilot.tick (sim/autopilot_kernel.py) gives the scalar Python form's rotor commands, thrust
    and setpoints, bit for bit, over up to 12 ticks (the position loop on the first and sixth, the
    yaw wrap, the clamps, NaN and infinities where the Python form goes on), from arrays or tuples."""
    g = AutopilotGains(**gains, max_tilt=max_tilt)
    a, b = Autopilot(_NOMINAL, g), PythonAutopilot(_NOMINAL, g)
    for x in (a, b):
        x.reset(setpoint, yaw_sp)
        x.set_gain_scale(*scales)
    with np.errstate(all="ignore"):
        for k, (pos, roll, pitch, yaw, rates) in enumerate(ticks):
            try:
                want = list(b.tick(tuple(pos.tolist()), roll, pitch, yaw, tuple(rates.tolist())))
            except (ValueError, ZeroDivisionError, OverflowError):
                return    # a diverged state the Python form stopped on (math.cos of an infinity)
            got = a.tick(pos if arrays else tuple(pos.tolist()), roll, pitch, yaw, rates if arrays else tuple(rates.tolist()))
            assert _bits(got) == _bits(want), (k, got, want)
            for f in ("thrust", "roll_sp", "pitch_sp", "rotor_cmd"):
                assert _bits(getattr(a, f)) == _bits(getattr(b, f)), (k, f)


def test_autopilot_clone_is_independent() -> None:
    """A deep copy (Lab.clone) steps on its own state."""
    a = Autopilot(_NOMINAL, AutopilotGains())
    a.reset((0.0, 0.0, 1.0), 0.3)
    z = np.zeros(3)
    a.tick(np.array([0.1, 0.0, 1.0]), 0.0, 0.0, 0.3, z)
    b = copy.deepcopy(a)
    want = b.tick(np.array([0.2, 0.1, 1.0]), 0.01, 0.0, 0.3, z).copy()
    a.tick(np.array([0.5, 0.0, 0.0]), 0.0, 0.0, 0.3, z)
    assert np.array_equal(copy.deepcopy(b).rotor_cmd, want) and not np.array_equal(a.rotor_cmd, want)


# ---------------------------------------------------------------------------------------------- servo bus
class PythonServoBus:
    """The scalar Python servo bus sim/servo_kernel.py replaced, as it was (the reference). Turns joint commands into position-actuator targets, one control tick at a time.

    Args:
        cfg: bus and firmware settings.
        q0: initial joint positions [rad], shape (n,).
        dt: control tick [s].
    """

    def __init__(self, cfg: ServoConfig, q0: np.ndarray, dt: float) -> None:
        q0 = [float(v) for v in q0]
        self._ring = [list(q0) for _ in range(cfg.bus_latency_ticks)]
        """Commands on the bus, the oldest at `_slot` (it arrives next) [rad], (latency) lists of n."""
        self._slot = 0
        self._target = list(q0)
        self._integral = [0.0] * len(q0)
        self._max_step = cfg.profile_velocity * dt
        self._ki_dt = cfg.integral_rate * dt

    @property
    def target(self) -> np.ndarray:
        """Where the profile generator currently is [rad], shape (n,) (a new array)."""
        return np.array(self._target)

    @property
    def integral(self) -> np.ndarray:
        """The firmware integrator's offset on the target [rad], shape (n,) (a new array)."""
        return np.array(self._integral)

    def step(self, q_cmd: np.ndarray, q_true: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Send q_cmd [rad]; return the actuator targets [rad] for this tick given the true
        joint positions q_true [rad] (read through the servo's own encoder), written into `out`
        when given (e.g. MjData.ctrl's servo entries), else a new array.

        Scalar Python on the n = 4 joints (numpy's per-call cost dominates on 4 numbers); element by
        element the operations of the array form: step clipped to the profile's, the encoder's
        rint(q counts) / counts, the integral clipped to +-0.3 rad."""
        cmd = q_cmd.tolist() if isinstance(q_cmd, np.ndarray) else [float(v) for v in q_cmd]
        ring = self._ring
        if ring:
            k = self._slot
            sent = ring[k]                  # the command sent `latency` ticks ago
            ring[k] = cmd
            self._slot = (k + 1) % len(ring)
        else:
            sent = cmd
        hi = self._max_step
        lo = -hi
        ki_dt = self._ki_dt
        target, integral = self._target, self._integral
        res = []
        for i, q in enumerate(q_true.tolist()):
            step = sent[i] - target[i]
            t = target[i] + (hi if step > hi else (lo if step < lo else step))
            target[i] = t
            counts = q * COUNTS_PER_RAD
            try:
                r = round(counts)                      # half to even, as np.rint
            except (ValueError, OverflowError):        # a diverged state: NaN / inf go on as in numpy
                r = counts
            enc = r * _RAD_PER_COUNT if r else math.copysign(0.0, counts)   # np.rint keeps a zero's sign
            v = integral[i] + (t - enc) * ki_dt
            v = 0.3 if v > 0.3 else (-0.3 if v < -0.3 else v)
            integral[i] = v
            res.append(t + v)
        if out is None:
            return np.array(res)
        out[:] = res
        return out


@settings(max_examples=400, deadline=None)
@given(latency=st.integers(0, 4), velocity=st.floats(0.1, 20.0), rate=st.floats(0.0, 50.0), q0=_vec(4, _PLAIN),
       ticks=st.lists(st.tuples(_vec(4), _vec(4)), min_size=1, max_size=8), halves=st.booleans(), into=st.booleans())
def test_servo_bus_step_matches_python(latency, velocity, rate, q0, ticks, halves, into) -> None:
    """ServoBus.step (sim/servo_kernel.py) gives the scalar Python form's actuator targets, profile
    targets and integrals, bit for bit, over up to 8 ticks: bus latencies 0 to 4, encoder readings
    on half counts (half to even), zeros of both signs, NaN and infinities."""
    cfg = ServoConfig(bus_latency_ticks=latency, profile_velocity=velocity, integral_rate=rate)
    a, b = ServoBus(cfg, q0, 0.002), PythonServoBus(cfg, q0, 0.002)
    with np.errstate(all="ignore"):
        for k, (cmd, q) in enumerate(ticks):
            if halves:     # exact half counts: rint's ties
                q = (np.floor(q * 100.0) + 0.5) / COUNTS_PER_RAD
            want = b.step(cmd, q)
            got = a.step(cmd, q, out=np.empty(4)) if into else a.step(list(cmd), q)
            assert _bits(got) == _bits(want), (k, got, want)
            assert _bits(a.target) == _bits(b.target) and _bits(a.integral) == _bits(b.integral), k
    assert _RAD_PER_COUNT == 1.0 / COUNTS_PER_RAD


# ---------------------------------------------------------------------------------------------- rotor noise
@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), std=st.sampled_from([0.0, 0.3, 2.0]), corner=st.floats(0.01, 100.0),
       top=st.floats(0.5, 20.0), ticks=st.lists(_vec(4), min_size=1, max_size=6), refill=st.booleans())
def test_rotor_noise_add_clamped_matches_python(seed, std, corner, top, ticks, refill) -> None:
    """ColouredNoise.add_clamped (sim/noise_kernel.py) gives step()'s values and the lab's old scalar
    clamp of command plus noise, bit for bit, across a block refill, NaN and infinities."""
    a = ColouredNoise(np.random.default_rng(seed), 4, std, corner, 0.002)
    if refill:
        a.step()
        a._k = 999
    b = copy.deepcopy(a)
    with np.errstate(all="ignore"):
        for k, base in enumerate(ticks):
            res = []
            for f, n in zip(base.tolist(), b.step().tolist()):    # sim/lab.py's Python form, as it was
                v = f + n
                v = 0.0 if v <= 0.0 else v
                res.append(top if v > top else v)
            out = np.empty(4)
            a.add_clamped(base, top, out)
            assert _bits(out) == _bits(np.array(res)), k
            assert _bits(a.value) == _bits(b.value), k


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), std=st.sampled_from([0.0, 0.3, 2.0]), corner=st.floats(0.01, 100.0),
       m=st.integers(1, 3), ops=st.lists(st.sampled_from(["step", "step", "row", "set_std", "refill", "copy"]),
                                         min_size=1, max_size=12), early=st.booleans())
def test_noise_bank_sources_are_the_plain_ones(seed, std, corner, m, ops, early) -> None:
    """Sources in a NoiseBank (sim/noise.py, the fans' gusts) give the plain ColouredNoise's values,
    rows, blocks and draws bit for bit through step, next_row, set_std, a block's end and a deep
    copy; the bank's arrays are their state."""
    from amc.sim.noise import NoiseBank

    plain = [ColouredNoise(np.random.default_rng(seed + i), 3, std, corner, 0.002) for i in range(m)]
    if early:
        for s in plain:
            s.step()
    banked = copy.deepcopy(plain)
    bank = NoiseBank(banked)
    for op in ops:
        for i, (a, b) in enumerate(zip(plain, banked)):
            if op == "step":
                assert _bits(a.step()) == _bits(b.step())
            elif op == "row":
                assert a.next_row() == b.next_row()
            elif op == "set_std":
                a.set_std(0.5 * std)
                b.set_std(0.5 * std)
            elif op == "refill":
                a._k = b._k = 1000
            elif op == "copy" and i == 0:
                banked = copy.deepcopy(banked)
                bank = banked[0]._bank
                assert bank.sources == tuple(banked)
            assert _bits(a.value) == _bits(b.value) and _bits(a.scaled) == _bits(b.scaled), op
            assert a._k == b._k == bank.k[i] and len(a.scaled) == bank.rows[i], op
            assert _bits(b.value) == _bits(bank.value[i]) and _bits(a._block) == _bits(b._block), op
    assert all(_bits(a.rng.standard_normal(2)) == _bits(b.rng.standard_normal(2)) for a, b in zip(plain, banked))


def test_kernels_load_with_their_owner_not_at_import() -> None:
    """The compiled loops (numba) load when their owners are made, not when amc's modules are imported;
    the autopilot kernel's gravity is the autopilot's."""
    import subprocess
    import sys

    code = ("import sys, amc.console.cli, amc.sim.lab; assert 'numba' not in sys.modules; "
            "from amc.sim.config import LabConfig; amc.sim.lab.Lab(LabConfig()); assert 'numba' in sys.modules; "
            "from amc.sim import autopilot, autopilot_kernel; assert autopilot_kernel.GRAVITY == autopilot.GRAVITY")
    subprocess.run([sys.executable, "-c", code], check=True)


# ---------------------------------------------------------------------------------------------- the ideal lab's tick
def _drag_python(w: np.ndarray, v: np.ndarray, k_xy: float, k_z: float) -> np.ndarray:
    """WindField.drag's force from the wind w (the Python form sim/lab_kernel.py `drag` replaced in the tick)."""
    (wx, wy, wz), (vx, vy, vz) = w.tolist(), np.asarray(v, float).tolist()
    hx, hy, vz = wx - vx, wy - vy, wz - vz
    h = math.hypot(hx, hy)
    return np.array([k_xy * h * hx, k_xy * h * hy, k_z * abs(vz) * vz])


_EXP = st.builds(lambda m, e: math.ldexp(m, e), st.floats(-0.9999, 0.9999, width=64), st.integers(-1080, 1024))
_HYPOT = st.one_of(_ANY, _EXP, st.sampled_from([5e-324, -5e-324, 2.2250738585072014e-308, 1e-310, 1.7976931348623157e308]))


@settings(max_examples=3000, deadline=None)
@given(x=_HYPOT, y=_HYPOT, near=st.booleans())
def test_py_hypot_is_cpythons(x, y, near) -> None:
    """lab_kernel.py_hypot gives math.hypot's bits (CPython's own algorithm, not libm's): zeros,
    subnormals, overflow to infinity, NaN and infinities (an infinity wins over a NaN), near-equal
    coordinates."""
    from amc.sim.lab_kernel import py_hypot

    if near and math.isfinite(x):
        y = x * (1.0 + 1e-9 * (y if math.isfinite(y) and abs(y) < 1.0 else 0.5))
    with np.errstate(all="ignore"):
        assert _bits(py_hypot(x, y)) == _bits(math.hypot(x, y)), (x, y)


def test_py_hypot_is_cpythons_below_2_to_the_minus_1024() -> None:
    """Below 2**-1024 CPython 3.11 divides by the larger coordinate (it would overflow its scale):
    a fixed sweep of such pairs, so no run depends on hypothesis drawing one (a DBL_MIN rescale, as
    in CPython 3.12, differed in the last bit on about 1 % of them)."""
    from amc.sim.lab_kernel import py_hypot

    rng = np.random.default_rng(0)
    big = np.ldexp(rng.uniform(0.5, 1.0, 20000), rng.integers(-1074, -1024, 20000))
    small = big * rng.choice([1.0, 0.5, 1e-2, 1e-9, 0.0], 20000) * rng.uniform(0.0, 1.0, 20000)
    pairs = [(2.225073858507203e-309, 1e-310), *zip(big.tolist(), small.tolist())]
    bad = [(x, y) for x, y in pairs if _bits(py_hypot(x, y)) != _bits(math.hypot(x, y))]
    assert not bad, (len(bad), bad[:3])


def _lab_state(lab) -> list[bytes]:
    r = lab.readings
    d = lab.data
    return [_bits(getattr(r, f)) for f in ("t", "mocap_pos", "mocap_quat", "mocap_yaw", "roll", "pitch", "gyro", "accel",
                                           "q", "qd", "gripper")] + [
        _bits(d.qpos), _bits(d.qvel), _bits(d.act), _bits(d.ctrl), _bits(d.xfrc_applied), _bits(lab.rotor_thrust_cmd),
        _bits(lab.drag_force), _bits(lab.wind.last_wind), _bits(lab.autopilot.state), _bits(lab.servos.state), _bits(lab.rotor_noise.value), _bits([lab.sensors.roll, lab.sensors.pitch]),
        str(lab.diverged).encode(), str(lab.servos.slot).encode(), str(lab.sensors._k).encode()]


def _step_python(lab, q_cmd, gripper_cmd: float = 0.02):
    """Lab.step of the ideal lab as it was before sim/lab_kernel.py (the reference): the owners' own
    methods one after the other."""
    import mujoco

    d, idx = lab.data, lab.idx
    if lab.schedule.phases:
        ts, rs, k = lab.schedule.at(lab.t)
        if k != lab.gain_phase:
            lab.gain_phase = k
            lab.autopilot.set_gain_scale(ts, rs)
    r = lab.readings
    thrust = lab.autopilot.tick(r.mocap_pos, r.roll, r.pitch, r.mocap_yaw, r.gyro)
    cmd = lab.rotor_thrust_cmd
    cmd[:] = thrust
    lab.rotor_noise.add_clamped(thrust, idx.rotor_max, lab._ctrl_rotors)
    lab.servos.step(q_cmd, lab._q, out=lab._ctrl_servos)
    half = 0.5 * min(max(float(gripper_cmd), 0.0), 0.05)
    lab._ctrl_fingers[:] = half
    w = lab.wind                # WindField.drag with wind_at's Python form (sim/wind_kernel.py replaced it)
    lab._drag_applied[:] = _drag_python(_wind_python(w, lab._uav_pos), lab._uav_vel, w.k_xy, w.k_z)
    mujoco.mj_step(lab.model, d, lab.cfg.substeps)
    lab.ticks += 1
    lab.t = lab.ticks * lab.dt
    lab._check()
    lab.readings = lab._measure()
    return lab.readings


def _lab_configs():
    from amc.sim.config import FanConfig, GainPhase, LabConfig, RotorNoiseConfig, WindConfig

    fans = (FanConfig(position=(0.0, -1.0, 1.0), target=(0.0, 0.0, 1.0), speed=6.0),
            FanConfig(position=(0.0, 1.0, 1.0), target=(0.0, 0.0, 1.0), speed=4.0, enabled=False))
    yield LabConfig(q0=(-0.124, -0.231, 0.046, 0.186), seed=3)
    yield LabConfig(seed=5, wind=WindConfig(steady=(1.5, -0.5, 0.2), fans=fans), servo=ServoConfig(bus_latency_ticks=0),
                    gain_schedule=(GainPhase(start=0.1, translational=1.3, rotational=0.8),))
    yield LabConfig(seed=7, rotor_noise=RotorNoiseConfig(enabled=False), sensors=SensorConfig(enabled=False),
                    servo=ServoConfig(bus_latency_ticks=3), wind=WindConfig(steady=(-2.0, 1.0, 0.0)))


@pytest.mark.parametrize("which", [0, 1, 2])
def test_ideal_lab_step_flies_as_the_python_form(which) -> None:
    """Lab.step (the ideal lab: sim/lab_kernel.py's two loops) gives the owners' methods one after
    the other (`_step_python`, the tick as it was) bit for bit: readings, MjData, the autopilot's,
    servo bus's, noise's and filter's state, drag and wind, over 600 ticks with the arm swinging
    (a rotor noise block refill), lists and arrays as commands, fans, a steady wind, a gain
    schedule, latencies 0 to 3, noise off; a clone and a copied state on for 50 more; then a floor
    strike, a tilt and a non-finite state detected with the same messages."""
    cfg = list(_lab_configs())[which]
    a, b = Lab(cfg), Lab(cfg)
    rng = np.random.default_rng(which)
    with np.errstate(all="ignore"):
        for k in range(600):
            q = np.array(cfg.q0) + 0.4 * np.sin(0.01 * k + np.arange(4)) + 0.01 * rng.standard_normal(4)
            g = float(rng.uniform(-0.01, 0.07))
            ra = a.step(q if k % 3 else q.tolist(), g)
            rb = _step_python(b, q if k % 3 else q.tolist(), g)
            assert _lab_state(a) == _lab_state(b), k
            assert ra is a.readings and rb is b.readings
        c, e = a.clone(), Lab(cfg)      # a clone and a copied state fly on as the original
        e.copy_state_from(a)
        for k in range(50):
            q = np.array(cfg.q0) + 0.1 * np.cos(0.02 * k + np.arange(4))
            for lab in (a, c, e):
                lab.step(q, 0.03)
            _step_python(b, q, 0.03)
            assert _lab_state(a) == _lab_state(b) == _lab_state(c) == _lab_state(e), k
        for poke in ("floor", "tilt", "nan"):
            for lab in (a, b):
                if poke == "floor":
                    lab.data.qpos[2] = 0.25
                elif poke == "tilt":
                    lab.data.qpos[2], lab.data.qpos[3:7] = 1.0, (0.5, 0.7, 0.5, 0.1)
                else:
                    lab.data.qvel[0] = np.nan
                lab.diverged = None
            a.step(np.array(cfg.q0))
            _step_python(b, np.array(cfg.q0))
            assert a.diverged is not None and _lab_state(a) == _lab_state(b), poke


def test_ideal_lab_step_readings_are_new_arrays_and_no_compile_in_flight() -> None:
    """Each tick's readings are new arrays (a kept reading does not change), drag_force is a copy,
    and the first ticks of a new lab compile nothing (its loops were warmed when it was made)."""
    from amc.sim import lab_kernel

    lab = Lab(LabConfig())
    n = (len(lab_kernel.actuate.signatures), len(lab_kernel.sense.signatures))
    r1 = lab.step(np.zeros(4))
    keep = [r1.mocap_pos.copy(), r1.gyro.copy(), r1.q.copy()]
    f = lab.drag_force
    f[:] = 99.0
    for _ in range(3):
        r2 = lab.step([0.1, 0.0, 0.0, 0.0], 0)
    ro = np.zeros(4)
    ro.flags.writeable = False
    lab.step(ro)                            # a read-only and a strided command: copied, not compiled for
    lab.step(np.zeros(8)[::2])
    assert all(np.array_equal(x, y) for x, y in zip(keep, [r1.mocap_pos, r1.gyro, r1.q]))
    assert r2.mocap_pos.base is not r1.mocap_pos.base and not np.array_equal(lab.drag_force, 99.0)
    assert (len(lab_kernel.actuate.signatures), len(lab_kernel.sense.signatures)) == n


def test_lab_kernel_cache_is_stale_with_the_loops_it_calls() -> None:
    """The lab's loops' numba cache entries carry the stamps of the modules they call (sim/jit.py
    compiled_with), so an edit to any of them recompiles the lab's loops too."""
    from amc.sim import autopilot_kernel, lab_kernel, noise_kernel, sensors_kernel, servo_kernel
    from amc.sim.jit import _stamp

    for fn, deps in ((lab_kernel.actuate, (autopilot_kernel, noise_kernel, servo_kernel)),
                     (lab_kernel.sense, (sensors_kernel,))):
        stamp = fn._cache._cache_file._source_stamp
        assert stamp[1:] == tuple(_stamp(m) for m in deps)


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), latency=st.integers(0, 3), ticks=st.lists(st.tuples(
           _vec(3), _ANGLE, _ANGLE, _ANGLE, _vec(3), _vec(4), _vec(4), _ANY, _vec(3), _vec(3)), min_size=1, max_size=7),
       std=st.sampled_from([0.0, 0.3]), top=st.floats(0.5, 20.0), k=st.tuples(st.floats(0.0, 1.0), st.floats(0.0, 1.0)))
def test_lab_actuate_matches_the_owners_methods(seed, latency, ticks, std, top, k) -> None:
    """lab_kernel.actuate gives Autopilot.tick, the command's copy, ColouredNoise.add_clamped,
    ServoBus.step, the gripper's clamp and WindField.drag's Python form one after the other, bit
    for bit, over up to 7 ticks (the position loop on the first and sixth), NaN and infinities."""
    from amc.sim import lab_kernel as K
    from amc.sim.lab import _lab_kernel

    _lab_kernel()
    ap = Autopilot(_NOMINAL, AutopilotGains())
    noise = ColouredNoise(np.random.default_rng(seed), 4, std, 2.0, 0.002)
    bus = ServoBus(ServoConfig(bus_latency_ticks=latency), np.zeros(4), 0.002)
    ap2, noise2, bus2 = copy.deepcopy(ap), copy.deepcopy(noise), copy.deepcopy(bus)
    lay = np.zeros(K.LAY, np.int64)
    lay[K.ROT], lay[K.SRV], lay[K.FIN], lay[K.QARM], lay[K.NQ] = 1, 5, 9, 2, 4
    par = np.zeros(K.PAR)
    par[K.ROTOR_MAX], par[K.NOISE_A], par[K.MAX_STEP], par[K.KI_DT] = top, noise.a, bus.max_step, bus.ki_dt
    par[K.COUNTS], par[K.RAD_PER_COUNT], par[K.K_XY], par[K.K_Z] = COUNTS_PER_RAD, _RAD_PER_COUNT, *k
    ctrl, want_ctrl, thrust_cmd, drag = np.zeros(12), np.zeros(12), np.zeros(4), np.zeros((2, 6))
    with np.errstate(all="ignore"):
        for n, (pos, roll, pitch, yaw, rates, q_cmd, q_true, grip, wind, vel) in enumerate(ticks):
            try:
                want_thrust = ap2.tick(tuple(pos.tolist()), roll, pitch, yaw, tuple(rates.tolist())).copy()
            except (ValueError, ZeroDivisionError, OverflowError):
                return
            noise2.add_clamped(want_thrust, top, want_ctrl[1:5])
            bus2.step(q_cmd, q_true, out=want_ctrl[5:9])
            want_ctrl[9:11] = 0.5 * min(max(grip, 0.0), 0.05)
            want_drag = _drag_python(wind, vel, *k)
            qpos = np.concatenate([[7.0, 7.0], q_true, [7.0]])
            row = noise.next_row()
            bus.slot = K.actuate(ap.state, ap.params, n % ap.position_divider == 0, pos, roll, pitch, yaw, rates,
                                 thrust_cmd, noise.value, noise.scaled, row, q_cmd, bus.state, bus.slot, grip, wind, ctrl,
                                 qpos, vel, drag[1, 0:3], par, lay)
            ap.count += 1
            assert _bits(thrust_cmd) == _bits(want_thrust), n
            assert _bits(ctrl) == _bits(want_ctrl), n
            assert _bits(drag[1, 0:3]) == _bits(want_drag), n
            assert _bits(ap.state) == _bits(ap2.state) and _bits(noise.value) == _bits(noise2.value), n
            assert _bits(bus.target) == _bits(bus2.target) and _bits(bus.integral) == _bits(bus2.integral), n
            assert bus.slot == bus2.slot and noise._k == noise2._k, n


def _check_python(z: float, v: list[float], bad: list[int], quat: list[float]) -> bool:
    """Whether Lab._check (its Python form) would call the state diverged."""
    if not math.isfinite(z) or not math.isfinite(v[0] + v[3] + v[6]):
        return True
    if bad[0] or bad[1] or bad[2]:
        return True
    if z < 0.3:
        return True
    _, x, y, _ = quat
    return 1.0 - 2.0 * (x * x + y * y) < 0.2


@settings(max_examples=500, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), enabled=st.booleans(), start=st.booleans(), qpos=_vec(9), qvel=_vec(10),
       pos=_vec(3), quat=_vec(4), sensordata=_vec(7), bad=st.lists(st.sampled_from([0, 0, 0, 1, 3]), min_size=3, max_size=3))
def test_lab_sense_matches_check_and_sample(seed, enabled, start, qpos, qvel, pos, quat, sensordata, bad) -> None:
    """lab_kernel.sense gives Lab._check's verdict (as its screen: any state _check would call
    diverged), _sample_python's readings and filter state and the fingers' sum, bit for
    bit, NaN and infinities included."""
    from amc.sim import lab_kernel as K
    from amc.sim.lab import _lab_kernel

    _lab_kernel()
    a = SensorSuite(SensorConfig(enabled=enabled), np.random.default_rng(seed), 0.002)
    if start:
        a.initialised, a.roll, a.pitch = True, float(pos[0]) * 0.05, float(pos[1]) * 0.05
    b = copy.deepcopy(a)
    lay = np.zeros(K.LAY, np.int64)
    lay[K.QARM], lay[K.QFIN], lay[K.DARM], lay[K.UAV], lay[K.GYRO], lay[K.ACCEL], lay[K.NQ] = 3, 7, 6, 1, 0, 4, 3
    lay[K.BADQPOS], lay[K.BADQVEL], lay[K.BADQACC] = 2, 3, 5
    warnings = np.zeros((8, 2), np.int32)
    warnings[[2, 3, 5], 1] = bad
    xpos, xquat = np.zeros((2, 3)), np.zeros((2, 4))
    xpos[1], xquat[1] = pos, quat
    with np.errstate(all="ignore"):
        suspect = _check_python(float(qpos[2]), qvel.tolist(), bad, quat.tolist())
        try:
            want = _sample_python(b, 0.0, pos, quat, sensordata[0:3], sensordata[4:7], qpos[3:6], qvel[6:9], 0.0)
        except (ValueError, ZeroDivisionError, OverflowError):
            return
        out = np.empty(13 + 6)
        row = a.next_row()
        roll, pitch, yaw, grip, got_suspect = K.sense(qpos, qvel, xpos, xquat, sensordata, warnings[:, 1], a.block, row,
                                                      a.params, a.roll, a.pitch, a.mode(), out, lay)
    assert got_suspect == suspect
    assert _bits(grip) == _bits(qpos[7] + qpos[8])
    assert _bits([roll, pitch, yaw]) == _bits([want.roll, want.pitch, want.mocap_yaw])
    assert _bits(out) == _bits(np.concatenate([want.mocap_pos, want.mocap_quat, want.gyro, want.accel, want.q, want.qd]))


# ---------------------------------------------------------------------------------------------- the fans' wind
def _wind_python(field, p) -> np.ndarray:
    """WindField.wind_at's Python form (the steady wind plus each fan's `velocity`: its gusts' step,
    `mean_speed`'s `rel @ axis` and `np.linalg.norm`), the reference of sim/wind_kernel.py."""
    w = field.steady.copy()
    for fan in field.fans:
        w += fan.velocity(p)
    field.last_wind = w
    return w


_SPOT = st.floats(-3.0, 3.0, width=64)
_FAN = st.builds(lambda pos, aim, speed, radius, turb, corner, on: (pos, aim, speed, radius, turb, corner, on),
                 st.tuples(_SPOT, _SPOT, _SPOT), st.tuples(_SPOT, _SPOT, _SPOT), st.floats(0.0, 15.0),
                 st.floats(0.02, 1.0), st.sampled_from([0.0, 0.3, 1.0]), st.floats(0.01, 50.0), st.booleans())
_POINT = st.one_of(_vec(3, _SPOT), _vec(3, _SPOT), _vec(3), _vec(3, _HYPOT),
                   st.sampled_from(["target", "origin", "axis", "behind", "core"]))
_SWITCH = st.one_of(st.none(), st.tuples(st.booleans(), st.one_of(st.floats(0.0, 15.0), _ANY)))


def _fan_configs(fans):
    from amc.sim.config import FanConfig, SimConfigError

    out = []
    for pos, aim, speed, radius, turb, corner, on in fans:
        try:
            out.append(FanConfig(position=pos, target=aim, speed=speed, radius=radius, turbulence=turb,
                                 gust_corner_hz=corner, enabled=on))
        except SimConfigError:
            pass
    return tuple(out)


def _point(p, fan) -> np.ndarray:
    """p, or a point where the jet's special cases are: on the axis (r = 0), at the fan, behind it, in the core."""
    if not isinstance(p, str):
        return p
    o, a = fan.origin, fan.axis
    s = {"target": fan.s_target, "origin": 0.0, "axis": 0.5 * fan.s_target, "behind": -0.3, "core": 0.5 * fan.core}[p]
    return np.array(o + s * a)


@settings(max_examples=400, deadline=None)
@given(fans=st.lists(_FAN, min_size=1, max_size=3), steady=_vec(3, st.one_of(_SPOT, st.sampled_from([0.0, -0.0]))),
       seed=st.integers(0, 2**32 - 1), ticks=st.lists(st.tuples(_POINT, _SWITCH), min_size=1, max_size=6),
       refill=st.booleans())
def test_fans_wind_matches_python(fans, steady, seed, ticks, refill) -> None:
    """WindField.wind_now and wind_at (sim/wind_kernel.py, steady fans) give the Python form's wind,
    last_wind and gusts bit for bit (1 to 3 fans, on and off, switched in flight to any speed, a
    block refill, points on the axis, at and behind the fan, in the core, NaN and infinities);
    where the Python form raises, they raise the same error."""
    from amc.sim.config import WindConfig
    from amc.sim.disturbances import WindField

    cfgs = _fan_configs(fans)
    if not cfgs:
        return
    a = WindField(WindConfig(steady=tuple(steady.tolist()), fans=cfgs), np.random.default_rng(seed), 0.002)
    assert a._gusts is not None
    if refill:
        for fan in a.fans:
            fan.gusts.step()
            fan.gusts._k = 999
    b = copy.deepcopy(a)
    with np.errstate(all="ignore"):
        for k, (p, switch) in enumerate(ticks):
            p = _point(p, a.fans[k % len(a.fans)])
            if switch is not None:
                i = k % len(a.fans)
                for f in (a, b):
                    f.fans[i].enabled, f.fans[i].speed = switch
            try:
                want = _wind_python(b, p)
            except (OverflowError, ZeroDivisionError) as e:
                with pytest.raises(type(e)):
                    (a.wind_now if k % 2 else a.wind_at)(p)
                return
            got = (a.wind_now if k % 2 else a.wind_at)(p)
            assert _bits(got) == _bits(want), k
            assert got is a.last_wind and got is not want
            for fa, fb in zip(a.fans, b.fans):
                assert _bits(fa.gusts.value) == _bits(fb.gusts.value) and fa.gusts._k == fb.gusts._k, k
                assert (fa.speed, fa.enabled) == (fb.speed, fb.enabled) or math.isnan(fa.speed), k


def test_fans_wind_matches_python_over_the_jets() -> None:
    """The same over 20000 ticks of the wind mission's two fans at points all over their jets (a
    gusts' block refill every 1000): enough `(r / width) ** 2` for libm's pow to differ from
    `x * x` some 30 times (a loop squaring by a product fails here, at tick 510)."""
    from amc.sim.config import FanConfig, WindConfig
    from amc.sim.disturbances import WindField

    fans = (FanConfig(position=(0.0, -1.0, 1.0)), FanConfig(position=(0.0, 1.0, 1.0), turbulence=0.0))
    a = WindField(WindConfig(steady=(0.3, -0.0, 0.1), fans=fans), np.random.default_rng(2), 0.002)
    b = copy.deepcopy(a)
    pts = np.random.default_rng(3).uniform((-0.6, -1.5, 0.4), (0.6, 1.5, 1.6), (20000, 3))
    squares = 0
    for k, p in enumerate(pts):
        assert _bits(a.wind_now(p)) == _bits(_wind_python(b, p)), k
        for fan in a.fans:
            rel = p - fan.origin
            s = float(rel @ fan.axis)
            if s > 0.0:
                q = float(np.linalg.norm(rel - s * fan.axis)) / (fan.cfg.radius + 0.12 * s)
                squares += q ** 2 != q * q
    assert squares >= 5


def test_fans_wind_other_points_the_python_form_and_clones() -> None:
    """wind_at on a point the loop was not warmed for (a list, a read-only or strided array) takes the
    Python form; a clone's fans switch its own loop's bank; no call compiles after the field is made."""
    from amc.sim import wind_kernel
    from amc.sim.config import FanConfig, WindConfig
    from amc.sim.disturbances import WindField

    fans = (FanConfig(position=(0.0, -1.0, 1.0)), FanConfig(position=(0.0, 1.0, 1.0), speed=3.0))
    a = WindField(WindConfig(fans=fans), np.random.default_rng(1), 0.002)
    n = len(wind_kernel.wind.signatures)
    b = copy.deepcopy(a)
    ro = np.array([0.1, 0.2, 0.9])
    ro.flags.writeable = False
    for p in ([0.1, 0.2, 0.9], ro, np.array([0.1, 0.0, 0.2, 0.0, 0.9])[::2], np.array([0.1, 0.2, 0.9])):
        assert _bits(a.wind_at(p)) == _bits(_wind_python(b, np.array(p, float)))
    c = copy.deepcopy(a)
    c.fans[1].enabled = False
    assert a.fans[1].enabled and c._bank[1, wind_kernel.ENABLED] == 0.0 and c.fans[1]._bank is c._bank
    assert a.fans[0].origin.flags.writeable is False
    p = np.array([0.0, 0.3, 1.0])
    a.fans[1].enabled = False
    assert _bits(c.wind_now(p)) == _bits(a.wind_now(p))
    assert len(wind_kernel.wind.signatures) == n
