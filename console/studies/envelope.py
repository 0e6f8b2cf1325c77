"""`amc analyze envelope`: the flight envelope of the fields an operator can type, found by flying.

For each field, the shipped missions are flown with the field set to each value of a grid that
spans the range its validator accepts (everything else at the mission's values, the supervisor
and the enforced envelope off: this measures the bare coupled vehicle). A flight is stable when
it ends without an abort, the UAV tilts less than `TILT_LIMIT_DEG`, the end-effector error over
the metrics window stays under the field's limit (`EE_LIMIT_MM`; the baselines'
`BASELINE_EE_LIMIT_MM`) and the UAV's distance from its hover point under `UAV_LIMIT_MM`. A
field's stable range is the longest run of grid values around its default where every mission
flew stable; its ends are the first values that did not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

__all__ = ["BASELINE_EE_LIMIT_MM", "EE_LIMIT_MM", "FIELDS", "EnvelopeField", "TILT_LIMIT_DEG", "UAV_LIMIT_MM", "classify",
           "stable_range", "sweep", "read_log", "format_table"]

TILT_LIMIT_DEG = 15.0
"""A stable flight's largest UAV tilt [deg] (hover with the arm working: 1-4 deg)."""
EE_LIMIT_MM = 50.0
"""A stable flight's largest end-effector error in the metrics window [mm] (Table VI: 10-40)."""
BASELINE_EE_LIMIT_MM = 150.0
"""The baselines' largest end-effector error for a stable flight [mm] (over twice their own)."""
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
    duration: float | None = None
    """Seconds per flight, where the field needs the whole mission (the peg-in-hole task's 40 s);
    None: the sweep's."""
    ee_limit: float = EE_LIMIT_MM
    """A stable flight's largest end-effector error [mm]: the baselines' own error in the wind is
    50-65 mm at their defaults (Table VI), so theirs is `BASELINE_EE_LIMIT_MM`."""
    sets: tuple[str, ...] = ()
    """The overrides as `--set` texts with `{v}` for the value, where `path=value` cannot say it
    (a gain-schedule phase, both fans at once); empty: `path=value`."""

    def override(self, value: float) -> list[str]:
        v = int(value) if self.integer else float(value)
        return [t.format(v=repr(v)) for t in self.sets] if self.sets else [f"{self.path}={v!r}"]


