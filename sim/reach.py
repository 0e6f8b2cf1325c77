"""Collision-based reachability sampling of the arm (paper Section III-B, Fig. 3).

Joint configurations are drawn uniformly within the joint limits read from the model; for each
one MuJoCo computes the kinematics and the contacts with the UAV held fixed, and the
configuration is *feasible* when

- no arm geom (bodies link1..link4, finger_left, finger_right) touches an airframe geom (body
  `uav`: plate, rotor arms, motors, guards, outer frame, struts, legs, battery, mount);
- no two arm geoms touch (the pairs the model excludes on purpose, neighbouring servo horns,
  stay excluded). A self-colliding pose is as unbuildable as one through the airframe;
- the end-effector (site `ee`) is below the propeller guards' underside by `guard_margin`;
- the end-effector is inside the outer frame: |x|, |y| in the UAV body frame at most the
  frame's inner half-width less `frame_margin`.

MuJoCo's parent-child filter leaves out contacts between `uav` and `link1`: the first link is
bolted to the mount and only turns about its own axis, so it overlaps the mount by construction.

End-effector positions are returned in the arm-base frame F_Delta (site `arm_base`: x forward,
y right, z down; see control/frames.py), computed from MuJoCo's site positions, which makes them an
independent check of the POE model in control/arm/kinematics.py.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from amc.assets import ROBOT_XML

__all__ = ["ReachConfig", "ReachSamples", "ReachSampler", "ReachError", "ARM_BODIES", "AIRFRAME_BODY"]

ARM_BODIES = ("link1", "link2", "link3", "link4", "finger_left", "finger_right")
"""Bodies whose geoms make up the arm."""
AIRFRAME_BODY = "uav"
"""The body holding every airframe geom."""
_JOINTS = ("joint1", "joint2", "joint3", "joint4")
_FINGERS = ("finger_left", "finger_right")
_GUARD_PREFIX = "guard_"
_FRAME_X = ("frame_front", "frame_rear")
_FRAME_Y = ("frame_left", "frame_right")


class ReachError(ValueError):
    """Invalid reachability input, or a model without the expected bodies, joints or geoms."""

    def __init__(self, field: str, value: object, allowed: str) -> None:
        self.field = field
        self.value = value
        super().__init__(f"{field} = {value!r} is invalid: {allowed}")


@dataclass(frozen=True)
class ReachConfig:
    """Feasibility margins and the gripper pose used while sampling."""

    guard_margin: float = 0.01
    """Clearance of the end-effector below the guards' underside [m], in [0, 0.1]."""
    frame_margin: float = 0.01
    """Clearance of the end-effector inside the outer frame's inner edge, in x and y [m], in [0, 0.2]."""
    finger_opening: float = 0.02
    """Travel of each finger [m] (0 closed, 0.022 fully open); open fingers are the larger envelope."""

    def __post_init__(self) -> None:
        for name, value, hi in (("guard_margin", self.guard_margin, 0.1),
                                ("frame_margin", self.frame_margin, 0.2),
                                ("finger_opening", self.finger_opening, 0.022)):
            if not (0.0 <= float(value) <= hi):
                raise ReachError(f"reach.{name}", value, f"must be in [0, {hi}] m")


@dataclass(frozen=True)
class ReachSamples:
    """Result of evaluating K joint configurations."""

    q: np.ndarray
    """Joint positions [rad], shape (K, 4)."""
    ee: np.ndarray
    """End-effector positions in F_Delta [m], shape (K, 3)."""
    ee_body: np.ndarray
    """End-effector positions in the UAV body frame (FLU, origin P_b) [m], shape (K, 3)."""
    airframe_contact: np.ndarray
    """An arm geom touches an airframe geom, shape (K,) bool."""
    self_contact: np.ndarray
    """Two arm geoms touch, shape (K,) bool."""
    above_guards: np.ndarray
    """End-effector not below the guards' underside by the margin, shape (K,) bool."""
    outside_frame: np.ndarray
    """End-effector not inside the outer frame by the margin, shape (K,) bool."""

    @property
    def feasible(self) -> np.ndarray:
        """No contact and the end-effector inside its envelope, shape (K,) bool."""
        return ~(self.airframe_contact | self.self_contact | self.above_guards | self.outside_frame)

    def summary(self) -> dict[str, int]:
        """Counts of samples, feasible ones and each rejection reason (reasons may overlap)."""
        return {
            "samples": int(self.q.shape[0]),
            "feasible": int(self.feasible.sum()),
            "airframe_contact": int(self.airframe_contact.sum()),
            "self_contact": int(self.self_contact.sum()),
            "above_guards": int(self.above_guards.sum()),
            "outside_frame": int(self.outside_frame.sum()),
        }


