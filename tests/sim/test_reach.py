"""Reachability sampling: hand-made poses, envelope checks, seeding and the POE cross-check."""

from __future__ import annotations

import numpy as np
import pytest

from amc.control.arm.kinematics import ARM
from amc.sim.reach import ReachConfig, ReachError, ReachSampler


@pytest.fixture(scope="module")
def sampler() -> ReachSampler:
    return ReachSampler()


def test_l_pose_is_feasible(sampler: ReachSampler) -> None:
    r = sampler.evaluate(np.zeros((1, 4)))
    assert r.feasible[0]
    # Table II: T_0 puts the end-effector at [0.274, 0, 0.205] m in F_Delta
    np.testing.assert_allclose(r.ee[0], [0.274, 0.0, 0.205], atol=1e-9)
    # F_Delta origin is [0.11, 0, -0.03] FLU, axes flipped in y and z
    np.testing.assert_allclose(r.ee_body[0], [0.384, 0.0, -0.235], atol=1e-9)


def test_arm_folded_into_the_plate_is_infeasible(sampler: ReachSampler) -> None:
    # joint 1 turned sideways, joint 3 folded up: the fingers dig into the centre plate
    r = sampler.evaluate(np.array([[-1.6, -0.3, 1.45, 0.1]]))
    assert r.airframe_contact[0]
    assert not r.self_contact[0]
    assert not r.above_guards[0]
    assert not r.feasible[0]


def test_arm_raised_into_the_propellers_is_infeasible(sampler: ReachSampler) -> None:
    # joint 2 at its forward limit swings link 3 upwards, through the front guards
    r = sampler.evaluate(np.array([[0.0, 1.7, 0.0, 0.0]]))
    assert r.above_guards[0]
    assert r.airframe_contact[0]
    assert not r.feasible[0]


def test_self_collision_is_infeasible(sampler: ReachSampler) -> None:
    # elbow and wrist folded fully up: the gripper hits link 1
    r = sampler.evaluate(np.array([[0.0, 0.0, 1.5, 1.9]]))
    assert r.self_contact[0]
    assert not r.airframe_contact[0]
    assert not r.feasible[0]


def test_reaching_past_the_outer_frame_is_infeasible(sampler: ReachSampler) -> None:
    r = sampler.evaluate(np.array([[0.0, 0.8, -0.8, 0.0]]))
    assert abs(r.ee_body[0, 0]) > sampler.frame_half[0] - sampler.cfg.frame_margin
    assert r.outside_frame[0]
    assert not r.feasible[0]


def test_envelope_is_read_from_the_model(sampler: ReachSampler) -> None:
    # guards: cylinders centred 0.035 m above P_b, half-height 0.012; frame capsules at 0.45, radius 0.006
    assert sampler.guard_underside == pytest.approx(0.023)
    np.testing.assert_allclose(sampler.frame_half, [0.444, 0.444])
    np.testing.assert_allclose(sampler.joint_range, np.column_stack([ARM.q_min, ARM.q_max]))


def test_samples_are_seeded_and_within_limits(sampler: ReachSampler) -> None:
    a = sampler.sample_joints(500, seed=3)
    b = sampler.sample_joints(500, seed=3)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, sampler.sample_joints(500, seed=4))
    lo, hi = sampler.joint_range[:, 0], sampler.joint_range[:, 1]
    assert np.all(a >= lo) and np.all(a <= hi)
    # uniform: each joint's samples spread over most of its range
    assert np.all(a.max(0) - a.min(0) > 0.9 * (hi - lo))


def test_end_effector_matches_poe_model(sampler: ReachSampler) -> None:
    r = sampler.sample(200, seed=1)
    poe = np.array([ARM.position(q) for q in r.q])
    np.testing.assert_allclose(r.ee, poe, atol=1e-9)


def test_feasible_fraction_of_a_sample(sampler: ReachSampler) -> None:
    r = sampler.sample(2000, seed=0)
    s = r.summary()
    assert s["samples"] == 2000
    # the paper finds about 60 % (12,000 of 20,000); this airframe model gives about 71 %
    assert 0.5 < s["feasible"] / s["samples"] < 0.85
    assert s["airframe_contact"] > 0 and s["above_guards"] > 0 and s["self_contact"] > 0


def test_margins_shrink_the_feasible_set(sampler: ReachSampler) -> None:
    q = sampler.sample_joints(1000, seed=2)
    loose = ReachSampler(ReachConfig(guard_margin=0.0, frame_margin=0.0)).evaluate(q)
    tight = ReachSampler(ReachConfig(guard_margin=0.05, frame_margin=0.1)).evaluate(q)
    assert np.all(tight.feasible <= loose.feasible)
    assert tight.feasible.sum() < loose.feasible.sum()


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"guard_margin": -0.01}, "reach.guard_margin = -0.01 is invalid: must be in [0, 0.1] m"),
    ({"frame_margin": 0.5}, "reach.frame_margin = 0.5 is invalid: must be in [0, 0.2] m"),
    ({"finger_opening": 0.03}, "reach.finger_opening = 0.03 is invalid: must be in [0, 0.022] m"),
])
def test_config_validation(kwargs: dict, message: str) -> None:
    with pytest.raises(ReachError) as exc:
        ReachConfig(**kwargs)
    assert str(exc.value) == message


def test_input_validation(sampler: ReachSampler) -> None:
    with pytest.raises(ReachError, match=r"must have shape \(K, 4\)"):
        sampler.evaluate(np.zeros(4))
    with pytest.raises(ReachError, match="must be finite"):
        sampler.evaluate(np.full((1, 4), np.nan))
    with pytest.raises(ReachError, match="n = 0 is invalid: must be a positive integer"):
        sampler.sample_joints(0, seed=0)


def test_missing_model_parts_are_reported(tmp_path) -> None:
    xml = tmp_path / "bare.xml"
    xml.write_text("<mujoco><worldbody><body name='uav'><geom size='0.1'/></body></worldbody></mujoco>")
    with pytest.raises(ReachError, match="has no joint named 'joint1'"):
        ReachSampler(model_path=xml)
