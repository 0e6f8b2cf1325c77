"""The supervisor's logic on hand-made measurements: its signals against closed forms, each check's
threshold and persistence, the oscillation detector on sinusoids, steps and noise, the hold's
profile and pose (its centre of mass against MuJoCo's), resume, and the config's validation."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from amc.assets import ROBOT_XML
from amc.control.arm.kinematics import ARM
from amc.control.frames import arm_base_pose, euler_to_mat, quat_to_mat, world_to_arm_base
from amc.control.supervisor import HOLD_POSE, UAV_AXIS_DELTA, Supervisor, SupervisorConfig, arm_com
from amc.control.types import ArmCommand, Measurement, ReferenceWindow
from amc.control.validate import ControlConfigError

DT = 0.002
HOVER = np.array([0.0, 0.0, 1.0])
Q0 = np.array([0.05, 0.4, 0.3, -0.7])


def meas(t: float, q: np.ndarray = Q0, qd: np.ndarray | None = None, pos: np.ndarray = HOVER,
         rot: np.ndarray | None = None) -> Measurement:
    rot = np.eye(3) if rot is None else rot
    return Measurement(t=t, uav_pos=np.asarray(pos, float), uav_vel=np.zeros(3), uav_rot=rot,
                       uav_rpy=np.zeros(3), uav_omega=np.zeros(3), q=np.asarray(q, float),
                       qd=np.zeros(4) if qd is None else np.asarray(qd, float), gripper=0.02)


def ee_world(q: np.ndarray = Q0, pos: np.ndarray = HOVER, rot: np.ndarray | None = None) -> np.ndarray:
    o, r = arm_base_pose(np.asarray(pos, float), np.eye(3) if rot is None else rot)
    return o + r @ ARM.position(q)


EE0 = ee_world()
"""The end-effector at Q0 at hover, level [m]."""


def ref(t: float, p: np.ndarray, gripper: float = 0.02) -> ReferenceWindow:
    p = np.asarray(p, float)
    return ReferenceWindow(t=t, dt=DT, pos=np.tile(p, (3, 1)), vel=np.zeros((3, 3)), gripper=gripper)


def fly(sup: Supervisor, seconds: float, offset, t0: float = 0.0, **kw) -> list[ArmCommand | None]:
    """Ticks of `seconds` with the end-effector error offset(t) [m] (3-vector) added to the reference."""
    out = []
    for k in range(int(round(seconds / DT))):
        t = t0 + k * DT
        out.append(sup.check(meas(t, **kw), ref(t, EE0 - np.asarray(offset(t))), None))
    return out


def fresh(**cfg) -> Supervisor:
    sup = Supervisor(SupervisorConfig(**cfg), DT, HOVER)
    sup.reset(meas(0.0), ref(0.0, EE0))
    return sup


# ---------------------------------------------------------------------------- signals
def test_signals_against_closed_forms() -> None:
    sup = fresh()
    tilt = math.radians(25.0)
    rot = euler_to_mat(tilt, 0.0, 0.3)                         # roll 25 deg: the body z is 25 deg off
    pos = HOVER + np.array([0.3, -0.4, 0.0])                   # 0.5 m from the hover point
    d = np.array([0.01, -0.02, 0.02])                          # 30 mm end-effector error
    s, err = sup.signals(meas(0.0, qd=[0.1, -2.5, 0.3, 1.0], pos=pos, rot=rot),
                         ref(0.0, ee_world(pos=pos, rot=rot) - d))
    np.testing.assert_allclose(err, d, atol=1e-12)
    assert s.ee_error == pytest.approx(0.03, abs=1e-12)
    assert s.tilt == pytest.approx(25.0, abs=1e-9)
    assert s.distance == pytest.approx(0.5, abs=1e-12)
    assert (s.joint_rate, s.joint) == (2.5, 2)


def test_signals_follow_the_reference_tool_point() -> None:
    sup = fresh()
    tool = (0.0, 0.0, 0.1)
    o, r = arm_base_pose(HOVER, np.eye(3))
    tip = o + r @ ARM.with_tool(tool).position(Q0)
    w = ReferenceWindow(t=0.0, dt=DT, pos=np.tile(tip, (3, 1)), vel=np.zeros((3, 3)), tool=tool)
    s, _ = sup.signals(meas(0.0), w)
    assert s.ee_error < 1e-12


# ---------------------------------------------------------------------------- checks
@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), tool=st.sampled_from([None, (0.08, 0.0, 0.0), (0.05, 0.01, -0.02)]))
def test_ee_error_loop_has_the_python_forms_bits(seed: int, tool: tuple[float, float, float] | None) -> None:
    """control/supervisor_kernel.py (the z-y-y-y arm's kinematics as ArmModel._poe_zyyy writes
    them, R v as OpenBLAS's 3 x 3 kernel fuses it here) against the Python and numpy form the
    supervisor takes for other arms, bit for bit, anywhere in the joint range, any attitude, with
    and without a tool point."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(ARM.q_min, ARM.q_max)
    w = rng.normal(size=4)
    rot = quat_to_mat(w / np.linalg.norm(w))
    m = meas(0.0, q=q, pos=rng.normal(size=3), rot=rot)
    r = ReferenceWindow(t=0.0, dt=DT, pos=np.tile(rng.normal(size=3), (3, 1)), vel=np.zeros((3, 3)), tool=tool)
    sup = fresh()
    _, e = sup._signals(m, r)
    assert sup._fk[1] is not None                   # the compiled loop flew it
    sup._fk = (sup._tool_arm(r), None)             # the Python path
    _, e_py = sup._signals(m, r)
    assert np.array_equal(np.array(e).view(np.int64), np.array(e_py).view(np.int64))


def test_tilt_and_geofence_trip_at_once() -> None:
    sup = fresh(tilt_max=20.0)
    assert sup.check(meas(0.0, rot=euler_to_mat(math.radians(19.9), 0.0, 0.0)), ref(0.0, EE0), None) is None
    rot = euler_to_mat(0.0, math.radians(20.5), 0.0)
    assert sup.check(meas(DT, rot=rot), ref(DT, ee_world(rot=rot)), None) is not None
    (trip,) = sup.trips
    assert trip.reason == "tilt" and trip.values["tilt_deg"] == pytest.approx(20.5, abs=1e-6)
    assert "20.5 deg > 20 deg" in trip.text

    sup = fresh(geofence_radius=0.4)
    pos = HOVER + np.array([0.0, 0.41, 0.0])
    assert sup.check(meas(0.0, pos=pos), ref(0.0, ee_world(pos=pos)), None) is not None
    assert sup.trips[0].reason == "geofence" and sup.trips[0].values["distance_m"] == pytest.approx(0.41)


def test_ee_error_trips_after_its_persistence() -> None:
    sup = fresh(ee_error_max=0.05, ee_error_time=0.2)
    fly(sup, 1.0, lambda t: [0.0, 0.0, 0.0])
    assert fly(sup, 0.2 - DT, lambda t: [0.06, 0.0, 0.0], t0=1.0)[-1] is None      # one tick short
    assert fly(sup, 0.01, lambda t: [0.0, 0.0, 0.0], t0=1.2)[-1] is None            # back: the count restarts
    held = fly(sup, 0.2, lambda t: [0.0, 0.06, 0.0], t0=1.21)
    assert held[-2] is None and held[-1] is not None
    assert sup.trips[0].reason == "ee_error" and sup.trips[0].values["ee_error_mm"] == pytest.approx(60.0)


def test_joint_rate_trips_after_its_persistence() -> None:
    sup = fresh(joint_rate_max=3.0, joint_rate_time=0.1)
    n = int(round(0.1 / DT))
    out = [sup.check(meas(k * DT, qd=[0.0, 0.0, -3.2, 0.0]), ref(k * DT, EE0), None) for k in range(n)]
    assert all(c is None for c in out[:-1]) and out[-1] is not None
    assert sup.trips[0].reason == "joint_rate" and sup.trips[0].values["joint"] == 3


def test_ee_error_check_arms_once_the_error_is_small() -> None:
    # a start (or resume) far from the reference: no ee_error trip while the controller brings it
    # in, a no_recovery trip if it does not within recover_time
    sup = fresh(ee_error_max=0.05, ee_error_time=0.1, recover_time=2.0)
    assert all(c is None for c in fly(sup, 1.9, lambda t: [0.2 * (1 - t / 1.9) + 0.01, 0, 0]))
    assert fly(sup, 0.2, lambda t: [0.06, 0, 0], t0=1.9)[-1] is not None            # armed: trips
    sup = fresh(ee_error_max=0.05, recover_time=2.0)
    out = fly(sup, 2.1, lambda t: [0.2, 0, 0])
    assert out[int(1.99 / DT)] is None and out[-1] is not None
    assert sup.trips[0].reason == "no_recovery"


def test_disabled_never_trips() -> None:
    sup = fresh(enabled=False)
    rot = euler_to_mat(1.0, 0.0, 0.0)
    assert all(c is None for c in fly(sup, 0.5, lambda t: [1.0, 0, 0], rot=rot, qd=[9.0] * 4))
    assert sup.events == [] and sup.report()["enabled"] is False


# ---------------------------------------------------------------------------- oscillation
def _osc(offset, seconds: float = 6.0, **cfg) -> Supervisor:
    sup = fresh(ee_error_max=0.5, **cfg)
    fly(sup, seconds, offset)
    return sup


def test_oscillation_detector_trips_on_a_sustained_sinusoid_and_names_its_frequency() -> None:
    # 2.4 Hz, 30 mm amplitude on one axis: RMS 21 mm > 15 mm after the averaging (tau 0.5 s) rises
    sup = _osc(lambda t: [0.03 * math.sin(2 * math.pi * 2.4 * t), 0, 0])
    (trip,) = sup.trips
    assert trip.reason == "oscillation"
    assert trip.values["osc_hz"] == pytest.approx(2.4, rel=0.1)
    assert 1.0 < trip.t < 3.0                                    # osc_time 1 s after the RMS crosses


@pytest.mark.parametrize("name, offset", [
    ("step of 50 mm", lambda t: [0.05 * (t > 1.0), 0, 0]),
    ("0.2 Hz, 50 mm: below the band", lambda t: [0.05 * math.sin(2 * math.pi * 0.2 * t), 0, 0]),
    ("30 Hz, 20 mm: above the band", lambda t: [0.02 * math.sin(2 * math.pi * 30 * t), 0, 0]),
    ("2.4 Hz, 18 mm: below the RMS threshold", lambda t: [0.018 * math.sin(2 * math.pi * 2.4 * t), 0, 0]),
    ("a burst of 0.6 s", lambda t: [0.04 * math.sin(2 * math.pi * 3 * t) * (1 < t < 1.6), 0, 0]),
])
def test_oscillation_detector_ignores(name: str, offset) -> None:
    assert _osc(offset).trips == [], name


def test_oscillation_detector_ignores_noise(rng) -> None:
    noise = rng.normal(scale=0.003, size=(int(6 / DT) + 1, 3))       # 3 mm white noise per axis
    assert _osc(lambda t: noise[int(round(t / DT))]).trips == []


# ---------------------------------------------------------------------------- the hold
def test_hold_is_a_rate_limited_cosine_from_the_measured_joints_to_the_pose() -> None:
    sup = fresh(hold_rate=0.8)
    rot = euler_to_mat(0.0, math.radians(30), 0.0)
    first = sup.check(meas(1.0, rot=rot), ref(1.0, EE0), ArmCommand(q=np.zeros(4), gripper=0.011))
    assert first is not None and sup.holding
    np.testing.assert_allclose(first.q, Q0, atol=1e-12)                  # no jump from where the arm is
    span = np.max(np.abs(np.array(HOLD_POSE) - Q0))
    duration = 0.5 * math.pi * span / 0.8
    ts = 1.0 + np.arange(1, int(duration / DT) + 200) * DT
    qs = np.array([sup.check(meas(t, rot=rot), ref(t, EE0), None).q for t in ts])
    rates = np.abs(np.diff(np.vstack([first.q, qs]), axis=0)) / DT
    assert rates.max() <= 0.8 + 1e-6 and rates.max() > 0.79
    np.testing.assert_allclose(qs[-1], HOLD_POSE, atol=1e-12)
    assert sup.check(meas(9.0), ref(9.0, EE0), None).gripper == 0.011   # the gripper as it was
    assert sup.hold_time == pytest.approx((len(ts) + 2) * DT)
    assert len(sup.trips) == 1 and sup.mode == "hold"                    # one trip, however long the hold


def test_resume_returns_the_arm_then_hands_back_once_and_rearms() -> None:
    sup = fresh(recover_time=1.0, hold_rate=0.8)
    rot = euler_to_mat(0.0, math.radians(30), 0.0)
    hold = [sup.check(meas(t, rot=rot), ref(t, EE0), ArmCommand(q=Q0, gripper=0.011)) for t in (0.0, 10.0)]
    np.testing.assert_allclose(hold[-1].q, HOLD_POSE)
    sup.resume()
    assert sup.mode == "return" and not sup.take_resume()
    # back to the joints that put the end-effector on the reference at nominal hover (Q0 here),
    # at the hold's rate, checks on the UAV armed, the gripper as it was
    t, back = 10.0, []
    while True:
        t += DT
        cmd = sup.check(meas(t, q=HOLD_POSE), ref(t, EE0), None)
        if cmd is None:
            break
        back.append(cmd)
    np.testing.assert_allclose(back[-1].q, Q0, atol=1e-3)
    assert back[-1].gripper == 0.011
    assert np.max(np.abs(np.diff([c.q for c in back], axis=0))) / DT <= 0.8 + 1e-6
    assert sup.mode == "fly" and sup.take_resume() and not sup.take_resume()
    assert [e.kind for e in sup.events] == ["trip", "resume"]
    # the controller starts where the arm is: the error check waits for the error to come in
    assert all(c is None for c in fly(sup, 0.9, lambda t: [0.3, 0, 0], t0=t))
    assert sup.check(meas(t + 1.0, rot=rot), ref(t + 1.0, EE0), None) is not None   # the other checks are armed
    report = sup.report()
    assert [e["reason"] for e in report["trips"]] == ["tilt", "tilt"] and len(report["resumes"]) == 1
    assert report["mode"] == "hold"


def test_a_trip_in_the_return_goes_back_to_the_hold() -> None:
    sup = fresh(tilt_max=20.0)
    rot = euler_to_mat(0.0, math.radians(30), 0.0)
    sup.check(meas(0.0, rot=rot), ref(0.0, EE0), None)
    sup.resume()
    assert sup.check(meas(1.0, q=HOLD_POSE), ref(1.0, EE0), None) is not None and sup.mode == "return"
    assert sup.check(meas(1.1, q=HOLD_POSE, rot=rot), ref(1.1, EE0), None) is not None
    assert sup.mode == "hold" and len(sup.trips) == 2


def _mujoco_arm_com(m: mujoco.MjModel, d: mujoco.MjData, q: np.ndarray) -> np.ndarray:
    d.qpos[:] = 0.0
    d.qpos[2] = 1.0
    d.qpos[3] = 1.0
    d.qpos[[m.jnt_qposadr[m.joint(f"joint{i}").id] for i in range(1, 5)]] = q
    mujoco.mj_forward(m, d)
    uav = m.body("uav").id
    return world_to_arm_base(d.subtree_com[m.body("link1").id], d.xpos[uav], quat_to_mat(d.xquat[uav]))


def test_arm_com_matches_mujoco(rng) -> None:
    m = mujoco.MjModel.from_xml_path(str(ROBOT_XML))
    d = mujoco.MjData(m)
    for _ in range(50):
        q = rng.uniform(ARM.q_min, ARM.q_max)
        np.testing.assert_allclose(arm_com(q), _mujoco_arm_com(m, d, q), atol=5e-4)   # [m], CoMs to 0.1 mm


def test_hold_pose_puts_the_com_on_the_uav_axis_and_touches_nothing() -> None:
    com = arm_com(np.array(HOLD_POSE))
    assert np.hypot(com[0] - UAV_AXIS_DELTA[0], com[1] - UAV_AXIS_DELTA[1]) < 0.002        # [m]
    assert np.hypot(*arm_com(np.zeros(4))[:2] - UAV_AXIS_DELTA[:2]) > 0.2                  # stretched out: 0.21 m
    m = mujoco.MjModel.from_xml_path(str(ROBOT_XML))
    d = mujoco.MjData(m)
    _mujoco_arm_com(m, d, np.array(HOLD_POSE))
    assert d.ncon == 0, [(m.geom(c.geom1).name, m.geom(c.geom2).name) for c in d.contact[: d.ncon]]


# ---------------------------------------------------------------------------- config
@pytest.mark.parametrize("kw, field, allowed", [
    ({"tilt_max": 0.0}, "supervisor.tilt_max", "[1, 90]"),
    ({"ee_error_max": math.nan}, "supervisor.ee_error_max", "finite number"),
    ({"joint_rate_max": True}, "supervisor.joint_rate_max", "finite number"),
    ({"hold_rate": 10.0}, "supervisor.hold_rate", "[0.05, 4.8]"),
    ({"osc_low_hz": 5.0, "osc_high_hz": 4.0}, "supervisor.osc_high_hz", "must exceed osc_low_hz = 5 Hz"),
    ({"hold_pose": (0.0, -1.3, 0.0, 0.0)}, "supervisor.hold_pose[1]", "[-1.2, 1.7]"),
    ({"hold_pose": (0.0, 0.0)}, "supervisor.hold_pose", "4 joint positions"),
    ({"enabled": 1}, "supervisor.enabled", "true or false"),
])
def test_config_refuses_naming_field_value_and_range(kw, field, allowed) -> None:
    with pytest.raises(ControlConfigError) as exc:
        SupervisorConfig(**kw)
    assert exc.value.field == field and allowed in str(exc.value)
