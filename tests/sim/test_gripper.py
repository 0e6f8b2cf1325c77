"""The two-finger gripper holds an 11 mm pen by contact and friction alone (no weld)."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from amc.assets import LAB_XML
from amc.sim.servo_id import clamped_model

PEN_RADIUS = 0.0055  # 11 mm pen
PEN_HALF_LENGTH = 0.07


def _model_with_pen() -> tuple[mujoco.MjModel, mujoco.MjData]:
    spec = mujoco.MjSpec.from_file(str(LAB_XML))
    for j in list(spec.body("uav").joints):
        spec.delete(j)
    pen = spec.worldbody.add_body(name="pen")
    pen.add_freejoint()
    pen.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[PEN_RADIUS, PEN_HALF_LENGTH, 0], mass=0.01,
                 friction=[0.8, 0.01, 0.001], condim=4)
    m = spec.compile()
    return m, mujoco.MjData(m)


def test_clamped_model_has_no_free_uav() -> None:
    m = clamped_model()
    assert m.body("uav").jntnum[0] == 0


def test_gripper_holds_a_pen_against_gravity_and_arm_motion() -> None:
    m, d = _model_with_pen()
    arm = [m.jnt_qposadr[m.joint(f"joint{i}").id] for i in range(1, 5)]
    servos = [m.actuator(f"servo{i}").id for i in range(1, 5)]
    fingers = [m.actuator(a).id for a in ("finger_right", "finger_left")]
    finger_q = [m.jnt_qposadr[m.joint(a).id] for a in ("finger_right", "finger_left")]
    q = np.array([0.0, 0.3, -0.6, -1.2708])  # tool pointing down (q2 + q3 + q4 = -pi/2)
    d.qpos[arm] = q
    d.ctrl[servos] = q
    d.qpos[finger_q] = 0.012
    d.ctrl[fingers] = 0.012
    mujoco.mj_forward(m, d)
    # the pen between the pads, its axis along the tool axis (vertical), gripped 2 cm from its top
    ee = d.site("ee").xpos.copy()
    pen_qadr = m.jnt_qposadr[m.body("pen").jntadr[0]]
    d.qpos[pen_qadr: pen_qadr + 3] = ee + np.array([0.0, 0.0, -(PEN_HALF_LENGTH - 0.02)])
    d.qpos[pen_qadr + 3: pen_qadr + 7] = [1, 0, 0, 0]
    mujoco.mj_forward(m, d)
    d.ctrl[fingers] = 0.0  # close: the position servos squeeze the pen
    for _ in range(400):
        mujoco.mj_step(m, d)
    opening = d.qpos[finger_q].sum()
    assert math.isclose(opening, 2 * PEN_RADIUS, abs_tol=1.5e-3), opening
    start = d.body("pen").xpos - d.site("ee").xpos
    # swing joint 1 and lift: the pen must come along
    for k in range(1500):
        d.ctrl[servos] = q + np.array([0.4 * math.sin(k * 0.004), -0.2 * min(1.0, k / 500), 0.0, 0.0])
        mujoco.mj_step(m, d)
    rel = d.body("pen").xpos - d.site("ee").xpos
    assert np.linalg.norm(rel - start) < 0.01, rel - start
    assert d.body("pen").xpos[2] > 0.3  # not on the floor
