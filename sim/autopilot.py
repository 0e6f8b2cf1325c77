"""The on-board cascaded PID autopilot (paper Sections V-B and VI-A), as the STM32F7 flight
controller runs it: a PD position loop (plus a small integral) at 100 Hz producing thrust and a
roll/pitch setpoint, a PID attitude loop at 500 Hz producing torques, and the X-configuration mixer.

It is designed from *nominal* parameters only: the weighed total mass, the bare airframe's inertia
and the rotor geometry. It knows nothing of the arm's CoM or motion; the attitude integrator takes
up the CoM torque. Everything is in the MuJoCo world frame (z up) and the FLU body frame.
One compiled loop (sim/autopilot_kernel.py) steps it: at 500 Hz numpy's per-call overhead would dominate, and
scalar Python's attribute look-ups did.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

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
    every `position_divider`-th tick. The loops' state and parameters are two float vectors that
    one compiled loop steps (sim/autopilot_kernel.py, the bits of the scalar Python form it
    replaced: tests/sim/test_kernels.py)."""

    def __init__(self, nominal: NominalVehicle, gains: AutopilotGains, attitude_rate: float = 500.0,
                 position_rate: float = 100.0) -> None:
        self.nominal = nominal
        self.dt_att = 1.0 / attitude_rate
        self.position_divider = max(1, round(attitude_rate / position_rate))
        self.dt_pos = self.dt_att * self.position_divider
        rows = [[1.0] * 4, [y for _, y in nominal.rotor_xy], [-x for x, _ in nominal.rotor_xy], list(nominal.yaw_coeff)]
        self._mix = _invert4(rows)
        _load()
        self.state = np.zeros(K.STATE)
        """The loops' state, sim/autopilot_kernel.py's layout (the compiled tick steps it in place)."""
        self.params = np.zeros(K.PARAMS)
        """The loops' parameters, sim/autopilot_kernel.py's layout."""
        par = self.params
        par[K.DT_ATT], par[K.DT_POS] = self.dt_att, self.dt_pos
        par[K.INERTIA: K.INERTIA + 3] = nominal.inertia
        par[K.MASS], par[K.FMAX] = nominal.mass, nominal.max_thrust
        par[K.MIX: K.MIX + 16] = [v for row in self._mix for v in row]
        self.gains = gains
        self.trans_scale = 1.0
        self.rot_scale = 1.0
        self.reset((0.0, 0.0, 1.0), 0.0)

    @property
    def gains(self) -> AutopilotGains:
        return self._gains

    @gains.setter
    def gains(self, gains: AutopilotGains) -> None:
        self._gains = gains
        self.params[K.GAINS: K.GAINS + 12] = (gains.kp_xy, gains.kd_xy, gains.ki_xy, gains.kp_z, gains.kd_z, gains.ki_z,
                                            gains.kp_att, gains.kd_att, gains.ki_att, gains.kp_yaw, gains.kd_yaw,
                                            gains.ki_yaw)
        self.params[K.MAX_TILT] = gains.max_tilt

    @property
    def trans_scale(self) -> float:
        return float(self.params[K.TS])

    @trans_scale.setter
    def trans_scale(self, v: float) -> None:
        self.params[K.TS] = v

    @property
    def rot_scale(self) -> float:
        return float(self.params[K.RS])

    @rot_scale.setter
    def rot_scale(self, v: float) -> None:
        self.params[K.RS] = v

    @property
    def setpoint(self) -> tuple[float, float, float]:
        """Hover setpoint [m]."""
        return tuple(self.params[K.SETPOINT: K.SETPOINT + 3].tolist())

    @property
    def yaw_sp(self) -> float:
        """Yaw setpoint [rad]."""
        return float(self.params[K.YAW_SP])

    @property
    def thrust(self) -> float:
        """Collective thrust of the last tick [N]."""
        return float(self.state[K.THRUST])

    @property
    def roll_sp(self) -> float:
        return float(self.state[K.ROLL_SP])

    @property
    def pitch_sp(self) -> float:
        return float(self.state[K.PITCH_SP])

    @property
    def rotor_cmd(self) -> list[float]:
        """The last tick's four rotor thrust commands [N] (fr, fl, rl, rr)."""
        return self.state[K.ROTOR_CMD:].tolist()

    def reset(self, setpoint: tuple[float, float, float], yaw: float) -> None:
        """Clear the integrators and set the hover setpoint [m] and yaw [rad]."""
        self.params[K.SETPOINT: K.SETPOINT + 3] = tuple(float(v) for v in setpoint)
        self.params[K.YAW_SP] = float(yaw)
        self.count = 0
        """Ticks since the reset (the position loop runs on every `position_divider`-th from the first)."""
        st = self.state
        st[:] = 0.0                      # no previous position, velocity and integrators zero, level setpoints
        thrust = self.nominal.mass * GRAVITY
        st[K.THRUST] = thrust
        st[K.ROTOR_CMD:] = thrust / 4.0
        st[K.AZ] = GRAVITY

    def set_gain_scale(self, translational: float, rotational: float) -> None:
        """Scale the loops' gains (a ground-station retune in flight, paper Experiment III)."""
        self.trans_scale = float(translational)
        self.rot_scale = float(rotational)

    def tick(self, pos: np.ndarray, roll: float, pitch: float, yaw: float, rates: np.ndarray) -> np.ndarray:
        """One attitude-loop step from the estimates: position [m], roll/pitch/yaw [rad], body rates
        [rad/s] (float64 arrays, or sequences). Returns the four rotor thrust commands [N] (fr, fl,
        rl, rr), shape (4,), a view of the state (the next tick overwrites it)."""
        if type(pos) is not np.ndarray:
            pos = np.array(pos, float)
        if type(rates) is not np.ndarray:
            rates = np.array(rates, float)
        k = self.count
        self.count = k + 1
        K.tick(self.state, self.params, k % self.position_divider == 0, pos, roll, pitch, yaw, rates)
        return self.state[K.ROTOR_CMD:]


K: Any = None
"""sim/autopilot_kernel.py (the compiled tick, its state's and parameters' layout) once `_load` has
imported it: it loads numba, so the first autopilot does, not `amc`'s import."""


def _load() -> None:
    """Import the compiled tick and load it (from numba's cache after the first install)."""
    global K
    if K is None:
        from amc.sim import autopilot_kernel as k

        z = np.zeros(3)
        k.tick(np.zeros(k.STATE), np.ones(k.PARAMS), True, z, 0.0, 0.0, 0.0, z)
        K = k
