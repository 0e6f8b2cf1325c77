"""The ideal lab's tick around the physics (sim/lab.py `Lab.step`) as two compiled loops (numba):

- `actuate`, before `mj_step`: the autopilot's tick (sim/autopilot_kernel.py), the rotors' noisy
  thrust clamped to [0, rotor_max] (sim/noise_kernel.py), the servo bus (sim/servo_kernel.py), the
  gripper's clamp and the airframe drag (sim/disturbances.py `WindField.drag`), all written into
  MjData's `ctrl` and `xfrc_applied`;
- `sense`, after it: `Lab._check`'s divergence screen and the sensors' sample
  (sim/sensors_kernel.py) with the gripper's opening.

They call the owners' own compiled loops (so their bits are those loops' bits) and do the rest
with the same IEEE operations in the same order as the Python forms they replaced: CPython's
`math.hypot` is ported (`py_hypot`, CPython 3.11's vector_norm for two coordinates, its NaN and
infinity rules included; libm's hypot differs from it in the last bit now and then), Python's
`min` and `max` as compares that keep the first argument on a tie or a NaN.
tests/sim/test_kernels.py compares each with its Python form, bit for bit. A call costs numba's
dispatch of its arguments (some 0.05 us an array): the arrays are whole MjData fields and the
owners' state, the addresses in `lay`, the constants in `par`.

Compiled once per install and CPU and cached on disk (sim/jit.py `compiled_with`: the cache entry
is also stale when a module it calls changed); loaded when a lab is made, not in a flight's
first tick.
"""

from __future__ import annotations

import math

import numpy as np

from amc.sim import autopilot_kernel, noise_kernel, sensors_kernel, servo_kernel
from amc.sim.jit import compiled, compiled_with

__all__ = ["actuate", "sense", "py_hypot", "drag", "LAY", "PAR", "ROT", "SRV", "FIN", "QARM", "DARM", "UAV", "GYRO",
           "ACCEL", "NQ", "BADQPOS", "BADQVEL", "BADQACC", "ROTOR_MAX", "NOISE_A", "MAX_STEP", "KI_DT", "COUNTS", "RAD_PER_COUNT", "K_XY", "K_Z"]

# `lay`'s entries (int64): ctrl addresses of the rotors, servos and fingers, qpos address of the arm
# joints and of the fingers, qvel address of the arm joints, the UAV's body id, sensordata addresses
# of the gyro and the accelerometer, the number of arm joints, MuJoCo's warning numbers of a bad
# qpos, qvel and qacc
ROT, SRV, FIN, QARM, QFIN, DARM, UAV, GYRO, ACCEL, NQ, BADQPOS, BADQVEL, BADQACC = range(13)
LAY = 13
# `par`'s entries (float64): the rotors' top thrust, the rotor noise's pole, the servo profile's step
# and integral rate times dt, the encoder's counts per radian and its inverse, the drag coefficients
ROTOR_MAX, NOISE_A, MAX_STEP, KI_DT, COUNTS, RAD_PER_COUNT, K_XY, K_Z = range(8)
PAR = 8

_SPLIT = 134217729.0          # 2**27 + 1, Veltkamp's splitter


@compiled
def _sq(x: float) -> tuple[float, float]:
    """(hi, lo) with hi + lo = x * x exactly (Dekker's product; CPython's dl_mul gives the same)."""
    hi = x * x
    t = _SPLIT * x
    xh = t - (t - x)
    xl = x - xh
    lo = (((xh * xh - hi) + xh * xl) + xl * xh) + xl * xl
    return hi, lo


@compiled
def _norm2(a: float, b: float, mx: float) -> float:
    """CPython's vector_norm for two finite non-negative coordinates, mx their maximum (normal, not 0)."""
    e = math.frexp(mx)[1]
    scale = math.ldexp(1.0, -e)
    csum, frac1, frac2 = 1.0, 0.0, 0.0
    for v in (a, b):
        hi, lo = _sq(v * scale)
        s = csum + hi
        frac2 += (csum - s) + hi
        csum = s
        frac1 += lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    hi, lo = _sq(h)                              # dl_mul(-h, h) is (-hi, -lo)
    s = csum - hi
    frac2 += (csum - s) - hi
    csum = s
    frac1 -= lo
    x = csum - 1.0 + (frac1 + frac2)
    h += x / (2.0 * h)
    return h / scale


@compiled
def py_hypot(x: float, y: float) -> float:
    """math.hypot(x, y) as CPython 3.11 computes it (an infinity wins over a NaN)."""
    a, b = abs(x), abs(y)
    mx = 0.0
    if a > mx:
        mx = a
    if b > mx:
        mx = b
    if math.isinf(mx):
        return mx
    if math.isnan(a) or math.isnan(b):
        return math.nan
    if mx == 0.0:
        return mx
    if math.frexp(mx)[1] < -1023:
        # below 2**-1024 ldexp(1, -e) would overflow: CPython 3.11 divides by the maximum instead and
        # sums the squares compensated from 1.0 (3.12 rescales by DBL_MIN; 3.11's bits are these)
        csum, frac = 1.0, 0.0
        for v in (a, b):
            v = v / mx
            v = v * v
            old = csum
            csum += v
            frac += (old - csum) + v
        return mx * math.sqrt(csum - 1.0 + frac)
    return _norm2(a, b, mx)


