"""Replay of a recorded session: scene.viser (built from the recorded frames) and a loopback
server that plays it in viser's own client.

viser ships its client as one self-contained page, `viser/client/build/index.html` inside the
installed package (the JavaScript is zstd-compressed inside it). Opened with
`?playbackPath=<url of a .viser file>` it fetches the file and plays it (FilePlayback.tsx:
play/pause, speed, a time slider, looping) without any websocket. `serve_replay` serves exactly
two things on 127.0.0.1: that page at `/` and the session's scene at `/scene.viser`, and
prints `http://127.0.0.1:PORT/?playbackPath=/scene.viser`; with `at` (`amc replay DIR --at T`) the same
page with AT_SCRIPT, at `/at?playbackPath=/scene.viser&at=T`, opens the recording at T seconds.

The scene file itself is written by `amc.console.record.scene_file.write_scene`.
"""

from __future__ import annotations

import http.server
import sys
import threading
from pathlib import Path
from typing import Any

import numpy as np

from amc.console.foreground import serve_until_interrupted
from amc.console.record.mcap_io import read_mcap
from amc.console.record.scene_file import SceneFrames, write_scene

__all__ = ["scene_from_mcap", "client_build", "serve_replay", "ReplayServer", "ensure_scene"]


def scene_from_mcap(mcap_path: Path | str) -> SceneFrames:
    """The scene frames recorded in a telemetry.mcap (to rebuild scene.viser after a crash)."""
    d = read_mcap(mcap_path, topics=("/scene/frame", "/scene/reference"),
                  keep_messages=("/scene/frame", "/scene/reference"))
    names = d.metadata.get("scene", {}).get("body_names", "").split(",")
    fr = SceneFrames(names)
    for m in d.messages.get("/scene/frame", []):
        fr.t.append(float(m["t"]))
        fr.xpos.append(np.asarray(m["body_position"], float))
        fr.xquat.append(np.asarray(m["body_orientation"], float))
        fr.ee.append(np.asarray(m["ee"], float))
        fr.ee_ref.append(np.asarray(m["ee_desired"], float))
        fr.forecast.append(np.asarray(m["forecast"], float).reshape(-1, 3))
        fr.plan.append(np.asarray(m["plan"], float).reshape(-1, 3))
    for m in d.messages.get("/scene/reference", []):
        fr.references.append((float(m["t"]), np.asarray(m["points"], float).reshape(-1, 3)))
    return fr




# ------------------------------------------------------------------------------ serving
def client_build() -> Path:
    """viser's built client page (index.html) inside the installed package."""
    import viser

    p = Path(viser.__file__).resolve().parent / "client" / "build" / "index.html"
    if not p.is_file():
        raise FileNotFoundError(f"viser's client build is missing ({p}); reinstall viser")
    return p


def ensure_scene(session: Path | str) -> Path:
    """The session's scene.viser, rebuilt from telemetry.mcap's /scene/frame topic (and the
    mission file's model) when it is missing, e.g. after the recording process was killed."""
    folder = Path(session)
    scene = folder / "scene.viser"
    if scene.is_file():
        return scene
    mcap = folder / "telemetry.mcap"
    if not mcap.is_file():
        raise FileNotFoundError(f"{folder}: neither scene.viser nor telemetry.mcap")
    import mujoco

    from amc.assets import LAB_XML
    from amc.console.mission.schema import load_mission

    frames = scene_from_mcap(mcap)
    mission = load_mission(folder / "mission.toml") if (folder / "mission.toml").is_file() else None
    xml = LAB_XML
    if mission is not None and getattr(mission, "scene", None):   # the mission's own MJCF scene
        from amc.assets import asset_path

        xml = asset_path(mission.scene)
    model = mujoco.MjModel.from_xml_path(str(xml))
    if frames.xpos and frames.xpos[0].shape[0] != model.nbody:
        raise ValueError(f"{mcap}: frames have {frames.xpos[0].shape[0]} bodies, the lab model {model.nbody}")
    from amc.console.mission.workspace import compute_workspace

    hover, yaw = (mission.hover, mission.yaw) if mission is not None else ((0.0, 0.0, 1.0), 0.0)
    return write_scene(scene, model, frames, compute_workspace(), hover, yaw)


