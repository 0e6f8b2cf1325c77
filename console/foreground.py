"""The foreground of a serving command: wait for Ctrl-C (or SIGTERM / SIGHUP, which the CLI turns
into KeyboardInterrupt), then stop what was serving, in order, whatever ended the wait."""

from __future__ import annotations

import time
from typing import Callable

__all__ = ["serve_until_interrupted"]


def serve_until_interrupted(*stops: Callable[[], None]) -> None:
    """Sleep until interrupted; then call each of `stops` in order (also on any other exception)."""
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        for stop in stops:
            stop()
