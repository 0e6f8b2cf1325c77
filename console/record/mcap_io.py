"""MCAP telemetry files: a lean writer for batched JSON rows and a reader back to numpy.

Files are standard MCAP (https://mcap.dev) with JSON messages described by JSON schemas (what
Foxglove shows of them: console/record/topics.py). Every record type is the `mcap` package's (`mcap.records`);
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
import struct
import zlib
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Iterable

import numpy as np

try:   # a dependency of viser; 10x faster than the standard library on float arrays
    import msgspec

    encode_json_fast = msgspec.json.Encoder().encode
    decode_json = msgspec.json.Decoder().decode
except ImportError:  # pragma: no cover - viser brings msgspec
    import json

    def encode_json_fast(obj: Any) -> bytes:
        return json.dumps(obj, allow_nan=True).replace("NaN", "null").encode()

    decode_json = json.loads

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

__all__ = ["McapWriter", "McapData", "read_mcap", "encode_json", "decode_json", "MAGIC"]

MAGIC = b"\x89MCAP0\r\n"
_MSG_HEAD = struct.Struct("<BQHIQQ")   # opcode, record length, channel id, sequence, log time, publish time
_ZSTD_LEVEL = 1


def encode_json(obj: Any) -> bytes:
    """Compact JSON of plain Python values (NaN and infinities become null)."""
    return encode_json_fast(obj)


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
                        schemas[rec.id] = decode_json(rec.data) if rec.data else {}
                    except ValueError:
                        schemas[rec.id] = {}
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec.topic
                    schema_of[rec.topic] = schemas.get(rec.schema_id, {})
                elif isinstance(rec, Message):
                    topic = channels.get(rec.channel_id)
                    if topic is None or (want is not None and topic not in want):
                        continue
                    rows[topic].append(decode_json(rec.data))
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


