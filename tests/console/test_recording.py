"""Session recordings: the MCAP writer against the mcap library's readers, truncated files,
the recorder's rows against the runner's telemetry, operator changes, failures that never stop
the flight, SIGKILL mid-run, the CLI's --record and `amc report`."""

from __future__ import annotations

import errno
import io
import json
import os
import signal
import subprocess
import sys
import time
import tomllib
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import NonSeekingReader, make_reader

from amc.console.cli import main
from amc.console.live.targets import with_target
from amc.console.mission.schema import load_mission
from amc.console.record.foxglove import FOXGLOVE_TOPICS
from amc.console.record.mcap_io import McapWriter, encode_json, read_mcap
from amc.console.record.recorder import SessionRecorder
from amc.console.record.session_files import read_changes, read_telemetry
from amc.console.record.topics import PLOT_TOPIC, TOPICS
from amc.console.run.runner import Runner
from tests.conftest import mission as shipped
from tests.console.test_signals import default_stop_signals, warn_if_sigint_changed
from tests.figure_checks import check_figure


def _short(name: str = "setpoint", seconds: float = 1.0, *extra: str):
    return shipped(name, f"duration={seconds}", f"metrics.start={0.25 * seconds}", *extra)


@pytest.fixture(scope="module")
def region():
    from amc.console.mission.workspace import compute_workspace

    return compute_workspace().region


# ------------------------------------------------------------------------------ the file format
def _write_sample(path: Path, blocks: int = 4, rows: int = 50) -> None:
    w = McapWriter(path)
    sid = w.add_schema("amc.Test", {"type": "object", "properties": {"t": {"type": "number"}}})
    a, b = w.add_channel("/a", sid), w.add_channel("/b", sid)
    w.add_metadata("mission", {"toml": 'name = "x"'})
    for k in range(blocks):
        ts = [(k * rows + i) * 2_000_000 for i in range(rows)]
        w.add_messages(a, ts, [encode_json({"t": t * 1e-9, "v": [float(i), float("nan")]}) for i, t in enumerate(ts)])
        w.add_messages(b, ts[:3], [encode_json({"t": t * 1e-9, "s": "ok"}) for t in ts[:3]])
        w.flush()
    w.finish()


def test_written_files_read_with_the_mcap_librarys_readers(tmp_path: Path) -> None:
    p = tmp_path / "x.mcap"
    _write_sample(p)
    with open(p, "rb") as f:   # indexed reading: summary, chunk indexes and message indexes
        r = make_reader(f)
        s = r.get_summary()
        assert s.statistics.message_count == 4 * 53 and s.statistics.chunk_count == 4
        assert {c.topic for c in s.channels.values()} == {"/a", "/b"}
        msgs = list(r.iter_messages(topics=["/a"]))
        assert len(msgs) == 200 and [m.log_time for _, _, m in msgs] == sorted(m.log_time for _, _, m in msgs)
        assert [m.name for m in r.iter_metadata()] == ["mission"]
    with open(p, "rb") as f:   # streaming reading with every CRC checked
        n = sum(1 for _ in NonSeekingReader(f, validate_crcs=True).iter_messages())
    assert n == 212
    d = read_mcap(p)
    assert not d.truncated and d.counts == {"/a": 200, "/b": 12}
    assert d["/a"]["v"].shape == (200, 2) and np.isnan(d["/a"]["v"][:, 1]).all()   # null reads as NaN
    assert list(d["/b"]["s"]) == ["ok"] * 12
    assert d.metadata["mission"]["toml"] == 'name = "x"'


