"""The run's telemetry: one row per control tick, each signal a named column group with its unit
(`Telemetry.UNITS`). A row is written as a `TelemetryRow`, whose fields are the columns by name,
in order.

Memory does not grow with the run's duration. Rows live in blocks of `BLOCK_ROWS`; at most
`memory_rows` of the newest rows stay in memory. Older blocks are handed to the `on_block`
listeners (the run's streaming statistics, `FlightStats`) and then either dropped
(`keep="recent"`: the console, which never saves the rows) or spilled, one temporary file per
signal, to disk (`keep="all"`: `save` and `trimmed` read them back). Runs shorter than
`memory_rows` ticks never touch the disk.
"""

from __future__ import annotations

import tempfile
import zipfile
from pathlib import Path
from typing import IO, Callable, Iterator, NamedTuple, Sequence

import numpy as np

from amc.console.paths import atomic_file

__all__ = ["BLOCK_ROWS", "MEMORY_ROWS", "PREDICTION_HORIZONS", "Telemetry", "TelemetryRow"]

PREDICTION_HORIZONS = (5, 10, 15, 20)
"""Forecast steps whose errors metrics.json reports."""
BLOCK_ROWS = 4096
"""Rows per telemetry block (8.2 s at 500 Hz, 3.5 MB)."""
MEMORY_ROWS = 16 * BLOCK_ROWS
"""Default number of newest rows kept in memory (131 s at 500 Hz, 57 MB)."""


