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
