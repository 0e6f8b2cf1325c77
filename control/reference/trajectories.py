"""End-effector reference trajectories in the world frame (z up), sampled over the horizon.

Kinds:
- `setpoint`: a fixed position (paper Experiment I/II).
- `ellipse`: the paper's Experiment I shape. In the paper's z-down frame it is
  [cx + R sin(wt)/sqrt(5/4), cy + R cos(wt)/sqrt(5), cz - R cos(wt)]; mapped to z-up (y and z
  flip sign, control/frames.py) the offsets are [R sin(wt)/sqrt(5/4), -R cos(wt)/sqrt(5), R cos(wt)].
- `circle`: a circle of radius R in a horizontal or vertical plane, with an angular-rate
  schedule (paper Section IV-A data collection: stages of constant rate).
- `waypoints`: positions with hold times, travel speeds and gripper actions.

Each config is a frozen dataclass validated on construction; `build()` gives a trajectory whose
`sample(times)` returns positions and velocities, shape (K, 3) each.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from amc.control.reference.sequencer import PegInHoleRef  # the peg-in-hole mission sequencer (reacts to measurements)
from amc.control.validate import ControlConfigError, check_number, check_vec3

__all__ = [
    "Trajectory",
    "SetpointRef",
    "EllipseRef",
    "CircleRef",
    "Waypoint",
    "WaypointsRef",
    "REFERENCE_KINDS",
    "GRIPPER_OPEN",
    "GRIPPER_CLOSED",
]

GRIPPER_OPEN = 0.03
"""Gripper opening command for 'open' [m] (finger to finger)."""
GRIPPER_CLOSED = 0.0
"""Gripper opening command for 'close' [m]: the fingers squeeze whatever is between them."""


class Trajectory(Protocol):
    """A world-frame end-effector reference."""

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions [m] and velocities [m/s] at times t [s] shape (K,): two arrays (K, 3)."""

    def gripper(self, t: float) -> float:
        """Gripper opening command [m] at time t [s]."""

    def key_points(self) -> np.ndarray:
        """Points the trajectory must reach, world frame [m], shape (M, 3) (for validation)."""


class _Fixed:
    def __init__(self, p: np.ndarray) -> None:
        self.p = p
        self._cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k = len(t)
        if k not in self._cache:  # constant: one read-only window per length
            pos, vel = np.tile(self.p, (k, 1)), np.zeros((k, 3))
            pos.flags.writeable = False
            vel.flags.writeable = False
            self._cache[k] = (pos, vel)
        return self._cache[k]

    def gripper(self, t: float) -> float:
        return GRIPPER_OPEN

    def key_points(self) -> np.ndarray:
        return self.p[None, :]


@dataclass(frozen=True)
class SetpointRef:
    """Hold the end-effector at a fixed world position."""

    position: tuple[float, float, float]
    """Target [m], world frame."""
    kind: str = "setpoint"

    def __post_init__(self) -> None:
        check_vec3("reference.position", self.position)

    def build(self) -> Trajectory:
        return _Fixed(np.asarray(self.position, float))


def _ellipse_kernel() -> Any:
    """control/reference/ellipse_kernel.py's `ellipse_window`, imported on first use (it loads
    numba, about 0.3 s, which a process flying no ellipse does not pay), then kept."""
    global _ellipse_window
    if _ellipse_window is None:
        from amc.control.reference.ellipse_kernel import ellipse_window

        _ellipse_window = ellipse_window
    return _ellipse_window


_ellipse_window = None
"""ellipse_kernel.ellipse_window once `_ellipse_kernel` has loaded it."""


class _Ellipse:
    def __init__(self, c: np.ndarray, r: float, w: float) -> None:
        self.c, self.r, self.w = c, r, w
        self.ax = np.array([1.0 / math.sqrt(1.25), 0.0, 0.0])  # sin term
        self.bx = np.array([0.0, -1.0 / math.sqrt(5.0), 1.0])  # cos term
        self.sample(np.zeros(1))    # loads the compiled loop now, not in a flight's first tick

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # c + r (sin(w t) ax + cos(w t) bx) and r w (cos(w t) ax - sin(w t) bx): control/reference/
        # ellipse_kernel.py's loop, the bits of these operations on (k, 3) arrays in numpy (tested)
        t = np.asarray(t, float)
        pos, vel = np.empty((len(t), 3)), np.empty((len(t), 3))
        _ellipse_kernel()(np.ascontiguousarray(t), self.c, self.ax, self.bx, self.r, self.w, pos, vel)
        return pos, vel

    def gripper(self, t: float) -> float:
        return GRIPPER_OPEN

    def key_points(self) -> np.ndarray:
        phases = np.linspace(0.0, 2.0 * math.pi, 24, endpoint=False)
        return self.sample(phases / self.w)[0]


