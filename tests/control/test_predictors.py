"""The predictor registry and the comparison set (AR, linearized) on synthetic data with known answers."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import amc.control.predict.classic as classic_module
import amc.control.predict.esn as esn_module
from amc.control.frames import euler_to_mat
from amc.control.predict.base import MAX_HORIZON, PredictorContext
from amc.control.predict.classic import (
    AR_LAGS,
    ARConfig,
    ARPredictor,
    LinearizedConfig,
    LinearizedPredictor,
    discretise,
    fit_ar,
    hover_dynamics,
)
from amc.control.predict.features import (
    StateFeatures,
    euler_to_mats,
    forecast_from_increments,
    heading_rot,
    quadratic_fit_weights,
    wrap_angle,
)
from amc.control.predict.registry import PREDICTORS, make_predictor, predictor_names
from amc.control.types import Measurement
from amc.control.validate import ControlConfigError

DT = 0.002
CTX = PredictorContext(dt=DT)


def test_registry_names() -> None:
    for name in ("none", "esn", "esn-rls", "ar", "linearized"):
        assert name in PREDICTORS
        assert PREDICTORS[name].causal
    assert set(predictor_names(causal_only=True)) >= {"none", "esn", "esn-rls", "ar", "linearized"}
    assert esn_module.MAX_HORIZON == MAX_HORIZON == classic_module.MAX_HORIZON


def test_unknown_parameter_is_named() -> None:
    with pytest.raises(ControlConfigError, match="predictor.linearized"):
        make_predictor("linearized", {"nope": 1}, CTX)
    with pytest.raises(ControlConfigError, match="kp_xy"):
        make_predictor("linearized", {"kp_xy": -1.0}, CTX)


def _still(t: float, pos: np.ndarray, rpy: np.ndarray = np.zeros(3), omega: np.ndarray = np.zeros(3)) -> Measurement:
    return Measurement(t=t, uav_pos=np.asarray(pos, float), uav_vel=np.zeros(3), uav_rot=euler_to_mat(*rpy),
                       uav_rpy=np.asarray(rpy, float), uav_omega=np.asarray(omega, float), q=np.zeros(4),
                       qd=np.zeros(4), gripper=0.02)


def test_euler_to_mats_matches_frames(rng: np.random.Generator) -> None:
    rpy = rng.uniform(-1, 1, (7, 3))
    np.testing.assert_allclose(euler_to_mats(rpy), np.array([euler_to_mat(*r) for r in rpy]), atol=1e-15)


def _fma(a: float, b: float, c: float) -> float:
    """a b + c rounded once (exact rationals, then the one rounding of float())."""
    return float(Fraction(a) * Fraction(b) + Fraction(c))


def test_forecast_poses_are_the_numpy_formulas_bits(rng: np.random.Generator) -> None:
    """forecast_from_increments's compiled angles and rotations (control/predict/pose_kernel.py)
    give the bits of uav_rpy + inc[:, 3:6] and euler_to_mats of it, for contiguous and strided
    increments, exact zeros and large angles; its position is uav_pos + the heading rotation as
    chains of fused multiply-adds, which are the bits of numpy's product inc[:, 0:3] @ R^T through
    OpenBLAS on this machine (a BLAS that does not fuse would differ in last bits there)."""
    rot_h = heading_rot(0.7)
    for k in range(300):
        m = _still(1.0, rng.normal(size=3), rng.uniform(-3.0, 3.0, 3))
        block = rng.normal(size=(25, 8)) * rng.choice([0.01, 1.0, 3.0])
        inc = block[2:22, 1:7] if k % 2 else np.ascontiguousarray(block[2:22, 1:7])
        inc[rng.integers(0, 20, 3), rng.integers(3, 6, 3)] = -m.uav_rpy[0]
        buf = np.empty((30, 3))
        f = forecast_from_increments(m, inc, rot_h, DT, buf[:20] if k % 3 else None)
        rpy = m.uav_rpy + inc[:, 3:6]
        assert np.array_equal(f.rot, euler_to_mats(rpy)) and np.array_equal(f.pos, m.uav_pos + inc[:, 0:3] @ rot_h.T)
        assert f.rot.shape == (20, 3, 3) and f.t0 == 1.0 and f.dt == DT
        if k % 10 == 0:
            for i in range(20):
                x, y, z = inc[i, 0:3].tolist()
                for j in range(3):
                    h0, h1, h2 = rot_h[j].tolist()
                    assert f.pos[i, j] == m.uav_pos[j] + _fma(z, h2, _fma(y, h1, x * h0))
        if k % 3:
            assert np.array_equal(buf[:20], rpy)


def test_quadratic_fit_is_exact_for_parabolas() -> None:
    w = quadratic_fit_weights(40, DT)
    t = (np.arange(40) - 39) * DT
    x = 0.3 + 2.0 * t - 1.5 * t**2
    np.testing.assert_allclose(w @ x, [0.3, 2.0, -3.0], atol=1e-9)


def test_state_features_velocity_and_joint_acceleration() -> None:
    sf = StateFeatures(DT)
    v = np.array([0.02, -0.01, 0.005])
    qdd = np.array([1.0, -2.0, 0.5, 0.0])
    for i in range(400):
        t = i * DT
        m = Measurement(t=t, uav_pos=np.array([0, 0, 1.0]) + v * t, uav_vel=np.zeros(3), uav_rot=np.eye(3),
                        uav_rpy=np.zeros(3), uav_omega=np.zeros(3), q=0.5 * qdd * t**2, qd=qdd * t, gripper=0.02)
        if i == 0:
            sf.reset(m)
        x = sf.step(m)
    np.testing.assert_allclose(x[0:3], v * 399 * DT, atol=1e-12)
    np.testing.assert_allclose(x[3:6], v, atol=1e-9)  # fitted velocity, exact on a straight line
    np.testing.assert_allclose(x[20:24], qdd, rtol=1e-6)  # filtered acceleration settles on the truth
    np.testing.assert_allclose(x[24:27], 0.0, atol=1e-12)


class _NumpyFeatures:
    """StateFeatures.step in numpy, as it was written before the compiled loop (the reference the
    loop must match bit for bit)."""

    def __init__(self, dt: float, meas: Measurement, qdd_corner_hz: float = 15.0, window: int = 40) -> None:
        self.dt, self.fit = dt, quadratic_fit_weights(window, dt)
        self.hist, self.alpha = np.zeros((window, 3)), 1.0 - math.exp(-2.0 * math.pi * qdd_corner_hz * dt)
        self.ref_pos, self.ref_yaw = np.array(meas.uav_pos, float), float(meas.uav_rpy[2])
        self.ref_rot_t = heading_rot(self.ref_yaw).T
        self.prev: list[float] | None = None
        self.fresh, self.f1, self.f2 = True, [0.0] * 4, [0.0] * 4

    def step(self, meas: Measurement) -> tuple[np.ndarray, np.ndarray]:
        pos = np.empty(3)
        np.matmul(self.ref_rot_t, meas.uav_pos - self.ref_pos, out=pos)
        roll, pitch, yaw = meas.uav_rpy.tolist()
        att = np.array((roll, pitch, wrap_angle(yaw - self.ref_yaw)))
        if self.fresh:
            self.hist[:] = pos
            self.fresh = False
        else:
            self.hist[:-1] = self.hist[1:]
            self.hist[-1] = pos
        est = np.empty((3, 3))
        np.dot(self.fit, self.hist, out=est)
        qd = meas.qd.tolist()
        if self.prev is not None:
            for i in range(4):
                self.f1[i] += self.alpha * ((qd[i] - self.prev[i]) / self.dt - self.f1[i])
                self.f2[i] += self.alpha * (self.f1[i] - self.f2[i])
        self.prev = qd
        x = np.concatenate((pos, est[1], att, meas.uav_omega, meas.q, meas.qd, self.f2, est[0] - pos, est[2]))
        return x, np.concatenate((pos, att))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), yaw0=st.floats(-4.0, 4.0), scale=st.sampled_from([1e-4, 1e-2, 1.0]))
def test_state_features_loop_has_the_numpy_forms_bits(seed: int, yaw0: float, scale: float) -> None:
    """StateFeatures.step (control/predict/features_kernel.py) against its numpy form, bit for bit:
    a random-walk flight with yaw across +-pi (the wrap), joints moving, a reset half way."""
    rng = np.random.default_rng(seed)
    n = 120
    pos = np.array([0.3, -0.2, 1.0]) + np.cumsum(scale * rng.standard_normal((n, 3)), axis=0)
    rpy = np.array([0.0, 0.0, yaw0]) + np.cumsum(0.05 * rng.standard_normal((n, 3)), axis=0)
    q = np.cumsum(0.01 * rng.standard_normal((n, 4)), axis=0)
    qd = rng.standard_normal((n, 4))
    ms = [Measurement(t=DT * i, uav_pos=pos[i], uav_vel=np.zeros(3), uav_rot=np.eye(3), uav_rpy=rpy[i],
                      uav_omega=rng.standard_normal(3), q=q[i], qd=qd[i], gripper=0.02) for i in range(n)]
    sf = StateFeatures(DT)
    for start in (0, n // 2):
        sf.reset(ms[start])
        ref = _NumpyFeatures(DT, ms[start])
        for m in ms[start:]:
            x = sf.step(m)
            x_ref, pose_ref = ref.step(m)
            assert np.array_equal(x.view(np.int64), x_ref.view(np.int64))
            assert np.array_equal(sf.pose.view(np.int64), pose_ref.view(np.int64))


# ---------------------------------------------------------------------------- AR
def test_ar_predicts_a_sinusoid() -> None:
    """On a pure sinusoid in every channel, the fitted AR model forecasts it to 1e-5 of its amplitude."""
    w, amp = 2.0 * math.pi * 1.3, 1e-3
    t = DT * np.arange(6000)
    poses = amp * np.sin(w * t[:, None] + np.arange(6)[None, :])
    coef = fit_ar([(poses, np.ones(len(t), bool))], AR_LAGS, MAX_HORIZON, ridge=1e-13)
    pred = ARPredictor(ARConfig(), CTX, coef, AR_LAGS)
    base = np.array([0.0, 0.0, 1.0])
    for i in range(200):
        p = poses[i]
        m = _still(t[i], base + p[:3], rpy=p[3:])
        if i == 0:
            pred.reset(_still(0.0, base, rpy=np.zeros(3)))
        pred.update(m)
    fc = pred.forecast(20)
    truth = amp * np.sin(w * (t[199] + DT * np.arange(1, 21))[:, None] + np.arange(6)[None, :])
    np.testing.assert_allclose(fc.pos, base + truth[:, :3], atol=1e-8)
    rpy = np.array([[math.atan2(r[2, 1], r[2, 2]), -math.asin(r[2, 0]), math.atan2(r[1, 0], r[0, 0])] for r in fc.rot])
    np.testing.assert_allclose(rpy, truth[:, 3:], atol=1e-8)
    assert pred.forecast(5).pos.shape == (5, 3)


def test_ar_from_a_model_file_without_coefficients_names_the_command(tmp_path, rng: np.random.Generator) -> None:
    from amc.control.predict.esn import ESNHyper, ESNModel, ModelFileError

    m = ESNModel(ESNHyper(n=5), np.zeros((120, 36)), np.zeros(30), np.ones(30), np.eye(36))
    m.save(tmp_path / "m.npz")
    with pytest.raises(ModelFileError, match="amc train"):
        make_predictor("ar", {"model_path": str(tmp_path / "m.npz")}, CTX)


# ---------------------------------------------------------------------------- linearized
def test_discretise_matches_eigen_decomposition() -> None:
    a = hover_dynamics(LinearizedConfig())
    vals, vecs = np.linalg.eig(a)
    ref = (vecs @ np.diag(np.exp(vals * DT)) @ np.linalg.inv(vecs)).real
    np.testing.assert_allclose(discretise(a, DT), ref, atol=1e-10)
    assert np.all(vals.real < 0)  # the nominal closed loop is stable


def test_linearized_predicts_a_decaying_return_to_the_setpoint() -> None:
    pred = make_predictor("linearized", {"hover": [0.0, 0.0, 1.0], "yaw": 0.0}, CTX)
    off = np.array([0.01, -0.008, 0.005])
    for i in range(50):  # held still 1 cm off the setpoint, level
        pred.update(_still(i * DT, np.array([0.0, 0.0, 1.0]) + off))
    fc = pred.forecast(MAX_HORIZON)
    err = fc.pos - np.array([0.0, 0.0, 1.0])
    # z returns at once (thrust loop); x, y first tilt the vehicle (attitude loop), so they start
    # slowly, but every step is closer to the setpoint than the last
    dist = np.abs(err)
    assert np.all(np.diff(dist, axis=0) <= 1e-15)
    assert np.all(np.sign(err) == np.sign(off))
    # z: second-order response kp_z, kd_z from rest: e(t) ~ e0 (1 - kp t^2 / 2) for small t
    t = MAX_HORIZON * DT
    assert err[-1, 2] == pytest.approx(off[2] * (1 - 6.0 * t**2 / 2), rel=0.05)
    # the attitude leans toward the setpoint: positive x error -> pitch back (negative)
    rot = fc.rot[-1]
    pitch = -math.asin(rot[2, 0])
    roll = math.atan2(rot[2, 1], rot[2, 2])
    assert pitch < 0 and roll < 0  # y error negative -> roll negative (dv_y = -g roll > 0)


def test_linearized_at_the_setpoint_predicts_the_setpoint() -> None:
    pred = LinearizedPredictor(LinearizedConfig(), CTX)
    m = _still(0.0, np.array([0.2, -0.1, 1.3]), rpy=np.array([0.0, 0.0, 0.4]))
    pred.reset(m)
    for i in range(10):
        pred.update(_still(i * DT, m.uav_pos, rpy=m.uav_rpy))
    fc = pred.forecast(15)
    np.testing.assert_allclose(fc.pos, np.broadcast_to(m.uav_pos, (15, 3)), atol=1e-15)
    np.testing.assert_allclose(fc.rot, np.broadcast_to(m.uav_rot, (15, 3, 3)), atol=1e-15)


def test_linearized_rate_carries_the_attitude() -> None:
    pred = LinearizedPredictor(LinearizedConfig(), CTX)
    m = _still(0.0, np.array([0.0, 0.0, 1.0]), omega=np.array([0.2, 0.0, 0.0]))
    pred.reset(m)
    pred.update(m)
    roll1 = math.atan2(pred.forecast(1).rot[0, 2, 1], pred.forecast(1).rot[0, 2, 2])
    assert roll1 == pytest.approx(0.2 * DT, rel=0.05)


def test_rls_switch_freezes_the_readout() -> None:
    from amc.control.predict.base import PredictorContext
    from amc.control.predict.esn import ESNRLSConfig, ESNRLSPredictor
    from amc.control.types import Measurement

    p = ESNRLSPredictor(ESNRLSConfig(), PredictorContext(dt=0.002))
    rng = np.random.default_rng(0)

    def meas(k: int) -> Measurement:
        pos = np.array([0.0, 0.0, 1.0]) + 0.002 * np.sin(0.01 * k) + 1e-4 * rng.standard_normal(3)
        return Measurement(0.002 * k, pos, np.zeros(3), np.eye(3), np.zeros(3), np.zeros(3),
                           np.array([-0.124, -0.231, 0.046, 0.186]), np.zeros(4), 0.02)

    p.reset(meas(0))
    for k in range(60):
        p.update(meas(k))
    p.rls_enabled = False
    frozen = p.rls.w.copy()
    for k in range(60, 120):
        p.update(meas(k))
    assert np.array_equal(p.rls.w, frozen)
    p.rls_enabled = True
    for k in range(120, 180):
        p.update(meas(k))
    assert not np.array_equal(p.rls.w, frozen)
