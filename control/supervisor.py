"""The supervisor (failsafe) of the companion computer: it watches the flight through what the
robot measures and, when the flight leaves its safe envelope, takes the arm from the controller
into a retracted hold that disturbs the UAV least, until the operator resumes.

What it sees is the controllers' `Measurement` (motion-capture UAV pose, IMU attitude, joint
encoders) and the reference window, never the simulator's truth. Every tick it derives

- the end-effector tracking error |P_e - P_e^d| [m], P_e from the measured UAV pose and the
  forward kinematics of the measured joints (eqs. 7-9), for the point the reference is for;
- the largest measured joint rate [rad/s];
- the UAV tilt, the angle of the body z axis from the vertical [deg];
- the distance of the measured UAV position from the hover setpoint [m] (the geofence);
- the oscillation in the end-effector error: the error band-passed to [osc_low_hz, osc_high_hz]
  (second-order high-pass, first-order low-pass),
  its RMS over about `osc_tau`, and its frequency (the RMS of its rate over its own RMS, / 2 pi:
  Rice's rate of sign changes). A step or a slow drift leaves the band within a
  fraction of a second; only a sustained sign-alternating error keeps the RMS up for `osc_time`.

A trip replaces the controller's command by a synchronised, rate-limited joint motion (a cosine
profile, peak rate `hold_rate`) from the measured joints to `hold_pose`, a folded pose whose
centre of mass lies on the UAV's vertical axis (so the arm's weight puts no moment on the UAV and
its inertia about the UAV is small), gripper command kept. `resume()` moves the arm back the
same way to the joints that put the end-effector on the reference at nominal hover, then hands it
to the controller, reset from that tick's measurement (no jump in the command).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from amc.control.arm.kinematics import ARM, ArmModel, IKError, twist_exp
from amc.control.frames import P_DELTA_FLU, R_DELTA_FLU, euler_to_mat, world_to_arm_base
from amc.control.types import ArmCommand, Measurement, ReferenceWindow, quick_init
from amc.control.validate import ControlConfigError, check_number

_S_DIAG = np.diag(R_DELTA_FLU).copy()
"""R_Delta^FLU's diagonal (it is diagonal)."""

__all__ = ["SupervisorConfig", "SupervisorEvent", "SupervisorSignals", "Supervisor", "LINK_COM", "arm_com",
           "HOLD_POSE", "UAV_AXIS_DELTA"]

LINK_COM = np.array([[0.0, 0.0, 0.0569], [0.0187, 0.0, 0.1767], [0.1228, 0.0, 0.205], [0.224, 0.0, 0.205]])
"""Centre of mass of links 1-4 (link 4 with the gripper and fingers) in F_Delta at q = 0 [m],
shape (4, 3), from the arm's parts (servos, brackets, gripper); masses `ArmModel.link_masses`."""

UAV_AXIS_DELTA = -(R_DELTA_FLU.T @ P_DELTA_FLU)
"""The UAV reference point P_b in F_Delta [m]: [-0.11, 0, -0.03]; its vertical axis at hover is
the line x = -0.11 m, y = 0 of F_Delta."""

HOLD_POSE = (0.0, -1.0, -1.0, -0.6)
"""Default retracted hold [rad]: the upper arm swung back, forearm and gripper folded under the
UAV; the arm's centre of mass 1 mm from the UAV's vertical axis, every link below the airframe
(tests/control/test_supervisor.py checks both)."""


def arm_com(q: np.ndarray, arm: ArmModel = ARM) -> np.ndarray:
    """The arm's centre of mass in F_Delta [m], shape (3,), at joint positions q [rad] (POE:
    link i's centre moved by Theta_1 ... Theta_i)."""
    t = np.eye(4)
    acc = np.zeros(3)
    masses = np.asarray(arm.link_masses, float)
    for i, (w, v, qi) in enumerate(zip(arm.omegas, arm.twists[:, 3:], q)):
        t = t @ twist_exp(w, v, float(qi))
        acc += masses[i] * (t[:3, :3] @ LINK_COM[i] + t[:3, 3])
    return acc / masses.sum()


