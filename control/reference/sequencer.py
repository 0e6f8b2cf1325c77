"""The pick and peg-in-hole mission sequencer (paper Experiment IV, Figs. 12-13).

A reference trajectory that reacts to measurements: the runner calls `observe(meas)` every tick
before it samples the reference window, and the sequencer moves through its phases

    settle -> approach -> descend -> close -> lift -> transport -> align -> insert -> open -> retreat -> done

each with its own completion condition (position tolerance held for a settle time, the gripper
closed on the pen, the pen's tip over the bore axis) and its own time-out. It generates the
end-effector reference in the world frame (a quintic move per phase, from where the previous phase
ended to the phase's target) and the gripper command. Everything it uses is measured on the
companion computer: the end-effector position and the tool's orientation from the forward
kinematics of the measured UAV pose (motion capture) and the joint encoders, and the gripper
opening (the finger servos' encoders). It never reads the simulator.

The pen in the fingers. The fingers are position servos squeezing the pen; nothing welds it, so
the pen sits in the grip where the fingers met it: its lower end stays where it stood on the
bracket while the fingers close (the pen tilts about it if the fingers are off-centre). So when the
gripper has closed, the tip's offset from the end-effector is known in the tool frame:
    tip_tool = R_tool^T (pick - [0, 0, tip_below_grasp] - ee_meas)
and from then on the reference is the path of the pen's tip, not of the end-effector: the
sequencer names that point (`tool_point` = tip_tool, passed on as ReferenceWindow.tool) and the
controllers track it through the kinematics of the arm with that tool offset (ArmModel.with_tool).
That takes out both the grasp error and the tool's tilt with the UAV's roll, which a 4-joint arm
cannot cancel by orientation (1 deg of roll moves a tip 0.12 m below the fingers by 2 mm): the
arm moves the fingers so that the tip, not the fingers, stays on the path, and the forecast of the
UAV's attitude enters through eq. 10 as for any point. The tip is estimated as
ee_meas + R_tool_meas tip_tool for the phase conditions.

Insertion: the tip is first aligned `align_height` above the rim until its estimated lateral
error stays under `align_tol` for `align_settle`; then it goes down at `slow_speed`. If the
tip stays more than `blocked_error` above its reference while going down (the pen stands
on the rim), it goes back up to align again, up to `retries` times.

Frames: world z up (control/frames.py). The tool rotation in F_Delta is Rz(q1) Ry(q2 + q3 + q4)
(joint 1 about z, joints 2-4 about y, T_0 has no rotation: control/arm/kinematics.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from amc.control.arm.kinematics import ARM, ArmModel
from amc.control.frames import arm_base_pose
from amc.control.types import Measurement
from amc.control.validate import ControlConfigError
from amc.control.validate import check_int as _int
from amc.control.validate import check_number as _num

__all__ = ["PHASES", "PegInHoleRef", "PegInHoleSequencer", "DEFAULT_TIMEOUTS"]

PHASES = ("settle", "approach", "descend", "close", "lift", "transport", "align", "insert", "open", "retreat",
          "done")
"""The phases in order."""

DEFAULT_TIMEOUTS = {"settle": 10.0, "approach": 8.0, "descend": 8.0, "close": 3.0, "lift": 6.0, "transport": 8.0,
                    "align": 8.0, "insert": 10.0, "open": 3.0, "retreat": 6.0}
"""Per-phase time-outs [s] (from the phase's start)."""

GRIPPER_OPEN = 0.03     # the same values as control/reference/trajectories.py (which imports this module)
GRIPPER_CLOSED = 0.0
TIP_REFINE_GAIN = 0.004
"""Per-observation gain of the tool point's mocap bias filter [-] (0.5 s time constant at 500 Hz)."""



def _vec3(name: str, v: Any) -> None:
    if not isinstance(v, (tuple, list)) or len(v) != 3:
        raise ControlConfigError(name, v, "must be a list of 3 numbers [m]")
    for i, x in enumerate(v):
        _num(f"{name}[{i}]", x, -20.0, 20.0)


@dataclass(frozen=True)
class PegInHoleRef:
    """The pick and peg-in-hole mission (reference kind `peg-in-hole`). Positions are world frame."""

    pick: tuple[float, float, float]
    """Grasp point on the pen's axis, world [m]: where `grasp_point` closes on the pen."""
    hole: tuple[float, float, float]
    """Centre of the hollow cylinder's rim [m]."""
    kind: str = "peg-in-hole"
    tip_below_grasp: float = 0.122
    """Length of pen below the grasp point [m] (140 mm pen gripped 18 mm below its top)."""
    pen_diameter: float = 0.011
    """[m]"""
    start: tuple[float, float, float] | None = None
    """End-effector position at the start [m]; None: above the midpoint of pick and hole, at the
    lift height."""
    approach_height: float = 0.028
    """End-effector height above the pick for the approach and after the lift [m]."""
    align_height: float = 0.003
    """Pen tip above the rim while aligning [m]."""
    insert_depth: float = 0.02
    """Pen tip below the rim at the release [m] (the released pen then drops to the bore floor)."""
    retreat_height: float = 0.025
    """End-effector rise after the release [m]."""
    speed: float = 0.05
    """Approach and transport speed [m/s] (a quintic move: its peak is 1.875x)."""
    lift_speed: float = 0.03
    """Lift and retreat speed [m/s]."""
    slow_speed: float = 0.02
    """Descend (to the grasp) and align speed [m/s]."""
    insert_speed: float = 0.05
    """Insert speed [m/s]: fast, so the tip crosses the rim before the floating base moves it."""
    position_tol: float = 0.008
    """End-effector distance from a phase target that completes a transit phase (settle, approach,
    lift, transport, insert, retreat) [m]."""
    grasp_tol: float = 0.003
    """End-effector distance from the pick that lets the gripper close [m]."""
    align_tol: float = 0.0015
    """Estimated tip distance from the bore axis that starts the insertion [m]."""
    settle_time: float = 0.2
    """Time a position tolerance must hold to complete a phase [s]."""
    align_settle: float = 0.15
    """Time the align tolerance must hold [s]."""
    start_settle: float = 2.0
    """Time at the start point before the approach [s] (the vehicle settles)."""
    close_time: float = 0.1
    """Time the opening must stay on the pen's diameter to complete the close [s]. Short: the pads
    close in about 25 ms, and while the held pen still stands on the bracket the arm's reaction to
    the floating base twists it in the pads (the tool pitched 11 deg in one 0.4 s close, the pen
    3 deg), which the tip offset taken at the contact does not know. peg-in-hole-wind at 3dc6ced,
    seeds 0-39: 0.4 s 27/40 successes, 0.1 s 29/40, and 35/40 with the UAV 35 mm closer as shipped."""
    open_time: float = 0.3
    """Time the opening must stay open to complete the release [s]."""
    retries: int = 2
    """Re-alignments allowed when the insertion is blocked [-]."""
    abort_lateral: float = 0.004
    """Estimated tip distance from the bore axis that, while the tip is still above the rim, sends
    the insertion back to the align height before it touches [m]."""
    max_realigns: int = 5
    """Largest number of those returns [-]."""
    blocked_lateral: float = 0.003
    """Estimated tip distance from the bore axis above which half of `blocked_error` counts as blocked [m]."""
    blocked_time: float = 0.05
    """Time the tip must stay `blocked_error` above its reference to count as blocked [s]."""
    inside_depth: float = 0.005
    """Tip depth below the rim from which a blocked insertion releases the pen rather than retrying [m]."""
    blocked_error: float = 0.006
    """End-effector height above its insert reference that means the pen stands on the rim [m]."""
    tool_pitch: float = 0.0
    """Tool pitch q2 + q3 + q4 of the start pose [rad] (0: the tool horizontal, the arm's "L"
    pose, with the pen upright across the fingers; -pi/2: pointing down)."""
    grasp_point: tuple[float, float, float] = (-0.018, 0.0, 0.0)
    """The point of the tool frame, from the end-effector point [m], where the pen's axis sits
    when the fingers close on it: the middle of the finger pads (40 mm long, 18 mm tall, ending
    2 mm beyond the end-effector point). The reference is for this point until the grasp. With
    the tool horizontal the pads' slot is open upwards and downwards, so the gripper comes down
    over the standing pen and the pen's top passes up through the slot."""
    timeouts: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_TIMEOUTS))
    """Time-out per phase [s]; phases not named keep DEFAULT_TIMEOUTS."""
    mocap_refine: bool = False
    """Where the end-effector carries motion-capture markers (the realism profile's `ee_mocap`),
    correct the tool-point estimate and the reference by mocap minus forward kinematics (0.5 s
    low-pass). Off by default: in the `paper` lab it lowered the align's success (README)."""

    def __post_init__(self) -> None:
        if not isinstance(self.mocap_refine, bool):
            raise ControlConfigError("reference.mocap_refine", self.mocap_refine, "must be true or false")
        _vec3("reference.pick", self.pick)
        _vec3("reference.hole", self.hole)
        if self.start is not None:
            _vec3("reference.start", self.start)
        if not isinstance(self.grasp_point, (tuple, list)) or len(self.grasp_point) != 3:
            raise ControlConfigError("reference.grasp_point", self.grasp_point, "must be a list of 3 numbers [m]")
        for i, x in enumerate(self.grasp_point):
            _num(f"reference.grasp_point[{i}]", x, -0.1, 0.1)
        for name, lo, hi in (("tip_below_grasp", 0.0, 0.5), ("pen_diameter", 0.002, 0.025),
                             ("approach_height", 0.005, 0.2), ("align_height", 0.0, 0.05),
                             ("insert_depth", 0.0, 0.2), ("retreat_height", 0.0, 0.2), ("speed", 1e-3, 0.5),
                             ("lift_speed", 1e-3, 0.5), ("slow_speed", 1e-3, 0.5), ("insert_speed", 1e-3, 0.5), ("position_tol", 1e-4, 0.05),
                             ("grasp_tol", 1e-4, 0.05), ("align_tol", 1e-4, 0.05), ("settle_time", 0.0, 10.0),
                             ("align_settle", 0.0, 10.0), ("start_settle", 0.0, 60.0), ("close_time", 0.0, 10.0),
                             ("open_time", 0.0, 10.0), ("blocked_error", 1e-3, 0.1), ("inside_depth", 0.0, 0.1), ("blocked_time", 0.0, 5.0), ("blocked_lateral", 0.0, 0.05), ("abort_lateral", 0.0, 0.05),
                             ("tool_pitch", -math.pi, math.pi)):
            _num(f"reference.{name}", getattr(self, name), lo, hi)
        for name in ("retries", "max_realigns"):
            _int(f"reference.{name}", getattr(self, name), 0, 10)
        if not isinstance(self.timeouts, dict):
            raise ControlConfigError("reference.timeouts", self.timeouts, "must be a table of phase = seconds")
        for k, v in self.timeouts.items():
            if k not in DEFAULT_TIMEOUTS:
                raise ControlConfigError(f"reference.timeouts.{k}", v, f"unknown phase; phases: {', '.join(DEFAULT_TIMEOUTS)}")
            _num(f"reference.timeouts.{k}", v, 0.1, 3600.0)
        lift_tip = self.pick[2] + self.approach_height - self.tip_below_grasp
        if lift_tip < self.hole[2] + self.align_height:
            raise ControlConfigError(
                "reference.approach_height", self.approach_height,
                f"lifts the pen tip to {lift_tip:.3f} m, below the align height over the rim "
                f"({self.hole[2] + self.align_height:.3f} m): the pen would hit the cylinder in the transport")

    def timeout(self, phase: str) -> float:
        """Time-out of a phase [s]."""
        return float(self.timeouts.get(phase, DEFAULT_TIMEOUTS.get(phase, math.inf)))

    # nominal end-effector targets (pen hanging straight down below the fingertips)
    def targets(self) -> dict[str, np.ndarray]:
        """Target of the grasp point (`grasp_point`) in each moving phase, world [m], with the pen
        upright in the fingers."""
        pick, hole = np.asarray(self.pick, float), np.asarray(self.hole, float)
        up = np.array([0.0, 0.0, 1.0])
        lift = pick + self.approach_height * up
        above = np.array([hole[0], hole[1], lift[2]])
        align = hole + (self.tip_below_grasp + self.align_height) * up
        insert = hole + (self.tip_below_grasp - self.insert_depth) * up
        start = np.asarray(self.start, float) if self.start is not None else 0.5 * (lift + above)
        return {"settle": start, "approach": lift, "descend": pick, "lift": lift, "transport": above,
                "align": align, "insert": insert, "retreat": insert + self.retreat_height * up}

    def build(self) -> "PegInHoleSequencer":
        return PegInHoleSequencer(self)


