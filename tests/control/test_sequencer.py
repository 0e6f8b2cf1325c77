"""The peg-in-hole sequencer (control/reference/sequencer.py) on scripted measurements, and the MPC's
null-space tool-pitch task it relies on."""

from __future__ import annotations

import math

import numpy as np
import pytest

from amc.control.arm.kinematics import ARM
from amc.control.controllers.base import ControlContext
from amc.control.frames import arm_base_pose, world_to_arm_base
from amc.control.mpc.controller import MPCConfig, MPCController, pitch_task_rate
from amc.control.reference.sequencer import DEFAULT_TIMEOUTS, PHASES, PegInHoleRef, PegInHoleSequencer
from amc.control.reference.trajectories import GRIPPER_CLOSED, GRIPPER_OPEN, REFERENCE_KINDS
from amc.control.types import Measurement, ReferenceWindow, SafeRegion
from amc.control.validate import ControlConfigError

tool_rotation = ARM.tool_rotation

DT = 0.002
HOVER = np.array([0.0, 0.0, 1.0])
PICK = (0.33, 0.06, 0.770)         # as in assets/missions/peg-in-hole.toml
HOLE = (0.33, -0.06, 0.638)
START = (0.33, 0.0, 0.810)
DOWN = -math.pi / 2


def meas(q: np.ndarray, t: float, gripper: float = 0.03, uav_pos=HOVER, uav_rot=np.eye(3)) -> Measurement:
    return Measurement(t, np.asarray(uav_pos, float), np.zeros(3), np.asarray(uav_rot, float), np.zeros(3),
                       np.zeros(3), np.array(q, float), np.zeros(4), gripper)


# ---------------------------------------------------------------------------- the MPC's pitch task
def _fly(cfg: MPCConfig, q0: np.ndarray, targets: list[np.ndarray], ticks: int) -> np.ndarray:
    """Fixed base, perfect servos; the reference steps through `targets` (world)."""
    region = SafeRegion(np.vstack([np.eye(3), -np.eye(3)]), np.array([0.35, 0.15, 0.40, -0.05, 0.15, -0.05]))
    c = MPCController(cfg, ControlContext(dt=DT, hover_pos=HOVER, hover_yaw=0.0, safe_region=region))
    q = q0.copy()
    N = cfg.horizon
    c.reset(meas(q, 0.0), ReferenceWindow(0.0, DT, np.tile(targets[0], (N + 1, 1)), np.zeros((N + 1, 3))))
    k = 0
    for p in targets:
        ref = ReferenceWindow(0.0, DT, np.tile(p, (N + 1, 1)), np.zeros((N + 1, 3)))
        for _ in range(ticks):
            q = c.step(meas(q, k * DT), ref, None).q
            k += 1
    return q


def test_tool_pitch_task_holds_the_tool_down_while_the_end_effector_moves() -> None:
    q0 = ARM.ik(world_to_arm_base(np.array([0.295, 0.0, 0.665]), HOVER, np.eye(3)), np.zeros(4), tool_pitch=DOWN)
    targets = [np.array(p) for p in ([0.295, 0.06, 0.665], [0.295, 0.06, 0.62], [0.295, -0.06, 0.665],
                                     [0.295, -0.06, 0.61])]
    free = _fly(MPCConfig(), q0, targets, 600)
    held = _fly(MPCConfig(tool_pitch=DOWN), q0, targets, 600)
    assert abs(ARM.tool_pitch(free) - DOWN) > 0.05          # J_v^+ alone lets the pitch drift
    assert abs(ARM.tool_pitch(held) - DOWN) < 0.005
    # the position task is unaffected
    p = ARM.position(held)
    assert np.allclose(p, world_to_arm_base(targets[-1], HOVER, np.eye(3)), atol=1e-3)


def test_pitch_task_rate_is_in_the_null_space() -> None:
    q = np.array([0.3, 0.4, -0.3, -1.2])
    p, jv = ARM.position_and_jacobian(q)
    from amc.control.arm.kinematics import damped_pinv

    r = pitch_task_rate(q, jv, damped_pinv(jv), DOWN, 5.0)
    assert np.linalg.norm(jv @ r) < 1e-6
    assert float(r[1] + r[2] + r[3]) * (DOWN - ARM.tool_pitch(q)) > 0      # towards the setpoint


def test_tool_pitch_option_validated_and_off_by_default() -> None:
    assert MPCConfig().tool_pitch is None
    with pytest.raises(ControlConfigError, match="tool_pitch"):
        MPCConfig(tool_pitch=5.0)


# ---------------------------------------------------------------------------- the sequencer
def _cfg(**kw) -> PegInHoleRef:
    base = dict(pick=PICK, hole=HOLE, start=START, tip_below_grasp=0.122, approach_height=0.04,
                start_settle=0.5)
    base.update(kw)
    return PegInHoleRef(**base)


def _q_at(p_world: np.ndarray, q_init: np.ndarray, tool=None) -> np.ndarray:
    return ARM.with_tool(tool).ik(world_to_arm_base(p_world, HOVER, np.eye(3)), q_init, tool_pitch=0.0)


