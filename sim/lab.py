"""The simulated vehicle in its lab: MuJoCo model and stepping, rotors with thrust noise, the
servo bus, the autopilot, the sensors and the wind.

One `Lab.step` is one control tick of the companion computer (2 ms at 500 Hz): the autopilot's
attitude loop runs once (its position loop every fifth tick), the arm command goes on the servo
bus, and the physics advances `substeps` MJCF timesteps. The arm and the UAV are coupled only
through MuJoCo's multibody dynamics: nothing here adds a term that knows what the arm does.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from amc.assets import LAB_XML
from amc.sim.autopilot import GRAVITY, Autopilot, NominalVehicle
from amc.sim.config import LabConfig, RotorNoiseConfig, SensorConfig
from amc.sim.disturbances import GainSchedule, WindField
from amc.sim.noise import ColouredNoise
from amc.sim.realism import Realism
from amc.sim.sensors import Readings, SensorSuite
from amc.sim.servo import COUNTS_PER_RAD, ServoBus

__all__ = ["Lab", "ModelIndex", "JOINTS", "ROTORS"]

JOINTS = ("joint1", "joint2", "joint3", "joint4")
ROTORS = ("rotor_fr", "rotor_fl", "rotor_rl", "rotor_rr")
SERVOS = ("servo1", "servo2", "servo3", "servo4")
FINGERS = ("finger_right", "finger_left")


@dataclass(frozen=True)
class ModelIndex:
    """Ids and address ranges looked up once from the compiled model."""

    uav: int
    ee_site: int
    arm_base_site: int
    qpos_joints: np.ndarray
    dof_joints: np.ndarray
    qpos_fingers: np.ndarray
    act_rotors: np.ndarray
    act_servos: np.ndarray
    act_fingers: np.ndarray
    gyro_adr: int
    accel_adr: int
    joint_range: np.ndarray
    """Joint limits [rad], shape (4, 2)."""
    qpos_arm: slice
    """qpos slice of the four arm joints (they are contiguous in the MJCF)."""
    dof_arm: slice
    """qvel slice of the four arm joints."""
    rotor_max: float
    """Largest rotor thrust [N]."""

    @staticmethod
    def of(m: mujoco.MjModel) -> "ModelIndex":
        def jid(name: str) -> int:
            return m.joint(name).id

        return ModelIndex(
            uav=m.body("uav").id,
            ee_site=m.site("ee").id,
            arm_base_site=m.site("arm_base").id,
            qpos_joints=np.array([m.jnt_qposadr[jid(j)] for j in JOINTS]),
            dof_joints=np.array([m.jnt_dofadr[jid(j)] for j in JOINTS]),
            qpos_fingers=np.array([m.jnt_qposadr[jid(j)] for j in FINGERS]),
            act_rotors=np.array([m.actuator(a).id for a in ROTORS]),
            act_servos=np.array([m.actuator(a).id for a in SERVOS]),
            act_fingers=np.array([m.actuator(a).id for a in FINGERS]),
            gyro_adr=int(m.sensor_adr[m.sensor("gyro").id]),
            accel_adr=int(m.sensor_adr[m.sensor("accel").id]),
            joint_range=np.array([m.jnt_range[jid(j)] for j in JOINTS]),
            rotor_max=float(m.actuator_ctrlrange[m.actuator(ROTORS[0]).id][1]),
            qpos_arm=_contiguous([m.jnt_qposadr[jid(j)] for j in JOINTS]),
            dof_arm=_contiguous([m.jnt_dofadr[jid(j)] for j in JOINTS]),
        )


def _view(a: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """a[ids] as a view of a (ids must be consecutive: the lab's actuators are)."""
    lo = int(ids[0])
    if list(ids) != list(range(lo, lo + len(ids))):
        raise ValueError(f"actuators must be consecutive in the model, got ids {list(ids)}")
    return a[lo: lo + len(ids)]


def _contiguous(addresses: list[int]) -> slice:
    if list(addresses) != list(range(addresses[0], addresses[0] + len(addresses))):
        raise ValueError(f"arm joints must be contiguous in the model, got addresses {addresses}")
    return slice(int(addresses[0]), int(addresses[0]) + len(addresses))


def nominal_vehicle(m: mujoco.MjModel, idx: ModelIndex, mass_error: float) -> NominalVehicle:
    """What the autopilot's designer knows: the weighed total mass, the bare airframe's inertia
    about its reference point (no arm), the rotor layout and yaw coefficients."""
    b = idx.uav
    mass = float(m.body_subtreemass[b]) * (1.0 + mass_error)
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, m.body_iquat[b])
    rot = rot.reshape(3, 3)
    c = m.body_ipos[b]
    inertia = rot @ np.diag(m.body_inertia[b]) @ rot.T + m.body_mass[b] * (c @ c * np.eye(3) - np.outer(c, c))
    rotor_xy = []
    yaw = []
    for a in ROTORS:
        act = m.actuator(a)
        site = m.site(int(act.trnid[0]))
        rotor_xy.append((float(site.pos[0]), float(site.pos[1])))
        yaw.append(float(act.gear[5]))
    return NominalVehicle(
        mass=mass,
        inertia=(float(inertia[0, 0]), float(inertia[1, 1]), float(inertia[2, 2])),
        rotor_xy=tuple(rotor_xy),
        yaw_coeff=tuple(yaw),
        max_thrust=idx.rotor_max,
    )


