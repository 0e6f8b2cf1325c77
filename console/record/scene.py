"""Geometry of a MuJoCo model for the web scene, and batched pose updates.

Each body's geoms are merged into one trimesh mesh in the body frame (vertex colours from the
geoms' rgba), split into an opaque part and a translucent one (viser's GLB path draws opaque
vertex colours; translucent parts get one colour and an opacity). Bodies with identical geometry
share one batched mesh handle, one instance per body (STYLE item 9, after mjviser's scene.py):
a frame update is then one `batched_positions` and one `batched_wxyzs` message per group, all
inside `server.atomic()`. Bodies welded to the world are not part of the frame update: they are
sent once, and again only by `refresh_static` (called when the world's layout changes, e.g. the
peg-in-hole objects placed by the operator): a moved one gets its new pose, one whose geoms changed
(a stand's post stretched to the floor) is drawn anew.

Whatever bodies the model has are drawn (the lab, the vehicle, future mission objects).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import mujoco
import numpy as np
import trimesh

from amc.console.record.geoms import VISIBLE_GROUPS, geom_rgba

__all__ = ["BodyGeometry", "GeomGroup", "body_geometry", "geom_mesh", "group_bodies", "BodyScene", "VISIBLE_GROUPS",
           "geom_rgba"]

_T = mujoco.mjtGeom


def _quat_to_mat(q: np.ndarray) -> np.ndarray:
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, np.asarray(q, float))
    return m.reshape(3, 3)


def geom_mesh(model: mujoco.MjModel, g: int) -> trimesh.Trimesh | None:
    """Geom g as a mesh in its body's frame [m], or None for a type not drawn (height fields,
    SDFs). Planes of size 0 (infinite) are drawn 20 m wide."""
    t = int(model.geom_type[g])
    s = model.geom_size[g]
    if t == _T.mjGEOM_PLANE:
        sx = s[0] if s[0] > 0 else 10.0
        sy = s[1] if s[1] > 0 else 10.0
        m = trimesh.creation.box(extents=(2 * sx, 2 * sy, 0.002))
        m.apply_translation((0.0, 0.0, -0.001))
    elif t == _T.mjGEOM_SPHERE:
        m = trimesh.creation.icosphere(subdivisions=2, radius=s[0])
    elif t == _T.mjGEOM_CAPSULE:
        m = trimesh.creation.capsule(height=2 * s[1], radius=s[0], count=(16, 16))
    elif t == _T.mjGEOM_ELLIPSOID:
        m = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
        m.apply_scale(s[:3])
    elif t == _T.mjGEOM_CYLINDER:
        m = trimesh.creation.cylinder(radius=s[0], height=2 * s[1], sections=24)
    elif t == _T.mjGEOM_BOX:
        m = trimesh.creation.box(extents=2 * s[:3])
    elif t == _T.mjGEOM_MESH:
        mid = int(model.geom_dataid[g])
        v0, nv = int(model.mesh_vertadr[mid]), int(model.mesh_vertnum[mid])
        f0, nf = int(model.mesh_faceadr[mid]), int(model.mesh_facenum[mid])
        m = trimesh.Trimesh(vertices=model.mesh_vert[v0:v0 + nv].copy(), faces=model.mesh_face[f0:f0 + nf].copy(),
                            process=False)
    else:
        return None
    tf = np.eye(4)
    tf[:3, :3] = _quat_to_mat(model.geom_quat[g])
    tf[:3, 3] = model.geom_pos[g]
    m.apply_transform(tf)
    return m


@dataclass
class BodyGeometry:
    """One body's merged geometry in its own frame."""

    body: int
    name: str
    opaque: trimesh.Trimesh | None
    """Merged opaque geoms with vertex colours, or None."""
    translucent: trimesh.Trimesh | None
    """Merged translucent geoms, or None."""
    translucent_rgba: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    """Mean colour and opacity of the translucent part."""
    static: bool = False
    """Welded to the world: drawn once, never updated."""
    key: str = ""
    """Hash of the geometry (bodies with equal keys share one batched handle)."""


