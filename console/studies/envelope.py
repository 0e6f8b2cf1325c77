"""`amc analyze envelope`: the flight envelope of the fields an operator can type, found by flying.

For each field, the shipped missions are flown with the field set to each value of a grid that
spans the range its validator accepts (everything else at the mission's values, the supervisor
off: this measures the bare coupled vehicle). A flight is stable when it ends without an abort,
the UAV tilts less than `TILT_LIMIT_DEG`, the end-effector error over the metrics window stays
under `EE_LIMIT_MM` and the UAV's distance from its hover point under `UAV_LIMIT_MM`. A field's
stable range is the longest run of grid values around its default where every mission flew
stable; its ends are the first values that did not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

__all__ = ["EE_LIMIT_MM", "FIELDS", "EnvelopeField", "TILT_LIMIT_DEG", "UAV_LIMIT_MM", "classify",
           "stable_range", "sweep", "format_table"]

TILT_LIMIT_DEG = 15.0
"""A stable flight's largest UAV tilt [deg] (hover with the arm working: 1-4 deg)."""
EE_LIMIT_MM = 50.0
"""A stable flight's largest end-effector error in the metrics window [mm] (Table VI: 10-40)."""
UAV_LIMIT_MM = 300.0
"""A stable flight's largest UAV distance from the hover point in the metrics window [mm]."""


@dataclass(frozen=True)
class EnvelopeField:
    """One operator field and the grid it is flown at."""

    path: str
    """The `--set` path (mission field)."""
    label: str
    """What the operator sees, with the unit."""
    default: float
    values: tuple[float, ...]
    """Grid, increasing, holding the default."""
    missions: tuple[str, ...] = ("setpoint", "wind")
    extra: tuple[str, ...] = ()
    """Other overrides the field needs (e.g. the controller it belongs to)."""
    integer: bool = False

    def override(self, value: float) -> str:
        v = int(value) if self.integer else float(value)
        return f"{self.path}={v!r}"


MPC = "controller.params"
FIELDS: tuple[EnvelopeField, ...] = (
    EnvelopeField(f"{MPC}.varsigma", "eq. 28 correction gain varsigma [1/s]", 10.0,
                  (0.0, 2.0, 5.0, 8.0, 10.0, 12.0, 15.0, 20.0, 50.0, 100.0)),
    EnvelopeField(f"{MPC}.horizon", "MPC horizon N [steps]", 15, (1, 3, 5, 8, 10, 15, 20, 25, 30), integer=True),
    EnvelopeField(f"{MPC}.track_weight", "tracking weight Lambda1 [1/m^2]", 1e6,
                  (1e-6, 1e2, 1e4, 1e5, 3e5, 1e6, 3e6, 1e7, 1e8, 1e10, 1e12)),
    EnvelopeField(f"{MPC}.smooth_weight", "smoothness weight Lambda2 [s^4/m^2]", 0.5,
                  (1e-9, 1e-3, 0.05, 0.2, 0.5, 2.0, 5.0, 50.0, 1e3, 1e9)),
    EnvelopeField(f"{MPC}.u_max", "acceleration bound u_max [m/s^2]", 20.0, (0.1, 1.0, 3.0, 5.0, 10.0, 20.0, 50.0, 200.0)),
    EnvelopeField(f"{MPC}.d0", "workspace safe distance d0 [m]", 0.01, (0.0, 0.005, 0.01, 0.02, 0.05, 0.1)),
    EnvelopeField(f"{MPC}.pitch_rate_weight", "pitch-rate weight w [-]", 0.0, (0.0, 1.0, 3.0, 10.0, 30.0, 100.0, 1e3, 1e6)),
    EnvelopeField(f"{MPC}.lead_steps", "reference lead [steps]", 0, (0, 2, 5, 10, 15, 20), integer=True,
                  missions=("setpoint",)),
    EnvelopeField(f"{MPC}.tool_pitch_gain", "tool-pitch task rate k [1/s]", 5.0, (0.0, 1.0, 5.0, 10.0, 20.0, 50.0, 100.0),
                  missions=("setpoint",), extra=(f"{MPC}.tool_pitch=-1.5707963",)),
    EnvelopeField("wind.fans.0.speed", "fan 1 speed [m/s]", 6.0, (0.0, 3.0, 6.0, 8.0, 10.0, 12.0, 15.0), missions=("wind",)),
)
"""The fields swept by default (`--field` picks some)."""


def classify(metrics: dict[str, Any]) -> tuple[bool, str]:
    """(stable, why not) of one flight's metrics.json."""
    if metrics.get("status") == "aborted":
        return False, f"aborted: {metrics.get('reason', '')}"
    tilt = metrics.get("uav_tilt_deg", {}).get("max", math.nan)
    ee = metrics.get("ee_mm", {}).get("kappa", math.nan)
    uav = metrics.get("uav_mm", {}).get("kappa", math.nan)
    if not tilt < TILT_LIMIT_DEG:
        return False, f"tilt {tilt:.0f} deg"
    if not ee < EE_LIMIT_MM:
        return False, f"end-effector error {ee:.0f} mm"
    if not uav < UAV_LIMIT_MM:
        return False, f"UAV {uav:.0f} mm from hover"
    return True, ""


