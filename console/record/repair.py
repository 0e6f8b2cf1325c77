"""`amc recording repair DIR`: give an MCAP file that was cut short its summary back.

A recording whose writer process was killed (SIGKILL to the whole process group, a lost machine)
ends after its last flushed chunk, without the summary and footer the `mcap` package's
`make_reader` needs. Its records up to the cut are intact (each chunk is written in one call and
carries a CRC), so the repair streams them and writes them again, in order and with the same
schemas, channels, metadata and log times, into a complete file. The cut-short original is kept
beside it as `telemetry.mcap.truncated`: nothing is lost, and repairing twice changes nothing.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from mcap.records import Channel, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from amc.console.record.mcap_io import McapWriter

__all__ = ["RepairError", "RepairResult", "repair_recording"]

FLUSH_MESSAGES = 20000
"""Messages per chunk of the repaired file."""


class RepairError(ValueError):
    """A path that holds no recording to repair; the message says which and why."""


@dataclass
class RepairResult:
    path: Path
    """The telemetry file (repaired, or found complete)."""
    repaired: bool
    """False when the file already had its summary."""
    messages: dict[str, int] = field(default_factory=dict)
    """Messages kept per topic."""
    backup: Path | None = None
    """The original, cut-short file."""
    cut: str = ""
    """Why the original's stream ended (its last record cut short), empty if it ended cleanly."""


def _telemetry_path(path: Path) -> Path:
    p = Path(path)
    if p.is_dir():
        p = p / "telemetry.mcap"
    if not p.is_file():
        raise RepairError(f"recording = {str(path)!r}: no telemetry.mcap there")
    return p


def _complete(p: Path) -> bool:
    """Whether the file ends with a footer and summary that the `mcap` package reads."""
    from mcap.reader import make_reader

    try:
        with open(p, "rb") as f:
            return make_reader(f).get_summary() is not None
    except Exception:
        return False


def repair_recording(path: Path | str) -> RepairResult:
    """Repair the telemetry.mcap of recording folder `path` (or that file) in place. Raises
    RepairError if there is none or it is not an MCAP file."""
    p = _telemetry_path(Path(path))
    if _complete(p):
        return RepairResult(path=p, repaired=False)
    tmp = p.with_name(f".{p.name}.{os.getpid()}.repair")
    out: McapWriter | None = None
    channel_map: dict[int, int] = {}
    schema_map: dict[int, int] = {0: 0}
    topics: dict[int, str] = {}
    counts: dict[str, int] = {}
    cut, pending = "", 0
    try:
        with open(p, "rb") as f:
            reader = StreamReader(f, skip_magic=False, validate_crcs=True)
            try:
                for rec in reader.records:
                    if isinstance(rec, Header):
                        out = McapWriter(tmp, profile=rec.profile)
                    elif out is None:
                        raise RepairError(f"recording = {str(p)!r}: not an MCAP file (no header)")
                    elif isinstance(rec, Schema):
                        schema_map[rec.id] = out.add_schema(rec.name, rec.data, rec.encoding)
                    elif isinstance(rec, Channel):
                        channel_map[rec.id] = out.add_channel(rec.topic, schema_map.get(rec.schema_id, 0),
                                                              rec.message_encoding, rec.metadata)
                        topics[rec.id] = rec.topic
                    elif isinstance(rec, Message) and rec.channel_id in channel_map:
                        out.add_messages(channel_map[rec.channel_id], [rec.log_time], [rec.data])
                        topic = topics[rec.channel_id]
                        counts[topic] = counts.get(topic, 0) + 1
                        pending += 1
                        if pending >= FLUSH_MESSAGES:
                            out.flush()
                            pending = 0
                    elif isinstance(rec, Metadata):
                        out.add_metadata(rec.name, rec.metadata)
                    elif isinstance(rec, Footer):
                        break
            except RepairError:
                raise
            except Exception as exc:      # the record the kill cut short: everything before it is good
                cut = f"{type(exc).__name__}: {exc}"
        if out is None:
            raise RepairError(f"recording = {str(p)!r}: not an MCAP file ({cut or 'empty'})")
        out.finish()
        backup = p.with_name(p.name + ".truncated")
        os.replace(p, backup)
        os.replace(tmp, p)
    except BaseException:
        if out is not None:
            out.close()
        tmp.unlink(missing_ok=True)
        raise
    return RepairResult(path=p, repaired=True, messages=counts, backup=backup, cut=cut)