def body_geometry(model: mujoco.MjModel, groups: tuple[int, ...] = VISIBLE_GROUPS,
                  bodies: list[int] | None = None) -> list[BodyGeometry]:
    """Every body (of `bodies`, default all) that has a visible geom, with its geoms merged (body frame)."""
    out = []
    for b in (range(model.nbody) if bodies is None else bodies):
        opaque, clear, clear_rgba = [], [], []
        for g in np.nonzero(model.geom_bodyid == b)[0]:
            if int(model.geom_group[g]) not in groups:
                continue
            rgba = geom_rgba(model, int(g))
            if rgba[3] <= 0.0:
                continue
            mesh = geom_mesh(model, int(g))
            if mesh is None:
                continue
            if rgba[3] >= 0.99:
                mesh.visual.vertex_colors = np.tile((np.clip(rgba, 0, 1) * 255).astype(np.uint8), (len(mesh.vertices), 1))
                opaque.append(mesh)
            else:
                clear.append(mesh)
                clear_rgba.append(rgba)
        if not opaque and not clear:
            continue
        op = trimesh.util.concatenate(opaque) if opaque else None
        cl = trimesh.util.concatenate(clear) if clear else None
        crgba = tuple(float(v) for v in np.mean(clear_rgba, axis=0)) if clear else (1.0, 1.0, 1.0, 1.0)
        h = hashlib.sha1()
        for part in (op, cl):
            if part is not None:
                h.update(np.round(part.vertices, 6).tobytes())
                h.update(part.faces.tobytes())
        if op is not None:
            h.update(np.asarray(op.visual.vertex_colors).tobytes())
        h.update(np.round(crgba, 4).tobytes())
        static = int(model.body_weldid[b]) == 0
        out.append(BodyGeometry(b, model.body(b).name, op, cl, crgba, static, h.hexdigest()))
    return out


@dataclass
class GeomGroup:
    """Bodies drawn by one batched handle (pair)."""

    key: str
    bodies: list[int]
    geometry: BodyGeometry
    static: bool
    handles: list = field(default_factory=list)
    names: list[str] = field(default_factory=list)
    """Scene-tree names of the handles."""


def geometry_signature(model: mujoco.MjModel, bodies: list[int]) -> bytes:
    """What the drawn meshes of these bodies depend on (their geoms' types, sizes, placements,
    colours), as bytes: equal signatures draw equal meshes."""
    g = np.nonzero(np.isin(model.geom_bodyid, bodies))[0]
    parts = (model.geom_type[g], model.geom_size[g], model.geom_pos[g], model.geom_quat[g], model.geom_rgba[g],
             model.geom_dataid[g], model.geom_group[g], model.geom_bodyid[g])
    return b"".join(np.ascontiguousarray(a).tobytes() for a in parts)


def model_structure(model: mujoco.MjModel) -> tuple:
    """The bodies and geoms a model has (names, parents, counts): equal structures index the
    same bodies, so a scene built for one draws the other's poses."""
    return (model.nbody, model.ngeom, tuple(model.body(b).name for b in range(model.nbody)),
            model.body_parentid.tobytes(), model.body_weldid.tobytes(), model.geom_bodyid.tobytes())


def group_bodies(geoms: list[BodyGeometry]) -> list[GeomGroup]:
    """Bodies with identical geometry grouped (static and moving bodies apart), in body order."""
    groups: dict[tuple[str, bool], GeomGroup] = {}
    for g in geoms:
        k = (g.key, g.static)
        if k not in groups:
            groups[k] = GeomGroup(g.key, [], g, g.static)
        groups[k].bodies.append(g.body)
    return list(groups.values())


FAN_BODY_PREFIX = "fan_"
"""The lab's fan bodies (assets/lab.xml: `fan_0`, `fan_1`; their +x axis is the jet): drawn only
for the mission's fans, at their positions, so the fans in the scene are the fans the Disturb tab
controls, in the console and in recordings."""


def idle_fan_bodies(model: mujoco.MjModel, n_fans: int) -> tuple[int, ...]:
    """The lab's fan bodies beyond a mission's `n_fans` fans (in body order): not drawn."""
    fans = [b for b in range(model.nbody) if (model.body(b).name or "").startswith(FAN_BODY_PREFIX)
            and model.body_parentid[b] == 0]
    return tuple(fans[n_fans:])


