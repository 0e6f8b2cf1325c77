"""The session recording's MCAP topics: their JSON schemas and the encoder that turns blocks of
telemetry rows into messages (and collects the scene frames that scene.viser plays)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from amc.console.record.mcap_io import McapWriter, encode_json
from amc.console.record.scene_file import SceneFrames, write_scene

# ---------------------------------------------------------------------------- the session's topics
DECIMALS = 7
"""Numbers are rounded to this many decimals (0.1 um, 0.1 urad; shorter JSON)."""
PLAN_DECIMALS = 4
"""The MPC plan's accelerations are rounded to 0.1 mm/s^2."""

_vec3 = {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3}
_vec4 = {"type": "array", "items": {"type": "number"}, "minItems": 4, "maxItems": 4}
_num = {"type": ["number", "null"]}
_str = {"type": "string"}
_pts = {"type": "array", "items": _vec3}


def _obj(title: str, props: dict[str, Any], doc: dict[str, str] | None = None) -> dict[str, Any]:
    p = {}
    for k, v in props.items():
        v = dict(v)
        if doc and k in doc:
            v["description"] = doc[k]
        p[k] = v
    return {"title": title, "type": "object", "properties": p}


TOPICS: dict[str, tuple[str, dict[str, Any], str]] = {
    "/uav/state": ("amc.UavState", _obj("amc.UavState", {
        "t": _num,
        "true": _obj("true", {"position": _vec3, "orientation": _vec4, "linear_velocity": _vec3,
                              "angular_velocity": _vec3},
                     {"position": "m world", "orientation": "wxyz world-from-body", "linear_velocity": "m/s world",
                      "angular_velocity": "rad/s body (FLU)"}),
        "measured": _obj("measured", {"position": _vec3, "rpy": _vec3, "linear_velocity": _vec3,
                                      "angular_velocity": _vec3, "imu_roll_pitch": {"type": "array"}},
                         {"position": "m world (mocap)", "rpy": "rad (mocap attitude)",
                          "linear_velocity": "m/s world (differenced mocap, 25 Hz low-pass)",
                          "angular_velocity": "rad/s body (gyro)",
                          "imu_roll_pitch": "rad (autopilot's complementary filter)"}),
        "rotor_thrust_cmd": _vec4, "wind": _vec3, "drag": _vec3,
    }, {"t": "s simulated", "rotor_thrust_cmd": "N per rotor (autopilot)", "wind": "m/s world at the vehicle",
        "drag": "N world"}), "control rate: UAV pose and twist, true and as measured; rotor commands, wind"),
    "/arm/joints": ("amc.ArmJoints", _obj("amc.ArmJoints", {
        "t": _num, "position": _vec4, "velocity": _vec4, "measured": _vec4, "command": _vec4,
        "servo_target": _vec4, "gripper": _num, "gripper_command": _num,
    }, {"position": "rad (true)", "velocity": "rad/s (true)", "measured": "rad (encoders)",
        "command": "rad (controller)", "servo_target": "rad (after bus latency and profile)", "gripper": "m opening",
        "gripper_command": "m opening"}), "control rate: joint positions, velocities, commands, gripper"),
    "/ee": ("amc.EndEffector", _obj("amc.EndEffector", {
        "t": _num, "desired": _vec3, "actual": _vec3, "error_mm": _num,
    }, {"desired": "m world", "actual": "m world", "error_mm": "mm, |desired - actual|"}),
        "control rate: end-effector desired and actual, world frame"),
    "/controller": ("amc.ControllerState", _obj("amc.ControllerState", {
        "t": _num, "name": _str, "status": _str, "solve_us": _num, "refinements": _num, "controller_us": _num,
        "tick_us": _num, "plan": {"type": "array", "items": _vec3},
    }, {"name": "controller in use", "status": "MPC QP status: ok, refined, fallback ('-': no QP)",
        "solve_us": "us, all QP solves of the tick", "refinements": "margin refinements this tick",
        "controller_us": "us wall time of the controller", "tick_us": "us wall time of the tick",
        "plan": "MPC plan: end-effector accelerations u_1..u_N, F_Delta [m/s^2] (empty without a plan)"}),
        "control rate: controller, MPC plan and QP status, timings"),
    "/predictor": ("amc.Forecast", _obj("amc.Forecast", {
        "t": _num, "name": _str, "horizons": {"type": "array", "items": {"type": "integer"}},
        "position": _pts, "rpy": _pts, "predictor_us": _num,
    }, {"horizons": "steps ahead of each row", "position": "m world, predicted P_b at t + h dt",
        "rpy": "rad, predicted attitude at t + h dt", "predictor_us": "us wall time of update + forecast"}),
        "control rate: the UAV motion forecast at steps 5, 10, 15, 20 ahead"),
    "/mission/phase": ("amc.Phase", _obj("amc.Phase", {"t": _num, "phase": _str}),
                       "on change: mission phase in words"),
    "/events": ("amc.Event", _obj("amc.Event", {"t": _num, "kind": _str, "text": _str, "detail": {"type": "object"}},
                                  {"kind": "start, stop, mission_change, controller_switch, predictor_switch, "
                                           "qp_fallback, failure, operator"}),
                "on change: operator changes, controller switches, failures"),
    "/scene/frame": ("amc.SceneFrame", _obj("amc.SceneFrame", {
        "t": _num, "body_position": _pts, "body_orientation": {"type": "array", "items": _vec4},
        "ee": _vec3, "ee_desired": _vec3, "forecast": _pts, "plan": _pts,
    }, {"body_position": "m world, every body (names: metadata 'scene')", "body_orientation": "wxyz",
        "forecast": "m world, predicted UAV positions over the horizon",
        "plan": "m world, the MPC's predicted end-effector path y_1..y_N (empty without)"}),
        "30 Hz of simulated time: what scene.viser draws (it is rebuilt from these after a crash)"),
    "/scene/reference": ("amc.ReferencePath", _obj("amc.ReferencePath", {"t": _num, "points": _pts},
                                                  {"points": "m world, the reference over the mission"}),
                         "on change: the end-effector reference path"),
}
"""Topic -> (schema name, JSON schema, what and when). Log times are simulated time [ns]."""



