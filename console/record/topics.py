"""The session recording's MCAP topics: their JSON schemas and the encoder that turns blocks of
telemetry rows into messages (and collects the scene frames that scene.viser plays)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from amc.console.record.foxglove import FOXGLOVE_TOPICS, PATHS_HZ, FoxgloveScene, foxglove_schemas, log_message
from amc.console.record.mcap_io import McapWriter, encode_json
from amc.console.record.scene_file import SceneFrames, write_scene

# ---------------------------------------------------------------------------- the session's topics
DECIMALS = 7
"""Numbers are rounded to this many decimals (0.1 um, 0.1 urad; shorter JSON)."""
PLAN_DECIMALS = 4
"""The MPC plan's accelerations are rounded to 0.1 mm/s^2."""

_num = {"type": ["number", "null"]}
"""A number, or null: msgspec writes NaN (no value this tick) as JSON null."""
_vec3 = {"type": "array", "items": _num, "minItems": 3, "maxItems": 3}
_vec4 = {"type": "array", "items": _num, "minItems": 4, "maxItems": 4}
_str = {"type": "string"}
_pts = {"type": "array", "items": _vec3}


def _obj(title: str, props: dict[str, Any], doc: dict[str, str] | None = None) -> dict[str, Any]:
    p = {}
    for k, v in props.items():
        v = dict(v)
        if doc and k in doc:
            v["description"] = doc[k]
        p[k] = v
    return {"title": title, "type": "object", "properties": p, "required": list(p)}


