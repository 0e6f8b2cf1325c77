"""The run history (console/run/history.py): a branch from any earlier tick flies on bit for bit as
the first flight did, for every part of the state (lab and noise, MPC with PIQP workspaces, ESN-RLS,
baselines, the peg-in-hole sequencer, the metrics' statistics), and telemetry rewinds cleanly."""

from __future__ import annotations

import json

import numpy as np
import pytest

from amc.console.mission.schema import load_mission, resolve_mission
from amc.console.run.history import History, capture, restore
from amc.console.run.runner import Runner
from amc.console.run.telemetry import Telemetry, TelemetryRow

WALL = ("tick_us", "predictor_us", "controller_us")
PHYSICAL = [c for c in Telemetry.COLUMNS if c not in WALL]

STACKS = {   # mission, overrides, duration [s], the tick to branch from (between two snapshots)
    # a tight acceleration bound keeps the QP's inequality rows active, so PIQP solves every tick;
    # without the backend's `forget` at each snapshot this branch differs from tick 1345 on
    "mpc-esn-rls-piqp": ("ellipse", ['controller.params.u_max=0.5', "envelope=false"], 3.4, 1333),
    "peg-sequencer": ("peg-in-hole", [], 1.6, 611),
    "baseline2-wind": ("wind", ['controller.name="baseline2"', "controller.params={}", 'predictor.name="none"'],
                       1.6, 611),
    "baseline1-esn": ("setpoint", ['controller.name="baseline1"', "controller.params={}", 'predictor.name="esn"'],
                      1.6, 611),
}


def _runner(mission: str, extra: list[str], duration: float = 1.6) -> Runner:
    m = load_mission(resolve_mission(mission), [f"duration={duration}", "metrics.start=0"] + extra)
    return Runner(m, telemetry="recent")


def _fly(runner: Runner, history: History | None, until: int) -> None:
    while runner.telemetry.k < until and runner.tick():
        if history is not None:
            history.after_tick()


def _physical(runner: Runner, lo: int, hi: int) -> dict[str, np.ndarray]:
    return {c: runner.telemetry.column(c, lo, hi) for c in PHYSICAL}


def _scores(runner: Runner) -> dict:
    s = runner.stats.with_pending(*runner.telemetry.pending).summary()
    return {k: v for k, v in s.items() if "_us" not in k}


@pytest.mark.parametrize("stack", sorted(STACKS))
def test_branch_flies_on_bit_for_bit(stack: str) -> None:
    mission, extra, duration, k = STACKS[stack]
    r = _runner(mission, extra, duration)
    h = History(r, every_s=0.5)
    end = r.n_ticks
    _fly(r, h, end)
    assert r.telemetry.k == end and r.status == "ok", r.reason
    first = _physical(r, k, end)
    scores = _scores(r)
    b = h.branch(k)
    base = k // 250 * 250                     # snapshots every 0.5 s: 0, 250, 500, ... ticks
    assert (b.k, b.from_snapshot) == (k, base)
    assert r.telemetry.k == k
    np.testing.assert_array_equal(b.ghost_ee, first["ee_pos"])
    np.testing.assert_array_equal(b.ghost_uav, first["uav_pos"])
    assert [s.k for s in h.snapshots] == list(range(0, base + 1, 250))   # the old continuation's are gone
    _fly(r, h, end)
    again = _physical(r, k, end)
    for c in PHYSICAL:
        np.testing.assert_array_equal(again[c], first[c], err_msg=c)
    assert _scores(r) == scores
    if stack == "mpc-esn-rls-piqp":
        qp = r.controller.stats()["qp"]
        assert qp["shortcuts"] < qp["solves"] // 2, qp       # the test did exercise PIQP's workspaces


def test_scrubbing_after_a_branch_stays_on_the_flight_as_it_is_now() -> None:
    """After going back to k1 the timeline ends at k1: the old continuation (the ghost) is no moment
    to go to; once the new branch flies on to k3 a moment k2 in between is the new branch's (bit for
    bit), its continuation the new ghost; going back before k1 is the common past."""
    r = _runner("setpoint", ['predictor.name="none"'], duration=0.8)
    h = History(r, every_s=0.1)
    _fly(r, h, 300)
    b1 = h.branch(180)
    assert len(b1.ghost_ee) == 120 and r.telemetry.k == 180
    with pytest.raises(ValueError, match=r"tick 240 cannot be restored: the history holds ticks \[0, 180\]"):
        h.branch(240)                                        # on the ghost, ahead of the flight
    import dataclasses

    r.controller.update_config(dataclasses.replace(r.controller.cfg, track_weight=3.0 * r.controller.cfg.track_weight))
    _fly(r, h, 330)                                          # the new branch, with another weight
    new = _physical(r, 180, 330)
    assert not np.array_equal(new["ee_pos"][:120], b1.ghost_ee)
    b2 = h.branch(260)                                       # back inside the new branch
    np.testing.assert_array_equal(b2.ghost_ee, new["ee_pos"][80:])
    _fly(r, h, 330)
    np.testing.assert_array_equal(_physical(r, 180, 330)["ee_pos"], new["ee_pos"])   # the new branch, again
    b3 = h.branch(120)                                       # before the first branch: the common past
    assert b3.k == 120 and len(b3.ghost_ee) == 210
    assert [sn.k for sn in h.snapshots] == [0, 50, 100]