@dataclass(frozen=True)
class SupervisorConfig:
    """The safe envelope and the hold. A mission's `[supervisor]` table; `enabled = false` flies
    unsupervised (experiments).

    The defaults sit above the largest values measured on the shipped missions at their defaults
    (40 s each; README, "Supervisor") and below what the unstable settings of issue 13 reach
    before the vehicle is lost: end-effector error 14 mm with the MPC, 64 mm with the baselines in
    the wind, 120 mm with the uncompensated joint hold (-> 200 mm); joint rate 3.5 rad/s, in the
    start transient (-> 4.5 rad/s, below the servos' 4.8 rad/s no-load speed, which the unstable
    loops reach first); tilt 7 deg (-> 15 deg); 0.10 m from the hover point (-> 0.3 m); band RMS
    6 mm with the MPC (-> 15 mm, at 1-8 Hz: the far-reach oscillation is 2.5 Hz).
    """

    enabled: bool = True
    """Watch the flight and hold the arm on a trip."""
    ee_error_max: float = 0.2
    """End-effector tracking error beyond which the flight is off its envelope [m]."""
    ee_error_time: float = 0.2
    """How long the error must stay beyond `ee_error_max` to trip [s]."""
    joint_rate_max: float = 4.5
    """Measured joint rate (any joint) beyond which the arm is out of control [rad/s]."""
    joint_rate_time: float = 0.1
    """How long a joint rate must stay beyond `joint_rate_max` to trip [s]."""
    tilt_max: float = 15.0
    """UAV tilt (body z from the vertical) that trips at once [deg]."""
    geofence_radius: float = 0.3
    """Distance of the UAV from its hover setpoint that trips at once [m]."""
    osc_low_hz: float = 1.0
    """Lower edge of the oscillation detector's band [Hz]."""
    osc_high_hz: float = 8.0
    """Upper edge of the band [Hz]."""
    osc_tau: float = 0.5
    """Averaging time constant of the band-passed error's mean square [s]."""
    osc_rms_max: float = 0.015
    """RMS of the band-passed end-effector error beyond which it oscillates [m]."""
    osc_time: float = 1.0
    """How long the RMS must stay beyond `osc_rms_max`, at a frequency in the band, to trip [s]."""
    recover_time: float = 5.0
    """After a start or a resume: time the end-effector error may take to come within
    `ee_error_max` before the error check arms (else a trip) [s]."""
    hold_rate: float = 0.8
    """Peak joint rate of the retraction into the hold [rad/s]."""
    hold_pose: tuple[float, float, float, float] = HOLD_POSE
    """Joint positions of the hold [rad], inside the joint limits."""

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool):
            raise ControlConfigError("supervisor.enabled", self.enabled, "must be true or false")
        check_number("supervisor.ee_error_max", self.ee_error_max, 0.005, 1.0)
        check_number("supervisor.ee_error_time", self.ee_error_time, 0.0, 10.0)
        check_number("supervisor.joint_rate_max", self.joint_rate_max, 0.1, 20.0)
        check_number("supervisor.joint_rate_time", self.joint_rate_time, 0.0, 10.0)
        check_number("supervisor.tilt_max", self.tilt_max, 1.0, 90.0)
        check_number("supervisor.geofence_radius", self.geofence_radius, 0.01, 100.0)
        check_number("supervisor.osc_low_hz", self.osc_low_hz, 0.05, 100.0)
        check_number("supervisor.osc_high_hz", self.osc_high_hz, 0.05, 200.0)
        if not self.osc_low_hz < self.osc_high_hz:
            raise ControlConfigError("supervisor.osc_high_hz", self.osc_high_hz,
                                     f"must exceed osc_low_hz = {self.osc_low_hz:g} Hz")
        check_number("supervisor.osc_tau", self.osc_tau, 0.01, 10.0)
        check_number("supervisor.osc_rms_max", self.osc_rms_max, 1e-4, 1.0)
        check_number("supervisor.osc_time", self.osc_time, 0.0, 60.0)
        check_number("supervisor.recover_time", self.recover_time, 0.1, 600.0)
        check_number("supervisor.hold_rate", self.hold_rate, 0.05, 4.8)
        pose = self.hold_pose
        if not isinstance(pose, (tuple, list)) or len(pose) != 4:
            raise ControlConfigError("supervisor.hold_pose", pose, "must be a list of 4 joint positions [rad]")
        for i, v in enumerate(pose):
            check_number(f"supervisor.hold_pose[{i}]", v, float(ARM.q_min[i]), float(ARM.q_max[i]))


