"""The simulated vehicle: hover stability, determinism, calibration against the paper's hovering
platform (Table VII nominal: kappa 48.3, mu 19.4, sigma 8.8 mm), each disturbance's effect, the
sensors and divergence detection. The arm holds its pose unless a test moves it."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from amc.control.metrics import error_stats, tilt_deg
from amc.sim.config import FanConfig, GainPhase, LabConfig, RotorNoiseConfig, SensorConfig, SimConfigError, WindConfig
from amc.sim.lab import Lab

Q_SETPOINT = (-0.124, -0.231, 0.046, 0.186)  # the setpoint mission's pose


def fly(cfg: LabConfig, seconds: float, q_of_t=None, start: float = 10.0) -> dict:
    """Fly `seconds`, the arm at cfg.q0 (or q_of_t(t)); UAV error stats over [start, end]."""
    lab = Lab(cfg)
    n = int(round(seconds / lab.dt))
    pos = np.zeros((n, 3))
    quat = np.zeros((n, 4))
    q_cmd = np.array(cfg.q0)
    for k in range(n):
        if q_of_t is not None:
            q_cmd = q_of_t(lab.t)
        lab.step(q_cmd)
        assert lab.diverged is None, lab.diverged
        pos[k], quat[k] = lab.uav_pos, lab.uav_quat
    w = slice(int(start / lab.dt), n)
    stats = error_stats(np.broadcast_to(cfg.hover, pos[w].shape), pos[w])
    tilt = tilt_deg(quat[w])
    return {"uav": stats, "tilt_max": float(tilt.max()), "pos": pos, "lab": lab}


def quiet(**changes) -> LabConfig:
    """No rotor noise, exact sensors: only what a test switches on."""
    base = LabConfig(q0=Q_SETPOINT, rotor_noise=RotorNoiseConfig(enabled=False), sensors=SensorConfig(enabled=False))
    return replace(base, **changes)


@pytest.mark.slow
def test_hover_is_stable_for_60_s() -> None:
    r = fly(LabConfig(q0=Q_SETPOINT, seed=3), 60.0, start=5.0)
    assert r["uav"]["kappa"] < 100.0
    assert r["tilt_max"] < 8.0


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
def test_calibration_matches_the_hovering_platform(seed: int) -> None:
    r = fly(LabConfig(q0=Q_SETPOINT, seed=seed), 40.0)
    uav = r["uav"]
    assert 10.0 <= uav["mu"] <= 30.0, uav
    assert 30.0 <= uav["kappa"] <= 70.0, uav
    assert 0.5 <= r["tilt_max"] <= 6.0, r["tilt_max"]


def test_same_seed_is_bit_identical_and_seeds_differ() -> None:
    a = fly(LabConfig(q0=Q_SETPOINT, seed=7), 1.0, start=0.0)["pos"]
    b = fly(LabConfig(q0=Q_SETPOINT, seed=7), 1.0, start=0.0)["pos"]
    c = fly(LabConfig(q0=Q_SETPOINT, seed=8), 1.0, start=0.0)["pos"]
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_rotor_noise_is_what_moves_the_hovering_vehicle() -> None:
    noisy = fly(replace(quiet(), rotor_noise=RotorNoiseConfig()), 16.0)["uav"]["mu"]
    calm = fly(quiet(), 16.0)["uav"]["mu"]
    assert calm < 1.5 and noisy > 8.0


def test_arm_motion_disturbs_the_uav_through_the_physics() -> None:
    def swing(t: float) -> np.ndarray:
        q = np.array(Q_SETPOINT)
        q[1] += 0.3 * math.sin(2 * math.pi * 1.0 * t)
        q[0] += 0.3 * math.sin(2 * math.pi * 0.7 * t)
        return q

    still = fly(quiet(), 16.0)["uav"]["mu"]
    moving = fly(quiet(), 16.0, q_of_t=swing)["uav"]["mu"]
    assert moving > 5.0 * max(still, 0.2)
    assert moving > 3.0


def test_fans_raise_the_uav_error() -> None:
    fans = (FanConfig(position=(0.0, -1.0, 1.0), target=(0.0, 0.0, 1.0), speed=6.0),
            FanConfig(position=(0.0, 1.0, 1.0), target=(0.0, 0.0, 1.0), speed=6.0))
    base = LabConfig(q0=Q_SETPOINT, seed=2)
    still_air = fly(base, 30.0)
    windy = fly(replace(base, wind=WindConfig(fans=fans)), 30.0)
    assert windy["uav"]["mu"] > 1.25 * still_air["uav"]["mu"]
    assert 3.0 < float(np.linalg.norm(windy["lab"].wind.last_wind)) < 12.0


def test_fan_jet_speed_at_the_target_and_falling_with_distance() -> None:
    from amc.sim.disturbances import Fan

    fan = Fan(FanConfig(position=(0.0, -1.0, 1.0), target=(0.0, 0.0, 1.0), speed=6.0, turbulence=0.0),
              np.random.default_rng(0), 0.002)
    assert fan.mean_speed(np.array([0.0, 0.0, 1.0])) == pytest.approx(6.0)
    assert fan.mean_speed(np.array([0.0, 1.0, 1.0])) == pytest.approx(3.0)  # 1/distance
    assert fan.mean_speed(np.array([0.0, -2.0, 1.0])) == 0.0  # behind the fan
    assert fan.mean_speed(np.array([1.0, 0.0, 1.0])) < 0.5  # well off the jet axis


def test_gain_schedule_retunes_the_autopilot_in_flight() -> None:
    phases = (GainPhase(start=0.0), GainPhase(start=0.5, translational=1.3, rotational=1.1))
    lab = Lab(replace(quiet(), gain_schedule=phases))
    for _ in range(200):
        lab.step(np.array(Q_SETPOINT))
    assert (lab.autopilot.trans_scale, lab.autopilot.rot_scale) == (1.0, 1.0)
    for _ in range(100):
        lab.step(np.array(Q_SETPOINT))
    assert (lab.autopilot.trans_scale, lab.autopilot.rot_scale) == (1.3, 1.1)


def test_sensors_quantise_encoders_and_add_seeded_noise() -> None:
    lab = Lab(LabConfig(q0=Q_SETPOINT, seed=4))
    res = math.radians(0.088)
    errs = []
    for _ in range(500):
        r = lab.step(np.array(Q_SETPOINT))
        np.testing.assert_allclose(r.q / res, np.round(r.q / res), atol=1e-9)
        errs.append(r.mocap_pos - lab.uav_pos)
    std = np.std(np.array(errs), axis=0)
    assert np.all((std > 1e-4) & (std < 4e-4))  # sub-millimetre mocap noise (0.2 mm)


def test_complementary_filter_tracks_the_true_attitude() -> None:
    r = fly(LabConfig(q0=Q_SETPOINT, seed=5), 6.0, start=1.0)
    lab = r["lab"]
    from amc.control.frames import quat_to_euler

    roll, pitch, _ = quat_to_euler(lab.uav_quat)
    assert abs(lab.readings.roll - roll) < math.radians(1.5)
    assert abs(lab.readings.pitch - pitch) < math.radians(1.5)


def test_divergence_is_detected_not_hidden() -> None:
    lab = Lab(quiet())
    lab.data.qpos[2] = 0.2  # drop the vehicle through the floor clearance
    lab.step(np.array(Q_SETPOINT))
    assert lab.diverged is not None and "floor" in lab.diverged
    lab = Lab(quiet())
    lab.data.qvel[0] = np.nan
    lab.step(np.array(Q_SETPOINT))
    assert lab.diverged is not None and "non-finite" in lab.diverged


def test_config_errors_name_the_field_and_range() -> None:
    with pytest.raises(SimConfigError, match=r"rotor_noise.relative_std = 0.9: must be a finite number in \[0, 0.3\]"):
        RotorNoiseConfig(relative_std=0.9)
    with pytest.raises(SimConfigError, match="fan inside the vehicle"):
        LabConfig(wind=WindConfig(fans=(FanConfig(position=(0.2, 0.0, 1.0), target=(2.0, 0.0, 1.0)),)))
    with pytest.raises(SimConfigError, match="hover"):
        LabConfig(hover=(0.0, 0.0, 0.2))
