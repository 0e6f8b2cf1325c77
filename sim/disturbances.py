"""Disturbances from the simulated world: the fans' turbulent jets and the airframe drag they
cause, and the gain schedule (a ground-station retune in flight, paper Experiment III).

Rotor thrust noise lives with the rotors in sim/lab.py. Nothing here knows what a controller will
do; each source draws from its own seeded generator.
"""

from __future__ import annotations

import math

import numpy as np

from amc.sim.config import FanConfig, GainPhase, WindConfig
from amc.sim.noise import ColouredNoise

__all__ = ["Fan", "WindField", "GainSchedule"]


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


class Fan:
    """A fan's jet: centre-line speed falling as 1/distance past a potential core of two fan
    radii (a turbulent round jet), a Gaussian lateral profile widening with distance, and gusts
    (coloured noise along and across the axis, relative to the local mean speed)."""

    def __init__(self, cfg: FanConfig, rng: np.random.Generator, dt: float) -> None:
        self.cfg = cfg
        self.origin = np.asarray(cfg.position, float)
        target = np.asarray(cfg.target, float)
        self.axis = _unit(target - self.origin)
        helper = np.array([0.0, 0.0, 1.0]) if abs(self.axis[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        self.e1 = _unit(np.cross(self.axis, helper))
        self.e2 = np.cross(self.axis, self.e1)
        self.s_target = float(np.linalg.norm(target - self.origin))
        self.core = 2.0 * cfg.radius
        self.gusts = ColouredNoise(rng, 3, cfg.turbulence, cfg.gust_corner_hz, dt)
        self.enabled = cfg.enabled
        self.speed = cfg.speed

    def mean_speed(self, p: np.ndarray) -> float:
        """Mean jet speed [m/s] at world point p."""
        rel = p - self.origin
        s = float(rel @ self.axis)
        if s <= 0.0:
            return 0.0
        r = float(np.linalg.norm(rel - s * self.axis))
        centre = self.speed * self.s_target / max(s, self.core)
        width = self.cfg.radius + 0.12 * s
        return centre * math.exp(-((r / width) ** 2))

    def velocity(self, p: np.ndarray) -> np.ndarray:
        """Wind velocity [m/s] at p for the current gust sample, shape (3,)."""
        g = self.gusts.step()
        if not self.enabled or self.speed <= 0.0:
            return np.zeros(3)
        u = self.mean_speed(p)
        return u * ((1.0 + g[0]) * self.axis + g[1] * self.e1 + g[2] * self.e2)


class WindField:
    """Steady wind plus fans; `drag` gives the force on the airframe from the relative airflow."""

    def __init__(self, cfg: WindConfig, rng: np.random.Generator, dt: float) -> None:
        self.cfg = cfg
        self.steady = np.asarray(cfg.steady, float)
        self.fans = [Fan(f, np.random.default_rng(rng.integers(2**63)), dt) for f in cfg.fans]
        self.k_xy = 0.5 * cfg.air_density * cfg.drag_area_xy
        self.k_z = 0.5 * cfg.air_density * cfg.drag_area_z
        self.last_wind = np.zeros(3)

    def wind_at(self, p: np.ndarray) -> np.ndarray:
        """Wind velocity [m/s] at world point p (advances the gusts one sample)."""
        w = self.steady.copy()
        for fan in self.fans:
            w += fan.velocity(p)
        self.last_wind = w
        return w

    def drag(self, p: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Aerodynamic drag force [N] on the airframe at position p [m] moving at v [m/s] (world)."""
        rel = self.wind_at(p) - v
        hx, hy, vz = float(rel[0]), float(rel[1]), float(rel[2])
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
