"""The 3-D scene of the web console: the MuJoCo bodies (batched), the workspace cloud, the UAV
forecast, the MPC's plan, the end-effector's traces and the fans, pushed from the session's
snapshot inside `server.atomic()` (never from inside the control tick)."""

from __future__ import annotations

from typing import Any

import numpy as np

from amc.console.record.scene import FAN_BODY_PREFIX, BodyScene, model_structure
from amc.control.frames import arm_base_pose, euler_to_mat, mat_to_quat

__all__ = ["OVERVIEW", "SceneView", "colormap", "segments", "fan_pose", "COLORMAP_ANCHORS"]

OVERVIEW = ((1.75, -0.6, 1.45), (0.15, 0.0, 0.8))
"""Overview camera: position and look-at point, world frame [m]: the vehicle and its arm fill the
middle of the view between the docked panels, the fans 1 m to the sides at its edges."""

COLORMAP_ANCHORS = ((40, 30, 120), (30, 140, 150), (120, 200, 80), (250, 230, 40))
"""The workspace cloud's colours from low to high density (RGB)."""


def colormap(v: np.ndarray) -> np.ndarray:
    """Density in [0, 1] -> RGB uint8 (dark blue, teal, yellow), shape (n, 3)."""
    anchors = np.array(COLORMAP_ANCHORS, float)
    x = np.clip(np.asarray(v, float), 0.0, 1.0) * (len(anchors) - 1)
    i = np.minimum(x.astype(int), len(anchors) - 2)
    f = (x - i)[:, None]
    return (anchors[i] * (1 - f) + anchors[i + 1] * f).astype(np.uint8)


def segments(p: np.ndarray) -> np.ndarray:
    """A polyline (K, 3) as K-1 segments (K-1, 2, 3); a degenerate segment for K < 2."""
    p = np.asarray(p, np.float32)
    if len(p) < 2:
        q = p[0] if len(p) else np.zeros(3, np.float32)
        return np.stack([q, q])[None]
    return np.stack([p[:-1], p[1:]], axis=1)


def fan_pose(position: Any, target: Any) -> tuple[np.ndarray, np.ndarray]:
    """The pose of a fan body at `position` blowing at `target` (its +x axis on the jet, z up as far
    as it can be): position [m] and quaternion (w, x, y, z)."""
    p, a = np.asarray(position, float), np.asarray(target, float) - np.asarray(position, float)
    a = a / max(np.linalg.norm(a), 1e-9)
    yaw, pitch = float(np.arctan2(a[1], a[0])), float(-np.arcsin(np.clip(a[2], -1.0, 1.0)))
    return p, np.asarray(mat_to_quat(euler_to_mat(0.0, pitch, yaw)), float)


