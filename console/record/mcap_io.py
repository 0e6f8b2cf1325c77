"""MCAP telemetry files: a lean writer for batched JSON rows and a reader back to numpy.

Files are standard MCAP (https://mcap.dev) with JSON messages described by JSON schemas, so
Foxglove and PlotJuggler open them. Every record type is the `mcap` package's (`mcap.records`);
only the hot path differs from `mcap.writer.Writer`: a flush packs a whole block of rows (one
message per row and topic) into one zstd chunk with `struct`, about 1 us a message instead of
the library writer's ~5 us (measured: at 500 Hz and five topics that difference alone was 6 % of
the control loop's time).

Layout, so a file cut short (SIGKILL, power loss) still reads up to its last flush:

    magic, Header, every Schema and Channel record (outside chunks, first),
    per flush: Metadata records written since, then one Chunk + its MessageIndex records,
    at `finish`: DataEnd, the summary (schemas, channels, statistics, chunk and metadata
    indexes, summary offsets), Footer, magic.

`read_mcap` streams the records (it never needs the summary), stops at the first incomplete
record and reports `truncated`.
"""

from __future__ import annotations

import os
import queue
import struct
import threading
import zlib
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Iterable

import numpy as np

from amc.console.record.scene_file import SceneFrames, write_scene

try:   # a dependency of viser; 10x faster than the standard library on float arrays
    import msgspec

    _encode_json = msgspec.json.Encoder().encode
    _decode_json = msgspec.json.Decoder().decode
except ImportError:  # pragma: no cover - viser brings msgspec
    import json

    def _encode_json(obj: Any) -> bytes:
        return json.dumps(obj, allow_nan=True).replace("NaN", "null").encode()

    _decode_json = json.loads

import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.stream_reader import StreamReader

__all__ = ["McapWriter", "McapData", "read_mcap", "encode_json", "MAGIC", "TOPICS", "TelemetryEncoder",
           "InlineSink", "ProcessSink", "SinkError"]

MAGIC = b"\x89MCAP0\r\n"
_MSG_HEAD = struct.Struct("<BQHIQQ")   # opcode, record length, channel id, sequence, log time, publish time
_ZSTD_LEVEL = 1


def encode_json(obj: Any) -> bytes:
    """Compact JSON of plain Python values (NaN and infinities become null)."""
    return _encode_json(obj)