def test_branch_before_a_crash_flies_again() -> None:
    r = _runner("setpoint", ['predictor.name="none"'])
    h = History(r, every_s=0.4)
    _fly(r, h, 400)
    r.abort("test: the vehicle was lost")
    assert not r.tick()
    h.branch(300)
    assert r.status == "ok" and r.reason == ""
    assert r.tick()


def test_snapshot_is_reusable_and_independent() -> None:
    r = _runner("ellipse", [])
    _fly(r, None, 200)
    snap = capture(r)
    w = r.predictor.rls.w.copy()
    _fly(r, None, 300)
    assert not np.array_equal(r.predictor.rls.w, w)          # RLS adapted after the snapshot
    np.testing.assert_array_equal(snap.state["predictor"].rls.w, w)
    restore(r, snap)
    np.testing.assert_array_equal(r.predictor.rls.w, w)
    _fly(r, None, 250)
    restore(r, snap)                                          # a second restore from the same snapshot
    np.testing.assert_array_equal(r.predictor.rls.w, w)
    assert r.telemetry.k == 200
    assert r.predictor.reservoir.w is snap.state["predictor"].reservoir.w   # constants are shared


def test_history_is_bounded_and_refuses_ticks_it_does_not_hold() -> None:
    r = _runner("setpoint", ['predictor.name="none"', 'controller.name="hold"'], duration=3.0)
    h = History(r, every_s=0.2, keep_s=1.0)
    _fly(r, h, 1500)
    assert len(h.snapshots) <= 6
    assert h.earliest >= 1500 - 500 - 100
    with pytest.raises(ValueError, match=r"history holds ticks \[\d+, 1500\]"):
        h.branch(10)
    with pytest.raises(ValueError):
        h.branch(1501)
    with pytest.raises(ValueError, match="every_s"):
        History(r, every_s=0.0)


def _row(i: int) -> TelemetryRow:
    widths = [w for c, w in Telemetry.SPEC.items() if c != "tick_us"]
    return TelemetryRow(*[np.full(w, float(i)) for w in widths])


@pytest.mark.parametrize("k", [0, 1, 3, 4, 5, 8, 11])
def test_telemetry_rewind_matches_a_straight_recording(k: int) -> None:
    seen: list[tuple[int, float]] = []

    def make() -> Telemetry:
        t = Telemetry(40, keep="recent", memory_rows=16, block_rows=4)
        t.on_block.append(lambda first, sig: seen.append((first, float(sig["t"][-1]))))
        return t

    straight = make()
    for i in range(11):
        straight.append(_row(i))
        straight.set_tick_time(0.0)
    seen_straight = list(seen)
    seen.clear()
    t = make()
    for i in range(11):
        t.append(_row(i))
        t.set_tick_time(0.0)
    seen.clear()
    t.rewind(k)
    assert t.k == k
    for i in range(k, 11):
        t.append(_row(i))
        t.set_tick_time(0.0)
    np.testing.assert_array_equal(t.rows(0, 11), straight.rows(0, 11))
    # a block is handed on when the row after it is appended: again for those that row comes after k
    # (the caller restores the listeners' state as it was at row k)
    assert seen == [s for s in seen_straight if s[0] + 4 >= k]


def test_telemetry_rewind_refuses_rows_no_longer_in_memory() -> None:
    t = Telemetry(40, keep="recent", memory_rows=8, block_rows=4)
    for i in range(14):
        t.append(_row(i))
    assert t.first_in_memory == 8             # two blocks of 4 kept: rows 8-13
    with pytest.raises(ValueError, match="in memory"):
        t.rewind(8)
    with pytest.raises(ValueError):
        t.rewind(15)
    t.rewind(9)
    assert t.k == 9
    np.testing.assert_array_equal(t.rows(8, 9)[0, :1], [8.0])