class SceneView:
    """The scene's handles over one session: built at construction, updated by `render`.

    Args:
        server: the viser server.
        session: the live session whose snapshots are drawn.
        workspace: the arm's workspace model (points, density) for the point cloud.
    """

    def __init__(self, server: Any, session: Any, workspace: Any) -> None:
        self.server = server
        self.session = session
        self.workspace = workspace
        self.frames = 0
        """Scene frames pushed [-]."""
        self._last_seq = -1
        sc = self.server.scene
        snap = self.session.snapshot
        model = self.session.runner.lab.model
        sc.add_grid("/grid", width=8.0, height=8.0, cell_size=0.25, section_size=1.0, position=(0.0, 0.0, 0.001))
        self.bodies = BodyScene(sc, model, snap.xpos, snap.xquat, root="/mujoco")
        self._shown_layout = snap.layout
        ws = self.workspace
        self.h_workspace = sc.add_point_cloud("/workspace", points=np.asarray(ws.points, np.float32),
                                              colors=colormap(ws.density), point_size=0.004, point_shape="circle",
                                              visible=False)
        self.place_workspace()
        n = max(1, len(snap.forecast_pos))
        self.h_forecast = sc.add_point_cloud("/uav_forecast/points", points=snap.forecast_pos.astype(np.float32),
                                             colors=(255, 140, 0), point_size=0.008, point_shape="circle")
        self.h_forecast_axes = sc.add_batched_axes("/uav_forecast/axes", batched_wxyzs=snap.forecast_axes_quat,
                                                   batched_positions=snap.forecast_axes_pos, axes_length=0.06,
                                                   axes_radius=0.002)
        del n
        empty = np.zeros((1, 3), np.float32) + snap.ee_pos.astype(np.float32)
        self.h_plan = sc.add_point_cloud("/mpc/plan", points=empty, colors=(20, 170, 60), point_size=0.004,
                                         point_shape="circle", visible=False)
        self.h_reftf = sc.add_point_cloud("/mpc/reference", points=empty, colors=(200, 40, 200), point_size=0.004,
                                          point_shape="diamond", visible=False)
        self.h_trace_act = sc.add_line_segments("/ee/trace_actual", points=segments(empty), colors=(30, 90, 220),
                                                thickness=2.0, thickness_units="screen")
        self.h_trace_des = sc.add_line_segments("/ee/trace_desired", points=segments(empty), colors=(220, 40, 40),
                                                thickness=2.0, thickness_units="screen")
        self.h_ee = sc.add_icosphere("/ee/actual", radius=0.006, color=(30, 90, 220), position=tuple(snap.ee_pos))
        self.h_ee_ref = sc.add_icosphere("/ee/desired", radius=0.006, color=(220, 40, 40), opacity=0.6,
                                         position=tuple(snap.ee_ref))
        self.h_fans = None
        self._build_fans(snap)
        self.place_fans()

    def place_workspace(self) -> None:
        """Put the workspace cloud at the arm base of the mission's hover pose."""
        m = self.session.settings.mission
        origin, rot = arm_base_pose(np.asarray(m.hover, float), euler_to_mat(0.0, 0.0, m.yaw))
        self.h_workspace.position = tuple(float(v) for v in origin)
        self.h_workspace.wxyz = tuple(float(v) for v in mat_to_quat(rot))

    def place_fans(self, mission: Any = None) -> int:
        """Show the lab's fan bodies only for the mission's fans, each at its fan's position and aim
        (one fan body per fan; none for a mission without fans). Returns the fan bodies shown."""
        m = self.session.settings.mission if mission is None else mission
        model = self.session.runner.lab.model
        fans = m.wind.fans
        shown = 0
        for gr in self.bodies.groups:
            names = [model.body(b).name if b < model.nbody else "" for b in gr.bodies]
            if not names or not all(n.startswith(FAN_BODY_PREFIX) for n in names):
                continue
            poses = [fan_pose(f.position, f.target) for f in fans[:len(gr.bodies)]]
            # the lab's fan bodies beyond the mission's fans are drawn at scale 0 (not at all): one
            # batched handle holds them all, so the instances stay and only the mission's show
            scales = np.array([1.0] * len(poses) + [0.0] * (len(gr.bodies) - len(poses)), np.float32)
            for h in gr.handles:
                h.visible = bool(poses)
                if poses:
                    poses_n = poses + [poses[-1]] * (len(gr.bodies) - len(poses))
                    h.batched_wxyzs = np.asarray([q for _, q in poses_n], np.float32)
                    h.batched_positions = np.asarray([p for p, _ in poses_n], np.float32)
                    h.batched_scales = scales
            shown += len(poses)
        return shown

    def _fan_arrows(self, snap: Any) -> tuple[np.ndarray, np.ndarray]:
        pts, cols = [], []
        for origin, axis, on, speed in snap.fans:
            length = 0.15 + 0.06 * speed if on else 0.1
            pts.append([origin + 0.1 * axis, origin + (0.1 + length) * axis])
            cols.append((60, 160, 255) if on and speed > 0 else (150, 150, 150))
        return np.asarray(pts, np.float32), np.asarray(cols, np.uint8)

    def _build_fans(self, snap: Any) -> None:
        if self.h_fans is not None:
            self.h_fans.remove()
            self.h_fans = None
        if snap.fans:
            pts, cols = self._fan_arrows(snap)
            self.h_fans = self.server.scene.add_arrows("/fans/wind", points=pts, colors=cols, shaft_radius=0.015,
                                                       head_radius=0.04, head_length=0.08)
        self._fans_shown = len(snap.fans)

    def render(self, show_plan: bool) -> bool:
        """Push the latest snapshot to the scene (if new), the MPC's plan drawn if `show_plan`.
        Returns True if a frame was pushed."""
        snap = self.session.snapshot
        if snap.seq == self._last_seq:
            return False
        self._last_seq = snap.seq
        with self.server.atomic():
            if snap.layout != self._shown_layout and snap.model is not None:
                self._refresh_world(snap)
            self.bodies.update(snap.xpos, snap.xquat)
            self.h_forecast.points = snap.forecast_pos.astype(np.float32)
            self.h_forecast_axes.batched_positions = snap.forecast_axes_pos.astype(np.float32)
            self.h_forecast_axes.batched_wxyzs = snap.forecast_axes_quat.astype(np.float32)
            if snap.plan is not None:
                self.h_plan.points = snap.plan.astype(np.float32)
                self.h_reftf.points = snap.reference_tf.astype(np.float32)
            show_plan = snap.plan is not None and show_plan
            if self.h_plan.visible != show_plan:
                self.h_plan.visible = show_plan
                self.h_reftf.visible = show_plan
            # a new run (another mission, a reset) has no trace yet: the old one goes
            self.h_trace_act.points = segments(snap.trace_actual if len(snap.trace_actual) >= 2 else snap.ee_pos[None])
            self.h_trace_des.points = segments(snap.trace_desired if len(snap.trace_desired) >= 2 else snap.ee_ref[None])
            self.h_ee.position = tuple(float(v) for v in snap.ee_pos)
            self.h_ee_ref.position = tuple(float(v) for v in snap.ee_ref)
            if len(snap.fans) != self._fans_shown:
                self._build_fans(snap)
            elif self.h_fans is not None:
                pts, cols = self._fan_arrows(snap)
                self.h_fans.points = pts
                self.h_fans.colors = cols
        self.frames += 1
        return True

    def _refresh_world(self, snap: Any) -> None:
        """The static bodies after a layout change (the peg-in-hole objects moved, a new run's
        model); a model with other bodies (a mission on another scene) gets a new BodyScene."""
        if model_structure(snap.model) != self.bodies.structure:
            self.bodies.remove()
            self.bodies = BodyScene(self.server.scene, snap.model, snap.xpos, snap.xquat, root="/mujoco")
            self.place_fans()
        else:
            self.bodies.refresh_static(snap.model, snap.xpos, snap.xquat)
        self._shown_layout = snap.layout

    def update_cameras(self, snap: Any, camera_mode: dict[int, str]) -> None:
        """Move the cameras of the clients that follow the UAV or the end-effector (`camera_mode`
        by client id: "follow" or "ee"; clients that left are dropped from it)."""
        for cid, mode in list(camera_mode.items()):
            client = self.server.get_clients().get(cid)
            if client is None:
                camera_mode.pop(cid, None)
                continue
            uav = snap.xpos[self.session.runner.lab.idx.uav]
            if mode == "follow":
                look, pos = uav, uav + np.array([-1.1, -0.9, 0.6])
            else:
                look, pos = snap.ee_pos, snap.ee_pos + np.array([0.25, -0.32, 0.12])
            with client.atomic():
                client.camera.look_at = tuple(float(v) for v in look)
                client.camera.position = tuple(float(v) for v in pos)