TOPICS: dict[str, tuple[str, dict[str, Any], str]] = {
    "/uav/state": ("amc.UavState", _obj("amc.UavState", {
        "t": _num,
        "true": _obj("true", {"position": _vec3, "orientation": _vec4, "linear_velocity": _vec3,
                              "angular_velocity": _vec3},
                     {"position": "m world", "orientation": "wxyz world-from-body", "linear_velocity": "m/s world",
                      "angular_velocity": "rad/s body (FLU)"}),
        "measured": _obj("measured", {"position": _vec3, "rpy": _vec3, "linear_velocity": _vec3,
                                      "angular_velocity": _vec3, "imu_roll_pitch": {"type": "array", "items": _num}},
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
"""Topic -> (schema name, JSON schema, what and when). Log times are simulated time [ns]. The
Foxglove-native topics (/tf, /scene, /scene/paths, /log) are console/record/foxglove.py's.

NaN (no value this tick) is written as JSON null, so numbers are {"type": ["number", "null"]};
Foxglove's and Lichtblick's JSON schema parser takes neither type lists nor arrays of arrays, so
they show these topics' raw messages only as `/plot`'s flat numbers (PLOT_TOPIC)."""

PLOT_FIELDS = ("ee_error_mm", "ee_error_x_mm", "ee_error_y_mm", "ee_error_z_mm", "uav_hover_error_mm",
               "uav_hover_error_x_mm", "uav_hover_error_y_mm", "uav_hover_error_z_mm", "qp_solve_us", "controller_us",
               "predictor_us", "tick_us")
"""/plot's numbers, in this order after `t`."""
_PLOT_DOC = {
    "t": "s simulated", "ee_error_mm": "mm, |end-effector actual - desired|", "ee_error_x_mm": "mm, actual x - desired x",
    "ee_error_y_mm": "mm, actual y - desired y", "ee_error_z_mm": "mm, actual z - desired z",
    "uav_hover_error_mm": "mm, |UAV true position - the mission's hover setpoint|",
    "uav_hover_error_x_mm": "mm, UAV x - hover x", "uav_hover_error_y_mm": "mm, UAV y - hover y",
    "uav_hover_error_z_mm": "mm, UAV z - hover z", "qp_solve_us": "us, the tick's QP solves (absent without a QP)",
    "controller_us": "us wall time of the controller", "predictor_us": "us wall time of update + forecast",
    "tick_us": "us wall time of the tick",
}
PLOT_TOPIC = ("/plot", "amc.Plot", {
    "title": "amc.Plot", "type": "object",
    "properties": {k: {"type": "number", "description": _PLOT_DOC[k]} for k in ("t",) + PLOT_FIELDS},
    "required": ["t"]}, "control rate: flat numbers for plots (Foxglove reads them); a field is absent when NaN")
"""(topic, schema name, JSON schema, what and when) of the flat plot topic: every field a plain
number, so Foxglove's parser takes it; a value that is NaN is left out of that message."""



class TelemetryEncoder:
    """Turns the recorder's blocks into TOPICS messages, one chunk per block, and builds
    scene.viser at the end. Runs in the writer process (ProcessSink) or inline (InlineSink).

    Args:
        path: telemetry.mcap.
        meta: {'spec': Telemetry.SPEC (name -> width), 'horizons': PREDICTION_HORIZONS,
            'metadata': {name: {key: str}}, 'carry': the angular rates (6,) before the first row,
            'scene': None or {'path', 'model' (MjModel), 'workspace': (points, density) or None,
            'hover', 'yaw', 'body_names'}, 'foxglove': None or {'model', 'workspace', 'hover', 'yaw',
            'body_names'} (the geometry of /scene and the frames of /tf), 'hover': the hover setpoint
            at the start [m]}. A block's 'hovers' [(t, hover)] are later changes of the setpoint.
    """

    def __init__(self, path: Path | str, meta: dict[str, Any]) -> None:
        self.w = McapWriter(path)
        self.ch: dict[str, int] = {}
        for topic, (name, schema, doc) in TOPICS.items():
            sid = self.w.add_schema(name, schema)
            self.ch[topic] = self.w.add_channel(topic, sid, metadata={"doc": doc})
        topic, name, schema, doc = PLOT_TOPIC
        self.ch[topic] = self.w.add_channel(topic, self.w.add_schema(name, schema), metadata={"doc": doc})
        fox = foxglove_schemas()
        fox_sid = {name: self.w.add_schema(name, encode_json(fox[name])) for name in
                   dict.fromkeys(n for n, _ in FOXGLOVE_TOPICS.values())}
        for topic, (name, doc) in FOXGLOVE_TOPICS.items():
            self.ch[topic] = self.w.add_channel(topic, fox_sid[name], metadata={"doc": doc})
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
        fx = meta.get("foxglove")
        self.fox = FoxgloveScene(fx["model"], list(fx["body_names"]), fx.get("workspace"), tuple(fx["hover"]),
                                 float(fx["yaw"]), tuple(fx.get("hidden", ()))) if fx is not None else None
        self._next_paths = -np.inf
        self.hover_t: list[float] = [-np.inf]
        self.hover_v: list[np.ndarray] = [np.asarray(meta.get("hover", (np.nan,) * 3), float)]
        self.rows = 0

    def write(self, block: dict[str, Any]) -> None:
        """Encode one block and flush it as one chunk."""
        if block.get("tel") is not None and len(block["tel"]):
            self._rows(block)
        self._sparse(block)
        self.w.flush()

    def _rows(self, b: dict[str, Any]) -> None:
        for t_h, h in b.get("hovers") or []:
            self.hover_t.append(float(t_h))
            self.hover_v.append(np.asarray(h, float))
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
        hover = np.asarray(self.hover_v)[np.searchsorted(self.hover_t, t, side="right") - 1]
        hov = (col["uav_pos"] - hover) * 1000.0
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
        dev = (col["ee_pos"] - col["ee_ref"]) * 1000.0
        err = np.linalg.norm(dev, axis=1, keepdims=True)
        e_ = R(np.hstack((col["ee_ref"], col["ee_pos"], err)))
        add(ch["/ee"], ns, [enc({"t": ti, "desired": e[0:3], "actual": e[3:6], "error_mm": e[6]})
                            for ti, e in zip(ts, e_)])
        flat = np.hstack((err, dev, np.linalg.norm(hov, axis=1, keepdims=True), hov, x[:, 9:10], col["controller_us"],
                          col["predictor_us"], col["tick_us"]))
        add(ch["/plot"], ns, self._plot_rows(ts, np.round(flat, 4)))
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

    @staticmethod
    def _plot_rows(ts: list[float], flat: np.ndarray) -> list[bytes]:
        """/plot messages: PLOT_FIELDS of each row; a field that is NaN this tick is left out
        (Foxglove's JSON schema parser takes no "null" type, and JSON has no NaN)."""
        keys = PLOT_FIELDS
        ok = np.isfinite(flat)
        rows = flat.tolist()
        if ok.all():
            return [encode_json(dict(zip(keys, r), t=t)) for t, r in zip(ts, rows)]
        okl = ok.tolist()
        return [encode_json({"t": t, **{k: v for k, v, g in zip(keys, r, o) if g}}) for t, r, o in zip(ts, rows, okl)]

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
        logs = sorted([(t, k, s) for t, k, s, _ in ev] + [(t, "phase", p) for t, p in ph], key=lambda e: e[0])
        if logs:
            add(ch["/log"], ns(e[0] for e in logs), [enc(log_message(*e)) for e in logs])
        refs = b.get("refs") or []
        if refs:
            add(ch["/scene/reference"], ns(r[0] for r in refs),
                [enc({"t": t, "points": np.round(p, 5).tolist()}) for t, p in refs])
            if self.frames is not None:
                self.frames.references.extend(refs)
            if self.fox is not None:   # the whole scene again: a seek restores only a topic's last message
                add(ch["/scene"], ns(r[0] for r in refs), [enc(self.fox.scene(t, p)) for t, p in refs])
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
            if self.fox is not None:
                self._foxglove_frames(f, plans)
            fr = self.frames
            if fr is not None:
                fr.t.extend(f["t"])
                fr.xpos.extend(f["xpos"])
                fr.xquat.extend(f["xquat"])
                fr.ee.extend(f["ee"])
                fr.ee_ref.extend(f["ee_ref"])
                fr.forecast.extend(f["forecast"])
                fr.plan.extend(plans)

    def _foxglove_frames(self, f: dict[str, Any], plans: list[np.ndarray]) -> None:
        """/tf for every scene frame, /scene/paths at PATHS_HZ."""
        fox, add, ch = self.fox, self.w.add_messages, self.ch
        assert fox is not None
        ns = [int(round(t * 1e9)) for t in f["t"]]
        xpos, xquat, ee_ref = np.round(f["xpos"], 6), np.round(f["xquat"], 6), np.round(f["ee_ref"], 6)
        fc = [np.round(np.asarray(p, float), 6) for p in f["forecast"]]
        plans = [np.round(p, 6) for p in plans]
        add(ch["/tf"], ns, [encode_json(fox.transforms(t, xpos[i], xquat[i], ee_ref[i], fc[i],
                                                       np.asarray(f["plan_frot"][i]), plans[i]))
                            for i, t in enumerate(f["t"])])
        pt, pm = [], []
        for i, t in enumerate(f["t"]):
            if t + 1e-9 >= self._next_paths:   # on a grid of 1 / PATHS_HZ, like the scene frames
                self._next_paths = (np.floor(t * PATHS_HZ + 1e-9) + 1.0) / PATHS_HZ
                pt.append(ns[i])
                pm.append(encode_json(fox.paths(t, fc[i], plans[i])))
        add(ch["/scene/paths"], pt, pm)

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
                            self.scene["yaw"], self.scene.get("hidden", ()))
            info["scene_s"] = time.perf_counter() - t0
            info["scene_bytes"] = os.path.getsize(p)
        return info


