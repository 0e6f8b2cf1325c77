"""Telemetry in blocks (memory bounded: old rows spill to disk or are dropped) and the metrics as
streaming statistics, against the same figures computed over whole arrays."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from amc.console.mission.schema import load_mission, resolve_mission
from amc.console.run.flight_stats import FlightStats, LogHistogram
from amc.console.run.telemetry import Telemetry, TelemetryRow
from amc.control.frames import mats_to_euler, quats_to_euler
from amc.control.metrics import RunningErrorStats, error_stats

WIDTHS = [w for name, w in Telemetry.SPEC.items() if name != "tick_us"]


def _rows(n: int, seed: int = 0) -> np.ndarray:
    """n random rows (t increasing by 2 ms, unit quaternions, rotation matrices as forecasts)."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(n, Telemetry.WIDTH))
    c = Telemetry.COLUMNS
    a[:, c["t"][0]] = np.arange(n) * 0.002
    q = rng.normal(size=(n, 4))
    a[:, c["uav_quat"][0]: c["uav_quat"][0] + 4] = q / np.linalg.norm(q, axis=1, keepdims=True)
    for j in range(4):
        m, _ = np.linalg.qr(rng.normal(size=(n, 3, 3)))
        s = c["forecast_rot"][0] + 9 * j
        a[:, s: s + 9] = m.reshape(n, 9)
    a[:, c["tick_us"][0]] = rng.uniform(50, 500, n)
    return a


def _fill(tel: Telemetry, rows: np.ndarray) -> None:
    for r in rows:
        parts, c = [], 0
        for w in WIDTHS:
            parts.append(r[c: c + w])
            c += w
        tel.append(TelemetryRow(*parts))
        tel.set_tick_time(r[-1])


def test_rows_spilled_to_disk_come_back_whole_and_in_order(tmp_path):
    rows = _rows(203)
    tel = Telemetry(1000, keep="all", memory_rows=32, block_rows=16, spill_dir=tmp_path)
    _fill(tel, rows)
    assert tel.k == 203 and tel.first_in_memory == 203 // 16 * 16 - 16     # only two blocks in memory
    a = tel.trimmed()
    for name, (c, w) in Telemetry.COLUMNS.items():
        want = rows[:, c] if w == 1 else rows[:, c: c + w]
        np.testing.assert_array_equal(a[name], want, err_msg=name)
    tel.save(tmp_path / "t.npz")
    with np.load(tmp_path / "t.npz") as z:
        assert set(z.files) == set(Telemetry.SPEC)
        for name in Telemetry.SPEC:
            np.testing.assert_array_equal(z[name], a[name], err_msg=name)
    assert list(tmp_path.iterdir()) == [tmp_path / "t.npz"]              # spill files have no name
    np.testing.assert_array_equal(tel.rows(190, 203), rows[190:203])
    np.testing.assert_array_equal(tel.column("ee_pos", 180, 203, 3), rows[180:203:3, Telemetry.COLUMNS["ee_pos"][0]:][:, :3])
    np.testing.assert_array_equal(tel.last("q"), rows[-1, Telemetry.COLUMNS["q"][0]:][:4])
    with pytest.raises(ValueError, match="no longer in memory"):
        tel.rows(0, 10)


def test_recent_telemetry_drops_old_rows_and_refuses_to_save_them(tmp_path):
    tel = Telemetry(1000, keep="recent", memory_rows=32, block_rows=16, spill_dir=tmp_path)
    _fill(tel, _rows(100))
    assert tel.k == 100 and tel.first_in_memory > 0 and not list(tmp_path.iterdir())
    with pytest.raises(ValueError, match="dropped"):
        tel.trimmed()
    with pytest.raises(ValueError, match="dropped"):
        tel.save(tmp_path / "t.npz")


def test_short_runs_save_what_np_savez_would():
    rows = _rows(30)
    tel = Telemetry(30)
    _fill(tel, rows)
    with pytest.raises(IndexError, match="full"):
        _fill(tel, rows[:1])
    a = tel.trimmed()
    assert a["t"].shape == (30,) and a["forecast_rot"].shape == (30, 36)


