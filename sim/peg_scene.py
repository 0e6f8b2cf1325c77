"""Placing the peg-in-hole task objects (paper Experiment IV) where a mission says they are.

The scene (assets/lab_peg.xml) names the three task bodies, and everything here is read from the
compiled model by those names:

- `bracket`, welded to the world: its site `bracket_top` is the top face of its plate, where the
  pen stands; its geom `bracket_post` is the post it stands on;
- `pen`, on the free joint `pen_free`: its sites `pen_tip` (lower end) and `pen_top`;
- `hole`, welded to the world: its site `hole_rim` is the centre of the cylinder's rim; its geom
  `hole_post` is the post of its stand.

`place_task_objects(model, data, pick, hole, tip_below_grasp)` moves them, in the world frame:
the bracket (`model.body_pos`) so that its top is `tip_below_grasp` below the grasp point `pick`;
the pen upright on it (the free joint's `data.qpos`, and `model.qpos0` too, so that
`mj_resetData` and with it `Lab.reset` keep it there); the hollow cylinder (`model.body_pos`) so
that its rim centre is at `hole`; each post is stretched or shortened so that it still stands on
the floor (geom `floor`, z = 0 if there is none). Then `mj_forward`.

Before anything is changed the positions are checked, and a `SimConfigError` names the field, the
value and what is allowed: each stand's plate must stay at least `MIN_POST` above the floor, the
two stands' footprints must be `CLEARANCE` apart, and no object may come within `CLEARANCE` of the
vehicle (any body that is neither welded to the world nor the pen) as it stands in `data` (at the
start of a run: its start pose). A failed check leaves the model and the data as they were.

A position equal to the current one (within 1e-9 m) is not rewritten: placing the objects where
the MJCF already has them changes no bit of the simulation.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from amc.sim.config import SimConfigError, check_range, check_vec

__all__ = ["PegObjects", "CLEARANCE", "MIN_POST", "place_task_objects", "has_task_objects"]

CLEARANCE = 0.005
"""Smallest gap between the two stands' footprints, and between any task object and the
vehicle [m]."""

MIN_POST = 0.02
"""Smallest height of a stand's lowest plate above the floor [m] (the post must exist)."""

_SAME = 1e-9
"""Positions closer than this are the same (not rewritten) [m]."""


def _box_corners(model: mujoco.MjModel, g: int) -> np.ndarray:
    """Corners of geom g's bounding box in its body's frame [m], shape (8, 3)."""
    c, h = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    local = c + signs * h
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, model.geom_quat[g])
    return local @ rot.reshape(3, 3).T + model.geom_pos[g]


def _body_rot(model: mujoco.MjModel, b: int) -> np.ndarray:
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, model.body_quat[b])
    return rot.reshape(3, 3)


