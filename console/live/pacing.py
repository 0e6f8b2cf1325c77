"""Real-time pacing of the simulation thread (STYLE item 7): a time accumulator gains wall time
times the speed factor and pays one control period per tick. When the simulation falls more than
`MAX_LAG` behind, the excess is dropped and counted as missed ticks (the real-time factor then
shows it). The pacer also keeps the samples the real-time factor is measured over. A session
that is not paced never asks the pacer for ticks."""

from __future__ import annotations

import collections

__all__ = ["MAX_LAG", "Pacer"]

MAX_LAG = 0.1
"""Largest backlog of simulated time the pacing catches up on [s]; beyond it ticks are dropped."""


class Pacer:
    """The time accumulator of one session.

    Args:
        speed: the speed factor: simulated seconds per wall second [-].
    """

    def __init__(self, speed: float = 1.0) -> None:
        self.speed = float(speed)
        """Simulated seconds per wall second [-]."""
        self.owed = 0.0
        """Simulated time the ticks are behind the wall clock times the speed [s]."""
        self.missed_ticks = 0
        """Ticks dropped because the simulation fell more than MAX_LAG behind [-]."""
        self.rtf_samples: collections.deque[tuple[float, float]] = collections.deque(maxlen=64)
        """(wall time [s], simulated time [s]) pairs the real-time factor is measured over."""

    def restart(self) -> None:
        """A new run: nothing owed, no ticks missed, no samples (the speed factor is kept)."""
        self.owed = 0.0
        self.missed_ticks = 0
        self.rtf_samples.clear()

    def gain(self, wall_s: float) -> None:
        """Wall time `wall_s` [s] has passed while running."""
        self.owed += wall_s * self.speed

    def due(self, dt: float) -> bool:
        """True if a tick of `dt` [s] is owed."""
        return self.owed >= dt

    def pay(self, dt: float) -> None:
        """One tick of `dt` [s] was run."""
        self.owed -= dt

    def drop_backlog(self, dt: float) -> None:
        """Forget the ticks (of `dt` [s]) owed beyond MAX_LAG, counting them as missed."""
        if self.owed > MAX_LAG:
            dropped = int(self.owed / dt)
            self.missed_ticks += dropped
            self.owed -= dropped * dt

    def wait_s(self, dt: float) -> float:
        """Wall time until the next tick of `dt` [s] is owed [s]."""
        return (dt - self.owed) / self.speed