class McapWriter:
    """Writes one MCAP file. Not thread-safe: one owner thread calls everything.

    Args:
        path: the file (created or truncated).
        profile: MCAP profile string ('' for plain JSON).
    """

    def __init__(self, path: Path | str, profile: str = "") -> None:
        self.path = Path(path)
        self._f: IO[bytes] = open(self.path, "wb")
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._counts: dict[int, int] = defaultdict(int)
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._pending: list[bytes] = []      # message records of the chunk being built
        self._pending_index: dict[int, list[tuple[int, int]]] = defaultdict(list)
        self._pending_size = 0
        self._t0: int | None = None
        self._t1 = 0
        self._n_messages = 0
        self._n_metadata = 0
        self._n_chunks = 0
        self._finished = False
        self._f.write(MAGIC)
        self._write_record(Header(profile=profile, library="amc console/mcap_io"))

    # -- records -----------------------------------------------------------------------------------
    def _write_record(self, rec: Any) -> None:
        b = RecordBuilder()
        rec.write(b)
        self._f.write(b.end())

    def add_schema(self, name: str, schema: dict[str, Any] | bytes, encoding: str = "jsonschema") -> int:
        """Register a schema (a JSON schema dict for JSON channels). Returns its id."""
        sid = len(self._schemas) + 1
        data = schema if isinstance(schema, bytes) else encode_json(schema)
        rec = Schema(id=sid, name=name, encoding=encoding, data=data)
        self._schemas[sid] = rec
        self._write_record(rec)
        return sid

    def add_channel(self, topic: str, schema_id: int, message_encoding: str = "json",
                    metadata: dict[str, str] | None = None) -> int:
        """Register a channel on a topic. Returns its id."""
        cid = len(self._channels) + 1
        rec = Channel(id=cid, topic=topic, message_encoding=message_encoding, schema_id=schema_id,
                      metadata=dict(metadata or {}))
        self._channels[cid] = rec
        self._write_record(rec)
        return cid

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A Metadata record (string key-value pairs), written at once."""
        offset = self._f.tell()
        b = RecordBuilder()
        Metadata(name=name, metadata={str(k): str(v) for k, v in data.items()}).write(b)
        raw = b.end()
        self._f.write(raw)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(raw), name=name))
        self._n_metadata += 1

    def add_messages(self, channel_id: int, log_times_ns: Iterable[int], payloads: Iterable[bytes]) -> None:
        """Queue messages (publish time = log time) for the next chunk."""
        pend, idx = self._pending, self._pending_index[channel_id]
        seq = self._counts[channel_id]
        size = self._pending_size
        pack = _MSG_HEAD.pack
        n = 0
        t_lo, t_hi = None, self._t1
        for t, data in zip(log_times_ns, payloads):
            t = int(t)
            idx.append((t, size))
            rec = pack(Opcode.MESSAGE, 22 + len(data), channel_id, seq + n, t, t)
            pend.append(rec)
            pend.append(data)
            size += 31 + len(data)
            n += 1
            if t_lo is None or t < t_lo:
                t_lo = t
            if t > t_hi:
                t_hi = t
        if n == 0:
            return
        self._pending_size = size
        self._counts[channel_id] = seq + n
        self._n_messages += n
        self._t1 = t_hi
        if self._t0 is None or t_lo < self._t0:
            self._t0 = t_lo

    def flush(self) -> None:
        """Write the queued messages as one chunk and flush the file to the OS (which keeps it
        if the process is killed; no fsync)."""
        if self._pending:
            self._write_chunk()
        self._f.flush()

    def _write_chunk(self) -> None:
        raw = b"".join(self._pending)
        comp = zstandard.ZstdCompressor(level=_ZSTD_LEVEL).compress(raw)
        starts = [i[0][0] for i in self._pending_index.values() if i]
        ends = [max(t for t, _ in i) for i in self._pending_index.values() if i]
        chunk = Chunk(compression="zstd", data=comp, message_start_time=min(starts), message_end_time=max(ends),
                      uncompressed_crc=zlib.crc32(raw), uncompressed_size=len(raw))
        start = self._f.tell()
        b = RecordBuilder()
        chunk.write(b)
        chunk_bytes = b.end()
        offsets: dict[int, int] = {}
        b = RecordBuilder()
        pos = start + len(chunk_bytes)
        for cid, records in self._pending_index.items():
            if not records:
                continue
            offsets[cid] = pos + b.count
            MessageIndex(channel_id=cid, records=records).write(b)
        index_bytes = b.end()
        self._f.write(chunk_bytes + index_bytes)   # one write: an interrupt never splits a record
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=chunk.message_start_time, message_end_time=chunk.message_end_time,
            chunk_start_offset=start, chunk_length=len(chunk_bytes), message_index_offsets=offsets,
            message_index_length=len(index_bytes), compression="zstd", compressed_size=len(comp),
            uncompressed_size=len(raw)))
        self._n_chunks += 1
        self._pending = []
        self._pending_index = defaultdict(list)
        self._pending_size = 0

    def finish(self) -> None:
        """Write the last chunk, the summary and the footer, and close the file."""
        if self._finished:
            return
        self.flush()
        f = self._f
        self._write_record(DataEnd(data_section_crc=0))
        summary_start = f.tell()
        b = RecordBuilder()
        groups: list[SummaryOffset] = []

        def group(opcode: Opcode, records: Iterable[Any]) -> None:
            g0 = b.count
            for r in records:
                r.write(b)
            if b.count > g0:
                groups.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + g0,
                                            group_length=b.count - g0))

        group(Opcode.SCHEMA, self._schemas.values())
        group(Opcode.CHANNEL, self._channels.values())
        stats = Statistics(
            message_count=self._n_messages, schema_count=len(self._schemas), channel_count=len(self._channels),
            attachment_count=0, metadata_count=self._n_metadata, chunk_count=self._n_chunks,
            message_start_time=self._t0 or 0, message_end_time=self._t1,
            channel_message_counts=dict(self._counts))
        group(Opcode.STATISTICS, [stats])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        offset_start = summary_start + b.count
        for g in groups:
            g.write(b)
        summary = b.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, offset_start), crc)
        f.write(summary)
        self._write_record(Footer(summary_start=summary_start, summary_offset_start=offset_start, summary_crc=crc))
        f.write(MAGIC)
        f.flush()
        f.close()
        self._finished = True

    def close(self) -> None:
        """Close without a summary (the file then reads as truncated after its last flush)."""
        if not self._finished:
            self._finished = True
            try:
                self._f.close()
            except OSError:
                pass

    @property
    def size(self) -> int:
        """Bytes written so far."""
        return self._f.tell() if not self._f.closed else os.path.getsize(self.path)


# ---------------------------------------------------------------------------- reading
@dataclass
class McapData:
    """What `read_mcap` recovered."""

    topics: dict[str, dict[str, Any]]
    """Per topic, per flattened field ('true.position', 'status', ...): numpy arrays with one row per
    message (numbers as float arrays, NaN where the file had null; strings as object arrays;
    other values as lists)."""
    messages: dict[str, list[dict[str, Any]]]
    """Per topic, the decoded messages (only for topics listed in `keep_messages`)."""
    log_time_ns: dict[str, np.ndarray]
    """Per topic, the messages' log times [ns]."""
    metadata: dict[str, dict[str, str]]
    """Metadata records by name (the last of each name)."""
    schemas: dict[str, dict[str, Any]]
    """JSON schema per topic."""
    truncated: bool = False
    """The file ended before its footer (the writer did not finish): data up to the last flush."""
    error: str = ""
    """Why reading stopped early, if it did."""
    counts: dict[str, int] = field(default_factory=dict)
    """Messages read per topic."""

    def __getitem__(self, topic: str) -> dict[str, Any]:
        return self.topics[topic]


