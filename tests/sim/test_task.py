"""The peg-in-hole scene and the task referee (sim/task.py): the bore's tolerance by dropping the
pen, and every physical failure reason on a constructed case."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from amc.assets import asset_path
from amc.sim.task import FAILURES, IN_BORE_DEPTH, TaskGeometry, TaskMonitor

PEG_XML = asset_path("lab_peg.xml")


def _clamped() -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The peg lab with the UAV fixed at its hover point (no free joint)."""
    spec = mujoco.MjSpec.from_file(str(PEG_XML))
    for j in list(spec.body("uav").joints):
        spec.delete(j)
    m = spec.compile()
    d = mujoco.MjData(m)
    _open(m, d)
    return m, d


def _open(m: mujoco.MjModel, d: mujoco.MjData) -> None:
    """Fingers open (as the Lab starts them), the pen where the scene puts it."""
    for name in ("finger_right", "finger_left"):
        d.ctrl[m.actuator(name).id] = 0.015
        d.qpos[m.jnt_qposadr[m.joint(name).id]] = 0.015
    mujoco.mj_forward(m, d)


@pytest.fixture(scope="module")
def clamped() -> tuple[mujoco.MjModel, mujoco.MjData]:
    return _clamped()


def _place_pen(m: mujoco.MjModel, d: mujoco.MjData, tip: np.ndarray, tilt: float = 0.0) -> None:
    geo = TaskGeometry.of(m)
    a = geo.pen_qpos
    half = geo.pen_half_length
    axis = np.array([math.sin(tilt), 0.0, math.cos(tilt)])
    d.qpos[a: a + 3] = tip + half * axis
    d.qpos[a + 3: a + 7] = [math.cos(tilt / 2), 0.0, math.sin(tilt / 2), 0.0]
    d.qvel[geo.pen_dof: geo.pen_dof + 6] = 0.0
    mujoco.mj_forward(m, d)


def _released_monitor(m: mujoco.MjModel, d: mujoco.MjData) -> TaskMonitor:
    """A monitor that takes the pen as grasped and released at t = 0 (for drops)."""
    mon = TaskMonitor(m, d)
    mon.grasped = mon.released = True
    mon.t_release = 0.0
    # the gripper commanded open, as after a release
    for a in mon.geo.finger_actuators:
        d.ctrl[a] = 0.015
    return mon


def _run(m: mujoco.MjModel, d: mujoco.MjData, mon: TaskMonitor, seconds: float) -> None:
    for _ in range(int(seconds / m.opt.timestep)):
        mujoco.mj_step(m, d)
        mon.update()
        if mon.done:
            break


def test_scene_geometry(clamped) -> None:
    m, _ = clamped
    geo = TaskGeometry.of(m)
    assert geo is not None
    assert geo.pen_radius == pytest.approx(0.0055)
    assert 2 * geo.pen_half_length == pytest.approx(0.14)
    assert m.body("pen").mass[0] == pytest.approx(0.01)
    assert geo.bore_radius == pytest.approx(0.010)
    assert geo.depth == pytest.approx(0.060)
    walls = [g for g in range(m.ngeom) if (m.geom(g).name or "").startswith("hole_wall_")]
    assert 16 <= len(walls) <= 24
    # the walls' inner faces are at the bore radius from the axis
    for g in walls:
        centre = m.geom_pos[g][:2]
        assert np.linalg.norm(centre) - m.geom_size[g][0] == pytest.approx(geo.bore_radius, abs=1e-6)
    # the pen stands on the bracket; objects offset along y
    assert abs(m.body("pen").pos[1] - m.body("hole").pos[1]) > 0.08
    assert TaskGeometry.of(mujoco.MjModel.from_xml_path(str(asset_path("lab.xml")))) is None


@pytest.mark.parametrize("angle", [0.0, math.pi / 20, math.pi / 4, 2.0])
def test_a_pen_4mm_off_centre_slides_in(angle: float) -> None:
    m, d = _clamped()
    geo = TaskGeometry.of(m)
    tip = geo.rim + np.array([0.004 * math.cos(angle), 0.004 * math.sin(angle), 0.005])
    _place_pen(m, d, tip)
    mon = _released_monitor(m, d)
    _run(m, d, mon, 3.0)
    assert mon.outcome == "success", (mon.outcome, mon.detail)
    assert geo.rim[2] - mon.tip[2] > IN_BORE_DEPTH
    assert mon.pen_penetration < 2e-3       # the 65 mm fall onto the bore floor, 1.1 m/s


