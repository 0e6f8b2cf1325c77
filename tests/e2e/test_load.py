"""The console under the load of several browsers, in a module of its own: the other modules'
shared console (and its page) is closed by then, so it does not fly beside this one."""

from __future__ import annotations

from typing import Any

import pytest

pytestmark = pytest.mark.slow


def test_three_browsers_for_a_minute_of_flight(browser: Any) -> None:
    """The load test's function (`amc bench-ui --clients 3 --seconds 60` prints the figures):
    three browsers watch a flight and every one keeps receiving scene updates while the
    simulation keeps flying. The real-time factor itself is a benchmark figure, not asserted
    tightly here: this machine is shared (AMC_BENCH_UI_SECONDS sets the length, default 20 s)."""
    import os

    from amc.console.web.bench_ui import bench_ui

    seconds = float(os.environ.get("AMC_BENCH_UI_SECONDS", "20"))
    r = bench_ui("setpoint", clients=3, seconds=seconds, browser=browser)
    print(f"three browsers, {seconds:.0f} s: real-time factor {r['realtime_factor']:.2f}, "
          f"missed ticks {r['missed_ticks']}, server frames {r['server_frames_per_s']:.1f}/s, "
          f"messages per browser {r['ws_messages_per_s']}")
    assert r["state"] == "running" and r["controller"] == "mpc"
    # flying and serving, not stalled: loose bounds, since three software-rendered browsers share
    # the 2 cores with the simulation and whatever else runs on the machine (loaded: real-time
    # factor 0.19 and 0.049, 8.5 frames pushed per second; quiet: 1.0 and about 30)
    assert r["sim_s"] > 0.01 * r["wall_s"]
    assert r["server_frames_per_s"] > 1.0
    assert all(v > 1.0 for v in r["ws_messages_per_s"]), r["ws_messages_per_s"]
    assert all(v > 0.0 for v in r["pose_updates_applied_per_s"]), r["pose_updates_applied_per_s"]