MPC = "controller.params"
B1 = ('controller.name="baseline1"', "controller.params={}")
B2 = ('controller.name="baseline2"', "controller.params={}")
PRED = "predictor.params"
FIELDS: tuple[EnvelopeField, ...] = (
    EnvelopeField(f"{MPC}.varsigma", "eq. 28 correction gain varsigma [1/s]", 10.0,
                  (0.0, 5.0, 10.0, 20.0, 30.0, 50.0, 70.0, 100.0)),
    EnvelopeField(f"{MPC}.correction_lead", "eq. 28 correction lead tau [s]", 0.04,
                  (0.0, 0.01, 0.02, 0.04, 0.06, 0.1, 0.2, 0.5)),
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
    EnvelopeField(f"{MPC}.tool_pitch_gain", "tool-pitch task rate k [1/s]", 5.0, (0.0, 1.0, 5.0, 20.0, 100.0),
                  missions=("peg-in-hole",), duration=40.0),
    EnvelopeField(f"{MPC}.beta", "Baseline I gain beta [rad/(m^2 s)]", 200.0,
                  (0.0, 50.0, 200.0, 500.0, 1000.0, 1e4), extra=B1, ee_limit=BASELINE_EE_LIMIT_MM),
    EnvelopeField(f"{MPC}.k", "Baseline II feedback k [m/s]", 0.2, (0.0, 0.1, 0.2, 0.5, 1.0, 2.0, 10.0),
                  extra=B2, ee_limit=BASELINE_EE_LIMIT_MM),
    EnvelopeField(f"{MPC}.a", "Baseline II saturation slope a [1/m]", 100.0,
                  (1.0, 30.0, 100.0, 300.0, 1e4, 1e6), extra=B2, ee_limit=BASELINE_EE_LIMIT_MM),
    EnvelopeField(f"{MPC}.kp", "Baseline II potential Kp [1/m^2L]", 1e6, (0.0, 1e6, 1e8, 1e10, 1e15),
                  extra=B2, ee_limit=BASELINE_EE_LIMIT_MM),
    EnvelopeField(f"{MPC}.alpha", "Baseline II potential gain alpha [rad^2/s]", 1.0,
                  (0.0, 1.0, 10.0, 100.0, 1e4), extra=B2, ee_limit=BASELINE_EE_LIMIT_MM),
    EnvelopeField(f"{MPC}.zeta", "Baseline II dead zone zeta [m^2]", 1e-4, (0.0, 1e-4, 1e-2, 1.0),
                  extra=B2, ee_limit=BASELINE_EE_LIMIT_MM),
    EnvelopeField(f"{MPC}.L", "Baseline II exponent L [-]", 3, (3, 5, 10), integer=True, extra=B2, ee_limit=BASELINE_EE_LIMIT_MM),
    EnvelopeField(f"{PRED}.forgetting", "ESN-RLS forgetting factor [-]", 0.9999,
                  (0.9, 0.99, 0.999, 0.9999, 1.0)),
    EnvelopeField(f"{PRED}.combine_forgetting", "ESN-RLS combination forgetting [-]", 0.998,
                  (0.9, 0.99, 0.998, 1.0)),
    EnvelopeField(f"{PRED}.trace_bound", "ESN-RLS covariance trace bound [-]", 100.0,
                  (1.0, 100.0, 1e5, 1e9)),
    EnvelopeField("gain_schedule.N.translational", "autopilot translational gain scale [-]", 1.0,
                  (0.3, 0.5, 0.7, 1.0, 1.3, 1.6, 2.0),
                  sets=("gain_schedule=[{{start = 5.0, translational = {v}}}]",)),
    EnvelopeField("gain_schedule.N.rotational", "autopilot rotational gain scale [-]", 1.0,
                  (0.5, 0.7, 1.0, 1.3, 1.5),
                  sets=("gain_schedule=[{{start = 5.0, rotational = {v}}}]",)),
    EnvelopeField("rotor_noise.relative_std", "rotor thrust noise [x hover thrust]", 0.05,
                  (0.0, 0.05, 0.1, 0.2, 0.3)),
    EnvelopeField("sensors.mocap_pos_noise", "motion-capture position noise [m]", 2e-4,
                  (0.0, 2e-4, 3e-3, 0.05)),
    EnvelopeField("sensors.gyro_noise", "gyro noise [rad/s]", 3e-3, (0.0, 3e-3, 0.03, 0.3, 1.0)),
    EnvelopeField("wind.fans.0.speed", "fan 1 speed [m/s]", 6.0, (0.0, 3.0, 6.0, 8.0, 10.0, 12.0, 15.0), missions=("wind",)),
    EnvelopeField("wind.fans.N.speed", "both fans' speed [m/s]", 6.0, (0.0, 6.0, 7.0, 8.0, 10.0),
                  missions=("wind",), sets=("wind.fans.0.speed={v}", "wind.fans.1.speed={v}")),
)
"""The fields swept by default (`--field` picks some)."""


def classify(metrics: dict[str, Any], ee_limit: float = EE_LIMIT_MM) -> tuple[bool, str]:
    """(stable, why not) of one flight's metrics.json; `ee_limit` the largest end-effector error [mm]."""
    if metrics.get("status") == "aborted":
        return False, f"aborted: {metrics.get('reason', '')}"
    tilt = metrics.get("uav_tilt_deg", {}).get("max", math.nan)
    ee = metrics.get("ee_mm", {}).get("kappa", math.nan)
    uav = metrics.get("uav_mm", {}).get("kappa", math.nan)
    if not tilt < TILT_LIMIT_DEG:
        return False, f"tilt {tilt:.0f} deg"
    if not ee < ee_limit:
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


Job = tuple[str, list[str]]


