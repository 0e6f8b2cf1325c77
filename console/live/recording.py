"""The live session's recording: at most one in progress, one per run, started and stopped by the
operator (console/record/recorder.py writes the files). Closing a recording writes its scene file,
which takes a second or two, so by default it is finished off the simulation thread."""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any, Callable

from amc.console.live.commands import CommandError
from amc.console.record.recorder import SessionRecorder, default_session_folder

__all__ = ["LiveRecording"]


class LiveRecording:
    """The recording in progress, the last finished one, and the threads finishing recordings.

    Args:
        notify: called with (level, title, text) to tell the operator.
    """

    def __init__(self, notify: Callable[[str, str, str], None]) -> None:
        self.notify = notify
        self.recorder: SessionRecorder | None = None
        """The recording in progress, if any."""
        self.last: SessionRecorder | None = None
        """The last finished recording (for the download button)."""
        self._finishing: list[threading.Thread] = []
        self.folder: Path | None = None
        """The folder of the recording in progress (or the last one started)."""
        self.saving: list[str] = []
        """Folders still being written after their recording was stopped."""

    def start(self, runner: Any, mission_name: str, root: Path, workspace: Any, history: Any = None) -> None:
        """Record `runner` into a new timestamped folder under `root` (nothing if already
        recording); the scene file carries `workspace`'s cloud, the folder the snapshots of
        `history` (the timeline) at the telemetry's block boundaries, to fly on from in a replay.
        Raises CommandError."""
        if self.recorder is not None:
            return
        rec = SessionRecorder(on_error=lambda msg: self.notify("error", "Recording failed", msg), workspace=workspace,
                              snapshots=True)
        folder = default_session_folder(mission_name, root=root)
        if not rec.start(folder, runner, history=history):
            raise CommandError("record", str(folder), f"cannot record there: {rec.error}")
        self.recorder = rec
        self.folder = folder
        self.notify("info", "Recording", f"to {folder}")

    def stop(self, metrics: dict[str, Any], background: bool = True) -> None:
        """Close the recording in progress with the run's `metrics` (by default on another thread)."""
        rec, self.recorder = self.recorder, None
        if rec is None:
            return

        name = str(self.folder)
        self.saving.append(name)

        def finish() -> None:
            try:
                folder = rec.stop(metrics)
            finally:
                self.saving.remove(name)
            if rec.error is None and folder is not None:
                self.last = rec
                self.notify("info", "Recording saved", f"{folder} (Download gives it as a zip)")

        if background:
            t = threading.Thread(target=finish, name="amc-recording-stop", daemon=True)
            self._finishing = [x for x in self._finishing if x.is_alive()] + [t]
            t.start()
        else:
            finish()

    def join(self, timeout: float | None = None) -> None:
        """Wait for the recordings being finished in the background (each up to `timeout` [s])."""
        for t in self._finishing:
            t.join(timeout)

    def state_text(self, armed: bool = False) -> str:
        """What the status line says of recording: recording to a folder, saving one, armed for the
        next run, or '' (none)."""
        parts = []
        if self.recorder is not None:
            parts.append(f"recording to {self.folder}")
        elif armed:
            parts.append("recording armed: starts with the next run (Start or Reset)")
        parts += [f"saving {f} ..." for f in list(self.saving)]
        return "; ".join(parts)