def _follow(seq: PegInHoleSequencer, seconds: float, t0: float = 0.0, gripper_of=None) -> float:
    """A perfect arm on a fixed base: the joints put the point the reference names (the
    end-effector, then the pen tip: `tool_point`) on the reference each tick; the gripper opening
    is gripper_of(command) (default: a pen is between the fingers when closed)."""
    q = _q_at(seq.sample(np.array([t0]))[0][0], np.array([0.0, 0.1, -0.3, -1.3]))
    t = t0
    grip = gripper_of or (lambda c: 0.0108 if c < 0.011 else 0.03)
    while t < t0 + seconds and not seq.finished:
        seq.observe(meas(q, t, grip(seq.gripper(t))))
        q = _q_at(seq.sample(np.array([t]))[0][0], q, seq.tool_point)
        t += DT
    return t


def test_registered_as_a_reference_kind_and_validated() -> None:
    assert REFERENCE_KINDS["peg-in-hole"] is PegInHoleRef
    assert GRIPPER_OPEN == 0.03 and GRIPPER_CLOSED == 0.0      # the sequencer's copies match
    with pytest.raises(ControlConfigError, match="approach_height"):
        _cfg(hole=(0.33, -0.06, 0.70), approach_height=0.01)     # the lifted pen would hit the cylinder
    with pytest.raises(ControlConfigError, match="timeouts.fly"):
        _cfg(timeouts={"fly": 3.0})
    assert set(DEFAULT_TIMEOUTS) == set(PHASES) - {"done"}


def test_a_perfect_arm_goes_through_every_phase_in_order() -> None:
    seq = _cfg().build()
    _follow(seq, 40.0)
    assert seq.failure is None, seq.log
    assert seq.phase == "done"
    entered = [p for p, _ in seq.log]
    assert entered == list(PHASES)
    # the tip estimate ends over the bore axis, the gripper open
    assert seq.tip_lateral_error() < 1e-3
    assert seq.gripper(0.0) == GRIPPER_OPEN


def test_targets_put_the_pen_tip_where_the_task_needs_it() -> None:
    cfg = _cfg()
    tg = cfg.targets()
    tip = np.array([0.0, 0.0, -cfg.tip_below_grasp])
    assert np.allclose(tg["descend"], PICK)
    assert (tg["transport"] + tip)[2] > HOLE[2] + cfg.align_height          # clears the rim
    assert np.isclose((tg["insert"] + tip)[2], HOLE[2] - cfg.insert_depth)
    assert np.allclose((tg["align"] + tip)[:2], HOLE[:2])


def test_grasp_missed_when_the_gripper_closes_on_nothing() -> None:
    seq = _cfg().build()
    _follow(seq, 20.0, gripper_of=lambda c: 0.0 if c < 0.011 else 0.03)
    assert seq.failure == "grasp missed"
    assert seq.phase == "close"


def test_pen_dropped_when_the_opening_collapses_while_carrying() -> None:
    seq = _cfg().build()
    state = {"n": 0}

    def grip(c: float) -> float:
        if c < 0.011:
            state["n"] += 1
            return 0.0108 if state["n"] < 600 else 0.002      # held, then slips out during the lift
        return 0.03

    _follow(seq, 20.0, gripper_of=grip)
    assert seq.failure == "pen dropped"


@pytest.mark.parametrize("phase", ["descend", "lift", "transport"])
def test_each_phase_times_out(phase: str) -> None:
    seq = _cfg(timeouts={phase: 0.5}).build()
    # an arm that never moves: the phase can never complete
    q = _q_at(np.array(START), np.array([0.0, 0.1, -0.3, -1.3]))
    t = 0.0
    stuck_from = None
    while t < 30.0 and not seq.finished:
        if seq.phase == phase and stuck_from is None:
            stuck_from = t
        seq.observe(meas(q, t, 0.0108 if seq.gripper(t) < 0.011 else 0.03))
        if stuck_from is None:
            q = _q_at(seq.sample(np.array([t]))[0][0], q, seq.tool_point)
        t += DT
    assert seq.failure == "phase time-out", seq.log
    assert phase in seq.failure_detail
    assert t - stuck_from == pytest.approx(0.5, abs=0.01)


def test_tip_estimate_follows_the_tool_rotation() -> None:
    q = np.array([0.3, 0.2, -0.4, -1.3708])
    r = tool_rotation(q)
    t = ARM.fk(q)
    assert np.allclose(r, t[:3, :3], atol=1e-12)
    _, rot = arm_base_pose(HOVER, np.eye(3))
    down = rot @ tool_rotation(np.array([0.0, 0.3, -0.3, DOWN])) @ np.array([1.0, 0.0, 0.0])
    assert np.allclose(down, [0.0, 0.0, -1.0], atol=1e-12)