@quick_init
@dataclass(frozen=True, slots=True)
class SupervisorSignals:
    """What the supervisor derived from one tick's measurement."""

    ee_error: float
    """End-effector tracking error [m]."""
    joint_rate: float
    """Largest measured joint rate [rad/s]."""
    joint: int
    """The joint (1-4) of that rate."""
    tilt: float
    """UAV tilt [deg]."""
    distance: float
    """UAV distance from the hover setpoint [m]."""
    osc_rms: float
    """RMS of the band-passed end-effector error [m]."""
    osc_hz: float
    """Frequency of the band-passed error [Hz] (its rate's RMS over its own, over 2 pi)."""

    def values(self) -> dict[str, float]:
        """The signals for a report, units in the names."""
        return {"ee_error_mm": self.ee_error * 1000.0, "joint_rate_rad_s": self.joint_rate, "joint": self.joint,
                "tilt_deg": self.tilt, "distance_m": self.distance, "osc_rms_mm": self.osc_rms * 1000.0,
                "osc_hz": self.osc_hz}


@dataclass(frozen=True)
class SupervisorEvent:
    """A trip (the arm taken into the hold) or a resume (handed back to the controller)."""

    t: float
    """Time [s]."""
    kind: str
    """'trip' or 'resume'."""
    reason: str
    """A trip's check: 'ee_error', 'joint_rate', 'tilt', 'geofence', 'oscillation' or
    'no_recovery'; 'operator' for a resume."""
    text: str
    """One line for the operator."""
    values: dict[str, float] = field(default_factory=dict)
    """The measured signals at the event (`SupervisorSignals.values`)."""

    def as_dict(self) -> dict[str, Any]:
        return {"t": self.t, "kind": self.kind, "reason": self.reason, "text": self.text, "values": dict(self.values)}


def _kernel() -> Any:
    """control/supervisor_kernel.py, imported on first use (it loads numba), then kept."""
    global _supervisor_kernel
    if _supervisor_kernel is None:
        from amc.control import supervisor_kernel

        _supervisor_kernel = supervisor_kernel
    return _supervisor_kernel


_supervisor_kernel: Any = None
"""control/supervisor_kernel.py once `_kernel` has loaded it."""


class _OscillationDetector:
    """Band-pass (second-order high-pass at f_lo: two first-order stages, so that the UAV's own
    sub-hertz sway, which an uncompensated arm passes on to the end-effector, stays out; then a
    first-order low-pass at f_hi) of a 3-vector y, the
    exponentially averaged mean squares of y and of its rate, and from them the frequency
    sqrt(E[y'^2] / E[y^2]) / (2 pi): half of Rice's mean rate of sign changes, exactly f for a
    sinusoid of frequency f.

    Its coefficients and state are the float64 array `st` (control/supervisor_kernel.py's layout),
    which the compiled update (`osc_update`, or `fly_signals` on the flying path) changes in place;
    tests/control/test_supervisor_kernel.py keeps the scalar Python form it replaced as the oracle."""

    def __init__(self, cfg: SupervisorConfig, dt: float) -> None:
        rc_lo = 1.0 / (2.0 * math.pi * cfg.osc_low_hz)
        rc_hi = 1.0 / (2.0 * math.pi * cfg.osc_high_hz)
        k = _kernel()
        self.st = np.zeros(k.OSC_SIZE)
        """a_hp, a_lp, a_ms, dt, then the state (supervisor_kernel.py)."""
        self.st[:k.OSC_STATE] = (rc_lo / (rc_lo + dt), dt / (rc_hi + dt), 1.0 - math.exp(-dt / cfg.osc_tau), dt)
        # compile (or load) the update now, not in the flight's first tick
        k.osc_update(self.st.copy(), 0.0, 0.0, 0.0)

    def reset(self, x: np.ndarray | None) -> None:
        """Forget every input (x None), or start as if x had been the last one."""
        st = self.st
        st[_kernel().OSC_STATE:] = 0.0
        if x is not None:
            st[4] = 1.0
            st[5:8] = [float(v) for v in x]

    def update(self, x: "np.ndarray | list[float]") -> tuple[float, float]:
        """(RMS of the band-passed x [x's unit], its frequency [Hz], 0 before any energy)."""
        x0, x1, x2 = x.tolist() if isinstance(x, np.ndarray) else x
        return _supervisor_kernel.osc_update(self.st, float(x0), float(x1), float(x2))

    def last_input(self) -> list[float]:
        """The last input x (three floats; zeros before any)."""
        return self.st[5:8].tolist()