@dataclass(frozen=True)
class PegObjects:
    """Ids and dimensions of the task objects, looked up by name from the compiled model.
    Local offsets are in the owning body's frame [m]."""

    bracket: int
    pen: int
    hole: int
    pen_qpos: int
    """qpos address of the pen's free joint (7 values: position, quaternion w x y z)."""
    pen_dof: int
    """qvel address of the pen's free joint (6 values)."""
    bracket_top: np.ndarray
    """The `bracket_top` site in the bracket's frame, shape (3,)."""
    pen_tip: np.ndarray
    """The `pen_tip` site (lower end) in the pen's frame, shape (3,)."""
    pen_length: float
    """Distance from `pen_tip` to `pen_top` [m]."""
    hole_rim: np.ndarray
    """The `hole_rim` site in the hole body's frame, shape (3,)."""
    posts: tuple[tuple[int, int], ...]
    """(body, geom) of each stand's post (`bracket_post`, `hole_post`; those the scene has)."""
    post_top: tuple[float, ...]
    """Each post's top in its body's frame (z) [m]; it stays, the bottom follows the floor."""
    lowest: dict[int, float]
    """Per stand body: the lowest point of its geoms other than the post, body frame (z) [m]."""
    footprint: dict[int, tuple[np.ndarray, np.ndarray]]
    """Per body (bracket, pen, hole): (lo, hi) of its geoms' boxes in x, y, body frame [m]."""
    floor_z: float
    """Height of the floor [m]."""
    object_geoms: dict[int, np.ndarray]
    """Per body (bracket, pen, hole): its geom ids."""
    robot_geoms: np.ndarray
    """Every geom of a body that is neither welded to the world nor the pen (the vehicle)."""

    @staticmethod
    def of(model: mujoco.MjModel) -> "PegObjects | None":
        """The task objects of a scene, or None if it has none (bodies bracket, pen, hole)."""
        try:
            bracket, pen, hole = (model.body(n).id for n in ("bracket", "pen", "hole"))
        except KeyError:
            return None
        for b, name in ((bracket, "bracket"), (hole, "hole")):
            if int(model.body_weldid[b]) != 0:
                raise ValueError(f"body {name!r} must be welded to the world (a static stand)")
            if abs(_body_rot(model, b)[2, 2] - 1.0) > 1e-9:
                raise ValueError(f"body {name!r} must be upright (its z axis vertical) for its post to reach the floor")
        jnt = int(model.body_jntadr[pen])
        if jnt < 0 or int(model.jnt_type[jnt]) != mujoco.mjtJoint.mjJNT_FREE:
            raise ValueError("body 'pen' must have a free joint")

        def geoms(b: int) -> np.ndarray:
            return np.nonzero(model.geom_bodyid == b)[0]

        posts, post_top = [], []
        for b, name in ((bracket, "bracket_post"), (hole, "hole_post")):
            try:
                g = model.geom(name).id
            except KeyError:
                continue
            if int(model.geom_bodyid[g]) != b or int(model.geom_type[g]) != mujoco.mjtGeom.mjGEOM_BOX \
                    or np.any(np.abs(model.geom_quat[g] - (1.0, 0.0, 0.0, 0.0)) > 1e-9):
                raise ValueError(f"geom {name!r} must be an unrotated box of its stand")
            posts.append((b, g))
            post_top.append(float(model.geom_pos[g, 2] + model.geom_size[g, 2]))
        post_geoms = {g for _, g in posts}
        lowest, footprint, object_geoms = {}, {}, {}
        for b in (bracket, pen, hole):
            ids = geoms(b)
            object_geoms[b] = ids
            corners = [_box_corners(model, int(g)) for g in ids]
            if b != pen:
                rot = _body_rot(model, b)
                corners = [c @ rot.T for c in corners]
                rest = [c for g, c in zip(ids, corners) if int(g) not in post_geoms]
                lowest[b] = float(min(c[:, 2].min() for c in rest)) if rest else 0.0
            allc = np.vstack(corners) if corners else np.zeros((1, 3))
            footprint[b] = (allc[:, :2].min(axis=0), allc[:, :2].max(axis=0))
        try:
            floor_z = float(model.geom_pos[model.geom("floor").id, 2])
        except KeyError:
            floor_z = 0.0
        moving = model.body_weldid[model.geom_bodyid] != 0
        robot = np.nonzero(moving & (model.geom_bodyid != pen))[0]
        tip, top = model.site("pen_tip"), model.site("pen_top")
        return PegObjects(
            bracket=bracket, pen=pen, hole=hole, pen_qpos=int(model.jnt_qposadr[jnt]),
            pen_dof=int(model.jnt_dofadr[jnt]), bracket_top=model.site("bracket_top").pos.copy(),
            pen_tip=tip.pos.copy(), pen_length=float(np.linalg.norm(top.pos - tip.pos)),
            hole_rim=model.site("hole_rim").pos.copy(), posts=tuple(posts), post_top=tuple(post_top),
            lowest=lowest, footprint=footprint, floor_z=floor_z, object_geoms=object_geoms, robot_geoms=robot,
        )


def has_task_objects(model: mujoco.MjModel) -> bool:
    """True if the scene has the peg-in-hole task objects (bodies bracket, pen, hole)."""
    return PegObjects.of(model) is not None


def _stand_pos(model: mujoco.MjModel, body: int, site_local: np.ndarray, site_world: np.ndarray) -> np.ndarray:
    """Position of a static body that puts its site (local offset `site_local`) at `site_world` [m]."""
    return site_world - _body_rot(model, body) @ site_local


