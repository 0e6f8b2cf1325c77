"""The flight envelope: the stable range of each field an operator can type, enforced where a
mission is loaded (`amc run --set`, a mission file, the console's upload) and where the console
changes a flying mission (MPC weights, fans, rotor noise, autopilot gain scales).

The ranges are what `amc analyze envelope` found by flying the shipped missions over a grid of
each field (console/studies/envelope.py; the README's "Flight envelope" table has every figure):
inside them the coupled arm and UAV stayed stable, beyond them they crashed or lost millimetre
tracking; where `amc analyze loop` measured the eq. 28 loop, a range also stays below the gain
at which it measured that loop go unstable. They are narrower than what each configuration class
accepts (`MPCConfig` takes varsigma up to 100), which is what the classes' code can compute, not
what flies. A mission that
must go beyond them on purpose (an experiment on the instability itself) sets
`envelope = false`; the supervisor then still catches the flight.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterator

__all__ = ["CONTROLLER_RANGES", "ENVELOPE", "FIELD_RANGES", "MPC_RANGES", "PREDICTOR_RANGES", "StableRange",
           "check_controller_params", "check_fan_speed", "check_field", "check_gain_scale",
           "check_mission_envelope", "check_predictor_params"]


@dataclass(frozen=True)
class StableRange:
    lo: float
    hi: float
    unit: str
    beyond: str
    """What the sweep saw just outside (for the refusal's message and the README)."""

    def holds(self, value: Any) -> bool:
        try:
            return self.lo <= float(value) <= self.hi
        except (TypeError, ValueError):
            return True            # not a number: the field's own validator names it

    def allowed(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        return (f"must be in [{self.lo:g}, {self.hi:g}]{unit}, the stable range of `amc analyze envelope` "
                f"({self.beyond}); envelope = false flies beyond it on purpose")


MPC_RANGES: dict[str, StableRange] = {
    "varsigma": StableRange(0.0, 15.0, "1/s", "flown stable to 70 in setpoint and wind, 100 tilted 54 deg in "
                            "wind; kept below the 17-27 that `amc analyze loop` measured at 0.39 m reach"),
    "correction_lead": StableRange(0.0, 0.1, "s", "flown stable to 0.5 in setpoint and wind; beyond 0.1 the loop "
                                   "crosses over above the 20 Hz that `amc analyze loop` measures"),
    "horizon": StableRange(10, 30, "steps", "8 gave 8.5 mm, 5 tilted the UAV 37 deg in setpoint"),
    "track_weight": StableRange(1e5, 1e12, "1/m^2", "1e4 tilted the UAV 45 deg in setpoint and crashed in wind"),
    "smooth_weight": StableRange(1e-9, 5.0, "s^4/m^2", "50 crashed in setpoint and wind: 79 deg tilt"),
    "u_max": StableRange(10.0, 200.0, "m/s^2", "5 gave 177 mm end-effector error in wind"),
    "d0": StableRange(0.0, 0.05, "m", "0.1 gave 60 mm end-effector error in setpoint, 97 in wind"),
    "pitch_rate_weight": StableRange(0.0, 3.0, "", "10 flew (mu 1.4-2.1 mm); without the correction's lead 10 tilted the "
                                     "UAV 18 deg in setpoint and 1000 crashed"),
}
"""The MPC's parameters (`controller.params.*` with `controller.name = "mpc"`)."""

BASELINE1_RANGES: dict[str, StableRange] = {
    "beta": StableRange(0.0, 500.0, "rad/(m^2 s)", "1000 crashed in setpoint: 78 deg tilt"),
}
BASELINE2_RANGES: dict[str, StableRange] = {
    "k": StableRange(0.0, 1.0, "m/s", "2 crashed in setpoint and wind: 79 deg tilt"),
    "a": StableRange(1.0, 1e6, "1/m", "the grid's ends: 1 gave 62 mm in wind"),
    "kp": StableRange(0.0, 1e8, "1/m^(2L)", "1e10 crashed in setpoint and wind: 79 deg tilt"),
    "alpha": StableRange(0.0, 100.0, "rad^2/s", "1e4 crashed in setpoint and wind: 79 deg tilt"),
}
CONTROLLER_RANGES: dict[str, dict[str, StableRange]] = {"mpc": MPC_RANGES, "baseline1": BASELINE1_RANGES,
                                                        "baseline2": BASELINE2_RANGES}
"""Stable ranges of each controller's parameters, by controller name."""

PREDICTOR_RANGES: dict[str, dict[str, StableRange]] = {}
"""Stable ranges of each predictor's parameters (`predictor.params.*`), by predictor name. None
narrower than the validators': ESN-RLS flew stable over each one's whole range (forgetting and
combine_forgetting 0.9-1, trace_bound 1-1e9)."""

FIELD_RANGES: dict[str, StableRange] = {
    "wind.fans.N.speed": StableRange(0.0, 8.0, "m/s", "one fan at 10 gave 59 mm end-effector error in wind, 15 a "
                                     "46 deg tilt; both at 8 peaked at 45 mm (mu 4.5 mm), both at 10 at 83 mm"),
    "gain_schedule.N.translational": StableRange(0.7, 2.0, "", "0.5 gave 82 mm end-effector error in wind, 0.3 "
                                                 "85 mm and 20 deg tilt in setpoint"),
    "gain_schedule.N.rotational": StableRange(0.5, 1.5, "", "the validator's range: 0.5 gave 4.1 mm and 9 deg tilt "
                                              "in setpoint"),
    "rotor_noise.relative_std": StableRange(0.0, 0.1, "x hover thrust", "0.2 gave 77 mm end-effector error and 14 "
                                            "deg tilt in wind, 0.3 crashed"),
    "sensors.mocap_pos_noise": StableRange(0.0, 0.003, "m", "0.05 crashed in setpoint and wind: 79 deg tilt"),
    "sensors.gyro_noise": StableRange(0.0, 0.3, "rad/s", "1 crashed in setpoint and wind: 79 deg tilt"),
}
"""Stable ranges of the mission's other operator fields, by `--set` path (N: any index)."""

ENVELOPE: dict[str, StableRange] = {f"controller.params.{k}": v for k, v in MPC_RANGES.items()} | FIELD_RANGES
"""Every range by `--set` path (the MPC's parameters as `controller.params.*`)."""


def _check_params(section: str, ranges: dict[str, StableRange], params: dict[str, Any]) -> tuple[str, Any, str] | None:
    for name, value in params.items():
        rng = ranges.get(name)
        if rng is not None and not rng.holds(value):
            return f"{section}.params.{name}", value, rng.allowed()
    return None


def check_controller_params(controller: str, params: dict[str, Any]) -> tuple[str, Any, str] | None:
    """(field, value, allowed) of the first parameter of `controller` outside the envelope, else None."""
    return _check_params("controller", CONTROLLER_RANGES.get(controller, {}), params)


def check_predictor_params(predictor: str, params: dict[str, Any]) -> tuple[str, Any, str] | None:
    """(field, value, allowed) of the first parameter of `predictor` outside the envelope, else None."""
    return _check_params("predictor", PREDICTOR_RANGES.get(predictor, {}), params)


def check_field(path: str, value: Any, pattern: str | None = None) -> tuple[str, Any, str] | None:
    """(path, value, allowed) if field `path` (FIELD_RANGES key `pattern`, default `path`) is
    outside the envelope, else None."""
    rng = FIELD_RANGES.get(pattern or path)
    if rng is None or rng.holds(value):
        return None
    return path, value, rng.allowed()


def check_fan_speed(index: int, speed: Any) -> tuple[str, Any, str] | None:
    """(field, value, allowed) if fan `index`'s speed [m/s] is outside the envelope, else None."""
    return check_field(f"wind.fans.{index}.speed", speed, "wind.fans.N.speed")


def check_gain_scale(translational: Any, rotational: Any, index: int | None = None) -> tuple[str, Any, str] | None:
    """(field, value, allowed) if an autopilot gain scale is outside the envelope, else None;
    `index`: the gain-schedule phase (None: the console's live scale)."""
    where = "gain_schedule.N" if index is None else f"gain_schedule.{index}"
    return (check_field(f"{where}.translational", translational, "gain_schedule.N.translational")
            or check_field(f"{where}.rotational", rotational, "gain_schedule.N.rotational"))


def _mission_refusals(mission: Any) -> Iterator[tuple[str, Any, str] | None]:
    """Each of `mission`'s envelope checks, in order: its (field, value, allowed) or None."""
    yield check_controller_params(mission.controller.name, mission.controller.params)
    yield check_predictor_params(mission.predictor.name, mission.predictor.params)
    for i, fan in enumerate(mission.wind.fans):
        yield check_fan_speed(i, fan.speed)
    for i, phase in enumerate(mission.gain_schedule):
        yield check_gain_scale(phase.translational, phase.rotational, i)
    yield check_field("rotor_noise.relative_std", mission.rotor_noise.relative_std)
    for name in ("mocap_pos_noise", "gyro_noise"):
        yield check_field(f"sensors.{name}", getattr(mission.sensors, name))


def check_mission_envelope(mission: Any) -> tuple[str, Any, str] | None:
    """(field, value, allowed) of the first field of `mission` outside the envelope, else None."""
    return next((r for r in _mission_refusals(mission) if r is not None), None)
