"""Reading a session folder back: its telemetry as numpy arrays, the changes made in flight, and
the folder as a zip for the console's Download button."""

from __future__ import annotations

import io
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from amc.console.record.mcap_io import read_mcap

__all__ = ["zip_folder", "read_telemetry", "read_changes"]


def zip_folder(folder: Path) -> bytes:
    """A folder's files as one zip (deflated; the folder name as the top directory)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=6) as z:
        for p in sorted(folder.rglob("*")):
            if p.is_file():
                z.write(p, arcname=f"{folder.name}/{p.relative_to(folder)}")
    return buf.getvalue()


# ------------------------------------------------------------------------------ reading back
_TELEMETRY_FIELDS = {
    # Telemetry-like name: (topic, field, width)
    "t": ("/uav/state", "t"), "uav_pos": ("/uav/state", "true.position"), "uav_quat": ("/uav/state", "true.orientation"),
    "uav_vel": ("/uav/state", "true.linear_velocity"), "uav_omega": ("/uav/state", "true.angular_velocity"),
    "uav_pos_meas": ("/uav/state", "measured.position"), "uav_rpy_meas": ("/uav/state", "measured.rpy"),
    "uav_vel_meas": ("/uav/state", "measured.linear_velocity"), "gyro": ("/uav/state", "measured.angular_velocity"),
    "imu_rp": ("/uav/state", "measured.imu_roll_pitch"), "rotor_cmd": ("/uav/state", "rotor_thrust_cmd"),
    "wind": ("/uav/state", "wind"), "drag": ("/uav/state", "drag"),
    "q": ("/arm/joints", "position"), "qd": ("/arm/joints", "velocity"), "q_meas": ("/arm/joints", "measured"),
    "q_cmd": ("/arm/joints", "command"), "servo_target": ("/arm/joints", "servo_target"),
    "gripper": ("/arm/joints", "gripper"), "gripper_cmd": ("/arm/joints", "gripper_command"),
    "ee_ref": ("/ee", "desired"), "ee_pos": ("/ee", "actual"), "ee_err_mm": ("/ee", "error_mm"),
    "solve_us": ("/controller", "solve_us"), "refinements": ("/controller", "refinements"),
    "controller_us": ("/controller", "controller_us"), "tick_us": ("/controller", "tick_us"),
    "qp_status": ("/controller", "status"), "controller": ("/controller", "name"),
    "forecast_pos": ("/predictor", "position"), "forecast_rpy": ("/predictor", "rpy"),
    "predictor_us": ("/predictor", "predictor_us"), "predictor": ("/predictor", "name"),
}


def read_telemetry(path: Path | str) -> dict[str, Any]:
    """telemetry.mcap (complete or cut short) as numpy arrays named like `Telemetry`'s signals
    (plus uav_omega, uav_vel_meas, gyro, ee_err_mm, solve_us, qp_status, controller, ...), one row
    per recorded tick, rows shared by every control-rate topic (the shortest wins when a file was
    cut inside a flush). forecast_pos / forecast_rpy have shape (n, 4, 3). Also: 'events' (list of
    dicts), 'phases' (list of (t, phase)), 'truncated' (bool), 'metadata'."""
    topics = {tp for tp, _ in _TELEMETRY_FIELDS.values()} | {"/events", "/mission/phase"}
    d = read_mcap(path, topics=topics, keep_messages=("/events", "/mission/phase"))   # not the scene's
    n = min((d.counts.get(tp, 0) for tp in ("/uav/state", "/arm/joints", "/ee", "/controller", "/predictor")),
            default=0)
    out: dict[str, Any] = {}
    for name, (topic, fld) in _TELEMETRY_FIELDS.items():
        col = d.topics.get(topic, {}).get(fld)
        if col is None:
            out[name] = np.zeros((0,))
            continue
        out[name] = col[:n] if isinstance(col, np.ndarray) else np.asarray(col[:n], float)
    plan = d.topics.get("/controller", {}).get("plan")
    out["plan"] = plan[:n] if plan is not None else []
    out["events"] = d.messages.get("/events", [])
    out["phases"] = [(m["t"], m["phase"]) for m in d.messages.get("/mission/phase", [])]
    out["truncated"] = d.truncated
    out["metadata"] = d.metadata
    return out


def read_changes(folder: Path | str) -> list[dict[str, Any]]:
    """changes.toml of a session folder (empty if none)."""
    import tomllib

    p = Path(folder) / "changes.toml"
    if not p.is_file():
        return []
    return list(tomllib.loads(p.read_text()).get("changes", []))


# ------------------------------------------------------------------------------ benchmark