def place_task_objects(model: mujoco.MjModel, data: mujoco.MjData, pick: tuple[float, float, float],
                       hole: tuple[float, float, float], tip_below_grasp: float,
                       field_prefix: str = "reference.") -> PegObjects:
    """Move the task objects: the pen's grasp point to `pick`, the rim centre to `hole`.

    Args:
        model, data: the simulation (data forwarded, as after `Lab.reset` or a step); both are
            changed in place (`model.body_pos`, the posts' sizes, `model.qpos0` and `data.qpos`
            of the pen), then `mj_forward`.
        pick: grasp point on the pen's axis, world frame [m], shape (3,); the pen's lower end is
            `tip_below_grasp` below it, standing on the bracket's top.
        hole: centre of the hollow cylinder's rim, world frame [m], shape (3,).
        tip_below_grasp: length of pen below the grasp point [m], in (0, pen length].
        field_prefix: prefix of the field names in error messages (the mission's table).
    Returns:
        The objects' ids and dimensions.
    Raises:
        SimConfigError: a position out of its allowed range; nothing is changed then.
        ValueError: the scene has no task objects.
    """
    obj = PegObjects.of(model)
    if obj is None:
        raise ValueError("the scene has no peg-in-hole task objects (bodies 'bracket', 'pen', 'hole')")
    f_pick, f_hole, f_tip = f"{field_prefix}pick", f"{field_prefix}hole", f"{field_prefix}tip_below_grasp"
    check_vec(f_pick, tuple(pick) if isinstance(pick, np.ndarray) else pick, 3, -20.0, 20.0)
    check_vec(f_hole, tuple(hole) if isinstance(hole, np.ndarray) else hole, 3, -20.0, 20.0)
    check_range(f_tip, tip_below_grasp, 0.0, obj.pen_length)
    if tip_below_grasp <= 0.0:
        raise SimConfigError(f_tip, tip_below_grasp,
                             f"must be in (0, {obj.pen_length:g}] m: the grasp point must be on the pen")
    pick_w = np.asarray(pick, float)
    hole_w = np.asarray(hole, float)
    tip_w = pick_w - np.array([0.0, 0.0, float(tip_below_grasp)])
    bracket_pos = _stand_pos(model, obj.bracket, obj.bracket_top, tip_w)
    hole_pos = _stand_pos(model, obj.hole, obj.hole_rim, hole_w)
    pen_pos = tip_w - obj.pen_tip                      # upright: the body frame is the world's
    _check_floor(obj, bracket_pos, hole_pos, pick_w, hole_w, float(tip_below_grasp), f_pick, f_hole)
    _check_apart(obj, bracket_pos, pen_pos, hole_pos, pick_w, hole_w, f_hole)

    # apply, remembering what was there
    saved = (model.body_pos.copy(), model.geom_pos.copy(), model.geom_size.copy(), model.geom_rbound.copy(),
             model.geom_aabb.copy(), model.qpos0.copy(), data.qpos.copy(), data.qvel.copy())
    changed = False
    a = obj.pen_qpos
    pen_q = np.concatenate([pen_pos, (1.0, 0.0, 0.0, 0.0)])
    if np.max(np.abs(model.body_pos[obj.bracket] - bracket_pos)) > _SAME \
            or np.max(np.abs(model.qpos0[a: a + 7] - pen_q)) > _SAME:
        model.body_pos[obj.bracket] = bracket_pos
        model.qpos0[a: a + 7] = pen_q
        data.qpos[a: a + 7] = pen_q
        data.qvel[obj.pen_dof: obj.pen_dof + 6] = 0.0
        changed = True
    if np.max(np.abs(model.body_pos[obj.hole] - hole_pos)) > _SAME:
        model.body_pos[obj.hole] = hole_pos
        changed = True
    for (b, g), top in zip(obj.posts, obj.post_top):
        bottom = obj.floor_z - float(model.body_pos[b, 2])           # the floor in the body's frame
        half = 0.5 * (top - bottom)
        if abs(model.geom_size[g, 2] - half) > _SAME:
            model.geom_size[g, 2] = half
            model.geom_pos[g, 2] = 0.5 * (top + bottom)
            model.geom_aabb[g, 3:] = model.geom_size[g]
            model.geom_rbound[g] = float(np.linalg.norm(model.geom_size[g]))
            changed = True
    if changed:
        mujoco.mj_forward(model, data)
    try:
        _check_robot(model, data, obj, pick_w, hole_w, f_pick, f_hole)
    except SimConfigError:
        (model.body_pos[:], model.geom_pos[:], model.geom_size[:], model.geom_rbound[:], model.geom_aabb[:],
         model.qpos0[:], data.qpos[:], data.qvel[:]) = saved
        if changed:
            mujoco.mj_forward(model, data)
        raise
    return obj