AT_SCRIPT = b"""<script>(function () {
  // ?at=T: once the recording is loaded, go to T [s] (paused) through the player's own time field
  var at = parseFloat(new URLSearchParams(location.search).get("at"));
  if (!isFinite(at)) return;
  var n = 0, iv = setInterval(function () {
    var field = document.querySelector("input.mantine-NumberInput-input");
    if (!field) { if (++n > 3000) clearInterval(iv); return; }
    clearInterval(iv);
    Object.getOwnPropertyDescriptor(HTMLInputElement.prototype, "value").set.call(field, String(at));
    field.dispatchEvent(new Event("input", { bubbles: true }));
    window.__amcReplayAt = at;
  }, 100);
})();</script>"""
"""Added to viser's page served at `/at`: `/at?playbackPath=...&at=T` opens the recording at T
seconds (viser's player has no such parameter; this types T into its time field, which seeks there
and pauses)."""


def _client_page() -> bytes:
    """viser's client page with AT_SCRIPT before its closing body tag."""
    page = client_build().read_bytes()
    i = page.rfind(b"</body>")
    return page[:i] + AT_SCRIPT + page[i:] if i >= 0 else page + AT_SCRIPT


class _Handler(http.server.BaseHTTPRequestHandler):
    routes: dict[str, tuple[Path | bytes, str]] = {}

    def do_GET(self) -> None:  # noqa: N802 (http.server's name)
        path = self.path.split("?", 1)[0]
        if path not in self.routes:
            self.send_error(404, "not part of this replay")
            return
        file, ctype = self.routes[path]
        try:
            data = file if isinstance(file, bytes) else file.read_bytes()
        except OSError as exc:
            self.send_error(500, f"cannot read {file.name}: {exc.strerror}")
            return
        self.send_response(200)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(data)))
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        try:
            self.wfile.write(data)
        except (BrokenPipeError, ConnectionResetError):
            pass

    def log_message(self, format: str, *args: Any) -> None:  # quiet
        pass


class ReplayServer:
    """Serves viser's client and one .viser file on 127.0.0.1 (port 0: a free one)."""

    def __init__(self, scene: Path | str, port: int = 0, host: str = "127.0.0.1", at: float | None = None) -> None:
        self.scene = Path(scene)
        self.at = at
        """Where the printed URL opens the recording [s] (None: its start)."""
        routes: dict[str, tuple[Path | bytes, str]] = {
            "/": (client_build(), "text/html; charset=utf-8"), "/index.html": (client_build(), "text/html; charset=utf-8"),
            "/at": (_client_page(), "text/html; charset=utf-8"),     # the page that takes ?at=T
            "/scene.viser": (self.scene, "application/octet-stream")}
        handler = type("ReplayHandler", (_Handler,), {"routes": routes})
        self.httpd = http.server.ThreadingHTTPServer((host, port), handler)
        self.httpd.daemon_threads = True
        self.host = host
        self.port = int(self.httpd.server_address[1])
        self._thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        """The page that plays the scene."""
        if self.at is None:
            return f"http://{self.host}:{self.port}/?playbackPath=/scene.viser"
        return f"http://{self.host}:{self.port}/at?playbackPath=/scene.viser&at={self.at:g}"

    def start(self) -> "ReplayServer":
        self._thread = threading.Thread(target=self.httpd.serve_forever, name="amc-replay", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()
        if self._thread is not None:
            self._thread.join(5.0)


def serve_replay(session: Path | str, port: int = 0, block: bool = True, out: Any = None,
                 at: float | None = None) -> ReplayServer:
    """Serve a session folder's scene (or a .viser file) on loopback and print the URL (opening
    at `at` seconds if given); with block=True until Ctrl-C."""
    out = sys.stdout if out is None else out   # the stream of the call, not of the import

    p = Path(session)
    scene = p if p.suffix == ".viser" else ensure_scene(p)
    srv = ReplayServer(scene, port=port, at=at).start()
    print(f"amc replay: {srv.url}  ({scene}; Ctrl-C to stop)", file=out, flush=True)
    if block:
        serve_until_interrupted(srv.stop)
    return srv