def test_a_file_cut_anywhere_reads_a_prefix_of_whole_flushes(tmp_path: Path) -> None:
    p = tmp_path / "x.mcap"
    _write_sample(p, blocks=5, rows=40)
    data = p.read_bytes()
    full = read_mcap(p)["/a"]["t"]
    seen = []
    for cut in range(0, len(data), max(1, len(data) // 97)):
        q = tmp_path / "cut.mcap"
        q.write_bytes(data[:cut])
        d = read_mcap(q)
        assert d.truncated
        t = d.topics.get("/a", {}).get("t", np.zeros(0))
        assert len(t) % 40 == 0                       # whole flushes only
        np.testing.assert_array_equal(t, full[:len(t)])  # a prefix of what was written
        seen.append(len(t))
    assert seen == sorted(seen) and seen[-1] >= 160


# ------------------------------------------------------------------------------ the recorder
def test_rows_equal_the_runners_telemetry(tmp_path: Path, region) -> None:
    r = Runner(_short("setpoint", 1.0), safe_region=region)
    rec = SessionRecorder(scene=False, background=False)
    assert rec.start(tmp_path / "s", r)
    r.run()
    folder = rec.stop()
    assert rec.error is None and rec.rows == 500
    assert {p.name for p in folder.iterdir()} >= {"mission.toml", "metrics.json", "telemetry.mcap", "changes.toml"}
    d = read_telemetry(folder / "telemetry.mcap")
    a = r.telemetry.trimmed()
    assert not d["truncated"] and d["t"].shape == (500,)
    for name in ("t", "uav_pos", "uav_quat", "ee_pos", "ee_ref", "q", "q_cmd", "wind"):
        np.testing.assert_allclose(d[name], a[name], atol=6e-8, err_msg=name)
    np.testing.assert_allclose(d["forecast_pos"], a["forecast_pos"].reshape(-1, 4, 3), atol=6e-8)
    assert set(d["qp_status"]) <= {"ok", "refined", "fallback"} and set(d["controller"]) == {"mpc"}
    plan = np.asarray(d["plan"][-1])
    assert plan.shape == (r.controller.cfg.horizon, 3)
    np.testing.assert_allclose(plan, r.controller.last_plan, atol=6e-5)
    assert np.isfinite(d["gyro"][1:]).all() and np.isfinite(d["uav_vel_meas"]).all()
    assert [e["kind"] for e in d["events"]] == ["start", "stop"]
    assert json.loads((folder / "metrics.json").read_text())["status"] == "ok"
    assert load_mission(folder / "mission.toml") == r.mission
    mcap = read_mcap(folder / "telemetry.mcap")
    assert set(mcap.schemas) == set(TOPICS) | set(FOXGLOVE_TOPICS) | {PLOT_TOPIC[0]}
    assert all(s.get("type") == "object" for s in mcap.schemas.values())


def test_operator_changes_are_timed_and_the_mission_as_flown_loads(tmp_path: Path, region) -> None:
    m = _short("setpoint", 1.0)
    r = Runner(m, safe_region=region)
    rec = SessionRecorder(scene=False, background=False)
    rec.start(tmp_path / "s", r)
    for _ in range(200):
        r.tick()
    moved = with_target(r.mission, 0, tuple(np.asarray(m.reference.position) + [0.0, 0.01, 0.0]))
    r.mission = moved            # what the console's session does for a dragged target
    r.trajectory = moved.reference.build()
    rec.event("operator", "target dragged", {"client": 1})
    while r.tick():
        pass
    folder = rec.stop()
    ch = read_changes(folder)
    assert [c["field"] for c in ch] == ["reference.position"]
    assert ch[0]["t"] == pytest.approx(0.4, abs=0.003) and ch[0]["to"][1] == pytest.approx(ch[0]["from"][1] + 0.01)
    assert load_mission(folder / "mission.toml").reference.position == moved.reference.position
    assert load_mission(folder / "mission_initial.toml").reference.position == m.reference.position
    assert "reference.position" in (folder / "mission.toml").read_text().split("\n\n")[0]   # the comment block
    kinds = [e["kind"] for e in read_telemetry(folder / "telemetry.mcap")["events"]]
    assert kinds == ["start", "operator", "mission_change", "stop"]   # the change is seen at the next tick


def test_an_unwritable_folder_is_reported_and_the_flight_goes_on(region) -> None:
    errors: list[str] = []
    r = Runner(_short("hold", 0.5), safe_region=region)
    rec = SessionRecorder(on_error=errors.append, scene=False)
    assert rec.start("/dev/null/session", r) is False      # fails for root too: /dev/null is a file
    assert rec.error and "/dev/null/session" in rec.error and errors == [rec.error]
    assert r.run().ok and r.telemetry.k == 250
    assert rec.stop() == Path("/dev/null/session") and not rec.active


def test_a_full_disk_mid_run_stops_the_recording_not_the_flight(tmp_path: Path, region,
                                                                monkeypatch: pytest.MonkeyPatch) -> None:
    import amc.console.record.recorder as recording

    monkeypatch.setattr(recording, "FLUSH_PERIOD", 0.0)
    errors: list[str] = []
    r = Runner(_short("hold", 1.0), safe_region=region)
    rec = SessionRecorder(on_error=errors.append, scene=False, background=False)
    rec.start(tmp_path / "s", r)
    calls = {"n": 0}
    send = rec._sink.send

    def full_disk(block):
        calls["n"] += 1
        if calls["n"] > 3:
            raise OSError(errno.ENOSPC, "No space left on device")
        send(block)

    rec._sink.send = full_disk
    assert r.run().ok and r.telemetry.k == 500              # the flight went on
    assert len(errors) == 1 and "No space left on device" in errors[0] and not rec.active
    rec.stop()
    d = read_telemetry(tmp_path / "s" / "telemetry.mcap")  # what was flushed before still reads
    assert d["truncated"] and 1 <= len(d["t"]) < 500


def test_background_recording_with_scene_and_zip(tmp_path: Path, region) -> None:
    r = Runner(_short("setpoint", 1.0), safe_region=region)
    rec = SessionRecorder()
    assert rec.start(tmp_path / "setpoint-1", r)
    r.run()
    folder = rec.stop()
    assert rec.error is None, rec.error
    assert rec.info["rows"] == 500 and (folder / "scene.viser").stat().st_size > 10_000
    z = zipfile.ZipFile(io.BytesIO(rec.zip_bytes()))
    assert {n.split("/", 1)[1] for n in z.namelist()} >= {"mission.toml", "metrics.json", "telemetry.mcap",
                                                          "scene.viser", "changes.toml"}
    assert rec.zip_name == "setpoint-1.zip"
    assert read_telemetry(folder / "telemetry.mcap")["t"].shape == (500,)


# ------------------------------------------------------------------------------ nothing lost
def test_sigkill_mid_run_leaves_a_readable_prefix(tmp_path: Path, region) -> None:
    """`amc run --record` is killed with SIGKILL (with its writer process: the whole process
    group) once a few flushes are on disk; the file reads, and its rows are exactly the first
    rows of the same flight run here."""
    rec_dir = tmp_path / "rec"
    # 300 s of flight: killed after its first flushes, long before its end (a 30 s flight at 12x real
    # time had finished between two of the polls below, its recording complete, not cut short)
    cmd = [sys.executable, "-m", "amc.console.cli", "run", "setpoint", "--duration", "300", "--quiet",
           "--out", str(tmp_path / "out"), "--record", str(rec_dir)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    try:
        deadline = time.monotonic() + 120.0
        n = 0
        while time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.5)
            p = rec_dir / "telemetry.mcap"
            if p.is_file():
                n = len(read_telemetry(p)["t"])
                if n >= 600:        # at least two flushes' worth
                    break
        assert proc.poll() is None, proc.stderr.read().decode()
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    d = read_telemetry(rec_dir / "telemetry.mcap")
    k = len(d["t"])
    assert d["truncated"] and k >= n >= 600
    m = load_mission(rec_dir / "mission.toml")
    r = Runner(replace(m, duration=300.0), safe_region=region)
    for _ in range(k):
        r.tick()
    a = r.telemetry.trimmed()
    for name in ("t", "uav_pos", "ee_pos", "q_cmd"):
        np.testing.assert_allclose(d[name], a[name], atol=6e-8, err_msg=name)


def test_cli_record_then_report(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    rec = tmp_path / "rec"
    code = main(["run", "setpoint", "--duration", "1", "--set", "metrics.start=0.25", "--out", str(tmp_path / "out"),
                 "--quiet", "--record", str(rec)])
    assert code == 0
    assert f"recording: {rec}" in capsys.readouterr().err
    assert (rec / "scene.viser").is_file() and (tmp_path / "out" / "telemetry.npz").is_file()
    assert main(["report", str(rec)]) == 0
    out = rec / "report"
    check_figure(out / "errors", "simulated time t [s]", "error [mm]", "end-effector |desired - actual|",
                 "UAV |position - hover setpoint|", "metrics window")
    check_figure(out / "histogram", "error [mm]", "fraction of ticks")
    check_figure(out / "forecast", "x - hover x [mm]", "z - hover z [mm]", "forecast made 20 steps earlier",
                 "simulated time t [s]")
    check_figure(out / "solve_times", "wall time [us]", "QP solve", "whole control tick", "metrics window")
    text = (out / "summary.md").read_text()
    metrics = json.loads((rec / "metrics.json").read_text())
    assert f"| end-effector | {metrics['ee_mm']['kappa']:.2f} | {metrics['ee_mm']['mu']:.2f}" in text


def test_cli_record_into_an_unwritable_folder_refuses_before_flying(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """A session folder that can never be made is refused at once (exit 2), not after the flight;
    a recording that fails later (a full disk) is printed and the run goes on (SessionRecorder)."""
    code = main(["run", "hold", "--duration", "0.5", "--set", "metrics.start=0.1", "--out", str(tmp_path),
                 "--quiet", "--record", "/dev/null/rec"])
    assert code == 2
    err = capsys.readouterr().err
    assert "amc: error: --record = '/dev/null/rec': cannot create the folder" in err
    assert not (tmp_path / "metrics.json").exists()


def test_report_of_a_folder_without_telemetry_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["report", str(tmp_path)]) == 2
    assert "no telemetry.mcap" in capsys.readouterr().err


def test_changes_toml_is_valid_toml_without_changes(tmp_path: Path, region) -> None:
    r = Runner(_short("hold", 0.3), safe_region=region)
    rec = SessionRecorder(scene=False, background=False)
    rec.start(tmp_path / "s", r)
    r.run()
    rec.stop()
    assert tomllib.loads((tmp_path / "s" / "changes.toml").read_text()) == {"changes": []}
    assert not (tmp_path / "s" / "mission_initial.toml").exists()


def test_recording_a_live_console_session_from_another_thread(tmp_path: Path, region) -> None:
    """What the web console does: the simulation thread ticks, a GUI thread starts the recorder
    in flight, the operator drags the target and switches the controller, then stops."""
    from amc.console.live.commands import SetTarget, Start, SwitchController
    from amc.console.live.session import Session

    s = Session(_short("setpoint", 20.0), safe_region=region, paced=True, speed=4.0)
    s.start()
    try:
        s.submit(Start())
        deadline = time.monotonic() + 30
        while s.runner.telemetry.k < 300 and time.monotonic() < deadline:
            time.sleep(0.02)
        rec = SessionRecorder(scene=False)
        assert rec.start(tmp_path / "live", s.runner)          # in flight, from this thread
        k_start = s.runner.telemetry.k
        time.sleep(0.5)
        p = np.asarray(s.mission.reference.position) + [0.0, 0.005, 0.0]
        s.submit(SetTarget(0, tuple(p)))
        time.sleep(0.3)
        s.submit(SwitchController("baseline1"))
        time.sleep(0.5)
        folder = rec.stop(s.metrics())
    finally:
        s.stop()
    assert rec.error is None, rec.error
    d = read_telemetry(folder / "telemetry.mcap")
    tel = s.runner.telemetry
    k0 = int(round(d["t"][0] / s.runner.dt))
    assert abs(k0 - k_start) <= 2 and len(d["t"]) > 100
    np.testing.assert_allclose(np.diff(d["t"]), s.runner.dt, atol=1e-9)      # no tick lost or doubled
    np.testing.assert_allclose(d["ee_pos"], tel.column("ee_pos", k0, k0 + len(d["t"])), atol=6e-8)
    kinds = [e["kind"] for e in d["events"]]
    assert "mission_change" in kinds and "controller_switch" in kinds
    assert set(d["controller"]) == {"mpc", "baseline1"}
    fields = [c["field"] for c in read_changes(folder)]
    assert "reference.position" in fields and "controller.name" in fields
    assert load_mission(folder / "mission.toml").controller.name == "baseline1"


def test_ctrl_c_ends_the_recording_with_every_file_complete(tmp_path: Path) -> None:
    """SIGINT to the whole process group (a terminal's Ctrl-C): the writer process ignores it,
    the CLI stops the recorder, and every file is complete."""
    rec_dir = tmp_path / "rec"
    warn_if_sigint_changed()
    proc = subprocess.Popen([sys.executable, "-m", "amc.console.cli", "run", "setpoint", "--duration", "300", "--quiet",
                             "--out", str(tmp_path / "out"), "--record", str(rec_dir)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True,
                            preexec_fn=default_stop_signals)
    try:
        deadline = time.monotonic() + 120.0
        while time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.5)
            p = rec_dir / "telemetry.mcap"
            if p.is_file() and len(read_telemetry(p)["t"]) >= 300:
                break
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 3, err.decode()          # the run was aborted by the user
    assert "interrupted by the user" in out.decode() and "recording: " in err.decode()
    d = read_telemetry(rec_dir / "telemetry.mcap")
    assert not d["truncated"] and len(d["t"]) >= 300
    assert [e["kind"] for e in d["events"]][-2:] == ["failure", "stop"]
    assert json.loads((rec_dir / "metrics.json").read_text())["reason"] == "interrupted by the user"
    assert (rec_dir / "scene.viser").stat().st_size > 10_000


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full (every write fails with ENOSPC)")
def test_a_full_disk_in_the_writer_process_is_reported_and_the_flight_goes_on(tmp_path: Path, region) -> None:
    folder = tmp_path / "s"
    folder.mkdir()
    (folder / "telemetry.mcap").symlink_to("/dev/full")   # a disk that is full, even for root
    errors: list[str] = []
    r = Runner(_short("hold", 3.0), safe_region=region)
    rec = SessionRecorder(on_error=errors.append, scene=False)
    assert rec.start(folder, r)                              # the writer fails on its own process
    assert r.run().ok and r.telemetry.k == 1500
    rec.stop()
    assert len(errors) == 1 and "No space left on device" in errors[0], errors
    assert rec.error == errors[0] and not rec.active
