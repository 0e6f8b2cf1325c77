"""Foxglove-native topics beside the session's amc.* topics, so Foxglove (and Lichtblick, which
shares its readers) shows the robot, its frames and its log without any extension:

    /tf            foxglove.FrameTransforms   world -> every MuJoCo body; the end-effector and the
                                              arm base (fixed offsets below their bodies); the
                                              desired end-effector point, the forecast's last
                                              UAV pose and the MPC plan's last point (SCENE_HZ)
    /scene         foxglove.SceneUpdate       each body's geoms as primitives (triangle lists for
                                              meshes) locked to the body's frame, the workspace
                                              cloud, the reference path, the end-effector markers:
                                              once, and whole again when the reference changes
    /scene/paths   foxglove.SceneUpdate       the UAV forecast and the MPC plan as line strips (PATHS_HZ)
    /log           foxglove.Log               the recording's events and mission phases

The schemas are Foxglove's own JSON schemas (`assets/foxglove_schemas.json`, copied from the
npm package @foxglove/schemas); messages are JSON like the amc.* topics (msgspec), built in the
writer process from the scene frames the recorder already captures, so the control loop pays
nothing for them. Foxglove quaternions are (x, y, z, w); MuJoCo's are (w, x, y, z).

Why two scene topics: after a seek a player may restore only the last message before the seek
point of each topic; the geometry must then be in that message, so the 15 Hz paths travel apart
(and a reference change resends the whole scene).
"""

from __future__ import annotations

import json
from functools import lru_cache
from typing import Any

import numpy as np

__all__ = ["FOXGLOVE_TOPICS", "PATHS_HZ", "LOG_LEVELS", "foxglove_schemas", "FoxgloveScene", "log_message",
           "stamp"]

PATHS_HZ = 15.0
"""Rate of the forecast and plan line strips on /scene/paths [Hz of simulated time]."""

FOXGLOVE_TOPICS: dict[str, tuple[str, str]] = {
    "/tf": ("foxglove.FrameTransforms",
            "scene rate: world -> every body, ee and arm_base below their bodies, ee_desired, uav_forecast, "
            "mpc_plan_end"),
    "/scene": ("foxglove.SceneUpdate",
               "once and when the reference changes: body geometry (frame-locked), workspace cloud, reference path"),
    "/scene/paths": ("foxglove.SceneUpdate", "15 Hz: the UAV forecast and the MPC plan as line strips (world)"),
    "/log": ("foxglove.Log", "on change: the recording's events and mission phases"),
}
"""Topic -> (Foxglove schema name, what and when)."""

LOG_LEVELS = {"DEBUG": 1, "INFO": 2, "WARNING": 3, "ERROR": 4, "FATAL": 5}
_WARNING_KINDS = {"qp_fallback", "supervisor_trip"}
_ERROR_KINDS = {"failure"}

_IDENTITY = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
_ZERO_DURATION = {"sec": 0, "nsec": 0}
_COLOURS = {"forecast": (1.0, 0.55, 0.0, 1.0), "plan": (0.08, 0.67, 0.24, 1.0), "reference": (0.86, 0.16, 0.16, 0.8),
            "ee": (0.12, 0.35, 0.86, 1.0), "ee_desired": (0.86, 0.16, 0.16, 0.6)}


@lru_cache(maxsize=1)
def foxglove_schemas() -> dict[str, dict[str, Any]]:
    """Foxglove's JSON schemas by name ('foxglove.FrameTransforms', 'foxglove.SceneUpdate',
    'foxglove.Log'), as published in @foxglove/schemas."""
    from amc.assets import asset_path

    return json.loads(asset_path("foxglove_schemas.json").read_text())["schemas"]


def stamp(t: float) -> dict[str, int]:
    """A Foxglove time {sec, nsec} of `t` [s] (t >= 0)."""
    ns = max(0, int(round(t * 1e9)))
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _v3(p: Any) -> dict[str, float]:
    return {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])}


def _xyzw(q_wxyz: Any) -> dict[str, float]:
    return {"x": float(q_wxyz[1]), "y": float(q_wxyz[2]), "z": float(q_wxyz[3]), "w": float(q_wxyz[0])}


