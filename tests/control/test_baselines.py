"""Baselines I and II (paper Appendix, eqs. 31-33) on hand-computed cases and a closed loop."""

from __future__ import annotations

import numpy as np
import pytest

from amc.control.arm.kinematics import ARM
from amc.control.controllers.base import ControlContext
from amc.control.controllers.baselines import Baseline1Config, Baseline2Config, BaselineI, BaselineII, sat
from amc.control.controllers.registry import make_controller
from amc.control.frames import P_DELTA_FLU, arm_base_to_world
from amc.control.types import Measurement, ReferenceWindow
from amc.control.validate import ControlConfigError

DT = 0.002
HOVER = np.array([0.0, 0.0, 1.0])
P_DELTA = np.array([0.2, 0.0, 0.1])
"""End-effector position of the stub arm in F_Delta [m]."""
J_DELTA = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 2.0, 0.0, 0.0], [0.0, 0.0, 0.5, 0.0]])
"""Stub J_v: with the level UAV, R_Delta^W = diag(1, -1, -1), so T2 = diag-like [[1,0,0,0],[0,-2,0,0],[0,0,-0.5,0]]."""
T2_PINV = np.array([[1.0, 0.0, 0.0], [0.0, -0.5, 0.0], [0.0, 0.0, -2.0], [0.0, 0.0, 0.0]])
T2_T = np.array([[1.0, 0.0, 0.0], [0.0, -2.0, 0.0], [0.0, 0.0, -0.5], [0.0, 0.0, 0.0]])
PINV_TOL = 1e-6
"""The damped pseudo-inverse (damping 1e-4) differs from the exact one by ~1e-8 relative here."""


class StubArm:
    """An arm whose kinematics are a constant point and Jacobian (hand-computable T2)."""

    q_min = np.full(4, -3.0)
    q_max = np.full(4, 3.0)

    def position_and_jacobian(self, q):
        return P_DELTA.copy(), J_DELTA.copy()


def stub_ctx() -> ControlContext:
    return ControlContext(dt=DT, hover_pos=HOVER, hover_yaw=0.0, arm=StubArm())


def meas(q=np.zeros(4), uav_pos=HOVER) -> Measurement:
    return Measurement(0.0, np.asarray(uav_pos, float), np.zeros(3), np.eye(3), np.zeros(3), np.zeros(3),
                       np.array(q, float), np.zeros(4), 0.02)


P_E_WORLD = HOVER + P_DELTA_FLU + np.diag([1.0, -1.0, -1.0]) @ P_DELTA   # (0.31, 0, 0.87)


def window(p_des, v_des=np.zeros(3)) -> ReferenceWindow:
    return ReferenceWindow(0.0, DT, np.array([p_des, p_des]), np.array([v_des, v_des]))


def test_baseline1_matches_eq31_by_hand():
    beta = 50.0
    c = BaselineI(Baseline1Config(beta=beta), stub_ctx())
    dp = np.array([0.001, -0.002, 0.003])
    vd = np.array([0.1, 0.2, 0.3])
    c.reset(meas(), window(P_E_WORLD - dp))
    cmd = c.step(meas(), window(P_E_WORLD - dp, vd), None)
    assert np.allclose(c.last_error, dp, atol=1e-12)
    # T2^+ vd = (0.1, -0.1, -0.6, 0); T2^T dp = (0.001, 0.004, -0.0015, 0)
    expected = np.array([0.1, -0.1, -0.6, 0.0]) - beta * np.array([0.001, 0.004, -0.0015, 0.0])
    assert np.allclose(c.last_qdot, expected, atol=PINV_TOL)
    assert np.allclose(cmd.q, DT * expected, atol=PINV_TOL)        # integrated from q_cmd = q_meas = 0


def test_baseline2_matches_eqs32_33_by_hand_with_saturation():
    cfg = Baseline2Config(alpha=2.0, k=0.1, a=200.0, kp=1e6, zeta=1e-4, L=3)
    c = BaselineII(cfg, stub_ctx())
    dp = np.array([0.001, -0.02, 0.0])                 # a dp = (0.2, -4, 0): y saturates
    assert np.allclose(sat(cfg.a * dp), [0.2, -1.0, 0.0])
    c.reset(meas(), window(P_E_WORLD - dp))
    c.step(meas(), window(P_E_WORLD - dp), None)
    # |dp|^2 = 4.01e-4, excess 3.01e-4, grad Pi = 2 L Kp excess^2 dp = 0.543606 dp
    grad = 0.543606 * dp
    assert np.allclose(c.grad_potential(dp), grad, rtol=1e-12)
    expected = -2.0 * T2_T @ grad - 0.1 * T2_PINV @ np.array([0.2, -1.0, 0.0])
    assert np.allclose(c.last_qdot, expected, atol=PINV_TOL)


def test_baseline2_potential_is_zero_inside_dead_zone():
    c = BaselineII(Baseline2Config(zeta=1e-4), stub_ctx())
    assert np.all(c.grad_potential(np.array([0.005, 0.005, 0.005])) == 0.0)     # |dp|^2 = 7.5e-5 < zeta


@pytest.mark.parametrize("name", ["baseline1", "baseline2"])
def test_feedback_reduces_a_world_error_with_the_real_arm(name):
    """Perfect servos, fixed level UAV, static target 5 mm away: the error shrinks (sign check)."""
    q = np.array([0.0, 0.3, 0.3, -0.6])
    c = make_controller(name, {}, ControlContext(dt=DT, hover_pos=HOVER, hover_yaw=0.0))
    p0 = arm_base_to_world(ARM.position(q), HOVER, np.eye(3))
    target = p0 + np.array([0.003, -0.003, 0.003])
    ref = window(target)
    c.reset(meas(q), ref)
    for _ in range(250):
        q = c.step(meas(q), ref, None).q
    err = np.linalg.norm(arm_base_to_world(ARM.position(q), HOVER, np.eye(3)) - target)
    assert err < 0.5 * np.linalg.norm(target - p0)


def test_baseline_config_validation_names_field_and_range():
    with pytest.raises(ControlConfigError, match=r"baseline2\.L = 2: must be an integer in \[3, 10\]"):
        Baseline2Config(L=2)
    with pytest.raises(ControlConfigError, match=r"baseline1\.beta = -1\.0: must be a finite number in \[0, 10000\]"):
        Baseline1Config(beta=-1.0)


def test_commands_respect_the_servo_speed_and_joint_limits():
    from amc.control.controllers.baselines import QDOT_MAX

    c = BaselineI(Baseline1Config(beta=1e4), stub_ctx())
    dp = np.array([0.5, -0.5, 0.5])  # a huge error asks for a huge rate
    c.reset(meas(), window(P_E_WORLD - dp))
    for _ in range(2000):
        cmd = c.step(meas(), window(P_E_WORLD - dp), None)
        assert np.all(np.abs(c.last_qdot) <= QDOT_MAX + 1e-12)
    assert np.all(cmd.q <= StubArm.q_max) and np.all(cmd.q >= StubArm.q_min)
    assert np.any(np.isclose(np.abs(cmd.q), 3.0))