class ReachSampler:
    """Evaluates arm configurations on the robot model with the UAV fixed at its initial pose.

    Args:
        cfg: margins and gripper pose.
        model_path: MJCF of the aerial manipulator (default: the shipped robot, no lab).
    """

    def __init__(self, cfg: ReachConfig = ReachConfig(), model_path: Path | str = ROBOT_XML) -> None:
        self.cfg = cfg
        self.model_path = Path(model_path)
        m = mujoco.MjModel.from_xml_path(str(self.model_path))
        self.model = m
        self.data = mujoco.MjData(m)

        def need(kind: mujoco.mjtObj, name: str) -> int:
            i = mujoco.mj_name2id(m, kind, name)
            if i < 0:
                raise ReachError("model", str(self.model_path), f"has no {kind.name[6:].lower()} named {name!r}")
            return i

        joints = [need(mujoco.mjtObj.mjOBJ_JOINT, j) for j in _JOINTS]
        self._qadr = np.array([m.jnt_qposadr[j] for j in joints])
        self.joint_range = np.array([m.jnt_range[j] for j in joints])
        """Joint limits [rad], shape (4, 2), from the model."""
        fingers = [need(mujoco.mjtObj.mjOBJ_JOINT, f) for f in _FINGERS]
        self.data.qpos[[m.jnt_qposadr[f] for f in fingers]] = cfg.finger_opening
        self._uav = need(mujoco.mjtObj.mjOBJ_BODY, AIRFRAME_BODY)
        arm = {need(mujoco.mjtObj.mjOBJ_BODY, b) for b in ARM_BODIES}
        # geom class: 0 other, 1 airframe, 2 arm
        body = m.geom_bodyid
        self._geom_class = np.where(body == self._uav, 1, np.where(np.isin(body, list(arm)), 2, 0))
        self._ee = need(mujoco.mjtObj.mjOBJ_SITE, "ee")
        self._base = need(mujoco.mjtObj.mjOBJ_SITE, "arm_base")

        guards = [g for g in range(m.ngeom) if (m.geom(g).name or "").startswith(_GUARD_PREFIX)]
        if not guards:
            raise ReachError("model", str(self.model_path), f"has no propeller guard geoms ({_GUARD_PREFIX}*)")
        # cylinders: size = (radius, half-height), pos in the uav body frame
        self.guard_underside = float(min(m.geom_pos[g][2] - m.geom_size[g][1] for g in guards))
        """Lowest point of the propeller guards, z in the UAV body frame [m]."""
        fx = [need(mujoco.mjtObj.mjOBJ_GEOM, g) for g in _FRAME_X]
        fy = [need(mujoco.mjtObj.mjOBJ_GEOM, g) for g in _FRAME_Y]
        self.frame_half = np.array([min(abs(m.geom_pos[g][0]) - m.geom_size[g][0] for g in fx),
                                    min(abs(m.geom_pos[g][1]) - m.geom_size[g][0] for g in fy)])
        """Inner half-widths of the outer frame in x and y of the UAV body frame [m], shape (2,)."""

        mujoco.mj_kinematics(m, self.data)
        d = self.data
        self._base_pos = d.site_xpos[self._base].copy()
        self._base_rot = d.site_xmat[self._base].reshape(3, 3).copy()
        self._uav_pos = d.xpos[self._uav].copy()
        self._uav_rot = d.xmat[self._uav].reshape(3, 3).copy()

    def sample_joints(self, n: int, seed: int) -> np.ndarray:
        """n joint configurations [rad], shape (n, 4), uniform within the model's joint limits."""
        if int(n) != n or n < 1:
            raise ReachError("n", n, "must be a positive integer")
        rng = np.random.default_rng(seed)
        return rng.uniform(self.joint_range[:, 0], self.joint_range[:, 1], size=(int(n), 4))

    def evaluate(self, q: np.ndarray) -> ReachSamples:
        """Kinematics, contacts and envelope checks for joint configurations q [rad], shape (K, 4).

        Configurations outside the joint limits are evaluated as given (no clipping)."""
        q = np.asarray(q, float)
        if q.ndim != 2 or q.shape[1] != 4:
            raise ReachError("q", f"array of shape {q.shape}", "must have shape (K, 4) [rad]")
        if not np.all(np.isfinite(q)):
            raise ReachError("q", "non-finite values", "must be finite [rad]")
        m, d = self.model, self.data
        k_total = q.shape[0]
        ee_world = np.empty((k_total, 3))
        air = np.zeros(k_total, bool)
        selfc = np.zeros(k_total, bool)
        cls = self._geom_class
        qadr, ee = self._qadr, self._ee
        for k in range(k_total):
            d.qpos[qadr] = q[k]
            mujoco.mj_kinematics(m, d)
            mujoco.mj_collision(m, d)
            ee_world[k] = d.site_xpos[ee]
            if d.ncon:
                c = cls[d.contact.geom[: d.ncon]]
                arm_in = c == 2
                air[k] = bool(np.any(arm_in[:, 0] & (c[:, 1] == 1)) or np.any(arm_in[:, 1] & (c[:, 0] == 1)))
                selfc[k] = bool(np.any(arm_in[:, 0] & arm_in[:, 1]))
        ee_delta = (ee_world - self._base_pos) @ self._base_rot
        ee_body = (ee_world - self._uav_pos) @ self._uav_rot
        cfg = self.cfg
        above = ee_body[:, 2] > self.guard_underside - cfg.guard_margin
        outside = np.any(np.abs(ee_body[:, :2]) > self.frame_half - cfg.frame_margin, axis=1)
        return ReachSamples(q=q.copy(), ee=ee_delta, ee_body=ee_body, airframe_contact=air,
                            self_contact=selfc, above_guards=above, outside_frame=outside)

    def sample(self, n: int, seed: int) -> ReachSamples:
        """Evaluate n seeded configurations drawn uniformly within the joint limits."""
        return self.evaluate(self.sample_joints(n, seed))