def stable_range(field: EnvelopeField, stable: Sequence[bool]) -> tuple[float, float] | None:
    """The longest run of stable grid values that holds the default, as (lowest, highest); None
    when the default itself is unstable."""
    vals = list(field.values)
    i = min(range(len(vals)), key=lambda j: abs(vals[j] - field.default))
    if not stable[i]:
        return None
    lo = hi = i
    while lo > 0 and stable[lo - 1]:
        lo -= 1
    while hi < len(vals) - 1 and stable[hi + 1]:
        hi += 1
    return vals[lo], vals[hi]


def _fly(job: tuple[str, list[str]]) -> dict[str, Any]:
    from amc.console.mission.schema import load_mission, resolve_mission
    from amc.console.run.runner import Runner

    mission, overrides = job
    try:
        runner = Runner(load_mission(resolve_mission(mission), overrides), telemetry="recent")
    except ValueError as exc:               # refused by a validator: outside the accepted range
        return {"status": "refused", "reason": str(exc)}
    result = runner.run()
    m = result.metrics
    keep = ("status", "reason", "ee_mm", "uav_mm", "uav_tilt_deg", "sim_time_s")
    return {k: m[k] for k in keep if k in m}


def sweep(fields: Sequence[EnvelopeField], duration: float = 20.0, seed: int = 0, workers: int = 2,
          base: Sequence[str] = (), progress: Callable[[int, int], None] | None = None) -> list[dict[str, Any]]:
    """Fly every (field, value, mission); one dict per field with its runs and stable range."""
    from amc.console.studies.trials import in_workers

    start = min(10.0, 0.25 * duration)
    jobs, where = [], []
    for fi, f in enumerate(fields):
        for vi, v in enumerate(f.values):
            for mi, name in enumerate(f.missions):
                ov = [f"duration={duration}", f"seed={seed}", f"metrics.start={start}", "supervisor.enabled=false",
                      *base, *f.extra, f.override(v)]
                jobs.append((name, ov))
                where.append((fi, vi, mi))
    runs: list[list[list[dict[str, Any] | None]]] = [[[None] * len(f.missions) for _ in f.values] for f in fields]
    done = 0
    for i, m in in_workers(_fly, jobs, workers):
        fi, vi, mi = where[i]
        runs[fi][vi][mi] = m
        done += 1
        if progress is not None:
            progress(done, len(jobs))
    out = []
    for f, rows in zip(fields, runs):
        per_value = []
        for v, ms in zip(f.values, rows):
            verdicts = [classify(m) if m.get("status") != "refused" else (False, "refused") for m in ms]
            per_value.append({"value": v, "stable": all(ok for ok, _ in verdicts),
                              "why": "; ".join(f"{name}: {why}" for name, (ok, why) in zip(f.missions, verdicts) if not ok),
                              "missions": dict(zip(f.missions, ms))})
        rng = stable_range(f, [p["stable"] for p in per_value])
        out.append({"field": f.path, "label": f.label, "default": f.default, "missions": list(f.missions),
                    "stable_range": list(rng) if rng else None, "values": per_value})
    return out


def format_table(results: Sequence[dict[str, Any]]) -> str:
    """A markdown table: field, default, stable range, the first unstable value each side and why."""
    lines = ["| field | default | stable range | first unstable below | first unstable above |",
             "|---|---|---|---|---|"]
    for r in results:
        vals = r["values"]
        rng = r["stable_range"]
        if rng is None:
            lines.append(f"| {r['label']} (`{r['field']}`) | {r['default']:g} | default unstable | | |")
            continue
        idx = [p["value"] for p in vals]
        lo_i, hi_i = idx.index(rng[0]), idx.index(rng[1])
        below = f"{vals[lo_i - 1]['value']:g} ({vals[lo_i - 1]['why']})" if lo_i > 0 else "none in the grid"
        above = f"{vals[hi_i + 1]['value']:g} ({vals[hi_i + 1]['why']})" if hi_i < len(vals) - 1 else "none in the grid"
        lines.append(f"| {r['label']} (`{r['field']}`) | {r['default']:g} | [{rng[0]:g}, {rng[1]:g}] | {below} | {above} |")
    return "\n".join(lines)


def write(results: Sequence[dict[str, Any]], out: Path) -> None:
    """envelope.json (every flight) and envelope.md (the table) in folder `out`."""
    import json

    from amc.console.paths import atomic_file
    from amc.console.run.runner import json_safe

    out.mkdir(parents=True, exist_ok=True)
    with atomic_file(out / "envelope.json") as f:
        f.write((json.dumps(json_safe(list(results)), indent=1) + "\n").encode())
    with atomic_file(out / "envelope.md") as f:
        f.write((format_table(results) + "\n").encode())
