"""The one progress display of every long command (`amc run`, its trials, `amc train`,
`amc experiments`, `amc analyze envelope`), drawn by tqdm.

On a terminal the bar is redrawn in place (at most twice a second); anywhere else (a log file, CI,
a pipe) the same meter is written as one plain line per tenth of the work, or per finished item
for a count of items (trials, flights), so that a log stays readable. Lines fit 100 columns.
`write` prints a message above a live bar instead of through it.
"""

from __future__ import annotations

import shutil
import sys
import time
from typing import Any, Callable, TextIO

from tqdm import tqdm

__all__ = ["Progress", "phase_progress", "sim_progress", "write"]

WIDTH = 100
"""Widest line a progress display draws [columns]."""

_live: list[tqdm] = []


def _columns() -> int:
    """The terminal's width up to WIDTH (WIDTH where the terminal gives none)."""
    cols = shutil.get_terminal_size((WIDTH, 24)).columns
    return min(WIDTH, cols) if cols >= 40 else WIDTH


def write(msg: str, stream: TextIO | None = None) -> None:
    """Print one line to `stream` (stderr), above the live bar if one is drawn there."""
    stream = stream or sys.stderr
    if _live and _live[-1].fp is stream:
        tqdm.write(msg, file=stream)
    else:
        stream.write(msg + "\n")
        stream.flush()


class Progress:
    """A progress display for `total` units of work, updated with the amount done so far.

    `unit` is what is counted ("s sim", "trials"); `items` marks a count of whole items (shown as
    integers; off a terminal one line per item that comes with a note, else per tenth); `quiet`
    shows nothing. Call it as
    `progress(done, total=None, note="")`; `close()` (or the end of a `with` block) ends the line.
    """

    def __init__(self, desc: str, total: float, unit: str = "", *, items: bool = False,
                 stream: TextIO | None = None, quiet: bool = False) -> None:
        self.stream = stream or sys.stderr
        self.desc, self.total, self.unit, self.items = desc, total, unit, items
        self.t0 = time.perf_counter()
        self._tenth = -1
        self._done = 0.0
        self._closed = quiet
        whole = items or isinstance(total, int)
        count = "{n:.0f}/{total:.0f}" if whole else "{n:.1f}/{total:.1f}"
        self._format = "{desc}: {percentage:3.0f}%|{bar}| " + count + " " + unit + " [{elapsed}<{remaining}]{postfix}"
        tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._bar: tqdm | None = None
        if tty and not quiet:
            self._bar = tqdm(total=total, desc=desc, file=self.stream, bar_format=self._format, mininterval=0.5,
                             ncols=_columns(), leave=True)
            _live.append(self._bar)

    def __call__(self, done: float, total: float | None = None, note: str = "") -> None:
        if self._closed:
            return
        if total is not None and total != self.total:
            self.total = total
            if self._bar is not None:
                self._bar.total = total
        self._done = done
        if self._bar is not None:
            if note:
                self._bar.set_postfix_str(note, refresh=False)
            self._bar.update(done - self._bar.n)
            return
        frac = min(1.0, done / self.total) if self.total > 0 else 1.0
        tenth = int(10 * frac + 1e-9)
        if tenth > self._tenth or (self.items and note):
            self._tenth = tenth
            self._line(note)

    def _line(self, note: str) -> None:
        text = tqdm.format_meter(self._done, self.total, time.perf_counter() - self.t0, ncols=WIDTH,
                                 prefix=self.desc, bar_format=self._format,
                                 postfix=note or None)
        self.stream.write(text[:WIDTH] + "\n")
        self.stream.flush()

    def close(self) -> None:
        """End the display (the bar stays on screen); later calls do nothing."""
        self._closed = True
        if self._bar is not None:
            self._bar.update(self._done - self._bar.n)
            self._bar.close()
            if self._bar in _live:
                _live.remove(self._bar)
            self._bar = None

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def sim_progress(desc: str, duration: float, stream: TextIO | None = None) -> Callable[[float, float], None]:
    """A `Runner.run` callback, `progress(sim_time, duration)` [s], for a flight of `duration` [s]
    about to start: the bar, with the real-time factor; closed when the flight reaches its end."""
    bar = Progress(desc, duration, "s sim", stream=stream)

    def show(t: float, duration: float) -> None:
        wall = time.perf_counter() - bar.t0
        bar(t, duration, f"{t / wall:.1f}x real time" if wall > 0 else "")
        if t >= duration:
            bar.close()

    return show


def phase_progress(stream: TextIO | None = None) -> Callable[[str, float, float], None]:
    """A callback `progress(label, done, total)` for work in labelled phases (`amc train`'s flights,
    fit and replays): one bar per phase, a new one when the label changes."""
    state: dict[str, Any] = {"label": None, "bar": None}

    def show(label: str, done: float, total: float) -> None:
        if label != state["label"]:
            if state["bar"] is not None:
                state["bar"].close()
            state["label"], state["bar"] = label, Progress(label, total, stream=stream)
        state["bar"](done, total)
        if done >= total:
            state["bar"].close()

    return show
