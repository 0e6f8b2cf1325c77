"""Success and failure of the pick and peg-in-hole task (paper Experiment IV), read from the
physics: the pen's and the hollow cylinder's state and the contacts in MuJoCo.

The scene (assets/lab_peg.xml) names what is read here: the free body and geom `pen` with sites
`pen_tip` and `pen_top`, the body `hole` whose origin is the rim centre, its wall geoms
`hole_wall_*`, the bracket's and the stand's geoms (bodies `bracket` and `hole`), and the custom
numerics `hole_bore_radius`, `hole_depth`, `hole_outer_radius`. Nothing here knows the controller or
the mission sequencer: the monitor watches the world, tick by tick, as a referee would.

Outcome (the first decided one wins, `TaskMonitor.outcome`):
- "success": after the release the pen rests inside the bore (its lower end at least 20 mm below
  the rim, its axis inside the bore at the tip and at the rim) and stays there for 2 s;
- "grasp missed": the fingers closed past the pen's diameter without holding it, or the pen was
  knocked over (tilted beyond 20 deg) before it was held;
- "pen dropped": the pen left the fingers while they were commanded closed, or it was released
  away from the hole, or it reached the floor;
- "pen on the rim": after the release the pen touched the rim (or the outside of the wall) and
  did not go in within 1.5 s;
- "collision": the arm or the airframe touched the bracket, the cylinder or their stands.
(The sequencer's phase time-outs and the runner's aborts are decided on the control and console
sides.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

__all__ = ["TaskGeometry", "TaskMonitor", "FAILURES", "IN_BORE_DEPTH", "REST_TIME"]

FAILURES = ("grasp missed", "pen dropped", "pen on the rim", "collision", "phase time-out", "run aborted")
"""Every failure reason a peg-in-hole trial can record."""

IN_BORE_DEPTH = 0.020
"""The pen's lower end must be at least this far below the rim to count as inside [m]."""

REST_TIME = 2.0
"""Time the released pen must stay inside the bore [s]."""

_FINGER_GEOMS = ("finger_right_pad", "finger_left_pad")
_FINGER_ACTUATORS = ("finger_right", "finger_left")


@dataclass(frozen=True)
class TaskGeometry:
    """Ids and dimensions of the task objects, looked up once from the compiled model."""

    pen_body: int
    pen_geom: int
    pen_qpos: int
    """qpos address of the pen's free joint."""
    pen_dof: int
    tip_site: int
    top_site: int
    ee_site: int
    rim: np.ndarray
    """Rim centre, world frame [m], shape (3,)."""
    bore_radius: float
    """[m]"""
    depth: float
    """Bore depth below the rim [m]."""
    outer_radius: float
    """[m]"""
    pen_radius: float
    """[m]"""
    pen_half_length: float
    """[m]"""
    bracket_top: float
    """Height of the bracket's top plate, world [m]."""
    finger_geoms: tuple[int, int]
    finger_actuators: tuple[int, int]
    finger_qpos: tuple[int, int]
    is_robot: np.ndarray
    """Per geom: part of the arm or the airframe (the `uav` subtree), shape (ngeom,) bool."""
    is_object: np.ndarray
    """Per geom: the bracket, the cylinder wall, the stands, shape (ngeom,) bool."""
    is_wall: np.ndarray
    """Per geom: a wall box of the cylinder, shape (ngeom,) bool."""

    @staticmethod
    def of(m: mujoco.MjModel) -> "TaskGeometry | None":
        """The task geometry of a scene, or None if it has no pen and hole."""
        try:
            pen = m.body("pen")
            hole = m.body("hole")
            bracket = m.body("bracket")
        except KeyError:
            return None
        uav = m.body("uav").id

        def in_subtree(body: int, root: int) -> bool:
            while body > 0:
                if body == root:
                    return True
                body = int(m.body_parentid[body])
            return False

        def numeric(name: str) -> float:
            return float(m.numeric(name).data[0])

        ngeom = m.ngeom
        is_robot = np.array([in_subtree(int(m.geom_bodyid[g]), uav) for g in range(ngeom)])
        is_object = np.array([int(m.geom_bodyid[g]) in (hole.id, bracket.id) for g in range(ngeom)])
        is_wall = np.array([(m.geom(g).name or "").startswith("hole_wall_") for g in range(ngeom)])
        pen_geom = m.geom("pen")
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        jnt = int(pen.jntadr[0])
        return TaskGeometry(
            pen_body=pen.id, pen_geom=pen_geom.id, pen_qpos=int(m.jnt_qposadr[jnt]), pen_dof=int(m.jnt_dofadr[jnt]),
            tip_site=m.site("pen_tip").id, top_site=m.site("pen_top").id, ee_site=m.site("ee").id,
            rim=d.xpos[hole.id].copy(), bore_radius=numeric("hole_bore_radius"), depth=numeric("hole_depth"),
            outer_radius=numeric("hole_outer_radius"), pen_radius=float(pen_geom.size[0]),
            pen_half_length=float(pen_geom.size[1]), bracket_top=float(d.site("bracket_top").xpos[2]),
            finger_geoms=tuple(m.geom(g).id for g in _FINGER_GEOMS),  # type: ignore[arg-type]
            finger_actuators=tuple(m.actuator(a).id for a in _FINGER_ACTUATORS),  # type: ignore[arg-type]
            finger_qpos=tuple(int(m.jnt_qposadr[m.joint(a).id]) for a in _FINGER_ACTUATORS),  # type: ignore[arg-type]
            is_robot=is_robot, is_object=is_object, is_wall=is_wall,
        )


