"""The runner's compiled telemetry row (console/run/row_kernel.py) against `Telemetry.append_values`
(one np.concatenate of the pieces), bit for bit: NaN payloads, signed zeros and infinities are
copied, never computed; read-only and strided pieces take the one compiled version; a piece of the
wrong length is refused by name and leaves no row behind."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from amc.console.run.row_kernel import PIECES, WIDTHS, write_row
from amc.console.run.runner import _row_error
from amc.console.run.telemetry import PREDICTION_HORIZONS, Telemetry
from amc.control.types import Forecast

_ANY = st.one_of(st.floats(-20.0, 20.0, width=64), st.floats(allow_nan=True, allow_infinity=True, width=64),
                 st.sampled_from([0.0, -0.0, float("nan"), -float("nan"), float("inf"), -float("inf")]))
ROWS = np.array(PREDICTION_HORIZONS, np.int64) - 1


def _vec(n: int) -> st.SearchStrategy:
    return st.lists(_ANY, min_size=n, max_size=n).map(lambda v: np.array(v, float))


def _kernel_args(values: dict, block: np.ndarray, i: int) -> tuple:
    v = values
    return (block, i, WIDTHS, v["t"], *[v[p] for p in PIECES[:5]], v["roll"], v["pitch"],
            *[v[p] for p in PIECES[5:12]], v["gripper"], v["gripper_cmd"], *[v[p] for p in PIECES[12:]],
            v["fc_pos"], v["fc_rot"], ROWS, v["predictor_us"], v["controller_us"])


def _numpy_row(values: dict) -> np.ndarray:
    """The row as `append_values` writes it from the runner's old tuple."""
    v = values
    tel = Telemetry(2, block_rows=1, memory_rows=2)
    tel.append_values(((v["t"],), *[v[p] for p in PIECES[:5]], (v["roll"], v["pitch"]),
                       *[v[p] for p in PIECES[5:12]], (v["gripper"],), (v["gripper_cmd"],),
                       *[v[p] for p in PIECES[12:]], v["fc_pos"][ROWS].ravel(), v["fc_rot"][ROWS].ravel(),
                       (v["predictor_us"],), (v["controller_us"],)))
    return tel._blocks[-1][0].copy()


_VALUES = st.fixed_dictionaries({
    **{p: _vec(int(w)) for p, w in zip(PIECES, WIDTHS)},
    **{k: _ANY for k in ("t", "roll", "pitch", "gripper", "gripper_cmd", "predictor_us", "controller_us")},
    "fc_pos": st.lists(_ANY, min_size=60, max_size=60).map(lambda v: np.array(v).reshape(20, 3)),
    "fc_rot": st.lists(_ANY, min_size=180, max_size=180).map(lambda v: np.array(v).reshape(20, 3, 3)),
})


@settings(max_examples=300, deadline=None)
@given(values=_VALUES, read_only=st.booleans(), strided=st.booleans())
def test_the_compiled_row_is_the_concatenated_row_bit_for_bit(values: dict, read_only: bool, strided: bool) -> None:
    if strided:     # pieces as strided views (a forecast's rows, a column of a larger array)
        values = {k: (np.repeat(v, 2, axis=0)[::2] if isinstance(v, np.ndarray) else v) for k, v in values.items()}
    if read_only:
        for v in values.values():
            if isinstance(v, np.ndarray):
                v.flags.writeable = False
    block = np.full((3, Telemetry.WIDTH), 7.0)
    assert write_row(*_kernel_args(values, block, 1)) == -1
    want = _numpy_row(values)
    assert np.array_equal(block[1].view(np.uint64), want.view(np.uint64))
    assert (block[[0, 2]] == 7.0).all()          # the other rows untouched
    assert len(write_row.overloads) == 1         # one version for every layout and flag


@pytest.mark.parametrize("k", range(len(PIECES)))
def test_a_piece_of_the_wrong_length_is_named(k: int) -> None:
    values = {p: np.zeros(int(w)) for p, w in zip(PIECES, WIDTHS)}
    values.update(t=0.0, roll=0.0, pitch=0.0, gripper=0.0, gripper_cmd=0.0, predictor_us=0.0, controller_us=0.0,
                  fc_pos=np.zeros((20, 3)), fc_rot=np.zeros((20, 3, 3)))
    values[PIECES[k]] = np.zeros(int(WIDTHS[k]) + 1)
    assert write_row(*_kernel_args(values, np.zeros((1, Telemetry.WIDTH)), 0)) == k
    assert PIECES[k] in _row_error(k, Forecast(0.0, 0.002, values["fc_pos"], values["fc_rot"]))


def test_a_short_forecast_is_refused_not_read_beyond() -> None:
    values = {p: np.zeros(int(w)) for p, w in zip(PIECES, WIDTHS)}
    values.update(t=0.0, roll=0.0, pitch=0.0, gripper=0.0, gripper_cmd=0.0, predictor_us=0.0, controller_us=0.0,
                  fc_pos=np.zeros((10, 3)), fc_rot=np.zeros((10, 3, 3)))
    bad = write_row(*_kernel_args(values, np.zeros((1, Telemetry.WIDTH)), 0))
    assert bad == len(PIECES)
    assert "forecast" in _row_error(bad, Forecast(0.0, 0.002, values["fc_pos"], values["fc_rot"]))


def test_a_refused_row_is_not_recorded() -> None:
    tel = Telemetry(4, block_rows=2, memory_rows=4)
    tel.append_values(tuple(np.zeros(w) for w in Telemetry.SPEC.values())[:-1])
    block, i = tel.next_row()
    tel.unwrite_row()
    assert tel.k == 1 and np.isnan(block[i]).all()
    with pytest.raises(ValueError):
        tel.append_values((np.zeros(3),))
    assert tel.k == 1