@dataclass(frozen=True)
class EllipseRef:
    """The paper's Experiment I ellipse around `centre` (world frame)."""

    centre: tuple[float, float, float]
    """Ellipse centre [m], world frame."""
    radius: float = 0.06
    """R [m] (paper: 0.06)."""
    rate: float = 1.5
    """Angular rate w [rad/s] (paper: 1.5)."""
    kind: str = "ellipse"

    def __post_init__(self) -> None:
        check_vec3("reference.centre", self.centre)
        check_number("reference.radius", self.radius, 0.0, 0.2)
        check_number("reference.rate", self.rate, 0.01, 10.0)

    def build(self) -> Trajectory:
        return _Ellipse(np.asarray(self.centre, float), float(self.radius), float(self.rate))


class _Circle:
    def __init__(self, c: np.ndarray, r: float, u: np.ndarray, v: np.ndarray, rates: np.ndarray,
                 durations: np.ndarray, start_angle: float = 0.0) -> None:
        self.c, self.r, self.u, self.v = c, r, u, v
        self.rates = rates
        self.starts = np.concatenate([[0.0], np.cumsum(durations)[:-1]])
        # phase at each stage start: the start angle plus the integral of the rate
        self.phase0 = start_angle + np.concatenate([[0.0], np.cumsum(rates * durations)[:-1]])

    def phase(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k = np.clip(np.searchsorted(self.starts, t, side="right") - 1, 0, len(self.starts) - 1)
        w = self.rates[k]
        return self.phase0[k] + w * (t - self.starts[k]), w

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ph, w = self.phase(np.asarray(t, float))
        s, c = np.sin(ph)[:, None], np.cos(ph)[:, None]
        pos = self.c + self.r * (c * self.u + s * self.v)
        vel = self.r * w[:, None] * (-s * self.u + c * self.v)
        return pos, vel

    def gripper(self, t: float) -> float:
        return GRIPPER_OPEN

    def key_points(self) -> np.ndarray:
        ph = np.linspace(0.0, 2.0 * math.pi, 24, endpoint=False)[:, None]
        return self.c + self.r * (np.cos(ph) * self.u + np.sin(ph) * self.v)


_PLANES = {
    "horizontal": (np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])),
    "vertical-xz": (np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])),
    "vertical-yz": (np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])),
}


@dataclass(frozen=True)
class CircleRef:
    """A circle in a chosen plane with stages of constant angular rate (data collection)."""

    centre: tuple[float, float, float]
    """Circle centre [m], world frame."""
    radius: float = 0.06
    """[m] (paper: 0.06)."""
    plane: str = "horizontal"
    """'horizontal', 'vertical-xz' or 'vertical-yz'."""
    rates: tuple[float, ...] = (0.0, 0.2, 0.45, 0.7, 1.0, 1.2, 1.3, 1.5)
    """Angular rate of each stage [rad/s] (paper Table III)."""
    stage_duration: float = 120.0
    """Duration of each stage [s] (paper: 120)."""
    start_angle: float = 0.0
    """Angle of the start point on the circle [rad]: 0 is centre + radius along the plane's first
    axis (x for 'horizontal' and 'vertical-xz', the farthest reach ahead of the UAV), pi the
    nearest. The first stage (rate 0 in the paper's list) holds this point for its whole length."""
    kind: str = "circle"

    def __post_init__(self) -> None:
        check_vec3("reference.centre", self.centre)
        check_number("reference.radius", self.radius, 0.0, 0.2)
        if self.plane not in _PLANES:
            raise ControlConfigError("reference.plane", self.plane, f"must be one of {', '.join(_PLANES)}")
        if not isinstance(self.rates, (tuple, list)) or not self.rates:
            raise ControlConfigError("reference.rates", self.rates, "must be a non-empty list of rates [rad/s]")
        for i, w in enumerate(self.rates):
            check_number(f"reference.rates[{i}]", w, -10.0, 10.0)
        check_number("reference.stage_duration", self.stage_duration, 0.01, 1e5)
        check_number("reference.start_angle", self.start_angle, -2.0 * math.pi, 2.0 * math.pi)

    def build(self) -> Trajectory:
        u, v = _PLANES[self.plane]
        rates = np.asarray(self.rates, float)
        return _Circle(np.asarray(self.centre, float), float(self.radius), u, v, rates,
                       np.full(len(rates), float(self.stage_duration)), float(self.start_angle))


