"""`repair_recording`: an MCAP file cut short (its writer killed) gets its summary back, keeps
every record before the cut, and the `mcap` package's standard reader opens it."""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from amc.console.record.mcap_io import McapWriter
from amc.console.record.repair import RepairError, repair_recording


def _cut_short(path: Path, chunks: int = 3, per_chunk: int = 50) -> None:
    """A file as a killed writer leaves it: `chunks` flushed chunks, then half of one more."""
    w = McapWriter(path, profile="amc")
    sid = w.add_schema("amc.Ee", {"type": "object"})
    ee, ev = w.add_channel("/ee", sid), w.add_channel("/events", sid)
    w.add_metadata("session", {"mission": "setpoint"})
    for c in range(chunks):
        ts = [(c * per_chunk + i) * 2_000_000 for i in range(per_chunk)]
        w.add_messages(ee, ts, [json.dumps({"x": t}).encode() for t in ts])
        w.add_messages(ev, ts[:1], [b'{"kind": "start"}'])
        w.flush()
    size = w.size
    w.add_messages(ee, [10**12], [b"{}" * 5000])
    w.flush()
    w.close()
    with open(path, "r+b") as f:                  # the kill cut the last chunk in half
        f.truncate(size + (os.path.getsize(path) - size) // 2)


def test_a_cut_short_file_is_repaired_whole_and_the_original_kept(tmp_path: Path) -> None:
    p = tmp_path / "telemetry.mcap"
    _cut_short(p)
    with open(p, "rb") as f, pytest.raises(Exception):
        list(make_reader(f).iter_messages())
    res = repair_recording(tmp_path)
    assert res.repaired and res.messages == {"/ee": 150, "/events": 3} and res.cut
    assert res.backup == tmp_path / "telemetry.mcap.truncated" and res.backup.is_file()
    with open(p, "rb") as f:
        r = make_reader(f)
        s = r.get_summary()
        assert s is not None and s.statistics.message_count == 153
        msgs = [(c.topic, m.log_time, m.data) for _, c, m in r.iter_messages(topics=["/ee"])]
        assert [json.loads(d)["x"] for _, _, d in msgs] == [t for _, t, _ in msgs] == [i * 2_000_000 for i in range(150)]
        assert {m.name: m.metadata for m in r.iter_metadata()} == {"session": {"mission": "setpoint"}}
    again = repair_recording(p)
    assert not again.repaired and again.path == p


def test_no_recording_to_repair_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(RepairError, match="no telemetry.mcap"):
        repair_recording(tmp_path)
    (tmp_path / "telemetry.mcap").write_bytes(b"not an mcap file at all")
    with pytest.raises(RepairError, match="not an MCAP file"):
        repair_recording(tmp_path)
    assert (tmp_path / "telemetry.mcap").read_bytes() == b"not an mcap file at all"
    assert not list(tmp_path.glob(".*"))


@pytest.mark.slow
def test_a_recording_whose_process_group_was_killed_is_repaired(tmp_path: Path) -> None:
    """SIGKILL to the run and its writer process: no summary, no metrics; the repair makes the
    file standard again with every flushed tick."""
    from tests.console.test_signals import _run_until

    rec_dir, out = tmp_path / "rec", tmp_path / "out"
    proc = _run_until(rec_dir, out)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=60)
    time.sleep(0.5)
    res = repair_recording(rec_dir)
    assert res.repaired and res.messages["/ee"] >= 300
    with open(rec_dir / "telemetry.mcap", "rb") as f:
        assert sum(1 for _ in make_reader(f).iter_messages(topics=["/ee"])) == res.messages["/ee"]