class TelemetryEncoder:
    """Turns the recorder's blocks into TOPICS messages, one chunk per block, and builds
    scene.viser at the end. Runs in the writer process (ProcessSink) or inline (InlineSink).

    Args:
        path: telemetry.mcap.
        meta: {'spec': Telemetry.SPEC (name -> width), 'horizons': PREDICTION_HORIZONS,
            'metadata': {name: {key: str}}, 'carry': the angular rates (6,) before the first row,
            'scene': None or {'path', 'model' (MjModel), 'workspace': (points, density) or None,
            'hover', 'yaw', 'body_names'}}.
    """

    def __init__(self, path: Path | str, meta: dict[str, Any]) -> None:
        self.w = McapWriter(path)
        self.ch: dict[str, int] = {}
        for topic, (name, schema, doc) in TOPICS.items():
            sid = self.w.add_schema(name, schema)
            self.ch[topic] = self.w.add_channel(topic, sid, metadata={"doc": doc})
        for name, data in meta.get("metadata", {}).items():
            self.w.add_metadata(name, data)
        self.w.flush()
        self.cols: dict[str, slice] = {}
        c = 0
        for name, width in meta["spec"].items():
            self.cols[name] = slice(c, c + width)
            c += width
        self.horizons = list(meta["horizons"])
        self.carry = np.asarray(meta["carry"], float)
        self.scene = meta.get("scene")
        self.frames: Any = None
        if self.scene is not None:
            self.frames = SceneFrames(list(self.scene["body_names"]))
        self.rows = 0

    def write(self, block: dict[str, Any]) -> None:
        """Encode one block and flush it as one chunk."""
        if block.get("tel") is not None and len(block["tel"]):
            self._rows(block)
        self._sparse(block)
        self.w.flush()

    def _rows(self, b: dict[str, Any]) -> None:
        tel, x = b["tel"], b["x"]
        n = len(tel)
        col = {k: tel[:, s] for k, s in self.cols.items()}
        t = col["t"][:, 0]
        ns = np.round(t * 1e9).astype(np.int64).tolist()
        ts = np.round(t, 9).tolist()
        nxt = np.vstack((self.carry[None, :], x[:, 3:9]))   # rates of row i: read after tick i-1's step
        self.carry = nxt[-1].copy()
        rate = nxt[:-1]

        def R(v: np.ndarray) -> list[Any]:
            return np.round(v, DECIMALS).tolist()

        enc, add, ch = encode_json, self.w.add_messages, self.ch
        u_ = R(np.hstack((col["uav_pos"], col["uav_quat"], col["uav_vel"], rate[:, 0:3], col["uav_pos_meas"],
                          col["uav_rpy_meas"], x[:, 0:3], rate[:, 3:6], col["imu_rp"], col["rotor_cmd"], col["wind"],
                          col["drag"])))
        add(ch["/uav/state"], ns, [enc({
            "t": ti, "true": {"position": u[0:3], "orientation": u[3:7], "linear_velocity": u[7:10],
                              "angular_velocity": u[10:13]},
            "measured": {"position": u[13:16], "rpy": u[16:19], "linear_velocity": u[19:22],
                         "angular_velocity": u[22:25], "imu_roll_pitch": u[25:27]},
            "rotor_thrust_cmd": u[27:31], "wind": u[31:34], "drag": u[34:37]}) for ti, u in zip(ts, u_)])
        a_ = R(np.hstack((col["q"], col["qd"], col["q_meas"], col["q_cmd"], col["servo_target"], col["gripper"],
                          col["gripper_cmd"])))
        add(ch["/arm/joints"], ns, [enc({
            "t": ti, "position": j[0:4], "velocity": j[4:8], "measured": j[8:12], "command": j[12:16],
            "servo_target": j[16:20], "gripper": j[20], "gripper_command": j[21]}) for ti, j in zip(ts, a_)])
        err = np.linalg.norm(col["ee_ref"] - col["ee_pos"], axis=1, keepdims=True) * 1000.0
        e_ = R(np.hstack((col["ee_ref"], col["ee_pos"], err)))
        add(ch["/ee"], ns, [enc({"t": ti, "desired": e[0:3], "actual": e[3:6], "error_mm": e[6]})
                            for ti, e in zip(ts, e_)])
        plans = b["plans"]
        if isinstance(plans, np.ndarray):
            plan_l = np.round(plans, PLAN_DECIMALS).tolist()
        else:
            plan_l = [np.round(p, PLAN_DECIMALS).tolist() if p is not None else [] for p in plans]
        c_ = R(np.column_stack((x[:, 9], x[:, 10], col["controller_us"], col["tick_us"])))
        add(ch["/controller"], ns, [enc({
            "t": ti, "name": cn, "status": st, "solve_us": c[0], "refinements": c[1], "controller_us": c[2],
            "tick_us": c[3], "plan": pl}) for ti, c, st, cn, pl in zip(ts, c_, b["status"], b["ctrl"], plan_l)])
        from amc.control.frames import mats_to_euler

        h = len(self.horizons)
        fp = R(col["forecast_pos"].reshape(n, h, 3))
        fr = R(mats_to_euler(col["forecast_rot"].reshape(n * h, 3, 3)).reshape(n, h, 3))
        pu = R(col["predictor_us"][:, 0])
        hz = self.horizons
        add(ch["/predictor"], ns, [enc({"t": ti, "name": pn, "horizons": hz, "position": p, "rpy": q,
                                        "predictor_us": us})
                                   for ti, p, q, us, pn in zip(ts, fp, fr, pu, b["pred"])])
        self.rows += n

    def _sparse(self, b: dict[str, Any]) -> None:
        enc, add, ch = encode_json, self.w.add_messages, self.ch

        def ns(ts: Iterable[float]) -> list[int]:
            return [int(round(t * 1e9)) for t in ts]

        ev = b.get("events") or []
        if ev:
            add(ch["/events"], ns(e[0] for e in ev),
                [enc({"t": t, "kind": k, "text": s, "detail": d}) for t, k, s, d in ev])
        ph = b.get("phases") or []
        if ph:
            add(ch["/mission/phase"], ns(p[0] for p in ph), [enc({"t": t, "phase": p}) for t, p in ph])
        refs = b.get("refs") or []
        if refs:
            add(ch["/scene/reference"], ns(r[0] for r in refs),
                [enc({"t": t, "points": np.round(p, 5).tolist()}) for t, p in refs])
            if self.frames is not None:
                self.frames.references.extend(refs)
        f = b.get("frames")
        if f and len(f["t"]):
            from amc.control.frames import arm_base_pose

            plans = []
            for y, fpos, frot in zip(f["plan_y"], f["plan_fp"], f["plan_frot"]):
                if len(y):
                    o, rot = arm_base_pose(fpos, frot)
                    plans.append(np.einsum("nij,nj->ni", rot, y) + o)
                else:
                    plans.append(np.zeros((0, 3)))
            R6 = lambda v: np.round(v, 6).tolist()  # noqa: E731
            xp, xq, ee, er = R6(f["xpos"]), R6(f["xquat"]), R6(f["ee"]), R6(f["ee_ref"])
            add(ch["/scene/frame"], ns(f["t"]), [enc({
                "t": t, "body_position": xp[i], "body_orientation": xq[i], "ee": ee[i], "ee_desired": er[i],
                "forecast": R6(f["forecast"][i]), "plan": R6(plans[i])}) for i, t in enumerate(f["t"])])
            fr = self.frames
            if fr is not None:
                fr.t.extend(f["t"])
                fr.xpos.extend(f["xpos"])
                fr.xquat.extend(f["xquat"])
                fr.ee.extend(f["ee"])
                fr.ee_ref.extend(f["ee_ref"])
                fr.forecast.extend(f["forecast"])
                fr.plan.extend(plans)

    def finish(self, scene: bool = True) -> dict[str, Any]:
        """Write the summary and, if asked and configured, scene.viser. Returns sizes and times."""
        import time

        self.w.finish()
        info: dict[str, Any] = {"rows": self.rows, "mcap_bytes": os.path.getsize(self.w.path)}
        if scene and self.scene is not None and self.frames is not None and self.frames.t:
            from types import SimpleNamespace

            t0 = time.perf_counter()
            ws = self.scene.get("workspace")
            ws = SimpleNamespace(points=ws[0], density=ws[1]) if ws is not None else None
            p = write_scene(self.scene["path"], self.scene["model"], self.frames, ws, self.scene["hover"],
                            self.scene["yaw"])
            info["scene_s"] = time.perf_counter() - t0
            info["scene_bytes"] = os.path.getsize(p)
        return info


