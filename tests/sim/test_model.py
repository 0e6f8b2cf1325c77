"""The MJCF model against the paper: Table II joint axes and points, the mounting offset P_Delta,
masses, rotor layout, and every asset compiling."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from amc.assets import LAB_XML, ROBOT_XML, asset_path
from amc.control.arm.kinematics import ARM
from amc.control.frames import P_DELTA_FLU, R_DELTA_FLU
from amc.sim.lab import JOINTS, ROTORS

TABLE_II = [  # omega_i, r_i [m] in F_Delta, link mass [kg]
    ((0, 0, 1), (0, 0, 0.077), 0.210),
    ((0, 1, 0), (0, 0, 0.077), 0.146),
    ((0, 1, 0), (0.024, 0, 0.205), 0.138),
    ((0, 1, 0), (0.148, 0, 0.205), 0.236),
]


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(ROBOT_XML))


def _arm_base_frame(m: mujoco.MjModel, d: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
    site = m.site("arm_base").id
    return d.site_xpos[site].copy(), d.site_xmat[site].reshape(3, 3).copy()


@pytest.mark.parametrize("path", sorted(p.name for p in asset_path("").glob("*.xml")))
def test_every_asset_compiles(path: str) -> None:
    m = mujoco.MjModel.from_xml_path(str(asset_path(path)))
    assert m.nbody > 1


def test_joint_axes_and_points_equal_table_ii(model: mujoco.MjModel) -> None:
    d = mujoco.MjData(model)
    d.qpos[3] = 1.0
    mujoco.mj_forward(model, d)
    origin, rot = _arm_base_frame(model, d)
    for name, (omega, point, _) in zip(JOINTS, TABLE_II):
        j = model.joint(name).id
        axis = rot.T @ d.xaxis[j]
        anchor = rot.T @ (d.xanchor[j] - origin)
        np.testing.assert_allclose(axis, omega, atol=1e-12)
        # the anchor may sit anywhere on the axis: compare the component off the axis
        off = (anchor - np.asarray(point)) - np.dot(anchor - np.asarray(point), omega) * np.asarray(omega)
        np.testing.assert_allclose(off, 0.0, atol=1e-12)


def test_end_effector_at_zero_is_0126_beyond_joint4(model: mujoco.MjModel) -> None:
    d = mujoco.MjData(model)
    d.qpos[3] = 1.0
    mujoco.mj_forward(model, d)
    origin, rot = _arm_base_frame(model, d)
    ee = rot.T @ (d.site("ee").xpos - origin)
    np.testing.assert_allclose(ee, [0.148 + 0.126, 0.0, 0.205], atol=1e-12)


def test_arm_base_is_mounted_at_p_delta(model: mujoco.MjModel) -> None:
    site = model.site("arm_base")
    np.testing.assert_allclose(site.pos, P_DELTA_FLU, atol=1e-12)
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, site.quat)
    np.testing.assert_allclose(rot.reshape(3, 3), R_DELTA_FLU, atol=1e-12)
    assert site.bodyid[0] == model.body("uav").id
    np.testing.assert_allclose(model.body("link1").pos, P_DELTA_FLU, atol=1e-12)


def test_link_masses_equal_table_ii(model: mujoco.MjModel) -> None:
    subtree = [model.body_subtreemass[model.body(f"link{i}").id] for i in range(1, 5)]
    # link i's own mass is its subtree minus the next link's subtree (link 4 includes the fingers)
    own = [subtree[0] - subtree[1], subtree[1] - subtree[2], subtree[2] - subtree[3], subtree[3]]
    np.testing.assert_allclose(own, [row[2] for row in TABLE_II], atol=1e-12)
    np.testing.assert_allclose(ARM.link_masses, [row[2] for row in TABLE_II])


def test_vehicle_mass_and_hover_margin(model: mujoco.MjModel) -> None:
    total = model.body_subtreemass[model.body("uav").id]
    assert 2.6 < total < 3.2  # Sunnysky 3510-class quad with the 0.73 kg arm
    max_thrust = model.actuator_ctrlrange[model.actuator(ROTORS[0]).id][1] * 4
    assert max_thrust / (total * 9.81) > 2.0  # thrust-to-weight above 2


def test_battery_partially_compensates_the_arm_com(model: mujoco.MjModel) -> None:
    d = mujoco.MjData(model)
    d.qpos[3] = 1.0
    mujoco.mj_forward(model, d)
    uav = model.body("uav").id
    com_x = (d.subtree_com[uav] - d.xpos[uav])[0]
    arm_moment = model.body_subtreemass[model.body("link1").id] * (
        d.subtree_com[model.body("link1").id] - d.xpos[uav])[0]
    uncompensated = (arm_moment + 0.08 * 0.11) / model.body_subtreemass[uav]
    assert 0.0 < com_x < 0.75 * uncompensated  # forward of centre, but clearly less than without the battery


def test_rotors_form_an_x_with_opposite_yaw_reactions(model: mujoco.MjModel) -> None:
    gears = np.array([model.actuator(r).gear for r in ROTORS])
    np.testing.assert_allclose(gears[:, 2], 1.0)
    assert gears[:, 5].sum() == pytest.approx(0.0)
    for r in ROTORS:
        site = model.site(int(model.actuator(r).trnid[0]))
        assert math.hypot(site.pos[0], site.pos[1]) == pytest.approx(0.25, abs=1e-3)


def test_lab_has_floor_and_two_fans() -> None:
    m = mujoco.MjModel.from_xml_path(str(LAB_XML))
    assert m.geom("floor").type == mujoco.mjtGeom.mjGEOM_PLANE
    for i in range(2):
        assert m.body_mocapid[m.body(f"fan_{i}").id] >= 0
