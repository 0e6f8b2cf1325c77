"""Nothing lost on a signal: SIGTERM and SIGHUP end a run as Ctrl-C does, and files are written
complete or not at all."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from amc.console.paths import atomic_file
from amc.console.record.session_files import read_telemetry


def default_stop_signals() -> None:
    """(A Popen preexec_fn) the child's stop signals at their defaults, whatever this process's are:
    a process that starts with SIGINT ignored, as a shell's background job does, rightly keeps
    ignoring it, and the signal tests must not depend on how pytest was started or on what an
    earlier test left. This process's own SIGINT handler is reported if it is not Python's."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.SIG_DFL)


def warn_if_sigint_changed() -> None:
    if signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        import warnings

        warnings.warn(f"pytest's SIGINT handler is {signal.getsignal(signal.SIGINT)!r}, not Python's default")


def _run_until(rec_dir: Path | None, out: Path, rows: int = 300) -> subprocess.Popen:
    """`amc run setpoint` in its own process group, returned once `rows` ticks are on disk (or,
    without a recording, once it has flown a few seconds)."""
    cmd = [sys.executable, "-m", "amc.console.cli", "run", "setpoint", "--duration", "300", "--quiet", "--out", str(out)]
    if rec_dir is not None:
        cmd += ["--record", str(rec_dir)]
    warn_if_sigint_changed()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True,
                            preexec_fn=default_stop_signals)
    deadline = time.monotonic() + 120.0
    while time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.5)
        if rec_dir is None:
            if time.monotonic() > deadline - 110.0:
                break
            continue
        p = rec_dir / "telemetry.mcap"
        if p.is_file() and len(read_telemetry(p)["t"]) >= rows:
            break
    assert proc.poll() is None, proc.communicate()[1].decode()
    return proc


@pytest.mark.slow
def test_sigterm_to_the_process_group_leaves_metrics_and_a_standard_mcap(tmp_path: Path) -> None:
    """`kill -TERM -- -PGID` (what systemd and docker stop send, to the writer process too): the
    run ends as aborted with the reason, metrics.json is written, and the `mcap` package's own
    reader (which needs the summary) opens the telemetry."""
    from mcap.reader import make_reader

    rec_dir, out = tmp_path / "rec", tmp_path / "out"
    proc = _run_until(rec_dir, out)
    try:
        os.killpg(proc.pid, signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 3, stderr.decode()
    assert "stopped by SIGTERM" in stdout.decode()
    for folder in (out, rec_dir):
        m = json.loads((folder / "metrics.json").read_text())
        assert m["status"] == "aborted" and m["reason"] == "stopped by SIGTERM", folder
        assert math.isfinite(m["wall_time_s"]) and m["wall_time_s"] > 0
    assert (out / "telemetry.npz").is_file()
    with open(rec_dir / "telemetry.mcap", "rb") as f:
        reader = make_reader(f)
        assert reader.get_summary() is not None
        n = sum(1 for _ in reader.iter_messages(topics=["/ee"]))
    assert n >= 300
    assert not list(tmp_path.rglob("*.tmp"))


@pytest.mark.slow
def test_sighup_ends_a_run_as_aborted_with_its_metrics(tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = _run_until(None, out)
    try:
        os.kill(proc.pid, signal.SIGHUP)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 3, stderr.decode()
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "aborted" and m["reason"] == "stopped by SIGHUP"
    assert m["sim_time_s"] > 0 and math.isfinite(m["realtime_factor"])


def test_an_interrupted_write_leaves_the_old_file_and_no_temporary(tmp_path: Path) -> None:
    path = tmp_path / "metrics.json"
    path.write_text("old")
    with pytest.raises(KeyboardInterrupt):
        with atomic_file(path) as f:
            f.write(b"half a fi")
            raise KeyboardInterrupt
    assert path.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["metrics.json"]
    with atomic_file(path) as f:
        f.write(b"new")
    assert path.read_text() == "new" and [p.name for p in tmp_path.iterdir()] == ["metrics.json"]


def test_a_flights_stop_signals_wait_for_the_end_of_the_tick_and_a_second_one_does_not() -> None:
    """`amc run` takes Ctrl-C, SIGTERM and SIGHUP between two ticks (cli._stops_between_ticks): one
    raised inside the recorder's per-tick copy once left a block its writer could not encode
    (IndexError) and the recording unfinished. The first signal waits for the check; a second one
    before it raises at once; the handlers are restored after."""
    from amc.console.cli import Stopped, _raise_stopped, _stops_between_ticks

    sigs = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
    before = {s: signal.getsignal(s) for s in sigs}
    try:      # as `amc` sets them (pytest under nohup or CI may have them ignored)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, _raise_stopped)
        signal.signal(signal.SIGHUP, _raise_stopped)
        _check_stops_between_ticks(_stops_between_ticks, Stopped)
        signal.signal(signal.SIGINT, signal.SIG_IGN)        # an ignored signal stays ignored
        with _stops_between_ticks() as check:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.01)
            check()
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        for s, handler in before.items():
            signal.signal(s, handler)


def _check_stops_between_ticks(_stops_between_ticks, Stopped) -> None:
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    for sig, kind in ((signal.SIGINT, KeyboardInterrupt), (signal.SIGTERM, Stopped), (signal.SIGHUP, Stopped)):
        with _stops_between_ticks() as check:
            check()                                 # nothing pending
            os.kill(os.getpid(), sig)               # delivered here, in the main thread
            time.sleep(0.01)                        # the interpreter runs the handler: no raise
            with pytest.raises(kind) as got:
                check()
            if kind is Stopped:
                assert got.value.signame == signal.Signals(sig).name
        with pytest.raises(KeyboardInterrupt):
            with _stops_between_ticks():
                os.kill(os.getpid(), sig)
                time.sleep(0.01)
                os.kill(os.getpid(), sig)           # the operator insists: raised where it lands
                time.sleep(0.01)
    assert {s: signal.getsignal(s) for s in before} == before
