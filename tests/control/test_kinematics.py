"""POE kinematics (paper eqs. 1-6) against MuJoCo's own site positions and Jacobians, finite
differences and closed forms. Tolerances: 1e-9 m and 1e-9 m/rad (they agree to ~1e-15)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from amc.assets import ROBOT_XML
from amc.control.arm.kinematics import ARM, ArmModel, IKError, damped_pinv, twist_exp
from amc.control.frames import R_DELTA_FLU, quat_to_mat, world_to_arm_base


@pytest.fixture(scope="module")
def md() -> tuple[mujoco.MjModel, mujoco.MjData]:
    m = mujoco.MjModel.from_xml_path(str(ROBOT_XML))
    return m, mujoco.MjData(m)


def _random_pose(rng: np.random.Generator, d: mujoco.MjData, m: mujoco.MjModel) -> np.ndarray:
    d.qpos[:] = 0.0
    d.qpos[0:3] = rng.normal(size=3)
    quat = rng.normal(size=4)
    d.qpos[3:7] = quat / np.linalg.norm(quat)
    q = rng.uniform(ARM.q_min, ARM.q_max)
    d.qpos[[m.jnt_qposadr[m.joint(f"joint{i}").id] for i in range(1, 5)]] = q
    mujoco.mj_forward(m, d)
    return q


def test_poe_position_and_jacobian_equal_mujoco(md, rng) -> None:
    m, d = md
    uav = m.body("uav").id
    dofs = [m.jnt_dofadr[m.joint(f"joint{i}").id] for i in range(1, 5)]
    for _ in range(200):
        q = _random_pose(rng, d, m)
        rot = quat_to_mat(d.xquat[uav])
        p_mj = world_to_arm_base(d.site("ee").xpos, d.xpos[uav], rot)
        jac = np.zeros((3, m.nv))
        mujoco.mj_jacSite(m, d, jac, None, m.site("ee").id)
        j_mj = (rot @ R_DELTA_FLU).T @ jac[:, dofs]
        p, jv = ARM.position_and_jacobian(q)
        np.testing.assert_allclose(p, p_mj, atol=1e-9)
        np.testing.assert_allclose(jv, j_mj, atol=1e-9)
        np.testing.assert_allclose(ARM.position(q), p, atol=1e-12)
        np.testing.assert_allclose(ARM.jacobian_v(q), jv, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1.5, 1.5), min_size=4, max_size=4))
def test_jacobian_matches_finite_differences(qs: list[float]) -> None:
    q = np.array(qs)
    jv = ARM.jacobian_v(q)
    h = 1e-6
    for i in range(4):
        dq = np.zeros(4)
        dq[i] = h
        fd = (ARM.position(q + dq) - ARM.position(q - dq)) / (2 * h)
        np.testing.assert_allclose(jv[:, i], fd, atol=1e-8)


def test_twist_exponential_is_a_rotation_about_the_axis_point() -> None:
    w, r = np.array([0.0, 1.0, 0.0]), np.array([0.148, 0.0, 0.205])
    t = twist_exp(w, np.cross(r, w), 0.7)
    np.testing.assert_allclose(t[:3, :3] @ t[:3, :3].T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(t[:3, :3] @ r + t[:3, 3], r, atol=1e-12)  # points on the axis stay


def test_planar_closed_form() -> None:
    # joint 1 at 0: the arm moves in the x-z plane of F_Delta; tool horizontal at q2 = q3 = q4 = 0
    q = np.array([0.0, 0.3, -0.5, 0.2])
    l2 = np.array([0.024, 0.128])
    # a positive rotation about y of F_Delta turns (x, z) by -a in the x-z plane
    rot = lambda a, v: np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]]) @ v  # noqa: E731
    xz = np.array([0.0, 0.077]) + rot(q[1], l2) + 0.124 * rot(q[1] + q[2], np.array([1.0, 0.0])) \
        + 0.126 * rot(q[1] + q[2] + q[3], np.array([1.0, 0.0]))
    np.testing.assert_allclose(ARM.position(q)[[0, 2]], xz, atol=1e-12)
    assert ARM.position(q)[1] == pytest.approx(0.0, abs=1e-15)


def test_ik_round_trip_and_unreachable(rng) -> None:
    for _ in range(30):
        q = rng.uniform(ARM.q_min * 0.6, ARM.q_max * 0.6)
        target = ARM.position(q)
        sol = ARM.ik(target, q_init=np.zeros(4))
        np.testing.assert_allclose(ARM.position(sol), target, atol=1e-5)
        assert np.all(sol >= ARM.q_min) and np.all(sol <= ARM.q_max)
    with pytest.raises(IKError, match="unreachable"):
        ARM.ik(np.array([0.6, 0.0, 0.2]))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1.5, 1.5), min_size=4, max_size=4),
       st.lists(st.floats(-0.15, 0.15), min_size=3, max_size=3))
def test_a_tool_point_is_the_end_effector_plus_the_rotated_offset(qs: list[float], tool: list[float]) -> None:
    """ArmModel.with_tool: FK of a tool centre point (e.g. a held pen's tip) = p_e + R_tool(q) tool,
    and its Jacobian (fast scalar path) matches finite differences."""
    q = np.array(qs)
    arm = ARM.with_tool(tool)
    t = ARM.fk(q)
    np.testing.assert_allclose(ARM.tool_rotation(q), t[:3, :3], atol=1e-12)
    p, jv = arm.position_and_jacobian(q)
    np.testing.assert_allclose(p, t[:3, 3] + t[:3, :3] @ np.array(tool), atol=1e-12)
    np.testing.assert_allclose(arm.position(q), p, atol=1e-12)
    h = 1e-6
    for i in range(4):
        dq = np.zeros(4)
        dq[i] = h
        fd = (arm.position(q + dq) - arm.position(q - dq)) / (2 * h)
        np.testing.assert_allclose(jv[:, i], fd, atol=1e-8)
    assert ARM.with_tool(None) is ARM and ARM.with_tool((0.0, 0.0, 0.0)) is ARM
    with pytest.raises(ValueError, match="tool offset"):
        ARM.with_tool((0.0, float("nan"), 0.0))


def test_the_zyyy_path_is_the_general_product_bit_for_bit(md, rng) -> None:
    """_poe's z-y-y-y path (the axes' zero and unit products left out; the supervisor's point and
    the MPC's position and Jacobian) gives the general product's bits (point, moved axes and points
    on them), with and without a tool, at random joints, at exact zeros and quarter turns; and
    MuJoCo's site."""
    m, d = md
    specials = np.array([0.0, -0.0, np.pi / 2, -np.pi / 2, np.pi])
    for arm in (ARM, ARM.with_tool((0.01, -0.02, 0.03))):
        assert arm._fast.zyyy
        for k in range(2000):
            q = rng.uniform(-3.0, 3.0, 4)
            if k % 3 == 0:
                q[rng.integers(0, 4, 2)] = rng.choice(specials, 2)
            moved = bool(k % 2)
            assert arm._poe_zyyy(q.tolist(), moved) == arm._poe_general(q, moved)
        assert arm._poe_zyyy([0.0] * 4, True) == arm._poe_general(np.zeros(4), True)
    uav = m.body("uav").id
    for _ in range(20):
        q = _random_pose(rng, d, m)
        p_mj = world_to_arm_base(d.site("ee").xpos, d.xpos[uav], quat_to_mat(d.xquat[uav]))
        np.testing.assert_allclose(ARM.point_xyz(q), p_mj, atol=1e-9)
    other = ArmModel(omegas=np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 1.0, 0.0]]))
    assert not other._fast.zyyy      # another arm: the general product
    q = rng.uniform(-1.0, 1.0, 4)
    np.testing.assert_allclose(other.point_xyz(q), other.position(q), atol=1e-12)