class Lab:
    """The simulated world for one run.

    Args:
        cfg: the run's configuration (validated by its constructor).
        model_path: MJCF scene to load (default: the shipped lab).
    """

    def __init__(self, cfg: LabConfig, model_path: Path | str = LAB_XML) -> None:
        self.cfg = cfg
        self.model = mujoco.MjModel.from_xml_path(str(model_path))
        self.data = mujoco.MjData(self.model)
        self.idx = ModelIndex.of(self.model)
        self.dt = 1.0 / cfg.control_rate
        self.model.opt.timestep = self.dt / cfg.substeps
        self.nominal = nominal_vehicle(self.model, self.idx, cfg.nominal_mass_error)
        self.autopilot = Autopilot(self.nominal, cfg.autopilot, attitude_rate=cfg.control_rate)
        act = self.idx.act_servos    # the MJCF's servo gains: the realism profile may put others on the model
        self._servo_gains = (self.model.actuator_gainprm[act, 0].copy(), -self.model.actuator_biasprm[act, 2].copy())
        rot = self.idx.act_rotors    # the MJCF's rotor lag: `rotor_freewheel` replaces it by its own rotor model
        self._rotor_filter = (float(self.model.actuator_dynprm[rot[0], 0]), float(np.mean(np.abs(self.model.actuator_gear[rot, 5]))))
        self.reset()

    # ------------------------------------------------------------------ set-up
    def reset(self, seed: int | None = None) -> None:
        """Put the vehicle at its hover setpoint with the arm at q0 and restart every noise
        source from the seed (the config's, unless given)."""
        cfg = self.cfg
        m, d, idx = self.model, self.data, self.idx
        seed = cfg.seed if seed is None else seed
        root = np.random.SeedSequence(seed)
        rng_sensors, rng_rotors, rng_wind = (np.random.default_rng(s) for s in root.spawn(3))
        mujoco.mj_resetData(m, d)
        d.qpos[0:3] = cfg.hover
        half = 0.5 * cfg.yaw
        d.qpos[3:7] = (math.cos(half), 0.0, 0.0, math.sin(half))
        d.qpos[idx.qpos_joints] = cfg.q0
        d.ctrl[idx.act_servos] = cfg.q0
        hover_each = float(m.body_subtreemass[idx.uav]) * GRAVITY / 4.0
        d.act[:] = 0.0
        d.act[m.actuator_actadr[idx.act_rotors]] = hover_each
        d.ctrl[idx.act_rotors] = hover_each
        d.ctrl[idx.act_fingers] = 0.02
        d.qpos[idx.qpos_fingers] = 0.02
        mujoco.mj_forward(m, d)
        self.t = 0.0
        self.ticks = 0
        self.hover_thrust = hover_each
        self.autopilot.gains = cfg.autopilot
        self.autopilot.reset(cfg.hover, cfg.yaw)
        self.autopilot.set_gain_scale(1.0, 1.0)
        self.sensors = SensorSuite(cfg.sensors, rng_sensors, self.dt)
        rn = cfg.rotor_noise
        self.rotor_noise = ColouredNoise(rng_rotors, 4, rn.relative_std * hover_each if rn.enabled else 0.0,
                                         rn.corner_hz, self.dt)
        # the realism profile draws from a fifth child of the seed: the ideal lab's streams stay as they were
        self.realism: Realism | None = None
        if cfg.realism.active():
            act = idx.act_servos
            lag, yaw = self._rotor_filter
            self.realism = Realism(cfg.realism, root.spawn(1)[0], self.dt, hover_each, *self._servo_gains,
                                   rotor_lag=lag, rotor_yaw=yaw)
            m.actuator_gainprm[act, 0] = self.realism.kp
            m.actuator_biasprm[act, 1] = -self.realism.kp
            m.actuator_biasprm[act, 2] = -self.realism.kv
            if self.realism.rotors is not None:
                # the rotor model gives the thrust of each tick: MuJoCo's filter passes it through at once
                m.actuator_dynprm[idx.act_rotors, 0] = 1e-9
                m.actuator_actearly[idx.act_rotors] = True
        fans = self.realism.fan_rng if self.realism is not None else None
        self.wind = WindField(cfg.wind, rng_wind, self.dt, None if fans is None else (cfg.realism, fans))
        self.schedule = GainSchedule(cfg.gain_schedule)
        self.gain_phase = -1
        self.servos = ServoBus(cfg.servo if self.realism is None else self.realism.servo_config(cfg.servo),
                               np.array(cfg.q0, float), self.dt)
        self.rotor_thrust_cmd = np.full(4, hover_each)
        self.diverged: str | None = None
        self._bind_views()
        self._set_kernel_constants()
        self.readings = self._measure()

    def _set_kernel_constants(self) -> None:
        """The ideal lab's compiled tick (sim/lab_kernel.py): MjData addresses and the constants of
        its parts, as they are after `reset`."""
        K, idx = _lab_kernel(), self.idx
        lay = np.zeros(K.LAY, np.int64)
        lay[K.ROT], lay[K.SRV], lay[K.FIN] = idx.act_rotors[0], idx.act_servos[0], idx.act_fingers[0]
        _view(self.data.ctrl, idx.act_rotors), _view(self.data.ctrl, idx.act_servos)       # consecutive ids
        _view(self.data.ctrl, idx.act_fingers), _view(self.data.qpos, idx.qpos_fingers)
        lay[K.QARM], lay[K.DARM], lay[K.QFIN] = idx.qpos_arm.start, idx.dof_arm.start, idx.qpos_fingers[0]
        lay[K.UAV], lay[K.GYRO], lay[K.ACCEL], lay[K.NQ] = idx.uav, idx.gyro_adr, idx.accel_adr, len(JOINTS)
        w = mujoco.mjtWarning
        lay[K.BADQPOS], lay[K.BADQVEL], lay[K.BADQACC] = w.mjWARN_BADQPOS, w.mjWARN_BADQVEL, w.mjWARN_BADQACC
        par = np.zeros(K.PAR)
        par[K.ROTOR_MAX], par[K.NOISE_A] = idx.rotor_max, self.rotor_noise.a
        par[K.MAX_STEP], par[K.KI_DT] = self.servos.max_step, self.servos.ki_dt
        par[K.COUNTS], par[K.RAD_PER_COUNT] = COUNTS_PER_RAD, 1.0 / COUNTS_PER_RAD     # sim/servo.py's
        par[K.K_XY], par[K.K_Z] = self.wind.k_xy, self.wind.k_z
        self._lay, self._par = lay, par
        self._out_len = 13 + 2 * len(JOINTS)

    def _bind_views(self) -> None:
        """Views into this lab's MjData that the tick reads (re-made for a clone's own MjData)."""
        d, idx = self.data, self.idx
        # MuJoCo resets the state itself when it goes bad and only raises a warning: watch them
        self._bad = [d.warning[w] for w in (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
                                             mujoco.mjtWarning.mjWARN_BADQACC)]
        self._gyro = d.sensordata[idx.gyro_adr: idx.gyro_adr + 3]
        self._accel = d.sensordata[idx.accel_adr: idx.accel_adr + 3]
        self._fingers = d.qpos[idx.qpos_fingers[0]: idx.qpos_fingers[0] + 2]
        self._q = d.qpos[idx.qpos_arm]
        self._qd = d.qvel[idx.dof_arm]
        self._uav_pos = d.xpos[idx.uav]
        self._uav_quat = d.xquat[idx.uav]
        self._uav_vel = d.qvel[0:3]
        self._ee_pos = d.site_xpos[idx.ee_site]
        self._ctrl_rotors = _view(d.ctrl, idx.act_rotors)
        self._ctrl_servos = _view(d.ctrl, idx.act_servos)
        self._ctrl_fingers = _view(d.ctrl, idx.act_fingers)
        self._drag_applied = d.xfrc_applied[idx.uav, 0:3]
        self._qpos = d.qpos         # MjData's fields make a new view on every access: the tick keeps one each
        self._qvel = d.qvel
        self._ctrl = d.ctrl
        self._xpos = d.xpos
        self._xquat = d.xquat
        self._sensordata = d.sensordata
        self._warnings = d.warning.number   # MjData.warning's counts, a strided view (int32)

    _STATIC = frozenset({"model", "idx", "cfg", "nominal", "dt"})
    """Attributes that never change after construction: a clone shares them."""
    _VIEWS = frozenset({"data", "_bad", "_gyro", "_accel", "_fingers", "_q", "_qd", "_uav_pos", "_uav_quat",
                        "_uav_vel", "_ee_pos", "_ctrl_rotors", "_ctrl_servos", "_ctrl_fingers", "_drag_applied",
                        "_qpos", "_qvel", "_ctrl", "_xpos", "_xquat", "_sensordata", "_warnings"})
    """MjData and the views into it: copied with mj_copyData and re-bound."""

    def clone(self) -> "Lab":
        """An independent copy of the whole lab state (MuJoCo data, autopilot, servo bus, sensors and
        every noise generator, so that the copy draws the same noise this lab will), sharing only
        the immutable MjModel."""
        twin: Lab = copy.deepcopy(self, {id(self.model): self.model})
        twin._bind_views()
        return twin

    def copy_state_from(self, other: "Lab") -> None:
        """Bring this lab (a clone of `other`) to `other`'s current state: MuJoCo's by mj_copyData,
        the rest, noise generators included, by deep copy. Cheaper than a new clone per call."""
        mujoco.mj_copyData(self.data, other.model, other.data)
        memo = {id(other.model): other.model}
        for k, v in other.__dict__.items():
            if k not in self._STATIC and k not in self._VIEWS:
                setattr(self, k, copy.deepcopy(v, memo))
        self._bind_views()

    # ------------------------------------------------------------------ truth
    @property
    def uav_pos(self) -> np.ndarray:
        """True position of the UAV reference point in the world frame [m], shape (3,) (a view)."""
        return self._uav_pos

    @property
    def uav_quat(self) -> np.ndarray:
        """True world-from-body quaternion (w, x, y, z), shape (4,) (a view)."""
        return self._uav_quat

    @property
    def uav_vel(self) -> np.ndarray:
        """True linear velocity of the UAV reference point, world frame [m/s], shape (3,) (a view)."""
        return self._uav_vel

    @property
    def ee_pos(self) -> np.ndarray:
        """True end-effector position in the world frame [m], shape (3,) (a view)."""
        return self._ee_pos

    def tool_point(self, offset: "tuple[float, float, float] | np.ndarray") -> np.ndarray:
        """True world position [m], shape (3,), of the point `offset` [m] from the end-effector in the
        tool frame (the end-effector site's frame: x along the tool axis), e.g. a held pen's tip."""
        i = self.idx.ee_site
        return self.data.site_xpos[i] + self.data.site_xmat[i].reshape(3, 3) @ np.asarray(offset, float)

    @property
    def drag_force(self) -> np.ndarray:
        """The airframe drag applied over the last tick, world frame [N], shape (3,) (a new array)."""
        return self._drag_applied.copy()

    @property
    def q(self) -> np.ndarray:
        """True joint positions [rad], shape (4,) (a view)."""
        return self._q

    @property
    def qd(self) -> np.ndarray:
        """True joint velocities [rad/s], shape (4,) (a view)."""
        return self._qd

    @property
    def servo_target(self) -> np.ndarray:
        """Joint positions the servos are currently driving to [rad], shape (4,)."""
        return self.servos.target

    @property
    def gripper_opening(self) -> float:
        """Finger-to-finger opening [m]."""
        return self._gripper_fast()

    def _gripper_fast(self) -> float:
        a, b = self._fingers.tolist()
        return a + b

    # ------------------------------------------------------------------ stepping
    def set_rotor_noise(self, cfg: RotorNoiseConfig) -> None:
        """Change the rotor thrust noise in flight (its level; the corner stays the run's)."""
        self.rotor_noise.set_std(cfg.relative_std * self.hover_thrust if cfg.enabled else 0.0)

    def set_sensors(self, cfg: SensorConfig) -> None:
        """Change the sensors' configuration in flight, keeping the attitude filter's state."""
        self.sensors = self.sensors.with_config(cfg)

    def set_gain_scale(self, translational: float, rotational: float) -> None:
        """Retune the autopilot in flight (scales of the nominal gains)."""
        self.autopilot.set_gain_scale(translational, rotational)

    def _measure(self) -> Readings:
        rl = self.realism
        if rl is None:
            return self.sensors.sample(self.t, self._uav_pos, self._uav_quat, self._gyro, self._accel, self._q,
                                       self._qd, self._gripper_fast())
        q = rl.encoders(self._q, self.data.actuator_force[self.idx.act_servos])
        gyro, accel, q = rl.vibrate(self._gyro, self._accel, q)
        r = self.sensors.sample(self.t, self._uav_pos, self._uav_quat, gyro, accel, q, self._qd, self._gripper_fast())
        return rl.observe(r)

    def step(self, q_cmd: np.ndarray, gripper_cmd: float = 0.02) -> Readings:
        """Advance one control tick.

        Args:
            q_cmd: joint position command sent on the servo bus [rad], shape (4,).
            gripper_cmd: gripper opening command, finger to finger [m] (0 closes fully).
        Returns:
            The sensor readings at the end of the tick.
        """
        # scheduled retunes (paper Experiment III)
        if self.schedule.phases:
            ts, rs, k = self.schedule.at(self.t)
            if k != self.gain_phase:
                self.gain_phase = k
                self.autopilot.set_gain_scale(ts, rs)
        r = self.readings
        rl = self.realism
        if rl is None:
            return self._step_ideal(r, q_cmd, gripper_cmd)
        d, idx = self.data, self.idx
        roll, pitch, rates = rl.autopilot_view(r.roll, r.pitch, tuple(r.gyro.tolist()))
        thrust = self.autopilot.tick(r.mocap_pos, roll, pitch, r.mocap_yaw, rates)
        cmd = self.rotor_thrust_cmd
        cmd[:] = thrust
        # noisy thrust, clamped to [0, rotor_max], straight into MjData.ctrl
        if rl.thrust is None:
            # element by element on the 4 rotors, one compiled loop: the bits of
            # np.minimum(np.maximum(cmd + noise, 0), rotor_max) (a NaN passes through; np.maximum gives +0 for -0)
            self.rotor_noise.add_clamped(thrust, idx.rotor_max, self._ctrl_rotors)
        else:
            noisy = np.add(cmd, self.rotor_noise.step(), out=self._ctrl_rotors)
            noisy += rl.rotor_noise()
            np.minimum(np.maximum(noisy, 0.0, out=noisy), idx.rotor_max, out=noisy)
        if rl.rotors is not None:
            rl.rotors.step(self._ctrl_rotors)       # the thrust the rotors give over this tick (in place)
        if rl.gearing is None:
            self.servos.step(q_cmd, self._q, out=self._ctrl_servos)
        else:
            self.servos.step(rl.gearing.command(q_cmd), self._q, out=self._ctrl_servos)
            rl.gearing.actuate(self._ctrl_servos, self._q, self._qd)
        rl.after_rotors(self._ctrl_rotors)
        half = 0.5 * min(max(float(gripper_cmd), 0.0), 0.05)
        self._ctrl_fingers[:] = half
        # aerodynamic drag of the airframe from the local wind
        self._drag_applied[:] = self.wind.drag(self._uav_pos, self._uav_vel)
        mujoco.mj_step(self.model, d, self.cfg.substeps)
        self.ticks += 1
        self.t = self.ticks * self.dt
        self._check()
        self.readings = self._measure()
        return self.readings

    def _step_ideal(self, r: Readings, q_cmd: np.ndarray, gripper_cmd: float) -> Readings:
        """`step` of the ideal lab (no realism profile): one compiled loop before the physics and
        one after (sim/lab_kernel.py), on the state of the autopilot, the rotor noise, the servo bus
        and the sensors, with the bits of their own methods (`Autopilot.tick`,
        `ColouredNoise.add_clamped`, `ServoBus.step`, `WindField.drag`, `_check`,
        `SensorSuite.sample`; tests/sim/test_kernels.py flies both)."""
        K = _LK
        ap, noise, bus, s = self.autopilot, self.rotor_noise, self.servos, self.sensors
        k = ap.count
        ap.count = k + 1
        row = noise.next_row()              # first: it may draw a new block
        if type(q_cmd) is not np.ndarray or q_cmd.dtype != np.float64:      # as ServoBus.step
            q_cmd = np.array([float(v) for v in q_cmd])
        else:
            f = q_cmd.flags
            if not (f.c_contiguous and f.writeable):    # the one array type the loop was warmed for: a
                q_cmd = np.array(q_cmd)                  # strided or read-only one would compile in flight
        bus.slot = K.actuate(ap.state, ap.params, k % ap.position_divider == 0, r.mocap_pos, r.roll, r.pitch,
                             r.mocap_yaw, r.gyro, self.rotor_thrust_cmd, noise.value, noise.scaled, row, q_cmd,
                             bus.state, bus.slot, float(gripper_cmd), self.wind.wind_now(self._uav_pos), self._ctrl,
                             self._qpos, self._qvel, self._drag_applied, self._par, self._lay)
        mujoco.mj_step(self.model, self.data, self.cfg.substeps)
        self.ticks += 1
        t = self.t = self.ticks * self.dt
        row = s.next_row()
        out = np.empty(self._out_len)       # the readings' arrays: new every tick (the control side keeps them)
        roll, pitch, yaw, grip, suspect = K.sense(self._qpos, self._qvel, self._xpos, self._xquat, self._sensordata,
                                                  self._warnings, s.block, row, s.params, s.roll, s.pitch, s.mode(),
                                                  out, self._lay)
        s.roll, s.pitch = roll, pitch
        s.initialised = True
        if suspect:
            self._check()
        r = self.readings = Readings(t, out[0:3], out[3:7], yaw, roll, pitch, out[7:10], out[10:13], out[13:17],
                                     out[17:21], grip)         # the four joints' q and qd (JOINTS)
        return r

    def _check(self) -> None:
        z = self._qpos.item(2)
        v = self._qvel
        if not math.isfinite(z) or not math.isfinite(v.item(0) + v.item(3) + v.item(6)):
            self.diverged = "simulation diverged: non-finite state"
        elif self._bad[0].number or self._bad[1].number or self._bad[2].number:
            self.diverged = "simulation diverged: MuJoCo found a non-finite or huge state and reset it"
        elif z < 0.3:
            self.diverged = f"vehicle below the floor clearance: UAV height {z:.3f} m < 0.3 m"
        else:
            _, x, y, _ = self._uav_quat.tolist()
            cos_tilt = 1.0 - 2.0 * (x * x + y * y)
            if cos_tilt < 0.2:
                self.diverged = f"vehicle tilted {math.degrees(math.acos(max(-1.0, cos_tilt))):.0f} deg (crash)"


