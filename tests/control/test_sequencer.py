"""The peg-in-hole sequencer (control/sequencer.py) on scripted measurements, and the MPC's
null-space tool-pitch task it relies on."""

from __future__ import annotations

import math

import numpy as np
import pytest

from control.controllers import ControlContext, SafeRegion
from control.frames import arm_base_pose, world_to_arm_base
from control.kinematics import ARM
from control.mpc import MPCConfig, MPCController, pitch_task_rate
from control.reference import GRIPPER_CLOSED, GRIPPER_OPEN, REFERENCE_KINDS
from control.sequencer import DEFAULT_TIMEOUTS, PHASES, PegInHoleRef, PegInHoleSequencer, tool_rotation
from control.types import ControlConfigError, Measurement, ReferenceWindow

DT = 0.002
HOVER = np.array([0.0, 0.0, 1.0])
PICK = (0.295, 0.06, 0.62)
HOLE = (0.295, -0.06, 0.54)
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
    from control.mpc import damped_pinv

    r = pitch_task_rate(q, jv, damped_pinv(jv), DOWN, 5.0)
    assert np.linalg.norm(jv @ r) < 1e-6
    assert float(r[1] + r[2] + r[3]) * (DOWN - ARM.tool_pitch(q)) > 0      # towards the setpoint


def test_tool_pitch_option_validated_and_off_by_default() -> None:
    assert MPCConfig().tool_pitch is None
    with pytest.raises(ControlConfigError, match="tool_pitch"):
        MPCConfig(tool_pitch=5.0)