@dataclass(frozen=True)
class _Move:
    """A synchronised joint motion q0 -> target on a cosine profile of peak rate `rate`."""

    t0: float
    """Start time [s]."""
    q0: np.ndarray
    """Start joints [rad], shape (4,)."""
    target: np.ndarray
    """End joints [rad], shape (4,)."""
    duration: float
    """T = (pi / 2) max|target - q0| / rate [s] (at least one tick)."""
    gripper: float
    """Gripper opening command kept throughout [m]."""

    @staticmethod
    def start(t: float, q0: np.ndarray, target: np.ndarray, rate: float, dt: float, gripper: float) -> "_Move":
        span = float(np.max(np.abs(target - q0)))
        return _Move(float(t), q0, target, max(0.5 * math.pi * span / rate, dt), float(gripper))

    def command(self, t: float) -> ArmCommand:
        """q0 + (target - q0) (1 - cos(pi s)) / 2, s = (t - t0) / T clipped to [0, 1]."""
        s = min(1.0, max(0.0, (t - self.t0) / self.duration))
        return ArmCommand(q=self.q0 + (self.target - self.q0) * (0.5 * (1.0 - math.cos(math.pi * s))),
                          gripper=self.gripper)

    def done(self, t: float) -> bool:
        return t >= self.t0 + self.duration


