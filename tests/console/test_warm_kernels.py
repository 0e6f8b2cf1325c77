"""No compiled loop is compiled (or loaded from numba's disk cache) inside a flight: every kernel's
owner warms it, with the argument types the flight passes (read-only arrays included: a fixed
reference's window is read-only), when the owner is built. A kernel met first in a tick compiles
there, which on a fresh install (an empty cache) stalls that tick for seconds, and a live console
counts them as missed ticks. Each flight runs in a fresh process, because a kernel warmed by an
earlier flight in the same process would hide the miss."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

PROBE = r"""
import json, sys
from numba.core.registry import CPUDispatcher
from amc.console.mission.schema import load_mission, resolve_mission
from amc.console.run.runner import Runner

def specialisations():
    out = {}
    for name, mod in list(sys.modules.items()):
        if name.startswith("amc.") and mod is not None:
            for attr, obj in vars(mod).items():
                if isinstance(obj, CPUDispatcher) and obj.__module__ == name:
                    out[name + "." + attr] = [str(s) for s in obj.overloads]
    return out

runner = Runner(load_mission(resolve_mission(sys.argv[1]), ["duration=0.5", "metrics.start=0", *sys.argv[2:]]))
before = specialisations()
while runner.tick():
    pass
after = specialisations()
new = {k: [s for s in v if s not in before.get(k, [])] for k, v in after.items()}
print(json.dumps({"status": runner.status, "reason": runner.reason, "kernels": sorted(after),
                  "new": {k: v for k, v in new.items() if v}}))
"""

FLIGHTS = [
    *[(m, []) for m in ("collect", "ellipse", "gain-schedule", "hold", "peg-in-hole", "peg-in-hole-wind",
                         "setpoint", "wind")],
    *[("setpoint", [f'predictor.name="{p}"', "predictor.params={}"]) for p in ("esn", "ar", "linearized")],
    *[("setpoint", [f'controller.name="{c}"', "controller.params={}"]) for c in ("baseline1", "baseline2")],
    ("setpoint", ['lab.realism="paper"']),
    ("peg-in-hole", ['lab.realism="paper"']),
]


@pytest.mark.parametrize("mission,overrides", FLIGHTS, ids=[f"{m}{'-' + o[0] if o else ''}" for m, o in FLIGHTS])
def test_no_kernel_is_compiled_inside_a_flight(mission: str, overrides: list[str]) -> None:
    done = subprocess.run([sys.executable, "-c", PROBE, mission, *overrides], capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    got = json.loads(done.stdout.splitlines()[-1])
    assert got["status"] == "ok", got["reason"]
    assert got["kernels"], "no compiled loop loaded: the probe would pass whatever the warm-ups do"
    assert not got["new"], f"compiled inside the flight (not warmed when their owner was built): {got['new']}"