def _rgba(c: Any) -> dict[str, float]:
    return {"r": float(c[0]), "g": float(c[1]), "b": float(c[2]), "a": float(c[3])}


def _pose(p: Any, q_wxyz: Any = (1.0, 0.0, 0.0, 0.0)) -> dict[str, Any]:
    return {"position": _v3(p), "orientation": _xyzw(q_wxyz)}


def _tf(t: dict[str, int], parent: str, child: str, p: Any, q_wxyz: Any = (1.0, 0.0, 0.0, 0.0)) -> dict[str, Any]:
    return {"timestamp": t, "parent_frame_id": parent, "child_frame_id": child, "translation": _v3(p),
            "rotation": _xyzw(q_wxyz)}


def _entity(t: dict[str, int], frame: str, eid: str, locked: bool = False, **prims: list[Any]) -> dict[str, Any]:
    e: dict[str, Any] = {"timestamp": t, "frame_id": frame, "id": eid, "lifetime": _ZERO_DURATION,
                         "frame_locked": locked, "metadata": []}
    for k in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"):
        e[k] = prims.get(k, [])
    return e


def _line(points: np.ndarray, colour: Any, thickness: float) -> dict[str, Any]:
    """A LINE_STRIP of `points` (K, 3) [m] in its entity's frame, `thickness` in screen pixels."""
    pts = np.asarray(points, float).reshape(-1, 3)
    pts = pts[np.isfinite(pts).all(axis=1)]   # a JSON null is no number: drop what is not finite
    return {"type": 0, "pose": _pose((0, 0, 0)), "thickness": thickness, "scale_invariant": True,
            "points": [{"x": x, "y": y, "z": z} for x, y, z in pts.tolist()], "color": _rgba(colour), "colors": [], "indices": []}


def log_message(t: float, kind: str, text: str) -> dict[str, Any]:
    """A foxglove.Log of one recorder event (`kind` as the log's name; failures as errors, QP
    fallbacks and supervisor trips as warnings, the rest as info)."""
    level = "ERROR" if kind in _ERROR_KINDS else "WARNING" if kind in _WARNING_KINDS else "INFO"
    return {"timestamp": stamp(t), "level": LOG_LEVELS[level], "message": text or kind, "name": kind, "file": "",
            "line": 0}


def _quat_rotate(q_wxyz: np.ndarray, v: np.ndarray) -> np.ndarray:
    w, x, y, z = q_wxyz
    u = np.array([x, y, z])
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