class TaskMonitor:
    """Watches one trial. Call `update()` after every physics step (or control tick).

    Args:
        model, data: the running simulation (read only).
        geometry: the scene's task geometry (looked up when not given).
    """

    HELD_LOSS_S = 0.1
    """The pen counts as out of the fingers after this long without touching both pads [s]."""
    RIM_DECIDE_S = 1.5
    """After the release, a pen not in the bore by then (having touched the rim) is on the rim [s]."""
    TOPPLE_DEG = 20.0
    """An unheld pen tilted beyond this was knocked over [deg]."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, geometry: TaskGeometry | None = None) -> None:
        geo = geometry if geometry is not None else TaskGeometry.of(model)
        if geo is None:
            raise ValueError("the scene has no task objects (bodies 'pen', 'hole', 'bracket')")
        self.m, self.d, self.geo = model, data, geo
        self.outcome: str | None = None
        """'success', a failure reason, or None while undecided."""
        self.detail = ""
        self.t_decided = math.nan
        self.held = False
        self.grasped = False
        """The pen has been held with its lower end lifted off the bracket."""
        self.released = False
        self.t_release = math.nan
        self.grasp_offset = math.nan
        """Distance of the end-effector point from the pen's axis when the pen was lifted [m]."""
        self.insert_lateral_error = math.nan
        """Largest lateral offset of the pen tip from the bore axis during the final descent [m]."""
        self.max_penetration = 0.0
        """Deepest contact penetration between the arm or airframe and the objects [m]."""
        self.pen_penetration = 0.0
        """Deepest contact penetration between the pen and the objects [m]."""
        self.rim_contact = False
        self._t_unheld = 0.0
        self._t_in_bore = math.nan
        self._t = 0.0

    # ------------------------------------------------------------------ state
    @property
    def tip(self) -> np.ndarray:
        """Pen's lower end, world [m] (a view)."""
        return self.d.site_xpos[self.geo.tip_site]

    @property
    def axis(self) -> np.ndarray:
        """Pen's axis (tip to top), unit, world, shape (3,)."""
        return self.d.xmat[self.geo.pen_body].reshape(3, 3)[:, 2]

    def tip_lateral(self) -> float:
        """Horizontal distance of the pen tip from the bore axis [m]."""
        r = self.tip - self.geo.rim
        return math.hypot(float(r[0]), float(r[1]))

    def in_bore(self) -> bool:
        """The pen's lower end at least 20 mm below the rim and its axis inside the bore (at the
        tip and where it crosses the rim plane)."""
        g = self.geo
        tip = self.tip
        below = float(g.rim[2] - tip[2])
        if below < IN_BORE_DEPTH or below > g.depth + 0.005:
            return False
        slack = g.bore_radius - g.pen_radius + 0.0015      # play plus the 20-gon's corners and contact softness
        if self.tip_lateral() > slack:
            return False
        ax = self.axis
        if ax[2] < 0.5:                                     # lying across
            return False
        at_rim = tip + ax * (below / float(ax[2]))
        return math.hypot(float(at_rim[0] - g.rim[0]), float(at_rim[1] - g.rim[1])) < g.bore_radius

    def tilt_deg(self) -> float:
        """Pen's tilt from the vertical [deg]."""
        return math.degrees(math.acos(max(-1.0, min(1.0, float(self.axis[2])))))

    def gripper_command(self) -> float:
        """Commanded finger-to-finger opening [m] (both finger servos' targets)."""
        a, b = self.geo.finger_actuators
        return float(self.d.ctrl[a] + self.d.ctrl[b])

    def gripper_opening(self) -> float:
        """Measured finger-to-finger opening [m]."""
        a, b = self.geo.finger_qpos
        return float(self.d.qpos[a] + self.d.qpos[b])

    def grip_offset(self) -> float:
        """Distance of the finger pads' centre (the midpoint of the two pads) from the pen's axis
        line [m]: 0 for a pen held square in the middle of the pads."""
        f0, f1 = self.geo.finger_geoms
        e = 0.5 * (self.d.geom_xpos[f0] + self.d.geom_xpos[f1]) - self.d.xpos[self.geo.pen_body]
        ax = self.axis
        return float(np.linalg.norm(e - ax * float(e @ ax)))

    # ------------------------------------------------------------------ tick
    def _contacts(self) -> tuple[bool, bool]:
        """(held by both pads, touches a wall); records collisions and penetrations."""
        g, d = self.geo, self.d
        pen = g.pen_geom
        f0, f1 = g.finger_geoms
        touch0 = touch1 = wall = False
        for i in range(d.ncon):
            c = d.contact[i]
            a, b = int(c.geom1), int(c.geom2)
            if a == pen or b == pen:
                other = b if a == pen else a
                if other == f0:
                    touch0 = True
                elif other == f1:
                    touch1 = True
                elif g.is_object[other]:
                    self.pen_penetration = max(self.pen_penetration, -float(c.dist))
                    if g.is_wall[other]:
                        wall = True
                continue
            if (g.is_robot[a] and g.is_object[b]) or (g.is_robot[b] and g.is_object[a]):
                self.max_penetration = max(self.max_penetration, -float(c.dist))
                self._fail("collision", f"{self.m.geom(a).name} touched {self.m.geom(b).name}")
        return touch0 and touch1, wall

    def _fail(self, reason: str, detail: str = "") -> None:
        if self.outcome is None:
            self.outcome = reason
            self.detail = detail
            self.t_decided = self._t

    def update(self, t: float | None = None) -> None:
        """Look at the world after a step; `t` is the sim time [s] (data.time when omitted)."""
        g = self.geo
        prev = self._t
        self._t = float(self.d.time) if t is None else float(t)
        dt = max(0.0, self._t - prev)
        held, wall = self._contacts()
        self.held = held
        if self.outcome is not None:
            return
        tip = self.tip
        rim_z = float(g.rim[2])
        if tip[2] < 0.05:
            if self.released and self.rim_contact:
                self._fail("pen on the rim", "the pen fell off the rim to the floor")
            else:
                self._fail("pen dropped" if self.grasped else "grasp missed", "the pen reached the floor")
            return
        closed_cmd = self.gripper_command() < 2.0 * g.pen_radius
        if not self.grasped:
            if held and tip[2] > g.bracket_top + 0.005:
                self.grasped = True
                self.grasp_offset = self.grip_offset()
            elif not held and self.tilt_deg() > self.TOPPLE_DEG:
                self._fail("grasp missed", f"the pen was knocked over ({self.tilt_deg():.0f} deg)")
            elif closed_cmd and not held and self.gripper_opening() < 2.0 * g.pen_radius - 0.0025:
                self._fail("grasp missed", "the fingers closed without the pen between them")
            return
        if not self.released:
            if not closed_cmd:
                self.released = True
                self.t_release = self._t
            else:
                if held:
                    self._t_unheld = 0.0
                else:
                    self._t_unheld += dt
                    if self._t_unheld > self.HELD_LOSS_S:
                        self._fail("pen dropped", "the pen slipped out of the closed fingers")
                        return
                lat = self.tip_lateral()
                if rim_z - 0.020 <= tip[2] <= rim_z + 0.002 and lat < g.outer_radius + 0.01:
                    self.insert_lateral_error = lat if math.isnan(self.insert_lateral_error) else max(
                        self.insert_lateral_error, lat)
        if wall and tip[2] > rim_z - 0.010:
            self.rim_contact = True
        if not self.released:
            return
        if self.in_bore():
            if math.isnan(self._t_in_bore):
                self._t_in_bore = self._t
            if self._t - self._t_in_bore >= REST_TIME - 1e-9:
                self.outcome = "success"
                self.t_decided = self._t
            return
        self._t_in_bore = math.nan
        if self._t - self.t_release >= self.RIM_DECIDE_S:
            if self.rim_contact:
                self._fail("pen on the rim", f"pen tip {1000 * (tip[2] - rim_z):.0f} mm from the rim height, "
                                             f"{1000 * self.tip_lateral():.1f} mm off the bore axis")
            else:
                self._fail("pen dropped", "released away from the hole")

    @property
    def done(self) -> bool:
        return self.outcome is not None

    def metrics(self) -> dict[str, object]:
        """The physics side of metrics.json's `task` table (lengths in mm)."""
        return {
            "success": self.outcome == "success",
            "failure": None if self.outcome in (None, "success") else self.outcome,
            "failure_detail": self.detail,
            "grasped": self.grasped,
            "released": self.released,
            "grasp_offset_mm": 1000.0 * self.grasp_offset,
            "insert_lateral_error_mm": 1000.0 * self.insert_lateral_error,
            "max_penetration_mm": 1000.0 * self.max_penetration,
            "pen_penetration_mm": 1000.0 * self.pen_penetration,
            "decided_at_s": self.t_decided,
        }
