"""Disturbances from the simulated world: the fans' turbulent jets and the airframe drag they
cause, and the gain schedule (a ground-station retune in flight, paper Experiment III).

Rotor thrust noise lives with the rotors in sim/lab.py. Nothing here knows what a controller will
do; each source draws from its own seeded generator.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from amc.sim.config import FanConfig, GainPhase, RealismConfig, WindConfig
from amc.sim.noise import ColouredNoise, NoiseBank

__all__ = ["Fan", "WindField", "GainSchedule"]


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


class Fan:
    """A fan's jet: centre-line speed falling as 1/distance past a potential core of two fan
    radii (a turbulent round jet), a Gaussian lateral profile widening with distance, and gusts
    (coloured noise along and across the axis, relative to the local mean speed)."""

    def __init__(self, cfg: FanConfig, rng: np.random.Generator, dt: float) -> None:
        self.cfg = cfg
        self.meander: ColouredNoise | None = None
        self.pulsation: ColouredNoise | None = None
        self.origin = np.asarray(cfg.position, float)
        target = np.asarray(cfg.target, float)
        self.axis = _unit(target - self.origin)
        helper = np.array([0.0, 0.0, 1.0]) if abs(self.axis[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        self.e1 = _unit(np.cross(self.axis, helper))
        self.e2 = np.cross(self.axis, self.e1)
        self.s_target = float(np.linalg.norm(target - self.origin))
        self.core = 2.0 * cfg.radius
        self.gusts = ColouredNoise(rng, 3, cfg.turbulence, cfg.gust_corner_hz, dt)
        for a in (self.origin, self.axis, self.e1, self.e2):
            a.flags.writeable = False   # the jet's geometry is fixed: the compiled loop's `bank` has a copy
        K = _wind_kernel()
        self._bank = np.zeros((1, K.FAN))
        """Row `_row` of it is this fan's row of sim/wind_kernel.py's `bank`: its own array until a
        wind field takes the fan in, then the field's. The properties `speed` and `enabled` live
        there, so that a switch in flight reaches the compiled loop."""
        self._row = 0
        self._bank[0] = self._bank_row()
        self.enabled = cfg.enabled
        self.speed = cfg.speed

    @property
    def speed(self) -> float:
        """Centre-line wind speed at the target point [m/s] (switched in flight by the console)."""
        return self._bank.item(self._row, _WK.SPEED)

    @speed.setter
    def speed(self, value: float) -> None:
        self._bank[self._row, _WK.SPEED] = float(value)

    @property
    def enabled(self) -> bool:
        """Whether the fan blows (switched in flight by the console)."""
        return self._bank.item(self._row, _WK.ENABLED) != 0.0

    @enabled.setter
    def enabled(self, value: bool) -> None:
        self._bank[self._row, _WK.ENABLED] = 1.0 if value else 0.0

    def _bank_row(self) -> np.ndarray:
        """This fan's row of sim/wind_kernel.py's `bank` (a new array): its geometry, then its speed
        and switch as they are now."""
        K = _WK
        row = self._bank[self._row].copy()
        row[K.ORIGIN: K.ORIGIN + 3], row[K.AXIS: K.AXIS + 3] = self.origin, self.axis
        row[K.E1: K.E1 + 3], row[K.E2: K.E2 + 3] = self.e1, self.e2
        row[K.S_TARGET], row[K.CORE], row[K.RADIUS], row[K.GUST_A] = self.s_target, self.core, self.cfg.radius, self.gusts.a
        return row

    def make_unsteady(self, realism: RealismConfig, rng: np.random.Generator, dt: float) -> None:
        """A real fan's jet (realism profile `paper`): its axis wanders (two angles, coloured) and its
        speed pulsates, each from `rng` (its own generator, so the gusts' stream is unchanged)."""
        self.meander = ColouredNoise(rng, 2, realism.fan_meander, realism.fan_meander_hz, dt)
        self.pulsation = ColouredNoise(rng, 1, realism.fan_pulsation, realism.fan_pulsation_hz, dt)

    def mean_speed(self, p: np.ndarray, axis: np.ndarray | None = None) -> float:
        """Mean jet speed [m/s] at world point p (along `axis`, the jet's own by default)."""
        axis = self.axis if axis is None else axis
        rel = p - self.origin
        s = float(rel @ axis)
        if s <= 0.0:
            return 0.0
        r = float(np.linalg.norm(rel - s * axis))
        centre = self.speed * self.s_target / max(s, self.core)
        width = self.cfg.radius + 0.12 * s
        return centre * math.exp(-((r / width) ** 2))

    def velocity(self, p: np.ndarray) -> np.ndarray:
        """Wind velocity [m/s] at p for the current gust sample, shape (3,)."""
        g = self.gusts.step()
        if self.meander is not None:
            return self._unsteady_velocity(p, g)
        if not self.enabled or self.speed <= 0.0:
            return np.zeros(3)
        u = self.mean_speed(p)
        return u * ((1.0 + g[0]) * self.axis + g[1] * self.e1 + g[2] * self.e2)

    def _unsteady_velocity(self, p: np.ndarray, g: np.ndarray) -> np.ndarray:
        m = self.meander.step()
        k = 1.0 + float(self.pulsation.step()[0])
        if not self.enabled or self.speed <= 0.0:
            return np.zeros(3)
        axis = _unit(self.axis + m[0] * self.e1 + m[1] * self.e2)
        u = max(k, 0.0) * self.mean_speed(p, axis)
        return u * ((1.0 + g[0]) * axis + g[1] * self.e1 + g[2] * self.e2)


class WindField:
    """Steady wind plus fans; `drag` gives the force on the airframe from the relative airflow.

    Without the realism profile's unsteady fans, the fans' wind is one compiled loop a tick
    (sim/wind_kernel.py, the bits of `Fan.velocity` summed as `wind_at`'s Python form): the fans and
    their jets' geometry are fixed when the field is made; their `speed` and `enabled` may be
    switched at any time."""

    def __init__(self, cfg: WindConfig, rng: np.random.Generator, dt: float,
                 unsteady: tuple[RealismConfig, np.random.Generator] | None = None) -> None:
        self.cfg = cfg
        self.steady = np.asarray(cfg.steady, float)
        self.fans = [Fan(f, np.random.default_rng(rng.integers(2**63)), dt) for f in cfg.fans]
        if unsteady is not None:     # the realism profile's fans: from their own generator
            realism, urng = unsteady
            for fan in self.fans:
                fan.make_unsteady(realism, np.random.default_rng(urng.integers(2**63)), dt)
        self.k_xy = 0.5 * cfg.air_density * cfg.drag_area_xy
        self.k_z = 0.5 * cfg.air_density * cfg.drag_area_z
        self.last_wind = np.zeros(3)
        self._still = self.steady.copy()
        self._still.flags.writeable = False
        """The wind without fans (the steady wind), read-only: `wind_now`'s `last_wind` every tick."""
        self._gusts: NoiseBank | None = None
        """The fans' gusts in one bank when the compiled loop gives the wind (steady fans), else None."""
        if self.fans and unsteady is None:
            self._bank = np.array([fan._bank_row() for fan in self.fans])
            for i, fan in enumerate(self.fans):
                fan._bank, fan._row = self._bank, i
            self._gusts = NoiseBank([fan.gusts for fan in self.fans])
            _warm(len(self.fans))

    def wind_at(self, p: np.ndarray) -> np.ndarray:
        """Wind velocity [m/s] at world point p (advances the gusts one sample)."""
        if self._gusts is not None and type(p) is np.ndarray and p.dtype == np.float64 and p.shape == (3,):
            f = p.flags
            if f.c_contiguous and f.writeable:      # the array type the loop was warmed for
                return self._compiled_wind(p)
        w = self.steady.copy()
        for fan in self.fans:
            w += fan.velocity(p)
        self.last_wind = w
        return w

    def wind_now(self, p: np.ndarray) -> np.ndarray:
        """`wind_at(p)` for the lab's own use (read it, do not keep it): with no fan, `steady` itself
        and `last_wind` a read-only copy of it, the same every tick, not a new copy each time. With
        steady fans, p must be a writeable C-contiguous float64 array of 3 (the lab's view of the
        UAV's position: another type would compile the loop again)."""
        if self._gusts is not None:
            return self._compiled_wind(p)
        if not self.fans:
            self.last_wind = self._still
            return self.steady
        return self.wind_at(p)

    def _compiled_wind(self, p: np.ndarray) -> np.ndarray:
        """`wind_at`'s Python form as sim/wind_kernel.py's loop (a new array, also `last_wind`)."""
        g = self._gusts
        assert g is not None
        w = np.empty(3)
        i = _WK.wind(self.steady, p, self._bank, g.value, g.scaled, g.k, g.rows, 2.0, w)
        if i == -2:         # a fan's block is used up (every 1000 ticks): draw the next, then the same loop
            g.refill()
            i = _WK.wind(self.steady, p, self._bank, g.value, g.scaled, g.k, g.rows, 2.0, w)
        if i >= 0:          # the Python form raises in fan i's mean speed
            self.fans[i].mean_speed(p)
            raise AssertionError(f"fan {i}'s mean speed: the compiled loop stopped where the Python form goes on")
        self.last_wind = w
        return w

    def drag(self, p: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Aerodynamic drag force [N] on the airframe at position p [m] moving at v [m/s] (world).
        (The ideal lab's tick computes it in sim/lab_kernel.py `drag`, the same operations, after
        `wind_now`.)"""
        (wx, wy, wz), (vx, vy, vz) = self.wind_at(p).tolist(), np.asarray(v, float).tolist()
        hx, hy, vz = wx - vx, wy - vy, wz - vz      # the relative airflow, element by element
        h = math.hypot(hx, hy)
        return np.array([self.k_xy * h * hx, self.k_xy * h * hy, self.k_z * abs(vz) * vz])


class GainSchedule:
    """Piecewise-constant scales of the autopilot loops over time."""

    def __init__(self, phases: tuple[GainPhase, ...]) -> None:
        self.phases = phases

    def at(self, t: float) -> tuple[float, float, int]:
        """(translational scale, rotational scale, phase index or -1 before the first) at time t [s]."""
        k = -1
        for i, p in enumerate(self.phases):
            if t >= p.start:
                k = i
        if k < 0:
            return 1.0, 1.0, -1
        p = self.phases[k]
        return p.translational, p.rotational, k


_WK: Any = None
"""sim/wind_kernel.py once `_wind_kernel` has imported it: it loads numba, so the first fan does,
not `amc`'s import."""


def _wind_kernel() -> Any:
    """Import the fans' compiled loop (numba loads it from its cache on the first call)."""
    global _WK
    if _WK is None:
        from amc.sim import wind_kernel

        _WK = wind_kernel
    return _WK


def _warm(n: int) -> None:
    """Load (or compile) the loop, on arrays of the flight's types and layouts (n fans: any n is the same)."""
    K = _wind_kernel()
    bank = np.zeros((n, K.FAN))
    K.wind(np.zeros(3), np.zeros(3), bank, np.zeros((n, 3)), np.zeros((n, 1000, 3)), np.zeros(n, np.int64),
           np.full(n, 1000, np.int64), 2.0, np.empty(3))