def test_restore_puts_moved_task_objects_back() -> None:
    from amc.sim.peg_scene import PegObjects, place_task_objects

    r = _runner("peg-in-hole", [])
    _fly(r, None, 50)
    snap = capture(r)
    model = r.lab.model
    hole = PegObjects.of(model).hole
    before = model.body_pos[hole].copy()
    ref = r.mission.reference
    moved_hole = (ref.hole[0], ref.hole[1] + 0.03, ref.hole[2])
    place_task_objects(model, r.lab.data, ref.pick, moved_hole, ref.tip_below_grasp)   # the operator's drag
    assert not np.array_equal(model.body_pos[hole], before)
    assert restore(r, snap)[0] is True
    np.testing.assert_array_equal(model.body_pos[hole], before)
    assert restore(r, snap)[0] is False                          # nothing left to put back


def test_the_referees_watch_goes_back_with_the_flight(monkeypatch: pytest.MonkeyPatch) -> None:
    from amc.console.run.task_watch import attach_task
    from amc.sim.task import TaskMonitor

    r = _runner("peg-in-hole", [], duration=1.6)
    watch = attach_task(r)
    h = History(r, every_s=0.5, extras={"task": watch})
    _fly(r, h, r.n_ticks)
    first = watch.task()
    calls: list[float] = []
    update = TaskMonitor.update
    monkeypatch.setattr(TaskMonitor, "update", lambda self, t=None: (calls.append(t), update(self, t))[1])
    b = h.branch(611)
    monkeypatch.setattr(TaskMonitor, "update", update)
    assert len(calls) == 111                              # it watched the re-flown ticks (500 -> 611)
    new = b.extras["task"]
    assert new is not watch and h.extras["task"] is new
    assert new.sequencer is r.trajectory                  # copied with the runner: one object
    assert new.monitor.d is r.lab.data                    # the live lab's data, not a copy
    assert [f.__self__ for f in r.on_tick if getattr(f, "__self__", None) is not None] == [new]
    _fly(r, h, r.n_ticks)
    assert json.dumps(new.task(), sort_keys=True) == json.dumps(first, sort_keys=True)   # NaN for NaN


def _small_blocks(r: Runner, rows: int = 256) -> None:
    """Telemetry blocks of `rows` rows (a recording stores snapshots at block boundaries: 8.2 s
    apart with the runner's 4096-row blocks, too long a flight for a test)."""
    r.telemetry = Telemetry(r.n_ticks, keep="recent", memory_rows=16 * rows, block_rows=rows)
    r.telemetry.on_block.append(r.stats.fold)


