"""The on-board cascaded PID autopilot (paper Sections V-B and VI-A), as the STM32F7 flight
controller runs it: a PD position loop (plus a small integral) at 100 Hz producing thrust and a
roll/pitch setpoint, a PID attitude loop at 500 Hz producing torques, and the X-configuration mixer.

It is designed from *nominal* parameters only: the weighed total mass, the bare airframe's inertia
and the rotor geometry. It knows nothing of the arm's CoM or motion; the attitude integrator takes
up the CoM torque. Everything is in the MuJoCo world frame (z up) and the FLU body frame.
Scalar Python math on purpose: at 500 Hz numpy's per-call overhead would dominate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from amc.sim.config import AutopilotGains

__all__ = ["NominalVehicle", "Autopilot", "GRAVITY"]

GRAVITY = 9.81


@dataclass(frozen=True)
class NominalVehicle:
    """What the autopilot's designer knows of the vehicle."""

    mass: float
    """Weighed total mass [kg]."""
    inertia: tuple[float, float, float]
    """Diagonal inertia of the bare airframe about its reference point [kg m^2]."""
    rotor_xy: tuple[tuple[float, float], ...]
    """Rotor positions in the body frame [m], order fr, fl, rl, rr."""
    yaw_coeff: tuple[float, ...]
    """Yaw reaction torque per newton of thrust, signed per rotor [m]."""
    max_thrust: float
    """Largest thrust of one rotor [N]."""


def _invert4(m: list[list[float]]) -> list[list[float]]:
    """Gauss-Jordan inverse of a 4x4 matrix (done once at start-up)."""
    n = 4
    a = [row[:] + [1.0 if i == j else 0.0 for j in range(n)] for i, row in enumerate(m)]
    for c in range(n):
        p = max(range(c, n), key=lambda r: abs(a[r][c]))
        a[c], a[p] = a[p], a[c]
        pv = a[c][c]
        a[c] = [v / pv for v in a[c]]
        for r in range(n):
            if r != c:
                f = a[r][c]
                a[r] = [vr - f * vc for vr, vc in zip(a[r], a[c])]
    return [row[n:] for row in a]


class Autopilot:
    """Cascaded PID flight controller. Call `tick` at the attitude rate; the position loop runs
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
