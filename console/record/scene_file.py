"""scene.viser: a recording's scene frames played back in viser's own client.

`write_scene` turns recorded `SceneFrames` into the .viser file with viser's scene serializer
(`ViserServer.get_scene_serializer()`, `insert_sleep(dt)` between frames of simulated time,
`serialize()`): a private server on a free loopback port that no client ever sees builds the
scene through the public scene API (amc.console.record.scene's batched bodies included).
"""

from __future__ import annotations

import contextlib
import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["SceneFrames", "write_scene", "workspace_cloud", "SCENE_HZ", "TRAIL_SECONDS", "WORKSPACE_POINTS"]

SCENE_HZ = 30.0
"""Scene frames per second of simulated time [Hz]."""
TRAIL_SECONDS = 0.5
"""The end-effector's path in the scene is added in pieces of this much simulated time [s]."""
WORKSPACE_POINTS = 4000
"""Points of the workspace cloud drawn in the replay (evenly subsampled)."""


@dataclass
class SceneFrames:
    """Scene frames of one recording (what scene.viser plays)."""

    body_names: list[str]
    t: list[float] = field(default_factory=list)
    xpos: list[np.ndarray] = field(default_factory=list)
    """Body positions per frame, shape (nbody, 3) [m]."""
    xquat: list[np.ndarray] = field(default_factory=list)
    """Body orientations per frame (w, x, y, z), shape (nbody, 4)."""
    ee: list[np.ndarray] = field(default_factory=list)
    ee_ref: list[np.ndarray] = field(default_factory=list)
    forecast: list[np.ndarray] = field(default_factory=list)
    """Predicted UAV positions, shape (N, 3) [m]."""
    plan: list[np.ndarray] = field(default_factory=list)
    """The MPC's end-effector path in the world, shape (N, 3) [m], or (0, 3)."""
    references: list[tuple[float, np.ndarray]] = field(default_factory=list)
    """(time [s], reference path (M, 3) [m]) at the start and after each change."""



# ------------------------------------------------------------------------------ scene.viser
def _segments(p: np.ndarray) -> np.ndarray:
    p = np.asarray(p, np.float32)
    if len(p) < 2:
        p = np.vstack((p, p)) if len(p) else np.zeros((2, 3), np.float32)
    return np.stack((p[:-1], p[1:]), axis=1)


def _moved(frames: SceneFrames, i: int, ids: np.ndarray, tol: float = 1e-6) -> bool:
    """Whether any of the bodies `ids` moved between frame i - 1 and frame i."""
    return bool(np.max(np.abs(frames.xpos[i][ids] - frames.xpos[i - 1][ids]), initial=0.0) > tol
                or np.max(np.abs(frames.xquat[i][ids] - frames.xquat[i - 1][ids]), initial=0.0) > tol)


def workspace_cloud(workspace: Any, hover: tuple[float, float, float], yaw: float,
                    n: int = WORKSPACE_POINTS) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The workspace cloud as drawn: (origin [m] (3,), R_Delta^W (3, 3), points in F_Delta [m]
    (K, 3) float32, colours by density (K, 3) uint8), at most `n` points evenly subsampled, at
    the arm base's pose for the hover pose `hover` [m] and `yaw` [rad]."""
    from amc.control.frames import arm_base_pose, euler_to_mat

    origin, rot = arm_base_pose(np.asarray(hover, float), euler_to_mat(0.0, 0.0, float(yaw)))
    pts, dens = np.asarray(workspace.points, np.float32), np.asarray(workspace.density, float)
    if len(pts) > n:   # a light cloud: the arm stays visible through it
        keep = np.linspace(0, len(pts) - 1, n).astype(int)
        pts, dens = pts[keep], dens[keep]
    dn = (dens - dens.min()) / max(1e-12, float(np.ptp(dens)))
    cols = (np.stack([0.55 + 0.45 * dn, 0.75 - 0.35 * dn, 1.0 - 0.6 * dn], axis=1) * 255).astype(np.uint8)
    return origin, rot, pts, cols


def _add_workspace(sc: Any, workspace: Any, hover: tuple[float, float, float], yaw: float) -> None:
    """The workspace cloud (`workspace_cloud`) in the viser scene."""
    from amc.control.frames import mat_to_quat

    origin, rot, pts, cols = workspace_cloud(workspace, hover, yaw)
    sc.add_point_cloud("/workspace", points=pts, colors=cols,
                       point_size=0.002, point_shape="circle", position=tuple(float(v) for v in origin),
                       wxyz=tuple(float(v) for v in mat_to_quat(rot)))