def _follow_distorted(seq: PegInHoleSequencer, seconds: float, distort) -> None:
    """As `_follow`, but the named point reaches distort(reference, seq) instead of the reference."""
    q = _q_at(seq.sample(np.array([0.0]))[0][0], np.array([0.0, 0.1, -0.3, -1.3]), seq.tool_point)
    t = 0.0
    while t < seconds and not seq.finished:
        seq.observe(meas(q, t, 0.0108 if seq.gripper(t) < 0.011 else 0.03))
        q = _q_at(distort(seq.sample(np.array([t]))[0][0], seq), q, seq.tool_point)
        t += DT


def test_an_insertion_drifting_off_the_axis_above_the_rim_goes_back_to_align() -> None:
    seq = _cfg().build()
    state = {"drift": True}

    def distort(p: np.ndarray, s: PegInHoleSequencer) -> np.ndarray:
        if s.phase == "insert" and state["drift"]:
            return p + np.array([0.006, 0.0, 0.0])          # 6 mm off the axis while going down
        if s.realigns:
            state["drift"] = False                            # the next attempt is on the axis
        return p

    _follow_distorted(seq, 40.0, distort)
    assert seq.realigns == 1 and seq.retries_used == 0
    assert any(p.startswith("insert off the axis above the rim") for p, _ in seq.log)
    assert seq.phase == "done" and seq.failure is None


def test_a_pen_wedged_inside_the_bore_is_released_not_pulled_out() -> None:
    seq = _cfg().build()
    floor = HOLE[2] - 0.008                                   # wedged 8 mm inside the bore

    def distort(p: np.ndarray, s: PegInHoleSequencer) -> np.ndarray:
        return np.array([p[0], p[1], max(p[2], floor)]) if s.phase == "insert" else p

    _follow_distorted(seq, 40.0, distort)
    assert any(p == "insert blocked inside the bore: release" for p, _ in seq.log)
    assert seq.retries_used == 0 and seq.phase == "done"


def test_a_pen_on_the_rim_is_retried_then_times_out() -> None:
    seq = _cfg(retries=2).build()
    rim = HOLE[2] + 0.001                                     # the tip cannot go below the rim

    def distort(p: np.ndarray, s: PegInHoleSequencer) -> np.ndarray:
        return np.array([p[0], p[1], max(p[2], rim)]) if s.phase == "insert" else p

    _follow_distorted(seq, 60.0, distort)
    assert seq.retries_used == 2
    assert seq.failure == "phase time-out" and seq.phase == "insert"


def _follow_bent(seq: PegInHoleSequencer, seconds: float) -> tuple[float, float]:
    """A perfect arm whose links bend by what the encoders miss: the named point lands at
    FK + bend, with a bend that differs between the pick and the bore (mm across, as the arm's
    sag changes with its pose); the end-effector's markers show the bent pose. Returns the true
    tip's distance from the bore axis during the insertion and how far the bend moved the tip
    sideways between the grasp and then (what forward kinematics alone would miss) [m]."""
    def bend(p: np.ndarray) -> np.ndarray:
        return np.array([0.0, 0.05 * p[1], -0.02 * p[1]])
    origin, rot = arm_base_pose(HOVER, np.eye(3))
    q = _q_at(seq.sample(np.array([0.0]))[0][0], np.array([0.0, 0.1, -0.3, -1.3]))
    t, lateral, moved, pen, bent0 = 0.0, math.nan, math.nan, None, None
    while t < seconds and not seq.finished:
        ee = origin + rot @ ARM.position(q)
        r_tool = rot @ tool_rotation(q)
        m = meas(q, t, 0.0108 if seq.gripper(t) < 0.011 else 0.03)
        seq.observe(Measurement(*[getattr(m, f) for f in Measurement.__slots__[:-1]],
                                ee_mocap=np.concatenate((ee + bend(ee), r_tool.ravel()))))
        if pen is None and seq.phase == "lift":   # the pen stood at the pick when the bent arm closed on it
            pen = np.asarray(seq.tool_point) - r_tool.T @ bend(ee)
            bent0 = bend(ee)
        if seq.phase == "insert":
            tip = ee + bend(ee) + r_tool @ pen
            lateral = float(np.hypot(*(tip[:2] - np.array(HOLE[:2]))))
            moved = float(np.hypot(*(bend(ee) - bent0)[:2]))
        elif seq.phase == "open":      # the pen is in: what follows is the retreat
            break
        q = _q_at(seq.sample(np.array([t]))[0][0], q, seq.tool_point)
        t += DT
    return lateral, moved


def test_the_end_effector_markers_refine_the_tip_estimate() -> None:
    """With the mocap'd end-effector (realism `ee_mocap`, `mocap_refine`) the true tip goes onto the bore axis
    although the links' bend moved it mm sideways since the grasp, unseen by the encoders."""
    seq = _cfg(mocap_refine=True).build()
    on, moved = _follow_bent(seq, 40.0)
    assert seq.failure is None and seq.phase == "open", seq.log
    assert moved > 0.0025
    assert on < 0.2 * moved, (on, moved)
