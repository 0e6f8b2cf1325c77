"""Unit tests of the run's parts: the telemetry columns, the measurement adapter, one runner tick
and the lab clone the oracle forecasts with."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from amc.console.run.runner import Runner
from amc.console.run.telemetry import Telemetry, TelemetryRow
from amc.control.estimation import MeasurementAdapter
from amc.control.frames import euler_to_quat, mat_to_euler, quat_to_mat
from tests.conftest import mission


# ---------------------------------------------------------------------------- telemetry
def test_the_row_names_every_column_but_the_tick_time() -> None:
    assert TelemetryRow._fields == tuple(Telemetry.SPEC)[:-1]
    assert set(Telemetry.UNITS) == set(Telemetry.SPEC)


def test_each_field_lands_in_its_named_column() -> None:
    tel = Telemetry(3)
    values = {name: np.arange(w, dtype=float) + 100.0 * i for i, (name, w) in enumerate(Telemetry.SPEC.items())}
    tel.append(TelemetryRow(**{k: v for k, v in values.items() if k != "tick_us"}))
    tel.set_tick_time(7.5)
    a = tel.trimmed()
    assert tel.k == 1
    for name, v in values.items():
        expected = 7.5 if name == "tick_us" else (v[0] if len(v) == 1 else v)
        np.testing.assert_array_equal(a[name][0], expected, err_msg=name)


def test_a_row_of_the_wrong_width_is_refused() -> None:
    tel = Telemetry(2)
    row = {name: np.zeros(w) for name, w in Telemetry.SPEC.items() if name != "tick_us"}
    row["q"] = np.zeros(3)                      # one joint short: the columns would shift
    with pytest.raises(ValueError):
        tel.append(TelemetryRow(**row))


# ---------------------------------------------------------------------------- measurement adapter
def _readings(t: float, pos: np.ndarray, quat: np.ndarray) -> SimpleNamespace:
    return SimpleNamespace(t=t, mocap_pos=pos, mocap_quat=quat, mocap_yaw=float(mat_to_euler(quat_to_mat(quat))[2]),
                           gyro=np.zeros(3), q=np.zeros(4), qd=np.zeros(4), gripper=0.02)


def test_the_velocity_filter_settles_on_a_constant_velocity() -> None:
    """Differenced motion capture through a first-order low pass: for p(t) = p0 + v t the filtered
    velocity approaches v geometrically, (1 - alpha)^k of the step left after k ticks."""
    dt, v = 0.002, np.array([0.3, -0.2, 0.05])
    ad = MeasurementAdapter(dt, corner_hz=25.0)
    q = np.array([1.0, 0.0, 0.0, 0.0])
    for k in range(400):
        m = ad(_readings(k * dt, np.array([0.0, 0.0, 1.0]) + v * k * dt, q))
    left = (1.0 - ad.alpha) ** 399
    np.testing.assert_allclose(m.uav_vel, v * (1.0 - left), rtol=1e-9, atol=1e-12)


def test_the_attitude_is_converted_once_and_consistently() -> None:
    ad = MeasurementAdapter(0.002)
    quat = np.asarray(euler_to_quat(0.1, -0.2, 0.7))
    m = ad(_readings(0.0, np.zeros(3), quat))
    np.testing.assert_allclose(m.uav_rot, quat_to_mat(quat), atol=1e-15)
    np.testing.assert_allclose(m.uav_rpy, [0.1, -0.2, 0.7], atol=1e-12)
    np.testing.assert_allclose(mat_to_euler(m.uav_rot), m.uav_rpy, atol=1e-12)


def test_a_measurement_owns_its_velocity() -> None:
    ad = MeasurementAdapter(0.002)
    q = np.array([1.0, 0.0, 0.0, 0.0])
    first = ad(_readings(0.0, np.zeros(3), q))
    second = ad(_readings(0.002, np.array([0.001, 0.0, 0.0]), q))
    assert first.uav_vel[0] == 0.0 and second.uav_vel[0] > 0.0   # the first was not changed in place


# ---------------------------------------------------------------------------- one tick
def test_one_tick_records_one_row_and_steps_the_lab_once() -> None:
    r = Runner(mission("setpoint", "duration=0.1", "metrics.start=0", 'predictor.name="none"'))
    assert r.last_measurement is None
    t0 = r.lab.t
    assert r.tick()
    assert r.telemetry.k == 1 and r.lab.t == pytest.approx(t0 + r.dt)
    a = r.telemetry.trimmed()
    np.testing.assert_array_equal(a["uav_pos_meas"][0], r.last_measurement.uav_pos)
    np.testing.assert_array_equal(a["q_cmd"][0], r.last_command.q)
    np.testing.assert_array_equal(a["ee_ref"][0], r.reference_window(t0).pos[0])
    assert all(np.all(np.isfinite(v[0])) for v in a.values())
    while r.tick():
        pass
    assert r.telemetry.k == r.n_ticks == 50 and not r.tick()


def test_abort_stops_the_run_with_its_reason() -> None:
    r = Runner(mission("setpoint", "duration=0.1", "metrics.start=0", 'predictor.name="none"'))
    r.tick()
    r.abort("operator stop")
    assert r.status != "ok" and r.reason == "operator stop" and not r.tick()
    assert r.telemetry.k == 1


# ---------------------------------------------------------------------------- the oracle's clone
def test_a_clone_flies_the_same_future_and_leaves_the_original_alone() -> None:
    r = Runner(mission("wind", "duration=1.0", "metrics.start=0"))    # fans, rotor and sensor noise
    for _ in range(50):
        r.tick()
    lab = r.lab
    before = lab.data.qpos.copy()
    twin = lab.clone()
    assert twin.model is lab.model and twin.data is not lab.data
    q_cmd = np.array(lab.servo_target)
    twin_path = []
    for _ in range(20):
        twin.step(q_cmd, 0.02)
        twin_path.append(twin.data.qpos.copy())
    np.testing.assert_array_equal(lab.data.qpos, before)          # stepping the twin moved nothing here
    for k in range(20):                                            # the same noise draws: the same bits
        lab.step(q_cmd, 0.02)
        np.testing.assert_array_equal(lab.data.qpos, twin_path[k])
    twin.copy_state_from(lab)
    lab.step(q_cmd, 0.02)
    twin.step(q_cmd, 0.02)
    np.testing.assert_array_equal(twin.data.qpos, lab.data.qpos)
    np.testing.assert_array_equal(twin.readings.gyro, lab.readings.gyro)