class _Move:
    """A quintic move from a to b starting at t0, duration from the distance and speed."""

    def __init__(self, a: np.ndarray, b: np.ndarray, t0: float, speed: float) -> None:
        self.a, self.b, self.t0 = a, b, t0
        dist = float(np.linalg.norm(b - a))
        self.T = max(dist / speed, 0.2) if dist > 1e-9 else 0.0

    def end(self) -> float:
        return self.t0 + self.T

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.T <= 0.0:
            return np.tile(self.b, (len(t), 1)), np.zeros((len(t), 3))
        tau = np.clip((t - self.t0) / self.T, 0.0, 1.0)
        s = tau**3 * (10 - 15 * tau + 6 * tau**2)
        ds = 30 * tau**2 * (1 - tau) ** 2 / self.T
        d = self.b - self.a
        return self.a + s[:, None] * d, ds[:, None] * d


class PegInHoleSequencer:
    """The running sequencer (a Trajectory with `observe`). See the module docstring."""

    TIP_PHASES = ("lift", "transport", "align", "insert", "retreat")
    """Phases whose targets are for the pen's tip (once the gripper has closed on it)."""

    def __init__(self, cfg: PegInHoleRef, arm: ArmModel = ARM) -> None:
        self.cfg = cfg
        self.arm = arm
        self.tip_nominal = np.array([0.0, 0.0, -cfg.tip_below_grasp])
        self._targets = cfg.targets()
        self._tip_targets = {k: self._targets[k] + self.tip_nominal for k in self.TIP_PHASES}
        self.pick = np.asarray(cfg.pick, float)
        self.hole = np.asarray(cfg.hole, float)
        self.phase = "settle"
        self.t_phase = 0.0
        self.log: list[tuple[str, float]] = [("settle", 0.0)]
        self.failure: str | None = None
        self.failure_detail = ""
        self.retries_used = 0
        self.realigns = 0
        """Insertions sent back to the align height before touching (`abort_lateral`)."""
        self.ee = self._targets["settle"].copy()
        """Measured end-effector position, world [m]."""
        self.tool_point: tuple[float, float, float] = tuple(float(v) for v in cfg.grasp_point)
        """The point the reference is for, offset from the end-effector in the tool frame [m]
        (ReferenceWindow.tool): the grasp point until the gripper closes, then the pen's tip."""
        self.tip_est: np.ndarray | None = None
        """Estimated pen tip, world [m] (None before the grasp)."""
        self.point = self._targets["settle"].copy()
        """Measured position of the point the reference is for (grasp point, then tip), world [m]."""
        self.grasp_error = math.nan
        """Grasp point's distance from the pick when the gripper closed [m]."""
        self._holding = False
        self._contact: tuple[tuple[float, float, float], float] | None = None
        """(tip offset in the tool frame [m], grasp error [m]) when the pads met the pen."""
        self._move = _Move(self.point, self.point, 0.0, 1.0)
        self._ok_since: float | None = None
        self._blocked_since: float | None = None
        self._grip = GRIPPER_OPEN
        self._t = 0.0
        self._bias: np.ndarray | None = None
        """Where motion capture sees the tool point less where forward kinematics puts it, low-passed
        [m] (None without end-effector markers): the links' and brackets' bending the encoders miss."""
        self._last_mocap: np.ndarray | None = None
        self._mocap_tool: np.ndarray | None = None
        """The tool point's offset in the mocap'd end-effector frame [m] (grasp point, then the tip)."""

    # ------------------------------------------------------------------ Trajectory protocol
    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pos, vel = self._move.sample(np.asarray(t, float))
        if self._bias is not None:     # the reference in the controller's (forward-kinematics) terms
            pos = pos - self._bias
        return pos, vel

    def gripper(self, t: float) -> float:
        return self._grip

    def key_points(self) -> np.ndarray:
        return np.array(list(self._targets.values()))

    # ------------------------------------------------------------------ measurements
    def observe(self, meas: Measurement) -> None:
        """Take one tick's measurement and advance the phases."""
        t = float(meas.t)
        self._t = t
        q = np.asarray(meas.q, float)
        p_delta, _ = self.arm.position_and_jacobian(q)
        origin, rot = arm_base_pose(np.asarray(meas.uav_pos, float), np.asarray(meas.uav_rot, float))
        self.ee = origin + rot @ p_delta
        r_tool = rot @ self.arm.tool_rotation(q)
        self.point = self.ee + r_tool @ np.asarray(self.tool_point)
        self._last_mocap = None if meas.ee_mocap is None else np.asarray(meas.ee_mocap, float)
        if self._last_mocap is not None and self.cfg.mocap_refine:
            self._refine(self._last_mocap)
        if self._holding:
            self.tip_est = self.point
        if self.phase in ("done",) or self.failure is not None:
            return
        if t - self.t_phase > self.cfg.timeout(self.phase):
            self._fail("phase time-out", f"{self.phase} did not complete within {self.cfg.timeout(self.phase):g} s")
            return
        getattr(self, f"_phase_{self.phase}")(t, float(meas.gripper), r_tool)

    def _refine(self, pose: np.ndarray) -> None:
        """Fold in the end-effector's mocap pose (position (3,), frame (9,)): the tool point's bias
        (mocap minus forward kinematics, 0.5 s low-pass, the frames' latency averaged out) moves
        `point` and the tip estimate onto the mocap'd one and the reference the other way."""
        p, rot = pose[:3], pose[3:].reshape(3, 3)
        if self._mocap_tool is None:
            self._mocap_tool = np.asarray(self.tool_point, float)
        raw = p + rot @ self._mocap_tool - self.point
        if self._bias is None:
            self._bias = np.zeros(3)
        self._bias += TIP_REFINE_GAIN * (raw - self._bias)
        self.point = self.point + self._bias

    # ------------------------------------------------------------------ phases
    def _go(self, phase: str, t: float, speed: float | None = None) -> None:
        self.phase = phase
        self.t_phase = t
        self.log.append((phase, t))
        self._ok_since = None
        self._blocked_since = None
        targets = self._tip_targets if self._holding else self._targets
        if phase in targets:
            start = self._move.sample(np.array([t]))[0][0]
            self._move = _Move(start, targets[phase], t, speed or self.cfg.speed)

    def _fail(self, reason: str, detail: str) -> None:
        self.failure = reason
        self.failure_detail = detail
        self.log.append((f"failed: {reason}", self._t))

    def _held(self, t: float, ok: bool, needed: float) -> bool:
        if not ok:
            self._ok_since = None
            return False
        if self._ok_since is None:
            self._ok_since = t
        return t - self._ok_since >= needed

    def _arrived(self, t: float, tol: float) -> bool:
        near = t >= self._move.end() and float(np.linalg.norm(self.point - self._move.b)) <= tol
        return self._held(t, near, self.cfg.settle_time)

    def _phase_settle(self, t: float, opening: float, r_tool: np.ndarray) -> None:
        if t >= self.cfg.start_settle and self._arrived(t, self.cfg.position_tol):
            self._go("approach", t)

    def _phase_approach(self, t: float, opening: float, r_tool: np.ndarray) -> None:
        if self._arrived(t, self.cfg.position_tol):
            self._go("descend", t, self.cfg.slow_speed)

    def _phase_descend(self, t: float, opening: float, r_tool: np.ndarray) -> None:
        # close at the first tick within tolerance: waiting with the pen between the open fingers
        # lets the floating base bump them into it (a free-standing pen topples at 4.5 deg)
        near = t >= self._move.end() and float(np.linalg.norm(self.point - self._move.b)) <= self.cfg.grasp_tol
        if near:
            self._grip = GRIPPER_CLOSED
            self._go("close", t)

    def _phase_close(self, t: float, opening: float, r_tool: np.ndarray) -> None:
        d = self.cfg.pen_diameter
        if opening < d - 0.0025:
            self._fail("grasp missed", f"the gripper closed to {1000 * opening:.1f} mm: no pen between the fingers")
            return
        on_pen = opening <= d + 0.0015
        if on_pen and self._contact is None:
            # the pads have just met the pen, which still stands upright on the bracket: its lower end
            # is where it stood. (Later in the close the floating base drags the gripper by mm and
            # tilts the pen about that end, so the offset is taken now.)
            tip_world = self.pick + self.tip_nominal
            self._contact = (tuple(float(v) for v in r_tool.T @ (tip_world - self.ee)),
                             float(np.linalg.norm(self.point - self.pick)), self._mocap_contact(tip_world))
        elif not on_pen:
            self._contact = None
        if self._held(t, on_pen, self.cfg.close_time):
            self.tool_point, self.grasp_error, self._mocap_tool = self._contact
            if self._bias is not None:    # both estimates put the tip where it stood: no bias
                self._bias[:] = 0.0
            tip_world = self.ee + r_tool @ np.asarray(self.tool_point)
            self.tip_est = self.point = tip_world
            self._holding = True
            # from here the reference is the tip's path, starting where the tip is
            self._move = _Move(tip_world, tip_world, t, 1.0)
            self._go("lift", t, self.cfg.lift_speed)

    def _mocap_contact(self, tip_world: np.ndarray) -> np.ndarray | None:
        """The tip's offset in the mocap'd end-effector frame at the contact [m] (None without markers)."""
        pose = self._last_mocap
        if pose is None:
            return None
        return pose[3:].reshape(3, 3).T @ (tip_world - pose[:3])

    def _check_grip(self, opening: float) -> bool:
        if opening < self.cfg.pen_diameter - 0.0025:
            self._fail("pen dropped", f"the gripper opening fell to {1000 * opening:.1f} mm while carrying the pen")
            return False
        return True

    def _phase_lift(self, t: float, opening: float, r_tool: np.ndarray) -> None:
        if self._check_grip(opening) and self._arrived(t, self.cfg.position_tol):
            self._go("transport", t)

    def _phase_transport(self, t: float, opening: float, r_tool: np.ndarray) -> None:
        if self._check_grip(opening) and self._arrived(t, self.cfg.position_tol):
            self._go("align", t, self.cfg.slow_speed)

    def tip_lateral_error(self) -> float:
        """Estimated horizontal distance of the pen tip from the bore axis [m] (NaN before the grasp)."""
        if self.tip_est is None:
            return math.nan
        d = self.tip_est[:2] - self.hole[:2]
        return math.hypot(float(d[0]), float(d[1]))

    def _phase_align(self, t: float, opening: float, r_tool: np.ndarray) -> None:
        if not self._check_grip(opening):
            return
        if t < self._move.end():
            return
        err = self.tip_lateral_error() if self.tip_est is not None else float(np.linalg.norm((self.point - self._move.b)[:2]))
        if self._held(t, err <= self.cfg.align_tol, self.cfg.align_settle):
            self._go("insert", t, self.cfg.insert_speed)

    def _phase_insert(self, t: float, opening: float, r_tool: np.ndarray) -> None:
        if not self._check_grip(opening):
            return
        lat = self.tip_lateral_error()
        if self.tip_est is not None and float(self.tip_est[2]) > float(self.hole[2]) + 0.001 and \
                lat > self.cfg.abort_lateral and self.realigns < self.cfg.max_realigns:
            # still above the rim and drifting off the axis: back to the align height before it touches
            self.realigns += 1
            self.log.append((f"insert off the axis above the rim ({1000 * lat:.1f} mm): realign {self.realigns}", t))
            self._go("align", t, self.cfg.slow_speed)
            return
        ref_now = self._move.sample(np.array([t]))[0][0]
        lag = float(self.point[2] - ref_now[2])
        # blocked: the tip lags its reference downwards by blocked_error, or by half of it while it is
        # off the bore axis by blocked_lateral (over the rim rather than over the bore: stop pushing
        # early, before the push twists the pen in the fingers)
        blocked = lag > self.cfg.blocked_error or (lag > 0.5 * self.cfg.blocked_error
                                                   and self.tip_lateral_error() > self.cfg.blocked_lateral)
        if blocked:
            if self._blocked_since is None:
                self._blocked_since = t
            if t - self._blocked_since > self.cfg.blocked_time and self.tip_est is not None and \
                    float(self.tip_est[2]) < float(self.hole[2]) - self.cfg.inside_depth:
                # the tip is in the bore and wedged (the pen tilts with the UAV): let it go, it drops to
                # the floor of the bore; pulling a wedged pen out twists it in the fingers
                self.log.append(("insert blocked inside the bore: release", t))
                self._grip = GRIPPER_OPEN
                self._go("open", t)
                return
            if t - self._blocked_since > self.cfg.blocked_time and self.retries_used < self.cfg.retries:
                self.retries_used += 1
                self.log.append((f"insert blocked: retry {self.retries_used}", t))
                self._go("align", t, self.cfg.slow_speed)
                return
        else:
            self._blocked_since = None
        if self._arrived(t, self.cfg.position_tol):
            self._grip = GRIPPER_OPEN
            self._go("open", t)

    def _phase_open(self, t: float, opening: float, r_tool: np.ndarray) -> None:
        if self._held(t, opening >= GRIPPER_OPEN - 0.005, self.cfg.open_time):
            self._go("retreat", t, self.cfg.lift_speed)

    def _phase_retreat(self, t: float, opening: float, r_tool: np.ndarray) -> None:
        if self._arrived(t, self.cfg.position_tol):
            self._go("done", t)

    # ------------------------------------------------------------------ reporting
    @property
    def phase_reached(self) -> str:
        """The last phase entered."""
        return self.phase

    @property
    def finished(self) -> bool:
        """True once the sequence is done or has failed."""
        return self.phase == "done" or self.failure is not None

    def report(self) -> dict[str, Any]:
        """The sequencer's side of metrics.json's `task` table."""
        return {
            "phase_reached": self.phase,
            "sequencer_failure": self.failure,
            "sequencer_detail": self.failure_detail,
            "phases": [[p, round(t, 3)] for p, t in self.log],
            "retries": self.retries_used,
            "realigns": self.realigns,
            "grasp_error_est_mm": 1000.0 * self.grasp_error,
        }