def _flatten(msg: dict[str, Any], prefix: str, out: dict[str, Any]) -> None:
    for k, v in msg.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            _flatten(v, key + ".", out)
        else:
            out[key] = v


def _columns(rows: list[dict[str, Any]]) -> dict[str, Any]:
    flat: list[dict[str, Any]] = []
    for r in rows:
        d: dict[str, Any] = {}
        _flatten(r, "", d)
        flat.append(d)
    keys: dict[str, None] = {}
    for d in flat:
        for k in d:
            keys.setdefault(k, None)
    out: dict[str, Any] = {}
    for k in keys:
        vals = [d.get(k) for d in flat]
        sample = next((v for v in vals if v is not None), None)
        if isinstance(sample, str):
            out[k] = np.array(["" if v is None else v for v in vals], dtype=object)
            continue
        try:
            out[k] = np.array(vals, dtype=float)
        except (TypeError, ValueError):   # ragged or mixed: keep the Python values
            out[k] = vals
    return out


def read_mcap(path: Path | str, topics: Iterable[str] | None = None,
              keep_messages: Iterable[str] = ()) -> McapData:
    """Read a telemetry MCAP file (complete or cut short) into numpy columns.

    Args:
        path: the .mcap file.
        topics: only these topics (default: all).
        keep_messages: topics whose decoded messages are also returned as dicts (events).
    """
    want = set(topics) if topics is not None else None
    keep = set(keep_messages)
    channels: dict[int, str] = {}
    schemas: dict[int, dict[str, Any]] = {}
    schema_of: dict[str, dict[str, Any]] = {}
    rows: dict[str, list[dict[str, Any]]] = defaultdict(list)
    times: dict[str, list[int]] = defaultdict(list)
    metadata: dict[str, dict[str, str]] = {}
    truncated, error, footer = False, "", False
    with open(path, "rb") as f:
        reader = StreamReader(f, skip_magic=False, validate_crcs=True)
        try:
            for rec in reader.records:
                if isinstance(rec, Schema):
                    try:
                        schemas[rec.id] = _decode_json(rec.data) if rec.data else {}
                    except ValueError:
                        schemas[rec.id] = {}
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec.topic
                    schema_of[rec.topic] = schemas.get(rec.schema_id, {})
                elif isinstance(rec, Message):
                    topic = channels.get(rec.channel_id)
                    if topic is None or (want is not None and topic not in want):
                        continue
                    rows[topic].append(_decode_json(rec.data))
                    times[topic].append(rec.log_time)
                elif isinstance(rec, Metadata):
                    metadata[rec.name] = dict(rec.metadata)
                elif isinstance(rec, Footer):
                    footer = True
        except Exception as exc:  # a record cut short: everything before it is good
            truncated, error = True, f"{type(exc).__name__}: {exc}"
    if not footer:
        truncated = True
    out = {t: _columns(r) for t, r in rows.items()}
    return McapData(topics=out, messages={t: rows[t] for t in keep if t in rows},
                    log_time_ns={t: np.array(v, dtype=np.int64) for t, v in times.items()}, metadata=metadata,
                    schemas=schema_of, truncated=truncated, error=error, counts={t: len(r) for t, r in rows.items()})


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


# ---------------------------------------------------------------------------- sinks
class SinkError(OSError):
    """The writer failed (its message says why)."""


class InlineSink:
    """The encoder in the calling thread (tests, or where no process may be started)."""

    def __init__(self, path: Path | str, meta: dict[str, Any]) -> None:
        self.enc = TelemetryEncoder(path, meta)

    def send(self, block: dict[str, Any]) -> None:
        self.enc.write(block)

    def check(self) -> None:
        """Raise SinkError if the writer has failed (never for the inline sink: it raises at once)."""

    def finish(self, scene: bool = True, timeout: float = 600.0) -> dict[str, Any]:
        return self.enc.finish(scene)

    def close(self) -> None:
        try:
            self.enc.w.close()
        except Exception:
            pass