class BodyScene:
    """The model's bodies in a viser scene under `root`.

    Args:
        scene: `server.scene` (shared by every client).
        model: the compiled MuJoCo model.
        xpos: initial body positions, shape (nbody, 3) [m].
        xquat: initial body orientations (w, x, y, z), shape (nbody, 4).
        root: scene-tree prefix.
        hidden: bodies not drawn (e.g. `idle_fan_bodies`): their instances at scale 0, a group of
            hidden bodies only invisible.
    """

    def __init__(self, scene, model: mujoco.MjModel, xpos: np.ndarray, xquat: np.ndarray, root: str = "/mujoco",
                 hidden: tuple[int, ...] = ()) -> None:
        self.root = root
        self.hidden = frozenset(hidden)
        self.scene = scene
        self.structure = model_structure(model)
        """The model structure drawn (`model_structure`); another one needs a new BodyScene."""
        self.geometry = body_geometry(model)
        self.groups = group_bodies(self.geometry)
        self.node_names: list[str] = []
        self._moving = [g for g in self.groups if not g.static]
        self.updates = 0
        """Pose updates pushed (one per moving group and frame) [-]."""
        self.static_updates = 0
        """Static groups re-posed or redrawn by `refresh_static` [-]."""
        self._signature: dict[int, bytes] = {}
        self._static_pose: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        for gr in self.groups:
            self._add(model, gr, xpos, xquat)
        self.node_names = [n for g in self.groups for n in g.names]
        self._last: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def _add(self, model: mujoco.MjModel, gr: GeomGroup, xpos: np.ndarray, xquat: np.ndarray) -> None:
        """Create the handles of one group at the given poses."""
        ids = np.array(gr.bodies)
        pos, quat = xpos[ids].astype(np.float32), xquat[ids].astype(np.float32)
        name = f"{self.root}/{'_'.join(model.body(b).name or f'body{b}' for b in gr.bodies[:3])}"
        geo = gr.geometry
        gr.handles, gr.names = [], []
        shown = [b not in self.hidden for b in gr.bodies]
        scales = None if all(shown) else np.asarray(shown, np.float32)
        if geo.opaque is not None:
            h = self.scene.add_batched_meshes_trimesh(f"{name}/opaque", geo.opaque, batched_wxyzs=quat,
                                                      batched_positions=pos, batched_scales=scales, lod="off",
                                                      visible=any(shown))
            gr.handles.append(h)
            gr.names.append(f"{name}/opaque")
        if geo.translucent is not None:
            r, g_, b_, a = geo.translucent_rgba
            colour = (int(255 * r), int(255 * g_), int(255 * b_))
            h = self.scene.add_batched_meshes_simple(f"{name}/translucent", geo.translucent.vertices,
                                                     geo.translucent.faces, batched_wxyzs=quat, batched_positions=pos,
                                                     batched_scales=scales, batched_colors=colour, opacity=float(a),
                                                     lod="off", cast_shadow=False, visible=any(shown))
            gr.handles.append(h)
            gr.names.append(f"{name}/translucent")
        if gr.static:
            self._signature[id(gr)] = geometry_signature(model, gr.bodies)
            self._static_pose[id(gr)] = (pos, quat)

    def _drop(self, gr: GeomGroup) -> None:
        for h in gr.handles:
            try:
                h.remove()
            except Exception:   # already gone with its server
                pass
        gr.handles, gr.names = [], []
        self._signature.pop(id(gr), None)
        self._static_pose.pop(id(gr), None)

    def remove(self) -> None:
        """Remove every handle from the scene."""
        for gr in self.groups:
            self._drop(gr)
        self.node_names = []

    def refresh_static(self, model: mujoco.MjModel, xpos: np.ndarray, xquat: np.ndarray, tol: float = 1e-6) -> int:
        """Bring the bodies welded to the world up to date (call inside `server.atomic()`): a
        group whose geoms changed is drawn anew, one that moved by more than `tol` gets its new
        poses. `model` must have this scene's structure. Returns the groups updated."""
        if model_structure(model) != self.structure:
            raise ValueError("refresh_static: the model has other bodies than the scene drawn; build a new BodyScene")
        n = 0
        for gr in list(self.groups):
            if not gr.static:
                continue
            if geometry_signature(model, gr.bodies) != self._signature.get(id(gr)):
                self._drop(gr)
                new = group_bodies(body_geometry(model, bodies=gr.bodies))
                i = self.groups.index(gr)
                self.groups[i:i + 1] = new
                for g in new:
                    self._add(model, g, xpos, xquat)
                self.node_names = [nm for g in self.groups for nm in g.names]
                n += 1
                continue
            ids = np.array(gr.bodies)
            pos, quat = xpos[ids].astype(np.float32), xquat[ids].astype(np.float32)
            last = self._static_pose.get(id(gr))
            if last is not None and np.max(np.abs(last[0] - pos)) < tol and np.max(np.abs(last[1] - quat)) < tol:
                continue
            self._static_pose[id(gr)] = (pos, quat)
            for h in gr.handles:
                h.batched_positions = pos
                h.batched_wxyzs = quat
            n += 1
        self.static_updates += n
        return n

    def update(self, xpos: np.ndarray, xquat: np.ndarray, tol: float = 1e-5) -> int:
        """Push the moving bodies' poses (call inside `server.atomic()`); a group whose bodies
        did not move by more than `tol` is skipped. Returns the groups updated."""
        n = 0
        for i, gr in enumerate(self._moving):
            ids = gr.bodies
            pos = xpos[ids].astype(np.float32)
            quat = xquat[ids].astype(np.float32)
            last = self._last.get(i)
            if last is not None and np.max(np.abs(last[0] - pos)) < tol and np.max(np.abs(last[1] - quat)) < tol:
                continue
            self._last[i] = (pos, quat)
            for h in gr.handles:
                h.batched_positions = pos
                h.batched_wxyzs = quat
            n += 1
        self.updates += n
        return n