class Supervisor:
    """Watches each tick (`check`), holds the arm after a trip, and on `resume()` brings it back
    and hands it to the controller.

    Modes: 'fly' (the controller's command passes; every check armed), 'hold' (the retraction
    and the hold; no checks: the arm is already as safe as it gets), 'return' (after a resume:
    the same rate-limited motion from the hold to the joints that put the end-effector on the
    reference at nominal hover; tilt, geofence and joint-rate checks armed, a trip goes back to
    the hold), then 'fly' again with the controller reset.

    Args:
        cfg: the envelope and the hold.
        dt: control period [s].
        hover_pos: the UAV's hover setpoint, world frame [m], shape (3,) (the geofence's centre).
        hover_yaw: the hover yaw [rad] (the return's nominal pose).
        arm: the arm model (forward kinematics).
    """

    def __init__(self, cfg: SupervisorConfig, dt: float, hover_pos: np.ndarray, hover_yaw: float = 0.0,
                 arm: ArmModel = ARM) -> None:
        self.cfg = cfg
        self.dt = float(dt)
        self.hover_pos = np.array(hover_pos, float)
        self._hover = tuple(self.hover_pos.tolist())
        self.hover_rot = euler_to_mat(0.0, 0.0, float(hover_yaw))
        self.arm = arm
        self._arm_tool = arm
        self._fk: tuple[ArmModel | None, np.ndarray | None] = (None, None)
        """`_fk_of`'s last answer."""
        self._osc = _OscillationDetector(cfg, self.dt)
        # load the compiled tick now, not in the flight's first one (numba: about 0.5 s), for the
        # arrays a flight passes: float64, C-contiguous, the reference window's positions writeable
        # or read-only (a trajectory's cached window)
        k = _kernel()
        ref_pos = np.zeros((3, 3))
        for r in (ref_pos, ref_pos.view()):
            r.flags.writeable = r is ref_pos
            k.fly_signals(np.zeros(4), np.zeros(4), np.eye(3), np.zeros(3), r, np.zeros((k.GEOM_ROWS, 3)),
                          self._osc.st.copy())
        self.events: list[SupervisorEvent] = []
        """Every trip and resume so far."""
        self.on_event: Callable[[SupervisorEvent], None] | None = None
        """Called with each trip and resume as it happens (on the tick's thread; must be quick)."""
        self.hold_time = 0.0
        """Time spent in the hold and the return from it [s]."""
        self._last: SupervisorSignals | tuple | None = None
        """`last`, or the tuple of its fields (the tick's path makes no object it may not need)."""
        self.mode = "fly"
        """'fly', 'hold' or 'return' (see the class docstring)."""
        self._move: _Move | None = None
        self._trip_q = np.zeros(4)
        self._gripper = 0.02
        self._resumed = False
        self._t = 0.0
        self._arm_from(0.0)

    @property
    def last(self) -> SupervisorSignals | None:
        """The signals of the last tick watched (None before any)."""
        s = self._last
        if type(s) is tuple:
            s = self._last = SupervisorSignals(*s)
        return s

    @property
    def holding(self) -> bool:
        """True while the supervisor, not the controller, commands the arm."""
        return self.mode != "fly"

    @property
    def trips(self) -> list[SupervisorEvent]:
        """The trips so far."""
        return [e for e in self.events if e.kind == "trip"]

    def _arm_from(self, t: float) -> None:
        self._osc.reset(None)
        self._over = {"ee_error": 0.0, "joint_rate": 0.0, "oscillation": 0.0}
        self._ee_armed = False
        self._armed_at = t

    def _fk_of(self, arm: ArmModel) -> tuple[ArmModel, np.ndarray | None]:
        """(arm, control/supervisor_kernel.py's geometry for it: its joint points, its home point,
        P_Delta^FLU, the hover setpoint, (7, 3)), or (arm, None) for an arm that is not z-y-y-y (the
        Python path); kept for the next tick."""
        c = arm._fast  # type: ignore[attr-defined]
        if c.zyyy and len(c.points_t) == 4:
            self._fk = (arm, np.array([*c.points_t, c.t0_t, P_DELTA_FLU.tolist(), self._hover], float))
        else:
            self._fk = (arm, None)
        return self._fk

    def _tool_arm(self, ref: ReferenceWindow) -> ArmModel:
        if ref.tool is None:
            return self.arm
        if self._arm_tool.tool != tuple(ref.tool):
            self._arm_tool = self.arm.with_tool(ref.tool)
        return self._arm_tool

    # -- the signals -------------------------------------------------------------------------------
    def signals(self, meas: Measurement, ref: ReferenceWindow) -> tuple[SupervisorSignals, np.ndarray]:
        """This tick's signals and the end-effector error vector P_e - P_e^d (world) [m], shape (3,)."""
        s, e = self._signals(meas, ref)
        return s, np.array(e)

    def _signals(self, meas: Measurement, ref: ReferenceWindow) -> tuple[SupervisorSignals, list[float]]:
        """`signals` with the error vector as three floats."""
        s = self._raw(meas, ref)
        return SupervisorSignals(*s), self._osc.last_input()

    def _raw(self, meas: Measurement, ref: ReferenceWindow) -> tuple[float, float, int, float, float, float, float]:
        """This tick's signals as the tuple of `SupervisorSignals`' fields (the tick's path); the
        error vector is the oscillation detector's last input."""
        arm = self.arm if ref.tool is None else self._tool_arm(ref)
        fk = self._fk
        if fk[0] is not arm:
            fk = self._fk_of(arm)
        if fk[1] is not None:     # the z-y-y-y arm: all of the below in control/supervisor_kernel.py's loop
            return _supervisor_kernel.fly_signals(meas.q, meas.qd, meas.uav_rot, meas.uav_pos, ref.pos, fk[1],
                                                  self._osc.st)
        rot = meas.uav_rot
        px, py, pz = meas.uav_pos.tolist()
        x, y, z = arm.point_xyz(meas.q)
        # arm_base_pose's origin + R_Delta^W p with R_Delta^W p = R (S p) (S = diag(1, -1, -1): sign
        # flips are exact, so these are the bits of (R S) p); the sums element by element in the
        # array form's order, P_b + R P_Delta + R S p - P_e^d
        (a0, a1, a2), (b0, b1, b2) = (rot @ P_DELTA_FLU).tolist(), (rot @ np.array((x, -y, -z))).tolist()
        r0, r1, r2 = ref.pos[0].tolist()
        e = [px + a0 + b0 - r0, py + a1 + b1 - r1, pz + a2 + b2 - r2]
        rate, j = -1.0, 0
        for i, v in enumerate(meas.qd.tolist()):     # the largest |rate|, the last joint of equal ones
            if abs(v) >= rate:
                rate, j = abs(v), i
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, float(rot[2, 2])))))
        hx, hy, hz = self._hover
        dx, dy, dz = px - hx, py - hy, pz - hz
        rms, hz = self._osc.update(e)
        # |v| as sqrt(v0^2 + v1^2 + v2^2), summed in order: the bits of sqrt(v @ v)
        return (math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]), rate, j + 1, tilt,
                math.sqrt(dx * dx + dy * dy + dz * dz), rms, hz)

    def _persist(self, key: str, over: bool, limit: float) -> bool:
        """Count how long `over` has held [s]; True once that reaches `limit` [s]."""
        self._over[key] = self._over[key] + self.dt if over else 0.0
        return over and self._over[key] >= limit - 1e-12

    def _verdict(self, s: tuple[float, float, int, float, float, float, float], t: float,
                 tracking: bool = True) -> tuple[str, str] | None:
        """(reason, text) of the first check the signals (`_raw`'s tuple) fail, or None. `tracking`:
        also the checks on the end-effector error (oscillation, error), which mean nothing in a return."""
        ee_error, joint_rate, joint, tilt, distance, osc_rms, osc_hz = s
        c = self.cfg
        if tilt > c.tilt_max:
            return "tilt", f"UAV tilt {tilt:.1f} deg > {c.tilt_max:g} deg"
        if distance > c.geofence_radius:
            return "geofence", f"UAV {distance:.2f} m from the hover point > {c.geofence_radius:g} m (geofence)"
        if self._persist("joint_rate", joint_rate > c.joint_rate_max, c.joint_rate_time):
            return "joint_rate", (f"joint {joint} rate {joint_rate:.2f} rad/s > {c.joint_rate_max:g} rad/s "
                                  f"for {c.joint_rate_time:g} s")
        if not tracking:
            return None
        in_band = c.osc_low_hz <= osc_hz <= c.osc_high_hz
        if self._persist("oscillation", osc_rms > c.osc_rms_max and in_band, c.osc_time):
            return "oscillation", (f"end-effector error oscillates at {osc_hz:.1f} Hz, "
                                   f"{osc_rms * 1000:.1f} mm RMS > {c.osc_rms_max * 1000:g} mm for {c.osc_time:g} s")
        if not self._ee_armed:
            if ee_error <= c.ee_error_max:
                self._ee_armed = True
            elif t - self._armed_at > c.recover_time:
                return "no_recovery", (f"end-effector error {ee_error * 1000:.0f} mm still > "
                                       f"{c.ee_error_max * 1000:g} mm {c.recover_time:g} s after the start or resume")
            return None
        if self._persist("ee_error", ee_error > c.ee_error_max, c.ee_error_time):
            return "ee_error", (f"end-effector error {ee_error * 1000:.0f} mm > {c.ee_error_max * 1000:g} mm "
                                f"for {c.ee_error_time:g} s")
        return None

    # -- the tick ----------------------------------------------------------------------------------
    def reset(self, meas: Measurement, ref: ReferenceWindow) -> None:
        """Start watching from this measurement (a run's first tick)."""
        self.mode = "fly"
        self._move = None
        self._resumed = False
        self._arm_from(float(meas.t))

    def check(self, meas: Measurement, ref: ReferenceWindow, last: ArmCommand | None) -> ArmCommand | None:
        """Watch one tick. Returns None while the controller flies, else the supervisor's command.

        Args:
            meas: this tick's measurement.
            ref: this tick's reference window.
            last: the command sent last tick (its gripper opening is kept by a hold); None at the start.
        """
        if not self.cfg.enabled:
            return None
        t = self._t = float(meas.t)
        if self.mode == "hold":
            self.hold_time += self.dt
            return self._move.command(t)
        s = self._last = self._raw(meas, ref)
        verdict = self._verdict(s, t, tracking=self.mode == "fly")
        if verdict is None:
            if self.mode == "fly":
                return None
            return self._returning(meas, ref, t)
        reason, text = verdict
        self._emit(SupervisorEvent(t, "trip", reason, text, self.last.values()))  # type: ignore[union-attr]
        gripper = ref.gripper if last is None else last.gripper
        q0 = np.clip(np.asarray(meas.q, float), self.arm.q_min, self.arm.q_max)
        self._trip_q = q0
        self._move = _Move.start(t, q0, np.array(self.cfg.hold_pose, float), self.cfg.hold_rate, self.dt, gripper)
        self.mode = "hold"
        self.hold_time += self.dt
        return self._move.command(t)

    def _returning(self, meas: Measurement, ref: ReferenceWindow, t: float) -> ArmCommand | None:
        """A tick of the return; None (and the controller's turn) once it is done."""
        move = self._move
        if move is None:   # the return's first tick: from where the arm is
            q0 = np.clip(np.asarray(meas.q, float), self.arm.q_min, self.arm.q_max)
            self._move = move = _Move.start(t, q0, self._nominal_pose(ref), self.cfg.hold_rate, self.dt,
                                            self._gripper)
        if not move.done(t):
            self.hold_time += self.dt
            return move.command(t)
        self.mode = "fly"
        self._move = None
        self._resumed = True
        self._arm_from(t)
        return None

    def _nominal_pose(self, ref: ReferenceWindow) -> np.ndarray:
        """Joints that put the reference's point on ref.pos[0] with the UAV exactly at its hover
        setpoint [rad], shape (4,); the joints at the trip if that point is out of reach."""
        p = world_to_arm_base(np.asarray(ref.pos[0], float), self.hover_pos, self.hover_rot)
        try:
            return self._tool_arm(ref).ik(p, q_init=self._trip_q)
        except IKError:
            return self._trip_q.copy()

    def resume(self, t: float | None = None) -> None:
        """Leave the hold: from the next tick the arm moves back (rate-limited) to the pose that
        puts the end-effector on the reference at nominal hover, then the controller, reset from
        that tick's measurement, flies again; the end-effector error's check arms once the error
        is within `ee_error_max` (at most `recover_time` later). `t` [s]: the time of the resume
        (default: the last tick's). Nothing happens unless holding."""
        if self.mode != "hold":
            return
        when = self._t if t is None else float(t)
        self._gripper = self._move.gripper
        self._move = None
        self.mode = "return"
        self._emit(SupervisorEvent(when, "resume", "operator", "arm on its way back to the controller",
                                   {} if self.last is None else self.last.values()))
        self._over = {k: 0.0 for k in self._over}

    def _emit(self, event: SupervisorEvent) -> None:
        self.events.append(event)
        if self.on_event is not None:
            self.on_event(event)

    def take_resume(self) -> bool:
        """True once after a return: the controller must be reset before its next step."""
        out, self._resumed = self._resumed, False
        return out

    def report(self) -> dict[str, Any]:
        """The metrics block: enabled, trips and resumes (time, reason, text, values), time
        commanding the arm [s], the mode at the end."""
        return {"enabled": self.cfg.enabled, "trips": [e.as_dict() for e in self.trips],
                "resumes": [e.as_dict() for e in self.events if e.kind == "resume"],
                "hold_s": self.hold_time, "mode": self.mode}