def _damped_pinv_numpy(j: np.ndarray, damping: float) -> np.ndarray:
    """damped_pinv's 3-row form in numpy and scalar Python, as it was before the compiled loop
    (its reference)."""
    (a, b, c), (_, e, f), (_, _, i) = (j @ j.T).tolist()
    d2 = damping * damping
    a += d2
    e += d2
    i += d2
    c00, c01, c02 = e * i - f * f, c * f - b * i, b * f - c * e
    c11, c12, c22 = a * i - c * c, b * c - a * f, a * e - b * b
    r = 1.0 / (a * c00 + b * c01 + c * c02)
    return j.T @ np.array(((c00 * r, c01 * r, c02 * r), (c01 * r, c11 * r, c12 * r), (c02 * r, c12 * r, c22 * r)))


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), scale=st.sampled_from([1e-3, 1.0, 50.0]), damping=st.sampled_from([1e-4, 0.05]))
def test_damped_pinv_loop_has_the_numpy_forms_bits(seed: int, scale: float, damping: float) -> None:
    """control/arm/pinv_kernel.py (J J^T and J^T inv as OpenBLAS's fused chains here, the adjugate
    as written) against the numpy form, bit for bit, on the arm's Jacobians anywhere in its range
    and scaled; a 3 x 4 Jacobian that is not C-ordered takes the numpy form."""
    rng = np.random.default_rng(seed)
    _, jv = ARM.position_and_jacobian(rng.uniform(ARM.q_min, ARM.q_max))
    jv = jv * scale
    got = damped_pinv(jv, damping)
    assert np.array_equal(got.view(np.int64), _damped_pinv_numpy(jv, damping).view(np.int64))
    f = np.asfortranarray(jv)
    assert np.array_equal(damped_pinv(f, damping).view(np.int64), _damped_pinv_numpy(f, damping).view(np.int64))