def test_telemetry_settings_are_checked():
    with pytest.raises(ValueError, match="keep"):
        Telemetry(10, keep="some")
    with pytest.raises(ValueError, match="memory_rows"):
        Telemetry(10, memory_rows=10, block_rows=8)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(0, 1e3, allow_nan=False), min_size=1, max_size=60), st.integers(1, 7))
def test_running_error_stats_match_error_stats_over_any_batches(e, batch):
    e = np.asarray(e)
    run = RunningErrorStats()
    for i in range(0, len(e), batch):
        run.add(e[i: i + batch])
    want = error_stats(np.zeros((len(e), 3)), np.stack([e, 0 * e, 0 * e], axis=1), scale=1.0)
    got = run.result()
    for key in ("kappa", "mu", "sigma"):
        assert got[key] == pytest.approx(want[key], rel=1e-9, abs=1e-9), key


def test_one_batch_gives_error_stats_bit_for_bit():
    rng = np.random.default_rng(3)
    d, a = rng.normal(size=(500, 3)), rng.normal(size=(500, 3))
    run = RunningErrorStats()
    run.add_pairs(d, a)
    assert run.result() == error_stats(d, a)


def test_log_histogram_percentiles_within_half_a_bin():
    x = np.random.default_rng(1).lognormal(5.0, 1.0, 20000)
    h = LogHistogram()
    h.add(x[:7000])
    h.add(np.append(x[7000:], [np.nan, np.inf]))
    for q in (50.0, 99.0):
        assert h.percentile(q) == pytest.approx(np.percentile(x, q), rel=0.004)
    assert math.isnan(LogHistogram().percentile(50.0))


def _reference_metrics(a: dict[str, np.ndarray], mission) -> dict:
    """The metrics as the whole-array code computed them before blocks (the closed form)."""
    win = mission.in_metrics_window(a["t"])
    k = len(a["t"])
    hover = np.broadcast_to(np.asarray(mission.hover), (int(win.sum()), 3))
    out = {"ee_mm": error_stats(a["ee_ref"][win], a["ee_pos"][win]), "uav_mm": error_stats(hover, a["uav_pos"][win])}
    idx = np.nonzero(win)[0]
    true_rpy = quats_to_euler(a["uav_quat"])
    for j, h in enumerate((5, 10, 15, 20)):
        src = idx[idx + h < k]
        d = a["forecast_pos"][src, 3 * j: 3 * j + 3] - a["uav_pos"][src + h]
        dr = mats_to_euler(a["forecast_rot"][src, 9 * j: 9 * j + 9].reshape(-1, 3, 3)) - true_rpy[src + h]
        dr = (dr + math.pi) % (2 * math.pi) - math.pi
        out[f"pred{h}"] = (np.mean(np.linalg.norm(d, axis=1)) * 1000.0, np.mean(np.abs(d), axis=0) * 1000.0,
                           np.degrees(np.mean(np.abs(dr), axis=0)))
    return out


@pytest.mark.parametrize("block_rows", [16, 25, 1000])
def test_streaming_metrics_match_the_whole_array_formulas(block_rows):
    mission = load_mission(resolve_mission("setpoint"), ["metrics.start=0.1", "duration=0.5"])
    rows = _rows(250, seed=block_rows)
    tel = Telemetry(250, memory_rows=2 * block_rows, block_rows=block_rows)
    stats = FlightStats(mission)
    tel.on_block.append(stats.fold)
    _fill(tel, rows)
    got = stats.with_pending(*tel.pending).summary()
    a = {name: (rows[:, c] if w == 1 else rows[:, c: c + w]) for name, (c, w) in Telemetry.COLUMNS.items()}
    want = _reference_metrics(a, mission)
    for key in ("ee_mm", "uav_mm"):
        for s in ("kappa", "mu", "sigma"):
            assert got[key][s] == pytest.approx(want[key][s], rel=1e-12), (key, s)
    for h in (5, 10, 15, 20):
        norm, axis, deg = want[f"pred{h}"]
        assert got["prediction_mm"][str(h)] == pytest.approx(norm, rel=1e-12)
        np.testing.assert_allclose(got["prediction_axis_mm"][str(h)], axis, rtol=1e-12)
        np.testing.assert_allclose(got["prediction_deg"][str(h)], deg, rtol=1e-12)
    assert got["timing_us"]["tick"]["median"] == pytest.approx(np.median(a["tick_us"]), rel=0.02)