def plan(fields: Sequence[EnvelopeField], duration: float = 20.0, seed: int = 0,
         base: Sequence[str] = ()) -> tuple[list[Job], list[tuple[int, int, int]]]:
    """Every flight of a sweep: (mission, overrides) and where it belongs (field, value, mission)."""
    jobs, where = [], []
    for fi, f in enumerate(fields):
        secs = f.duration or duration
        start = min(10.0, 0.25 * secs)
        for vi, v in enumerate(f.values):
            for mi, name in enumerate(f.missions):
                ov = [f"duration={secs}", f"seed={seed}", f"metrics.start={start}", "supervisor.enabled=false",
                      "envelope=false", *base, *f.extra, *f.override(v)]
                jobs.append((name, ov))
                where.append((fi, vi, mi))
    return jobs, where


def summarize(fields: Sequence[EnvelopeField], flights: Sequence[dict[str, Any]],
              where: Sequence[tuple[int, int, int]]) -> list[dict[str, Any]]:
    """One dict per field with its runs and stable range, from the flights' metrics (plan's order)."""
    runs: list[list[list[dict[str, Any]]]] = [[[{}] * len(f.missions) for _ in f.values] for f in fields]
    for (fi, vi, mi), m in zip(where, flights):
        runs[fi][vi][mi] = m
    out = []
    for f, rows in zip(fields, runs):
        per_value = []
        for v, ms in zip(f.values, rows):
            verdicts = [classify(m, f.ee_limit) if m.get("status") != "refused" else (False, "refused") for m in ms]
            per_value.append({"value": v, "stable": all(ok for ok, _ in verdicts),
                              "why": "; ".join(f"{name}: {why}" for name, (ok, why) in zip(f.missions, verdicts) if not ok),
                              "missions": dict(zip(f.missions, ms))})
        rng = stable_range(f, [p["stable"] for p in per_value])
        out.append({"field": f.path, "label": f.label, "default": f.default, "missions": list(f.missions),
                    "controller": _controller(f), "stable_range": list(rng) if rng else None, "values": per_value})
    return out


def _controller(f: EnvelopeField) -> str:
    for ov in f.extra:
        if ov.startswith("controller.name="):
            return ov.split("=", 1)[1].strip('"')
    return "mpc"


def sweep(fields: Sequence[EnvelopeField], duration: float = 20.0, seed: int = 0, workers: int = 2,
          base: Sequence[str] = (), progress: Callable[[int, int], None] | None = None,
          log: Path | None = None) -> list[dict[str, Any]]:
    """Fly every (field, value, mission); one dict per field with its runs and stable range.

    `log`: a JSON-lines file that gets every flight as it lands (mission, overrides, metrics); the
    flights it already holds are not flown again, so an interrupted sweep resumes where it stopped."""
    import json

    from amc.console.studies.trials import in_workers

    jobs, where = plan(fields, duration, seed, base)
    flights: list[dict[str, Any]] = [{}] * len(jobs)
    done = read_log(log, jobs) if log is not None and log.exists() else {}
    for i, m in done.items():
        flights[i] = m
    todo = [i for i in range(len(jobs)) if i not in done]
    fh = log.open("a") if log is not None else None
    try:
        for n, (j, m) in enumerate(in_workers(_fly, [jobs[i] for i in todo], workers), 1):
            flights[todo[j]] = m
            if fh is not None:
                fh.write(json.dumps({"mission": jobs[todo[j]][0], "overrides": jobs[todo[j]][1], "metrics": m}) + "\n")
                fh.flush()
            if progress is not None:
                progress(len(done) + n, len(jobs))
    finally:
        if fh is not None:
            fh.close()
    return summarize(fields, flights, where)


def read_log(log: Path, jobs: Sequence[Job]) -> dict[int, dict[str, Any]]:
    """The flights of `log` that belong to `jobs`, by job index (a torn last line is skipped)."""
    import json

    index = {json.dumps([name, list(ov)]): i for i, (name, ov) in enumerate(jobs)}
    out: dict[int, dict[str, Any]] = {}
    for line in log.read_text().splitlines():
        try:
            rec = json.loads(line)
            key = json.dumps([rec["mission"], rec["overrides"]])
        except (ValueError, KeyError, TypeError):
            continue
        if key in index:
            out[index[key]] = rec["metrics"]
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