_LK: Any = None
"""sim/lab_kernel.py once `_lab_kernel` has imported it: it loads numba, so the first lab does, not
`amc`'s import."""


def _lab_kernel() -> Any:
    """Import the ideal lab's compiled tick and load it (from numba's cache after the first
    install), warmed on arrays of the flight's dtypes and layouts."""
    global _LK
    if _LK is None:
        from amc.sim import autopilot_kernel as A
        from amc.sim import lab_kernel as k

        lay = np.array([0, 4, 8, 0, 4, 0, 1, 0, 3, 4, 3, 4, 5], np.int64)
        par = np.array([10.0, 0.5, 0.1, 0.1, COUNTS_PER_RAD, 1.0 / COUNTS_PER_RAD, 0.1, 0.1])
        z3, ctrl, qpos = np.zeros(3), np.zeros(10), np.zeros(8)
        k.actuate(np.zeros(A.STATE), np.ones(A.PARAMS), True, z3, 0.0, 0.0, 0.0, z3, np.zeros(4), np.zeros(4),
                  np.zeros((1, 4)), 0, np.zeros(4), np.zeros((3, 4)), 0, 0.02, z3, ctrl, qpos, np.zeros(10),
                  np.zeros(6)[0:3], par, lay)
        xquat = np.zeros((2, 4))
        xquat[:, 0] = 1.0
        k.sense(qpos, np.zeros(10), np.zeros((2, 3)), xquat, np.array([0.0, 0.0, 0.0, 0.0, 0.0, 9.81]),
                np.zeros((8, 2), np.int32)[:, 1], np.zeros((1, 12)), 0, np.zeros(7), 0.0, 0.0, 2, np.empty(21), lay)
        _LK = k
    return _LK