def _check_floor(obj: PegObjects, bracket_pos: np.ndarray, hole_pos: np.ndarray, pick: np.ndarray,
                 hole: np.ndarray, tip_below_grasp: float, f_pick: str, f_hole: str) -> None:
    """Each stand's lowest plate at least MIN_POST above the floor."""
    for body, pos, ref, name, what in ((obj.bracket, bracket_pos, pick, f_pick, "the bracket's plate"),
                                       (obj.hole, hole_pos, hole, f_hole, "the cylinder's stand")):
        low = float(pos[2]) + obj.lowest[body]
        if low < obj.floor_z + MIN_POST - 1e-12:
            z_min = float(ref[2]) + (obj.floor_z + MIN_POST - low)
            extra = f", with the pen {tip_below_grasp:g} m below the grasp point" if body == obj.bracket else ""
            raise SimConfigError(name, [round(float(v), 4) for v in ref],
                                 f"z must be at least {z_min:.3f} m: {what} must stay {MIN_POST:g} m above the "
                                 f"floor (z = {obj.floor_z:g} m){extra}")


def _check_apart(obj: PegObjects, bracket_pos: np.ndarray, pen_pos: np.ndarray, hole_pos: np.ndarray,
                 pick: np.ndarray, hole: np.ndarray, f_hole: str) -> None:
    """The footprints of the bracket with its pen and of the cylinder's stand CLEARANCE apart
    (both stand on the floor, so footprints that overlap are objects that overlap)."""
    los, his = [], []
    for b, p in ((obj.bracket, bracket_pos), (obj.pen, pen_pos)):
        lo, hi = obj.footprint[b]
        los.append(lo + p[:2])
        his.append(hi + p[:2])
    a_lo, a_hi = np.min(los, axis=0), np.max(his, axis=0)
    b_lo, b_hi = obj.footprint[obj.hole][0] + hole_pos[:2], obj.footprint[obj.hole][1] + hole_pos[:2]
    gap = float(np.max(np.maximum(b_lo - a_hi, a_lo - b_hi)))
    if gap < CLEARANCE:
        # centre distances (pick to hole) that clear, per axis
        need = [float(max(a_hi[k] - pick[k], pick[k] - a_lo[k]) + max(b_hi[k] - hole[k], hole[k] - b_lo[k]))
                + CLEARANCE for k in range(2)]
        how = "overlap" if gap < 0 else f"be {1000 * gap:.1f} mm from"
        raise SimConfigError(f_hole, [round(float(v), 4) for v in hole],
                             f"the cylinder's stand would {how} the pen's bracket (at least {1000 * CLEARANCE:g} mm "
                             f"apart): keep the hole at least "
                             f"{need[0]:.3f} m from the pick along x or {need[1]:.3f} m along y")


def _check_robot(model: mujoco.MjModel, data: mujoco.MjData, obj: PegObjects, pick: np.ndarray, hole: np.ndarray,
                 f_pick: str, f_hole: str) -> None:
    """No task object within CLEARANCE of the vehicle as it stands in `data`."""
    robot = obj.robot_geoms
    if len(robot) == 0:
        return
    r_pos = data.geom_xpos[robot]
    r_rad = model.geom_rbound[robot]
    fromto = np.zeros(6)
    for body, name, ref, what in ((obj.pen, f_pick, pick, "the pen"), (obj.bracket, f_pick, pick, "the bracket"),
                                  (obj.hole, f_hole, hole, "the hollow cylinder")):
        for g in obj.object_geoms[body]:
            g = int(g)
            # bounding spheres first (a zero radius, as for a plane: always measured)
            gap = np.linalg.norm(r_pos - data.geom_xpos[g], axis=1) - r_rad - model.geom_rbound[g]
            near = robot[(gap < CLEARANCE) | (r_rad <= 0.0) | (model.geom_rbound[g] <= 0.0)]
            for r in near:
                d = mujoco.mj_geomDistance(model, data, int(r), g, CLEARANCE, fromto)
                if d < CLEARANCE:
                    where = "inside" if d < 0 else f"{1000 * d:.1f} mm from"
                    part = model.geom(int(r)).name or f"geom {int(r)}"
                    raise SimConfigError(name, [round(float(v), 4) for v in ref],
                                         f"{what} would be {where} the vehicle's {part} as it stands now (at "
                                         f"t = 0: its start pose); keep the objects {1000 * CLEARANCE:g} mm clear of it")