def _writer_main(conn: Any, path: str, meta: dict[str, Any]) -> None:
    """The writer process: blocks in, chunks out; on EOF (the recording process died) it still
    finishes the file and the scene."""
    import signal
    import time

    signal.signal(signal.SIGINT, signal.SIG_IGN)   # Ctrl-C is the recording process's to handle
    try:
        enc = TelemetryEncoder(path, meta)
        conn.send(("ready", None))
    except Exception as exc:
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
        return
    scene = True
    while True:
        try:
            kind, payload = conn.recv()
        except (EOFError, OSError):   # the parent is gone: keep what it sent
            kind, payload = "finish", {"scene": True}
        try:
            if kind == "block":
                enc.write(payload)
                continue
            scene = bool(payload.get("scene", True))
            cpu = time.process_time()
            info = enc.finish(scene)
            info["writer_cpu_s"] = cpu        # the writer's CPU time for the telemetry [s]
            info["writer_cpu_total_s"] = time.process_time()   # with the summary and the scene
            try:
                conn.send(("done", info))
            except OSError:
                pass
            return
        except Exception as exc:
            try:
                conn.send(("error", f"{type(exc).__name__}: {exc}"))
            except OSError:
                pass
            enc.w.close()
            return


class ProcessSink:
    """The encoder in a separate process (multiprocessing 'spawn'): the control loop only
    hands over blocks of numbers (pickled through a pipe by a sender thread) while encoding,
    compression, disk writes and the scene build run on another core. Failures (the file
    cannot be opened, a full disk) come back as SinkError from `send`, `check` or `finish`."""

    def __init__(self, path: Path | str, meta: dict[str, Any], timeout: float = 60.0) -> None:
        import multiprocessing as mp
        import signal

        ctx = mp.get_context("spawn")
        self.conn, child = ctx.Pipe(duplex=True)
        self.proc = ctx.Process(target=_writer_main, args=(child, str(path), meta), name="amc-recorder",
                                daemon=True)
        main = threading.current_thread() is threading.main_thread()
        old = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
        try:   # the child starts with SIGINT ignored (Python then installs no KeyboardInterrupt handler)
            self.proc.start()
        finally:
            if main:
                signal.signal(signal.SIGINT, old)
        child.close()
        self.error: str | None = None
        self._done: dict[str, Any] | None = None
        self._ready_timeout = timeout
        self._ready = threading.Event()
        # a sender thread waits for the writer to be ready, then pickles and writes each block to
        # the pipe: neither the writer's start-up (~1 s of imports) nor a busy writer blocks a tick
        self._queue: queue.Queue[Any] = queue.Queue()
        self._sender = threading.Thread(target=self._send_loop, name="amc-recorder-send", daemon=True)
        self._sender.start()

    def _wait_ready(self) -> None:
        try:
            if not self.conn.poll(self._ready_timeout):
                self.error = f"the recorder's writer process did not start within {self._ready_timeout:g} s"
                return
            kind, payload = self.conn.recv()
        except (EOFError, OSError) as exc:
            self.error = f"the recorder's writer process did not start ({exc})"
            return
        if kind != "ready":
            self.error = str(payload)

    def _send_loop(self) -> None:
        self._wait_ready()
        self._ready.set()
        while True:
            item = self._queue.get()
            try:
                if item is None:
                    return
                if self.error is None:
                    self.conn.send(item)
            except (OSError, EOFError, ValueError) as exc:
                self.error = self.error or f"the recorder's writer process is gone ({exc})"
            finally:
                self._queue.task_done()

    def _poll(self) -> None:
        if not self._ready.is_set():   # the sender thread owns the pipe's reading end until then
            return
        while self.error is None:
            try:
                if not self.conn.poll():
                    break
                kind, payload = self.conn.recv()
            except (EOFError, OSError):
                self.error = "the recorder's writer process ended unexpectedly"
                break
            if kind == "error":
                self.error = str(payload)
            elif kind == "done":
                self._done = dict(payload)

    def check(self) -> None:
        """Raise SinkError if the writer has reported a failure."""
        self._poll()
        if self.error is not None:
            raise SinkError(self.error)

    def send(self, block: dict[str, Any]) -> None:
        """Queue a block for the writer (returns at once)."""
        self.check()
        self._queue.put(("block", block))

    def finish(self, scene: bool = True, timeout: float = 600.0) -> dict[str, Any]:
        """Ask the writer to finish (summary, scene.viser) and wait for it."""
        self._queue.put(("finish", {"scene": scene}))
        self._queue.put(None)
        self._sender.join(timeout)
        try:
            while True:
                self.check()
                if self._done is not None:
                    return self._done
                if not self.conn.poll(timeout):
                    raise SinkError(f"the recorder's writer did not finish within {timeout:g} s")
        finally:
            self.close()

    def close(self) -> None:
        sender = getattr(self, "_sender", None)
        if sender is not None and sender.is_alive():
            self._queue.put(None)
            sender.join(5.0)
        try:
            self.conn.close()
        except OSError:
            pass
        self.proc.join(5.0)
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(2.0)
