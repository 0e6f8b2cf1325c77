"""What recording costs the control loop: the same mission flown unpaced without and with a
session recording (`python -m amc.console.studies.recording_bench [seconds] [controller] [repeats]`)."""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

from amc.console.record.recorder import SessionRecorder
from amc.console.run.runner import Runner

__all__ = ["benchmark"]


def benchmark(mission: str = "setpoint", controller: str = "mpc", seconds: float = 60.0, repeats: int = 1,
              background: bool = True, out: Any = None) -> dict[str, Any]:
    """Fly the same mission unpaced without and with recording (`repeats` pairs, the best of
    each kept) and print the control loop's time both ways: wall time and the loop thread's CPU
    time (the writer process runs on another core), the recorder's share, the stop time and the
    files' sizes."""
    import sys
    import tempfile

    from amc.console.mission.schema import load_mission, resolve_mission
    from amc.console.mission.workspace import compute_workspace

    out = out or sys.stdout
    ws = compute_workspace()
    m = load_mission(resolve_mission(mission), [f'controller.name="{controller}"', f"duration={seconds}",
                                                f"metrics.start={min(10.0, 0.25 * seconds)}"])
    runs: dict[str, list[tuple[float, float]]] = {"base": [], "rec": []}
    stop_s, info, timing, sizes = [], {}, {}, {}
    for _ in range(repeats):
        for mode in ("base", "rec"):
            r = Runner(m, safe_region=ws.region)
            rec = None
            with tempfile.TemporaryDirectory() as tmp:
                if mode == "rec":
                    rec = SessionRecorder(workspace=ws, background=background)
                    if not rec.start(Path(tmp) / "s", r):
                        raise RuntimeError(rec.error)
                w0, c0 = time.perf_counter(), time.thread_time()
                r.run()
                runs[mode].append((time.perf_counter() - w0, time.thread_time() - c0))
                if rec is not None:
                    s0 = time.perf_counter()
                    folder = rec.stop()
                    stop_s.append(time.perf_counter() - s0)
                    if rec.error:
                        raise RuntimeError(rec.error)
                    info, timing = dict(rec.info), dict(rec.timing)
                    sizes = {p.name: p.stat().st_size for p in sorted(folder.iterdir())}
    bw, bc = min(w for w, _ in runs["base"]), min(c for _, c in runs["base"])
    rw, rc = min(w for w, _ in runs["rec"]), min(c for _, c in runs["rec"])
    res = {"mission": mission, "controller": controller, "seconds": seconds, "ticks": r.telemetry.k,
           "loop_wall_s": bw, "loop_wall_recording_s": rw, "loop_cpu_s": bc, "loop_cpu_recording_s": rc,
           "wall_overhead": rw / bw - 1.0, "cpu_overhead": rc / bc - 1.0,
           "recorder_in_loop_s": timing.get("tick_s", math.nan), "stop_s": min(stop_s), "info": info,
           "sizes": sizes}
    print(f"{mission} [{controller}] {seconds:g} s simulated, {res['ticks']} ticks, unpaced, best of {repeats}:\n"
          f"  control loop wall time {bw:.2f} s -> {rw:.2f} s recording ({100 * res['wall_overhead']:+.1f} %)\n"
          f"  control loop thread CPU {bc:.2f} s -> {rc:.2f} s recording ({100 * res['cpu_overhead']:+.1f} %); "
          f"the recorder's hook itself: {res['recorder_in_loop_s']:.2f} s "
          f"({100 * res['recorder_in_loop_s'] / bw:.1f} % of the loop)\n"
          f"  writer process CPU: {info.get('writer_cpu_s', math.nan):.2f} s for the telemetry "
          f"({100 * info.get('writer_cpu_s', math.nan) / bc:.1f} % of the loop's CPU), "
          f"{info.get('writer_cpu_total_s', math.nan):.2f} s with scene.viser\n"
          f"  stop (summary + scene.viser in the writer process): {res['stop_s']:.2f} s\n"
          "  files: " + ", ".join(f"{k} {v / 1e6:.2f} MB" for k, v in sizes.items()), file=out)
    return res


if __name__ == "__main__":   # python -m amc.console.studies.recording_bench [seconds] [controller] [repeats]
    import sys

    benchmark(seconds=float(sys.argv[1]) if len(sys.argv) > 1 else 60.0,
              controller=sys.argv[2] if len(sys.argv) > 2 else "mpc",
              repeats=int(sys.argv[3]) if len(sys.argv) > 3 else 1)
