"""The runner's telemetry row (console/run/runner.py `Runner._record`) written in place by one
compiled call (numba).

In numpy the row is one `np.concatenate` of its 23 pieces into the block's row (3.5 us a tick,
about 150 ns a piece, most of it for the six scalars packed as tuples) after the forecast's kept
rows are gathered and flattened (1 us). Here the pieces are copied value by value, so the row's
bits are the pieces' bits (copies only, no arithmetic: NaN payloads and signed zeros pass
unchanged; tests/console/test_row_kernel.py checks it against `Telemetry.append_values`).

The signature is given, not inferred: every array as read-only of any layout (a writable or
contiguous one converts to it), so a flight's pieces (MuJoCo's views, a fixed reference's
read-only window, a forecast's strided rows) all take the one version compiled when this module
loads (from numba's disk cache after the first run), never a new one inside a tick.
"""

from __future__ import annotations

import numpy as np

from amc.console.run.telemetry import Telemetry
from amc.control.predict.jit import numba  # numba, loaded after the predictors' cache folder is set

types = numba.types

__all__ = ["write_row", "PIECES", "WIDTHS"]

PIECES = ("uav_pos", "uav_quat", "uav_vel", "uav_pos_meas", "uav_rpy_meas", "ee_pos", "ee_ref", "q", "qd",
          "q_meas", "q_cmd", "servo_target", "rotor_cmd", "wind", "drag")
"""The array pieces `write_row` takes, in its argument order; its return value k >= 0 names
PIECES[k] as the one of the wrong length (k = len(PIECES): the forecast rows out of range, or
a block row of another width)."""

_LAYOUT = ("t", *PIECES[:5], "imu_rp", *PIECES[5:12], "gripper", "gripper_cmd", *PIECES[12:], "forecast_pos",
           "forecast_rot", "predictor_us", "controller_us", "tick_us")
"""Telemetry's columns in the order `write_row` writes them."""
if tuple(Telemetry.SPEC) != _LAYOUT:    # one list of columns, checked at import
    raise RuntimeError("console/run/row_kernel.py writes another row than Telemetry.SPEC's")
WIDTHS = np.array([Telemetry.SPEC[name] for name in PIECES], np.int64)
"""Telemetry.SPEC's widths of PIECES, in order (`write_row`'s `widths`)."""

_NOT_A_PIECE = len(PIECES)
"""`write_row`'s answer for a forecast row out of range or a block row of another width."""

_V = types.Array(types.float64, 1, "A", readonly=True)
_F = types.float64
_SIGNATURE = types.int64(
    types.Array(types.float64, 2, "C"), types.int64, types.Array(types.int64, 1, "A", readonly=True),
    _F, *[_V] * 5, _F, _F, *[_V] * 7, _F, _F, *[_V] * 3,
    types.Array(types.float64, 2, "A", readonly=True), types.Array(types.float64, 3, "A", readonly=True),
    types.Array(types.int64, 1, "A", readonly=True), _F, _F)


@numba.njit(inline="always")
def _put(r: np.ndarray, c: int, a: np.ndarray, width: int) -> int:
    """a into r[c:c + width]; the next column, or -1 if a is not `width` long."""
    if a.shape[0] != width:
        return -1
    for j in range(width):
        r[c + j] = a[j]
    return c + width


@numba.njit(inline="always")
def _put_all(r: np.ndarray, c: int, k: int, arrays: tuple, widths: np.ndarray) -> tuple[int, int]:
    """The pieces `arrays` (PIECES[k], PIECES[k + 1], ...) one after the other from r[c]; (the next
    column, the next piece's index), or (-1, the index of the piece of the wrong length)."""
    for a in arrays:
        c = _put(r, c, a, widths[k])
        if c < 0:
            return c, k
        k += 1
    return c, k


@numba.njit(_SIGNATURE, cache=True)
def write_row(block, i, widths, t, uav_pos, uav_quat, uav_vel, uav_pos_meas, uav_rpy_meas, roll, pitch,
              ee_pos, ee_ref, q, qd, q_meas, q_cmd, servo_target, gripper, gripper_cmd, rotor_cmd, wind, drag,
              fc_pos, fc_rot, fc_rows, predictor_us, controller_us):  # type: ignore[no-untyped-def]
    """Row i of `block` (Telemetry's columns in order, tick_us NaN until set) from the tick's values.
    `widths`: Telemetry.SPEC's widths of PIECES, in order; fc_pos (N, 3) and fc_rot (N, 3, 3) the
    forecast, of which the rows `fc_rows` are kept. Returns -1, or the index into PIECES of a piece
    of the wrong length (nothing is to be trusted in the row then), len(PIECES) for a kept forecast
    row beyond the forecast or a row of another width."""
    for j in range(fc_rows.shape[0]):
        if fc_rows[j] < 0 or fc_rows[j] >= fc_pos.shape[0] or fc_rows[j] >= fc_rot.shape[0] \
                or fc_pos.shape[1] != 3 or fc_rot.shape[1] != 3 or fc_rot.shape[2] != 3:
            return _NOT_A_PIECE
    r = block[i]
    r[0] = t
    c, k = _put_all(r, 1, 0, (uav_pos, uav_quat, uav_vel, uav_pos_meas, uav_rpy_meas), widths)
    if c < 0:
        return k
    r[c] = roll
    r[c + 1] = pitch
    c, k = _put_all(r, c + 2, k, (ee_pos, ee_ref, q, qd, q_meas, q_cmd, servo_target), widths)
    if c < 0:
        return k
    r[c] = gripper
    r[c + 1] = gripper_cmd
    c, k = _put_all(r, c + 2, k, (rotor_cmd, wind, drag), widths)
    if c < 0:
        return k
    for j in range(fc_rows.shape[0]):
        n = fc_rows[j]
        for m in range(3):
            r[c] = fc_pos[n, m]
            c += 1
    for j in range(fc_rows.shape[0]):
        n = fc_rows[j]
        for m in range(3):
            for p in range(3):
                r[c] = fc_rot[n, m, p]
                c += 1
    if c + 3 != r.shape[0]:
        return _NOT_A_PIECE
    r[c] = predictor_us
    r[c + 1] = controller_us
    r[c + 2] = np.nan
    return -1
