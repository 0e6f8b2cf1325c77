"""Where a recording's encoded blocks go: encoded and written in this process (`InlineSink`) or in
a writer process fed through a pipe (`ProcessSink`), so that the control loop never waits on zstd
or the disk."""

from __future__ import annotations

import queue
import signal
import threading
from pathlib import Path
from typing import Any

from amc.console.record.topics import TelemetryEncoder

__all__ = ["STOP_SIGNALS", "SinkError", "InlineSink", "ProcessSink"]

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
"""The signals that stop a run (Ctrl-C, kill / systemd / docker stop, a closed terminal): the
recording process handles them and finishes the file; its writer process ignores them."""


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

    for sig in STOP_SIGNALS:   # Ctrl-C, kill, a closed terminal: the recording process's to handle
        signal.signal(sig, signal.SIG_IGN)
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
        old = {sig: signal.signal(sig, signal.SIG_IGN) for sig in STOP_SIGNALS} if main else {}
        try:   # the child starts with the stop signals ignored: a process group's SIGINT / SIGTERM is
            self.proc.start()   # the recording process's to handle; if that dies, the pipe's EOF finishes the file
        finally:
            for sig, handler in old.items():
                signal.signal(sig, handler)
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