class Telemetry:
    """Time series of one run, one row per control tick, in blocks (see the module docstring).

    Args:
        n: the most rows the run can record.
        keep: "all" (old blocks spill to disk, so `trimmed` and `save` return every row) or
            "recent" (old blocks are dropped after the `on_block` listeners saw them).
        memory_rows: newest rows kept in memory; at least two blocks.
        spill_dir: folder for the spill files (default: the system's temporary folder); they are
            unnamed temporary files, freed when the run's process ends however it ends.
        block_rows: rows per block.
    """

    SPEC = {
        "t": 1, "uav_pos": 3, "uav_quat": 4, "uav_vel": 3, "uav_pos_meas": 3, "uav_rpy_meas": 3,
        "imu_rp": 2, "ee_pos": 3, "ee_ref": 3, "q": 4, "qd": 4, "q_meas": 4, "q_cmd": 4, "servo_target": 4,
        "gripper": 1, "gripper_cmd": 1, "rotor_cmd": 4, "wind": 3, "drag": 3,
        "forecast_pos": 3 * len(PREDICTION_HORIZONS), "forecast_rot": 9 * len(PREDICTION_HORIZONS),
        "predictor_us": 1, "controller_us": 1, "tick_us": 1,
    }
    UNITS = {
        "t": "s", "uav_pos": "m world", "uav_quat": "wxyz world-from-body", "uav_vel": "m/s world",
        "uav_pos_meas": "m world (mocap)", "uav_rpy_meas": "rad (mocap attitude as the companion computer sees it)", "imu_rp": "rad roll, pitch from the autopilot's complementary filter",
        "ee_pos": "m world, true position of the controlled point (the end-effector, or the tool point the reference names: the held pen's tip)",
        "ee_ref": "m world, reference of that point", "q": "rad (true)", "qd": "rad/s (true)", "q_meas": "rad (encoders)",
        "q_cmd": "rad (controller command)", "servo_target": "rad (after bus latency and profile)",
        "gripper": "m opening", "gripper_cmd": "m opening", "rotor_cmd": "N (autopilot, before noise)",
        "wind": "m/s world at the vehicle", "drag": "N world",
        "forecast_pos": "m world, predicted P_b at steps 5, 10, 15, 20 ahead (x, y, z each)",
        "forecast_rot": "predicted R_FLU^W (row-major 3x3) at steps 5, 10, 15, 20 ahead",
        "predictor_us": "us wall time of predictor update + forecast", "controller_us": "us wall time of the controller",
        "tick_us": "us wall time of the whole tick",
    }
    WIDTH = sum(SPEC.values())
    """Floats per row."""
    COLUMNS: dict[str, tuple[int, int]] = {}
    """Each signal's first column in a row and its width (filled below the class)."""

    def __init__(self, n: int, keep: str = "all", memory_rows: int = MEMORY_ROWS,
                 spill_dir: str | Path | None = None, block_rows: int = BLOCK_ROWS) -> None:
        if keep not in ("all", "recent"):
            raise ValueError(f"telemetry keep = {keep!r}: must be 'all' or 'recent'")
        if block_rows < 1 or memory_rows < 2 * block_rows:
            raise ValueError(f"telemetry memory_rows = {memory_rows}: must be at least two blocks "
                             f"({2 * block_rows} rows)")
        self.n = int(n)
        self.k = 0
        """Rows recorded so far."""
        self.keep = keep
        self.block_rows = block_rows
        self.memory_blocks = memory_rows // block_rows
        self.spill_dir = spill_dir
        self.on_block: list[Callable[[int, dict[str, np.ndarray]], None]] = []
        """Called with (first row, the block's signals) when a block is full, before it may leave memory."""
        self._blocks: list[np.ndarray] = []     # in memory, oldest first; the last is being filled
        self._first = 0                         # row index of self._blocks[0][0]
        self._fill = block_rows                 # rows in the last block (full: a new one is needed)
        self._spill: dict[str, IO[bytes]] = {}  # one file per signal, rows [0, self._spilled)
        self._spilled = 0
        self._tick_col = self.WIDTH - 1

    # ------------------------------------------------------------------ writing
    def append(self, row: "TelemetryRow") -> None:
        """Record one tick's signals (tick_us follows with `set_tick_time`)."""
        self.append_values(tuple(row))      # a plain tuple: numpy indexes a NamedTuple 4x slower

    def append_values(self, values: tuple) -> None:
        """`append` with the row as a plain tuple of its values in TelemetryRow's field order (the
        runner's tick, which does not build the NamedTuple)."""
        block, i = self.next_row()
        r = block[i]
        try:
            np.concatenate(values, out=r[: self._tick_col])
        except BaseException:
            self.unwrite_row()
            raise
        r[self._tick_col] = np.nan             # until set_tick_time

    def next_row(self) -> tuple[np.ndarray, int]:
        """(block, index) of the next row, counted as recorded: the caller writes the whole row
        now, tick_us NaN until `set_tick_time` (the runner's tick, console/run/row_kernel.py)."""
        if self.k >= self.n:
            raise IndexError(f"telemetry is full ({self.n} rows)")
        if self._fill == self.block_rows:
            self._new_block()
        i = self._fill
        self._fill += 1
        self.k += 1
        return self._blocks[-1], i

    def unwrite_row(self) -> None:
        """Take back the row `next_row` just gave (its writer failed): blanked, not recorded."""
        self._fill -= 1
        self.k -= 1
        self._blocks[-1][self._fill] = np.nan

    def set_tick_time(self, us: float) -> None:
        """Fill tick_us of the last recorded row [us]."""
        self._blocks[-1][self._fill - 1, self._tick_col] = us

    def _new_block(self) -> None:
        if self._blocks:
            start = self.k - self.block_rows
            for fn in self.on_block:
                fn(start, self._signals(self._blocks[-1]))
        if len(self._blocks) >= self.memory_blocks:
            old = self._blocks.pop(0)
            if self.keep == "all":
                self._spill_block(old)
            self._first += self.block_rows
        # rows are written whole as they are recorded (`append`; `rewind` blanks what it drops): no fill,
        # which would touch the block's 3.5 MB at once in one tick
        self._blocks.append(np.empty((self.block_rows, self.WIDTH)))
        self._fill = 0

    def _spill_block(self, block: np.ndarray) -> None:
        if not self._spill:
            self._spill = {name: tempfile.TemporaryFile(prefix=f"amc-telemetry-{name}-", dir=self.spill_dir)
                           for name in self.SPEC}
        for name, (c, w) in self.COLUMNS.items():
            np.ascontiguousarray(block[:, c: c + w]).tofile(self._spill[name])
        self._spilled += len(block)

    def rewind(self, k: int) -> None:
        """Drop the rows from k on, as if only k rows had been recorded (the timeline's branch:
        console/run/history.py). The rows before k must still be in memory, k > first_in_memory
        (or 0): the blocks the listeners already saw stay seen, so the caller restores their state
        as it was at row k (a history snapshot holds it)."""
        if not (k == 0 or self._first < k <= self.k):
            raise ValueError(f"telemetry cannot rewind to row {k}: rows ({self._first}, {self.k}] are in memory")
        if k == 0 and self._first > 0:
            raise ValueError(f"telemetry cannot rewind to row 0: rows before {self._first} left memory")
        rows = k - self._first
        keep = -(-rows // self.block_rows)                  # blocks holding rows [first, k)
        del self._blocks[keep:]
        self._fill = rows - (keep - 1) * self.block_rows if keep else self.block_rows
        if keep:
            self._blocks[-1][self._fill:] = np.nan
        self.k = k

    def start_at(self, k: int) -> None:
        """Stand at row k with no row in memory, as if k rows had been recorded and handed to the
        listeners (a run restored from a recorded snapshot: console/run/snapshot_file.py); its
        first block starts there. Only an empty telemetry can."""
        if self.k != 0 or self._blocks or not 0 <= k <= self.n:
            raise ValueError(f"telemetry cannot start at row {k}: needs an empty telemetry and a row in [0, {self.n}]")
        self.k = self._first = k

    # ------------------------------------------------------------------ reading
    @property
    def first_in_memory(self) -> int:
        """Index of the oldest row still in memory."""
        return self._first

    @property
    def pending(self) -> tuple[int, dict[str, np.ndarray]]:
        """(first row, signals) of the block being filled: the rows the listeners have not seen."""
        if not self._blocks:
            return 0, self._signals(np.zeros((0, self.WIDTH)))
        return self.k - self._fill, self._signals(self._blocks[-1][: self._fill])

    def _signals(self, block: np.ndarray) -> dict[str, np.ndarray]:
        return {name: block[:, c] if w == 1 else block[:, c: c + w] for name, (c, w) in self.COLUMNS.items()}

    def rows(self, lo: int, hi: int) -> np.ndarray:
        """A copy of rows [lo, hi), shape (hi - lo, WIDTH); they must still be in memory."""
        hi = min(hi, self.k)
        if lo < self._first:
            raise ValueError(f"telemetry rows from {lo} are no longer in memory (the oldest is {self._first})")
        if hi <= lo:
            return np.zeros((0, self.WIDTH))
        b0 = (lo - self._first) // self.block_rows
        b1 = (hi - 1 - self._first) // self.block_rows
        whole = np.concatenate(self._blocks[b0: b1 + 1]) if b1 > b0 else self._blocks[b0]
        off = lo - self._first - b0 * self.block_rows
        return whole[off: off + hi - lo].copy()

    def column(self, name: str, lo: int = 0, hi: int | None = None, step: int = 1) -> np.ndarray:
        """A copy of one signal over rows lo, lo + step, ... < hi (default: to the last row), in
        memory; shape (m,) or (m, width)."""
        c, w = self.COLUMNS[name]
        hi = self.k if hi is None else min(hi, self.k)
        idx = np.arange(lo, hi, step)
        if len(idx) and idx[0] < self._first:
            raise ValueError(f"telemetry rows from {lo} are no longer in memory (the oldest is {self._first})")
        out = np.empty((len(idx), w))
        b = (idx - self._first) // self.block_rows
        local = (idx - self._first) % self.block_rows
        for bi in np.unique(b):
            sel = b == bi
            out[sel] = self._blocks[bi][local[sel], c: c + w]
        return out[:, 0] if w == 1 else out

    def last(self, name: str) -> np.ndarray | None:
        """A copy of one signal in the last recorded row (None before the first)."""
        if self.k == 0:
            return None
        c, w = self.COLUMNS[name]
        row = self._blocks[-1][self._fill - 1]
        return row[c].copy() if w == 1 else row[c: c + w].copy()

    def _check_complete(self) -> None:
        if self._first > self._spilled:
            raise ValueError(f"telemetry keeps only recent rows: rows before {self._first} were dropped")

    def _stored(self, name: str) -> Iterator[np.ndarray]:
        """One signal's rows in order, in pieces of at most a block: the spilled ones, then memory."""
        c, w = self.COLUMNS[name]
        if self._spilled:
            f = self._spill[name]
            f.seek(0)
            left = self._spilled
            while left:
                m = min(left, self.block_rows)
                left -= m
                piece = np.fromfile(f, dtype=np.float64, count=m * w)
                yield piece if w == 1 else piece.reshape(m, w)
            f.seek(0, 2)
        for i, block in enumerate(self._blocks):
            m = self._fill if i == len(self._blocks) - 1 else self.block_rows
            yield block[:m, c] if w == 1 else block[:m, c: c + w]

    def trimmed(self) -> dict[str, np.ndarray]:
        """Every row recorded so far, each signal one array (keep="all" only)."""
        self._check_complete()
        out = {}
        for name, (_, w) in self.COLUMNS.items():
            pieces = list(self._stored(name))
            out[name] = np.concatenate(pieces) if pieces else np.zeros((0,) if w == 1 else (0, w))
        return out

    def save(self, path: Path) -> None:
        """Write the recorded rows to an .npz file (numpy's format: `np.load` reads it), complete or
        not at all; streamed from the blocks, so it needs no more memory than a block."""
        self._check_complete()
        with atomic_file(path) as f, zipfile.ZipFile(f, "w", zipfile.ZIP_DEFLATED, allowZip64=True) as zf:
            for name, (_, w) in self.COLUMNS.items():
                header = {"descr": np.lib.format.dtype_to_descr(np.dtype(np.float64)), "fortran_order": False,
                          "shape": (self.k,) if w == 1 else (self.k, w)}
                with zf.open(name + ".npy", "w", force_zip64=True) as entry:
                    np.lib.format.write_array_header_1_0(entry, header)
                    for piece in self._stored(name):
                        entry.write(np.ascontiguousarray(piece).tobytes())


_c = 0
for _name, _w in Telemetry.SPEC.items():
    Telemetry.COLUMNS[_name] = (_c, _w)
    _c += _w
del _c, _name, _w


class TelemetryRow(NamedTuple):
    """One control tick's signals, each an array or a 1-element sequence (units: Telemetry.UNITS);
    its fields are Telemetry.SPEC's columns but the last (tick_us, measured after the tick)."""

    t: Sequence[float]
    uav_pos: np.ndarray
    uav_quat: np.ndarray
    uav_vel: np.ndarray
    uav_pos_meas: np.ndarray
    uav_rpy_meas: np.ndarray
    imu_rp: Sequence[float]
    ee_pos: np.ndarray
    ee_ref: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    q_meas: np.ndarray
    q_cmd: np.ndarray
    servo_target: np.ndarray
    gripper: Sequence[float]
    gripper_cmd: Sequence[float]
    rotor_cmd: np.ndarray
    wind: np.ndarray
    drag: np.ndarray
    forecast_pos: np.ndarray
    forecast_rot: np.ndarray
    predictor_us: Sequence[float]
    controller_us: Sequence[float]


if TelemetryRow._fields != tuple(Telemetry.SPEC)[:-1]:   # one list of columns, checked at import
    raise RuntimeError("TelemetryRow's fields and Telemetry.SPEC disagree")