@dataclass(frozen=True)
class Waypoint:
    """One waypoint: go there at `speed`, then hold for `hold` seconds, then act the gripper."""

    position: tuple[float, float, float]
    """[m], world frame."""
    hold: float = 1.0
    """Time to hold at the waypoint after arriving [s]."""
    speed: float = 0.05
    """Travel speed from the previous waypoint [m/s] (peak of a smooth quintic profile is 1.875x)."""
    gripper: str = ""
    """'open', 'close' or '' (no change), applied on arrival."""

    def __post_init__(self) -> None:
        check_vec3("reference.waypoints.position", self.position)
        check_number("reference.waypoints.hold", self.hold, 0.0, 1e4)
        check_number("reference.waypoints.speed", self.speed, 1e-3, 1.0)
        if self.gripper not in ("", "open", "close"):
            raise ControlConfigError("reference.waypoints.gripper", self.gripper, "must be 'open', 'close' or ''")


class _Waypoints:
    def __init__(self, points: np.ndarray, holds: np.ndarray, speeds: np.ndarray, grips: list[str]) -> None:
        self.points = points
        # segment k moves from point k-1 to point k (segment 0 has zero length: start at point 0)
        lengths = np.r_[0.0, np.linalg.norm(np.diff(points, axis=0), axis=1)]
        self.move = np.where(lengths > 0, np.maximum(lengths / speeds, 0.2), 0.0)
        self.holds = holds
        ends_move = np.cumsum(self.move + holds) - holds
        self.start_move = ends_move - self.move
        self.end_hold = ends_move + holds
        self.grips = grips

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(t, float)
        k = np.clip(np.searchsorted(self.end_hold, t, side="right"), 0, len(self.points) - 1)
        prev = np.maximum(k - 1, 0)
        dur = self.move[k]
        tau = np.where(dur > 0, np.clip((t - self.start_move[k]) / np.where(dur > 0, dur, 1.0), 0.0, 1.0), 1.0)
        s = tau**3 * (10 - 15 * tau + 6 * tau**2)
        ds = np.where(dur > 0, 30 * tau**2 * (1 - tau) ** 2 / np.where(dur > 0, dur, 1.0), 0.0)
        a, b = self.points[prev], self.points[k]
        return a + s[:, None] * (b - a), ds[:, None] * (b - a)

    def gripper(self, t: float) -> float:
        state = GRIPPER_OPEN
        arrive = self.start_move + self.move
        for k, g in enumerate(self.grips):
            if t >= arrive[k] and g:
                state = GRIPPER_OPEN if g == "open" else GRIPPER_CLOSED
        return state

    def key_points(self) -> np.ndarray:
        return self.points

    @property
    def duration(self) -> float:
        """Time at which the last hold ends [s]."""
        return float(self.end_hold[-1])


@dataclass(frozen=True)
class WaypointsRef:
    """A sequence of waypoints (the first is where the end-effector starts)."""

    waypoints: tuple[Waypoint, ...]
    kind: str = "waypoints"

    def __post_init__(self) -> None:
        if not isinstance(self.waypoints, (tuple, list)) or not self.waypoints:
            raise ControlConfigError("reference.waypoints", self.waypoints, "must be a non-empty list of waypoints")

    def build(self) -> Trajectory:
        w = self.waypoints
        return _Waypoints(np.array([p.position for p in w], float), np.array([p.hold for p in w], float),
                          np.array([p.speed for p in w], float), [p.gripper for p in w])


REFERENCE_KINDS: dict[str, type] = {
    "setpoint": SetpointRef,
    "ellipse": EllipseRef,
    "circle": CircleRef,
    "waypoints": WaypointsRef,
    "peg-in-hole": PegInHoleRef,
}
"""Reference config type by its `kind`."""
