"""The frame conventions of control/frames.py: conversions round-trip and match closed forms."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from amc.control.frames import (
    P_DELTA_FLU,
    arm_base_to_world,
    euler_to_mat,
    euler_to_quat,
    mat_to_euler,
    mat_to_quat,
    paper_to_world,
    quat_to_mat,
    world_to_arm_base,
    world_to_arm_base_along,
    world_to_paper,
)

angles = st.floats(-1.4, 1.4)


@settings(max_examples=80, deadline=None)
@given(angles, angles, st.floats(-3.1, 3.1))
def test_euler_matrix_quaternion_round_trip(roll: float, pitch: float, yaw: float) -> None:
    r = euler_to_mat(roll, pitch, yaw)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(mat_to_euler(r), (roll, pitch, yaw), atol=1e-9)
    np.testing.assert_allclose(quat_to_mat(mat_to_quat(r)), r, atol=1e-12)
    np.testing.assert_allclose(quat_to_mat(euler_to_quat(roll, pitch, yaw)), r, atol=1e-12)


def test_euler_is_zyx_about_the_z_up_axes() -> None:
    # a positive pitch tilts the nose down: body x -> (cos, 0, -sin)
    np.testing.assert_allclose(euler_to_mat(0, 0.3, 0)[:, 0], [math.cos(0.3), 0, -math.sin(0.3)], atol=1e-15)
    np.testing.assert_allclose(euler_to_mat(0, 0, 0.5)[:, 0], [math.cos(0.5), math.sin(0.5), 0], atol=1e-15)


def test_paper_frame_is_z_down() -> None:
    p = np.array([0.35, 0.03, 0.74])
    np.testing.assert_allclose(world_to_paper(p), [0.35, -0.03, -0.74])
    np.testing.assert_allclose(paper_to_world(world_to_paper(p)), p)


def test_arm_base_frame_hangs_z_down_at_p_delta() -> None:
    hover = np.array([1.0, 2.0, 1.5])
    level = np.eye(3)
    # the arm-base origin
    np.testing.assert_allclose(world_to_arm_base(hover + P_DELTA_FLU, hover, level), 0.0, atol=1e-15)
    # 0.2 m below the arm base is +0.2 along z of F_Delta
    np.testing.assert_allclose(world_to_arm_base(hover + P_DELTA_FLU + [0, 0, -0.2], hover, level), [0, 0, 0.2],
                               atol=1e-15)
    # to the UAV's left (world +y when level) is -y of F_Delta (y right)
    np.testing.assert_allclose(world_to_arm_base(hover + P_DELTA_FLU + [0, 0.1, 0], hover, level), [0, -0.1, 0],
                               atol=1e-15)


@settings(max_examples=50, deadline=None)
@given(angles, angles, st.floats(-3.1, 3.1))
def test_eq10_inverts_eq7(roll: float, pitch: float, yaw: float) -> None:
    rot = euler_to_mat(roll, pitch, yaw)
    pos = np.array([0.3, -0.2, 1.1])
    p_delta = np.array([[0.24, -0.03, 0.23], [0.1, 0.1, 0.3]])
    np.testing.assert_allclose(world_to_arm_base(arm_base_to_world(p_delta, pos, rot), pos, rot), p_delta,
                               atol=1e-12)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.tuples(angles, angles, st.floats(-3.1, 3.1)), min_size=1, max_size=20))
def test_eq10_along_a_trajectory_is_eq10_pose_by_pose(poses: list) -> None:
    """The MPC's batched eq. (10) (one UAV pose per step) against the single-pose function."""
    rng = np.random.default_rng(len(poses))
    rot = np.array([euler_to_mat(*a) for a in poses])
    pos = rng.normal(0.0, 0.5, (len(poses), 3)) + [0.0, 0.0, 1.0]
    p = rng.normal(0.0, 0.3, (len(poses), 3))
    expected = np.array([world_to_arm_base(p[i], pos[i], rot[i]) for i in range(len(poses))])
    np.testing.assert_allclose(world_to_arm_base_along(p, pos, rot), expected, rtol=0, atol=1e-15)