class FoxgloveScene:
    """The model's geometry as Foxglove primitives, and the builders of /tf, /scene and
    /scene/paths messages. Built once, in the writer process.

    Args:
        model: the compiled MuJoCo model (its bodies index the frames' poses).
        body_names: a frame name per body (body 0 is 'world').
        workspace: (points in F_Delta [m] (K, 3), density (K,)) or None.
        hover, yaw: the hover pose the workspace cloud is placed at [m], [rad].
        hidden: bodies whose geometry is left out (the lab's fan bodies the mission has no fan for).
    """

    def __init__(self, model: Any, body_names: list[str], workspace: Any = None,
                 hover: tuple[float, float, float] = (0.0, 0.0, 1.0), yaw: float = 0.0,
                 hidden: tuple[int, ...] = ()) -> None:
        self.names = [n or f"body{b}" for b, n in enumerate(body_names)]
        self.names[0] = "world"
        self._bodies = self._geometry(model, frozenset(hidden))
        self._fixed = self._sites(model)
        # numpy, not 2000 dicts: long-lived Python objects slow every full GC pass of the writer
        self._workspace = self._cloud(workspace, hover, yaw) if workspace is not None else None

    # -- built once --------------------------------------------------------------------------------
    def _geometry(self, model: Any, hidden: frozenset[int]) -> list[tuple[str, dict[str, list[Any]]]]:
        import mujoco

        from amc.console.record.geoms import VISIBLE_GROUPS, geom_rgba

        T = mujoco.mjtGeom
        out: dict[int, dict[str, list[Any]]] = {}
        for g in range(model.ngeom):
            if int(model.geom_group[g]) not in VISIBLE_GROUPS or int(model.geom_bodyid[g]) in hidden:
                continue
            rgba = np.clip(geom_rgba(model, g), 0.0, 1.0)
            if rgba[3] <= 0.0:
                continue
            b = int(model.geom_bodyid[g])
            prims = out.setdefault(b, {"cubes": [], "spheres": [], "cylinders": [], "triangles": []})
            t, s = int(model.geom_type[g]), np.asarray(model.geom_size[g], float)
            pos, quat = np.asarray(model.geom_pos[g], float), np.asarray(model.geom_quat[g], float)
            colour = _rgba(rgba)
            if t == T.mjGEOM_PLANE:
                sx, sy = (s[0] if s[0] > 0 else 10.0), (s[1] if s[1] > 0 else 10.0)
                centre = pos + _quat_rotate(quat, np.array([0.0, 0.0, -0.001]))
                prims["cubes"].append({"pose": _pose(centre, quat), "size": _v3((2 * sx, 2 * sy, 0.002)),
                                       "color": colour})
            elif t == T.mjGEOM_BOX:
                prims["cubes"].append({"pose": _pose(pos, quat), "size": _v3(2 * s[:3]), "color": colour})
            elif t in (T.mjGEOM_SPHERE, T.mjGEOM_ELLIPSOID):
                d = 2 * s[:3] if t == T.mjGEOM_ELLIPSOID else np.full(3, 2 * s[0])
                prims["spheres"].append({"pose": _pose(pos, quat), "size": _v3(d), "color": colour})
            elif t in (T.mjGEOM_CYLINDER, T.mjGEOM_CAPSULE):
                prims["cylinders"].append({"pose": _pose(pos, quat), "size": _v3((2 * s[0], 2 * s[0], 2 * s[1])),
                                           "bottom_scale": 1.0, "top_scale": 1.0, "color": colour})
                if t == T.mjGEOM_CAPSULE:   # the two end caps
                    for sign in (-1.0, 1.0):
                        c = pos + _quat_rotate(quat, np.array([0.0, 0.0, sign * s[1]]))
                        prims["spheres"].append({"pose": _pose(c, quat), "size": _v3(np.full(3, 2 * s[0])),
                                                 "color": colour})
            elif t == T.mjGEOM_MESH:
                mid = int(model.geom_dataid[g])
                v0, nv = int(model.mesh_vertadr[mid]), int(model.mesh_vertnum[mid])
                f0, nf = int(model.mesh_faceadr[mid]), int(model.mesh_facenum[mid])
                verts = np.asarray(model.mesh_vert[v0:v0 + nv], float)
                faces = np.asarray(model.mesh_face[f0:f0 + nf], int)
                prims["triangles"].append({"pose": _pose(pos, quat), "points": [_v3(v) for v in verts],
                                           "color": colour, "colors": [], "indices": faces.reshape(-1).tolist()})
        return [(self.names[b], p) for b, p in sorted(out.items())]

    def _sites(self, model: Any) -> list[dict[str, Any]]:
        """The end-effector and arm-base sites as transforms from their bodies (fixed offsets)."""
        out = []
        for name in ("ee", "arm_base"):
            try:
                s = model.site(name)
            except KeyError:
                continue
            out.append(_tf(stamp(0.0), self.names[int(model.site_bodyid[s.id])], name, model.site_pos[s.id],
                           model.site_quat[s.id]))
        return out

    @staticmethod
    def _cloud(workspace: Any, hover: tuple[float, float, float], yaw: float) -> tuple[np.ndarray, np.ndarray]:
        """The workspace cloud's points [m world] (K, 3) and colours (K, 3) in [0, 1]."""
        from types import SimpleNamespace

        from amc.console.record.scene_file import workspace_cloud

        origin, rot, pts, cols = workspace_cloud(SimpleNamespace(points=workspace[0], density=workspace[1]),
                                                 hover, yaw, n=2000)
        world = np.asarray(pts, float) @ rot.T + origin
        return np.round(world, 5), np.round(np.asarray(cols, float) / 255.0, 3)

    def _cloud_spheres(self) -> list[dict[str, Any]]:
        assert self._workspace is not None
        size = {"x": 0.004, "y": 0.004, "z": 0.004}
        return [{"pose": {"position": {"x": x, "y": y, "z": z}, "orientation": _IDENTITY}, "size": size,
                 "color": {"r": r, "g": g, "b": b, "a": 0.35}}
                for (x, y, z), (r, g, b) in zip(self._workspace[0].tolist(), self._workspace[1].tolist())]

    # -- messages ----------------------------------------------------------------------------------
    def scene(self, t: float, reference: np.ndarray | None) -> dict[str, Any]:
        """The whole /scene: every body's geometry (locked to its frame), the end-effector markers,
        the workspace cloud and the reference path (world, shape (M, 3) [m])."""
        ts = stamp(t)
        ents = [_entity(ts, name, f"body/{name}", True, **prims) for name, prims in self._bodies]
        marker = {"pose": _pose((0, 0, 0)), "size": _v3((0.012, 0.012, 0.012))}
        ents.append(_entity(ts, "ee", "ee", True, spheres=[{**marker, "color": _rgba(_COLOURS["ee"])}]))
        ents.append(_entity(ts, "ee_desired", "ee_desired", True,
                            spheres=[{**marker, "color": _rgba(_COLOURS["ee_desired"])}]))
        if self._workspace is not None:
            ents.append(_entity(ts, "world", "workspace", spheres=self._cloud_spheres()))
        if reference is not None and len(reference) > 1:
            ents.append(_entity(ts, "world", "reference", lines=[_line(np.round(reference, 5), _COLOURS["reference"],
                                                                       1.5)]))
        return {"deletions": [], "entities": ents}

    def transforms(self, t: float, xpos: np.ndarray, xquat: np.ndarray, ee_desired: np.ndarray,
                   forecast: np.ndarray, forecast_rot: np.ndarray | None, plan: np.ndarray) -> dict[str, Any]:
        """One /tf message: world -> every body (xpos (nbody, 3) [m], xquat (nbody, 4) wxyz), the
        fixed site frames, ee_desired, uav_forecast (the forecast's last pose: position
        (N, 3) [m], rotation (N, 3, 3) or None) and mpc_plan_end (the plan's last point, (N, 3) [m],
        if any)."""
        from amc.control.frames import mat_to_quat

        ts = stamp(t)
        ok = (np.isfinite(xpos).all(axis=1) & np.isfinite(xquat).all(axis=1)).tolist()
        tfs = [{"timestamp": ts, "parent_frame_id": "world", "child_frame_id": name,
                "translation": {"x": p[0], "y": p[1], "z": p[2]}, "rotation": {"x": q[1], "y": q[2], "z": q[3], "w": q[0]}}
               for name, p, q, k in zip(self.names[1:], xpos[1:].tolist(), xquat[1:].tolist(), ok[1:]) if k]
        tfs += [{**tf, "timestamp": ts} for tf in self._fixed]
        if np.isfinite(ee_desired).all():
            tfs.append(_tf(ts, "world", "ee_desired", ee_desired))
        if len(forecast) and np.isfinite(forecast[-1]).all():
            rot = forecast_rot[-1] if forecast_rot is not None and len(forecast_rot) == len(forecast) else None
            q = mat_to_quat(rot) if rot is not None and np.isfinite(rot).all() else (1.0, 0.0, 0.0, 0.0)
            tfs.append(_tf(ts, "world", "uav_forecast", forecast[-1], q))
        if len(plan) and np.isfinite(plan[-1]).all():
            tfs.append(_tf(ts, "world", "mpc_plan_end", plan[-1]))
        return {"transforms": tfs}

    @staticmethod
    def paths(t: float, forecast: np.ndarray, plan: np.ndarray) -> dict[str, Any]:
        """One /scene/paths message: the forecast (N, 3) and the plan (N, 3) [m world] as line
        strips; an empty plan deletes the plan's strip."""
        ts = stamp(t)
        ents = [_entity(ts, "world", "forecast", lines=[_line(forecast, _COLOURS["forecast"], 3.0)])]
        dels = []
        if len(plan):
            ents.append(_entity(ts, "world", "plan", lines=[_line(plan, _COLOURS["plan"], 3.0)]))
        else:
            dels.append({"timestamp": ts, "type": 0, "id": "plan"})
        return {"deletions": dels, "entities": ents}