@pytest.mark.parametrize("angle", [0.0, math.pi / 20, math.pi / 4, 2.0])
def test_a_pen_6mm_off_centre_does_not(angle: float) -> None:
    m, d = _clamped()
    geo = TaskGeometry.of(m)
    tip = geo.rim + np.array([0.006 * math.cos(angle), 0.006 * math.sin(angle), 0.005])
    _place_pen(m, d, tip)
    mon = _released_monitor(m, d)
    _run(m, d, mon, 3.0)
    assert mon.outcome == "pen on the rim", (mon.outcome, mon.detail)
    assert not mon.in_bore()


def test_pen_stands_on_the_bracket(clamped) -> None:
    m, d = clamped
    mujoco.mj_resetData(m, d)
    _open(m, d)
    mon = TaskMonitor(m, d)
    start = mon.tip.copy()
    _run(m, d, mon, 1.0)
    assert mon.outcome is None
    assert np.linalg.norm(mon.tip - start) < 1e-4
    assert mon.tilt_deg() < 0.1


def test_released_away_from_the_hole_is_a_drop() -> None:
    m, d = _clamped()
    geo = TaskGeometry.of(m)
    _place_pen(m, d, geo.rim + np.array([0.0, 0.25, 0.0]))   # aside from the objects and the arm, in the air
    mon = _released_monitor(m, d)
    _run(m, d, mon, 3.0)
    assert mon.outcome == "pen dropped"


def test_grasp_missed_when_the_fingers_close_on_nothing() -> None:
    m, d = _clamped()
    mon = TaskMonitor(m, d)          # the pen is on its bracket, far from the fingers
    for a in mon.geo.finger_actuators:
        d.ctrl[a] = 0.0
    _run(m, d, mon, 1.0)
    assert mon.outcome == "grasp missed"


def test_grasp_missed_when_the_pen_is_knocked_over() -> None:
    m, d = _clamped()
    geo = TaskGeometry.of(m)
    mujoco.mj_forward(m, d)
    tip = d.site_xpos[geo.tip_site].copy()
    _place_pen(m, d, tip, tilt=0.3)
    mon = TaskMonitor(m, d)
    _run(m, d, mon, 1.0)
    assert mon.outcome == "grasp missed"


def test_pen_dropped_from_closed_fingers() -> None:
    m, d = _clamped()
    geo = TaskGeometry.of(m)
    mon = TaskMonitor(m, d)
    mon.grasped = True                                   # it was held; the fingers are closed
    for a in geo.finger_actuators:
        d.ctrl[a] = 0.0
    _place_pen(m, d, geo.rim + np.array([0.0, 0.25, 0.0]))
    _run(m, d, mon, 0.5)
    assert mon.outcome == "pen dropped"


def test_collision_of_the_arm_with_the_cylinder_is_detected_and_not_passed_through() -> None:
    from amc.control.arm.kinematics import ARM

    m, d = _clamped()
    servos = [m.actuator(f"servo{i}").id for i in range(1, 5)]
    arm = [m.jnt_qposadr[m.joint(f"joint{i}").id] for i in range(1, 5)]
    q = np.array([0.0, 0.6, -0.2, 0.0])
    q[3] = -math.pi / 2 - q[1] - q[2]                # tool pointing down
    q_low = ARM.ik(ARM.position(q) + np.array([0.0, 0.0, 0.04]), q_init=q)   # 4 cm lower (F_Delta z is down)
    d.qpos[arm] = q
    d.ctrl[servos] = q
    mujoco.mj_forward(m, d)
    ee = d.site("ee").xpos.copy()
    pad = d.geom("finger_left_pad").xpos.copy()
    hole = m.body("hole").id
    # the cylinder's wall right under the left finger pad, the rim 1 cm below the fingertips
    m.body_pos[hole] = [ee[0], pad[1] - 0.012, ee[2] - 0.01]
    mujoco.mj_forward(m, d)
    mon = TaskMonitor(m, d)
    mon.update()
    assert mon.outcome is None
    # drive the arm 4 cm down onto the rim: the servos push with up to 4.1 N.m
    for k in range(1500):
        d.ctrl[servos] = q + (q_low - q) * min(1.0, k / 500)
        mujoco.mj_step(m, d)
        mon.update()
    assert mon.outcome == "collision", mon.outcome
    assert "finger_left_pad" in mon.detail
    # the finger is stopped or deflected by the wall, never pushed through it
    assert 0.0 < mon.max_penetration < 1e-3, mon.max_penetration


def test_failure_reasons_are_named() -> None:
    assert set(FAILURES) == {"grasp missed", "pen dropped", "pen on the rim", "collision", "phase time-out",
                             "run aborted"}