@compiled
def drag(wind: np.ndarray, vel: np.ndarray, k_xy: float, k_z: float, out: np.ndarray) -> None:
    """`WindField.drag`'s force from the wind (3,) and the airframe's velocity (first 3 of `vel`) into `out` (3,)."""
    hx = wind[0] - vel[0]
    hy = wind[1] - vel[1]
    vz = wind[2] - vel[2]
    h = py_hypot(hx, hy)
    out[0] = k_xy * h * hx
    out[1] = k_xy * h * hy
    out[2] = k_z * abs(vz) * vz


@compiled_with(autopilot_kernel, noise_kernel, servo_kernel)
def actuate(ap_st: np.ndarray, ap_par: np.ndarray, position: bool, pos: np.ndarray, roll: float, pitch: float,
            yaw: float, rates: np.ndarray, thrust_cmd: np.ndarray, noise: np.ndarray, scaled: np.ndarray, row: int,
            q_cmd: np.ndarray, servo: np.ndarray, slot: int, gripper: float, wind: np.ndarray, ctrl: np.ndarray, qpos: np.ndarray, qvel: np.ndarray, drag_out: np.ndarray,
            par: np.ndarray, lay: np.ndarray) -> int:
    """Everything of a tick before the physics, into MjData's `ctrl` and the UAV's `xfrc_applied`
    row (`drag_out`); returns the servo ring's next slot.

    The autopilot's tick on its state `ap_st` (from `ap_par`, the readings' position, roll, pitch,
    yaw and body rates), its rotor commands copied into `thrust_cmd`; the rotor noise's step
    (`noise` in place, `scaled[row]`) and each command plus its noise clamped into ctrl; the servo
    bus (its `state` in place, the ring's `slot`) from `q_cmd` and the true joints; the
    gripper command clamped to [0, 0.05] m, half of it on each finger; the drag from `wind`."""
    autopilot_kernel.tick(ap_st, ap_par, position, pos, roll, pitch, yaw, rates)
    for i in range(4):
        thrust_cmd[i] = ap_st[autopilot_kernel.ROTOR_CMD + i]
    r = lay[ROT]
    noise_kernel.add_clamped(noise, par[NOISE_A], scaled, row, thrust_cmd, par[ROTOR_MAX], ctrl[r: r + 4])
    n, s, a = lay[NQ], lay[SRV], lay[QARM]
    slot = servo_kernel.step(q_cmd, qpos[a: a + n], servo, slot, par[MAX_STEP], par[KI_DT], par[COUNTS],
                             par[RAD_PER_COUNT], ctrl[s: s + n])
    g = gripper                     # min(max(g, 0.0), 0.05) as the builtins give it
    if 0.0 > g:
        g = 0.0
    if 0.05 < g:
        g = 0.05
    half = 0.5 * g
    f = lay[FIN]
    ctrl[f] = half
    ctrl[f + 1] = half
    drag(wind, qvel, par[K_XY], par[K_Z], drag_out)
    return slot


@compiled_with(sensors_kernel)
def sense(qpos: np.ndarray, qvel: np.ndarray, xpos: np.ndarray, xquat: np.ndarray, sensordata: np.ndarray,
          warnings: np.ndarray, block: np.ndarray, row: int, spar: np.ndarray, roll: float, pitch: float, mode: int,
          out: np.ndarray, lay: np.ndarray) -> tuple[float, float, float, float, bool]:
    """Everything of a tick after the physics: (roll, pitch, yaw, gripper opening, suspect).

    `suspect` is `Lab._check`'s screen: the UAV's height or the velocity sum not finite, a MuJoCo
    warning of a bad qpos, qvel or qacc (`warnings`, MjData.warning's numbers), the height below
    0.3 m, the tilt cosine below 0.2; the lab then runs `_check` itself. The sensors' sample (sensors_kernel.sample from the UAV's position and quaternion,
    the gyro and accelerometer, the arm joints; `block[row]` its noise, `spar` its parameters,
    `mode` its filter state, the hypot of the accelerometer pair CPython's) writes the readings'
    arrays into `out`; the gripper opening is the two fingers' sum."""
    b = lay[UAV]
    z = qpos[2]
    v = qvel[0] + qvel[3] + qvel[6]
    x, y = xquat[b, 1], xquat[b, 2]
    cos_tilt = 1.0 - 2.0 * (x * x + y * y)
    suspect = (not (math.isfinite(z) and math.isfinite(v)) or warnings[lay[BADQPOS]] != 0
               or warnings[lay[BADQVEL]] != 0 or warnings[lay[BADQACC]] != 0 or z < 0.3 or cos_tilt < 0.2)
    g, a = lay[GYRO], lay[ACCEL]
    accel = sensordata[a: a + 3]
    if mode == sensors_kernel.DISABLED:
        h = 0.0
    elif mode == sensors_kernel.LEVELLING:
        h = py_hypot(accel[1], accel[2])
    else:
        h = py_hypot(accel[1] + block[row, 10], accel[2] + block[row, 11])
    n, qa, da = lay[NQ], lay[QARM], lay[DARM]
    roll, pitch, yaw = sensors_kernel.sample(xpos[b], xquat[b], sensordata[g: g + 3], accel, qpos[qa: qa + n],
                                             qvel[da: da + n], block, row, spar, roll, pitch, mode, h, out)
    f = lay[QFIN]
    return roll, pitch, yaw, qpos[f] + qpos[f + 1], suspect