@pytest.mark.slow
@pytest.mark.parametrize("stack", ["mpc-esn-rls-piqp", "peg-sequencer", "baseline2-wind"])
def test_a_recorded_snapshot_flies_on_bit_for_bit(stack: str, tmp_path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Fly from a recording: the snapshot a recording stored at t, read into a new runner built from
    the snapshot's own mission text, flies on to the same telemetry as the recorded flight, bit for
    bit (in memory and in the two recordings' files), and the same scores."""
    from amc.console.mission.schema import parse_mission
    from amc.console.record.recorder import SessionRecorder
    from amc.console.record.session_files import read_telemetry
    from amc.console.run.snapshot_file import list_snapshots, read_snapshot
    from amc.console.run.task_watch import attach_task

    mission, extra, _, _ = STACKS[stack]
    r = _runner(mission, extra, 1.4)
    _small_blocks(r)
    watch = attach_task(r)
    extras = {"task": watch} if watch is not None else None
    rec = SessionRecorder(scene=False, workspace=False, background=False, snapshots=True, snapshot_every_s=0.256)
    assert rec.start(tmp_path / "first", r, extras=extras)
    _fly(r, None, r.n_ticks)
    rec.stop()
    assert rec.snapshot_error is None and r.status == "ok", (rec.snapshot_error, r.reason)
    infos = list_snapshots(tmp_path / "first")
    assert [i.k for i in infos] == [0, 256, 512]         # at the block boundaries
    info = infos[2]
    r2 = Runner(parse_mission(info.mission_toml), telemetry="recent")
    _small_blocks(r2)
    watch2 = attach_task(r2)
    extras2 = {"task": watch2} if watch2 is not None else None
    r2.telemetry.start_at(info.k)
    snap = read_snapshot(info.path, r2, extras2)
    _, restored = restore(r2, snap, extras2, rewind=False)
    h = History(r2, every_s=0.256, extras=restored)         # the console's timeline: it forgets at the same ticks
    rec2 = SessionRecorder(scene=False, workspace=False, background=False)
    assert rec2.start(tmp_path / "again", r2)
    _fly(r2, h, r2.n_ticks)
    rec2.stop()
    assert r2.status == "ok", r2.reason
    first, again = _physical(r, info.k, r.n_ticks), _physical(r2, info.k, r2.n_ticks)
    for c in PHYSICAL:
        np.testing.assert_array_equal(again[c], first[c], err_msg=c)
    assert _scores(r2) == _scores(r)
    a, b = read_telemetry(tmp_path / "first" / "telemetry.mcap"), read_telemetry(tmp_path / "again" / "telemetry.mcap")
    assert len(b["t"]) == r.n_ticks - info.k
    for c in ("t", "uav_pos", "uav_quat", "ee_pos", "q", "q_cmd", "rotor_cmd", "forecast_pos"):
        np.testing.assert_array_equal(b[c], a[c][info.k:], err_msg=c)
    if watch is not None:
        assert json.dumps(restored["task"].task(), sort_keys=True) == json.dumps(watch.task(), sort_keys=True)
        return
    # the console: Session.fly_from_recording at 1.1 s (the snapshot at 1.024 s, flown on to 1.1 s), paused
    # there; Start flies on as the recording did (the console's telemetry has its own 4096-row blocks)
    import amc.console.live.session as session_module
    from amc.console.live.commands import CommandError, Start
    from amc.console.live.session import Session

    monkeypatch.setattr(session_module, "HISTORY_EVERY_S", 0.256)
    s = Session(parse_mission(infos[0].mission_toml), safe_region=r.context.safe_region, paced=False)
    assert s.fly_from_recording(tmp_path / "first", 1.1) == pytest.approx(1.1)
    assert s.state == "paused" and s.runner.telemetry.k == 550
    assert any(n.title == "Flying from the recording" for n in s.notices)
    s.submit(Start())
    s.advance(10**6)
    assert s.state == "finished"
    np.testing.assert_array_equal(s.runner.telemetry.column("ee_pos", 512, r.n_ticks), first["ee_pos"])
    with pytest.raises(CommandError, match="carries no snapshots"):
        s.fly_from_recording(tmp_path / "again", 0.5)         # recorded without them


def test_a_snapshot_file_is_refused_when_it_does_not_fit(tmp_path) -> None:
    """A snapshot file names what it shares with the run it was taken of; read into a run with
    another controller it is refused with a message saying so, and a file of another format or a
    version this console does not read is refused by name (nothing in it is unpickled)."""
    from amc.console.run.snapshot_file import SnapshotFileError, code_fingerprint, read_snapshot, write_snapshot

    r = _runner("setpoint", [])
    _fly(r, None, 20)
    p = write_snapshot(capture(r), r, tmp_path / "s.npz")
    other = _runner("setpoint", ['controller.name="baseline1"', "controller.params={}"])
    other.telemetry.start_at(0)
    with pytest.raises(SnapshotFileError, match="different controller"):
        read_snapshot(p, other)
    z = dict(np.load(p, allow_pickle=False))
    doc = json.loads(bytes(z["graph"]).decode())
    doc["version"] = 99
    z["graph"] = np.frombuffer(json.dumps(doc).encode(), dtype=np.uint8)
    np.savez(tmp_path / "v99.npz", **z)
    with pytest.raises(SnapshotFileError, match="version 99"):
        read_snapshot(tmp_path / "v99.npz", _runner("setpoint", []))
    doc["version"] = 1
    for code in ("0123456789abcdef", None):     # another version of the code, or a file from before it was recorded
        if code is None:
            del doc["code"]
        else:
            doc["code"] = code
        z["graph"] = np.frombuffer(json.dumps(doc).encode(), dtype=np.uint8)
        np.savez(tmp_path / "old.npz", **z)
        with pytest.raises(SnapshotFileError, match="another version of amc .*replays, but"):
            read_snapshot(tmp_path / "old.npz", _runner("setpoint", []))
    doc["code"] = code_fingerprint()
    doc["root"]["state"]["v"][0][1] = {"$": "obj", "cls": ["os", "system"], "a": {}}
    z["graph"] = np.frombuffer(json.dumps(doc).encode(), dtype=np.uint8)
    np.savez(tmp_path / "evil.npz", **z)
    with pytest.raises(SnapshotFileError, match="not of an imported amc module"):
        read_snapshot(tmp_path / "evil.npz", _runner("setpoint", []))
    # a view that would read raw bytes as Python objects: refused
    doc["root"]["state"]["v"][0][1] = {"$": "view", "of": 0, "offset": 0, "shape": [1], "strides": [8], "dtype": "|O"}
    z["graph"] = np.frombuffer(json.dumps(doc).encode(), dtype=np.uint8)
    np.savez(tmp_path / "evil2.npz", **z)
    with pytest.raises(SnapshotFileError, match="is not a plain number or text type"):
        read_snapshot(tmp_path / "evil2.npz", _runner("setpoint", []))