class _Playback:
    """The scene's moving parts, re-posed frame by frame: the reference path, the UAV forecast, the
    MPC's plan, the actual and desired end-effector and the end-effector's path so far."""

    def __init__(self, sc: Any, frames: SceneFrames) -> None:
        self.sc, self.frames = sc, frames
        self.refs = list(frames.references)
        self.ref_i = 0
        self.h_ref: Any = None
        if self.refs and self.refs[0][0] <= frames.t[0] + 1e-9:
            self.h_ref = self._draw_ref(self.refs[0][1])
            self.ref_i = 1
        f0 = np.asarray(frames.forecast[0], np.float32)
        self.h_fc = sc.add_point_cloud("/uav_forecast", points=f0, colors=(255, 140, 0), point_size=0.008,
                                       point_shape="circle")
        p0 = frames.plan[0] if len(frames.plan) and len(frames.plan[0]) else frames.ee[0][None, :]
        self.h_plan = sc.add_point_cloud("/mpc/plan", points=np.asarray(p0, np.float32), colors=(20, 170, 60),
                                         point_size=0.004, point_shape="circle")
        self.h_ee = sc.add_icosphere("/ee/actual", radius=0.006, color=(30, 90, 220), position=tuple(frames.ee[0]))
        self.h_des = sc.add_icosphere("/ee/desired", radius=0.006, color=(220, 40, 40), opacity=0.6,
                                      position=tuple(frames.ee_ref[0]))
        self.h_trail = sc.add_line_segments("/trajectories/actual/current", points=_segments(frames.ee[0][None, :]),
                                            colors=(30, 90, 220), thickness=2.0, thickness_units="screen")
        self.per_piece = max(2, int(round(TRAIL_SECONDS * SCENE_HZ)))
        self.piece_start, self.pieces = 0, 0

    def _draw_ref(self, points: np.ndarray) -> Any:
        return self.sc.add_line_segments("/trajectories/reference", points=_segments(points), colors=(220, 40, 40),
                                         thickness=1.5, thickness_units="screen")

    def update_reference(self, i: int) -> None:
        """Redraw the reference path for each change recorded up to frame i."""
        while self.ref_i < len(self.refs) and self.refs[self.ref_i][0] <= self.frames.t[i] + 1e-9:
            if self.h_ref is not None:
                self.h_ref.remove()
            self.h_ref = self._draw_ref(self.refs[self.ref_i][1])
            self.ref_i += 1

    def update_markers(self, i: int) -> None:
        """Frame i's end-effector, desired point, forecast, plan and path so far."""
        frames = self.frames
        self.h_ee.position = tuple(float(v) for v in frames.ee[i])
        self.h_des.position = tuple(float(v) for v in frames.ee_ref[i])
        self.h_fc.points = np.asarray(frames.forecast[i], np.float32)
        if i < len(frames.plan) and len(frames.plan[i]):
            self.h_plan.points = np.asarray(frames.plan[i], np.float32)
        if i - self.piece_start + 1 >= self.per_piece:   # the path so far grows in fixed pieces
            self.sc.add_line_segments(f"/trajectories/actual/p{self.pieces:05d}",
                                      points=_segments(np.asarray(frames.ee[self.piece_start:i + 1])),
                                      colors=(30, 90, 220), thickness=2.0, thickness_units="screen")
            self.pieces += 1
            self.piece_start = i
            self.h_trail.points = _segments(np.asarray(frames.ee[i:i + 1]))
        elif i > self.piece_start:
            self.h_trail.points = _segments(np.asarray(frames.ee[self.piece_start:i + 1]))


def _serialize_scene(server: Any, model: Any, frames: SceneFrames, workspace: Any,
                     hover: tuple[float, float, float], yaw: float, hidden: tuple[int, ...]) -> bytes:
    """Build the scene on `server` and serialize every frame, with sleeps of simulated time [s]."""
    from amc.console.record.scene import BodyScene

    sc = server.scene
    server.initial_camera.position = (1.25, -1.15, 1.3)
    server.initial_camera.look_at = (0.2, 0.0, 0.85)
    sc.add_grid("/grid", width=8.0, height=8.0, cell_size=0.25, section_size=1.0, position=(0.0, 0.0, 0.001))
    bodies = BodyScene(sc, model, frames.xpos[0], frames.xquat[0], root="/mujoco", hidden=hidden)
    if workspace is not None:
        _add_workspace(sc, workspace, hover, yaw)
    playback = _Playback(sc, frames)
    ser = server.get_scene_serializer()
    static_ids = np.nonzero(np.asarray(model.body_weldid) == 0)[0]   # bodies welded to the world
    for i in range(len(frames.t)):
        if i > 0:
            ser.insert_sleep(max(0.0, frames.t[i] - frames.t[i - 1]))
        with server.atomic():
            playback.update_reference(i)
            if i > 0 and _moved(frames, i, static_ids):   # e.g. the operator moved the hole
                bodies.refresh_static(model, frames.xpos[i], frames.xquat[i])
            bodies.update(frames.xpos[i], frames.xquat[i])
            playback.update_markers(i)
    return ser.serialize()


def write_scene(path: Path | str, model: Any, frames: SceneFrames, workspace: Any = None,
                hover: tuple[float, float, float] = (0.0, 0.0, 1.0), yaw: float = 0.0,
                hidden: tuple[int, ...] = ()) -> Path:
    """Write scene.viser from recorded frames: the MuJoCo bodies (batched, console/record/scene.py; the
    bodies welded to the world re-posed in the frame where the recording shows them moved), the
    reference path (redrawn after each change), the end-effector's path so far, the
    forecast, the MPC's plan and the workspace cloud (once), with sleeps of the frames'
    simulated time so viser's player runs at the real pace. Uses a private viser server on a
    free loopback port that no client ever sees.

    Args:
        model: the MuJoCo model the frames' bodies belong to.
        workspace: anything with `points` (K, 3) in F_Delta [m] and `density` (K,), or None.
        hover, yaw: the nominal hover pose [m], [rad] the workspace cloud is placed at.
        hidden: bodies not drawn: the lab's fan bodies the mission has no fan for
            (console/record/scene.py `idle_fan_bodies`).
    """
    import viser

    path = Path(path)
    with contextlib.redirect_stdout(io.StringIO()):   # viser prints a banner whatever `verbose` says
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        if len(frames.t) == 0:
            raise ValueError("no scene frames recorded")
        data = _serialize_scene(server, model, frames, workspace, hover, yaw, tuple(hidden))
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()
    path.write_bytes(data)
    return path
