"""The flight envelope: the stable range of each field an operator can type, enforced where a
mission is loaded (`amc run --set`, a mission file, the console's upload) and where the console
changes a flying mission (MPC weights, fans, gain scales).

The ranges are what `amc analyze envelope` found by flying the shipped missions over a grid of
each field (console/studies/envelope.py; the README's "Flight envelope" table has every figure):
inside them the coupled arm and UAV stayed stable, beyond them they crashed or lost millimetre
tracking. They are narrower than what each configuration class accepts (`MPCConfig` takes
varsigma up to 100), which is what the classes' code can compute, not what flies. A mission that
must go beyond them on purpose (an experiment on the instability itself) sets
`envelope = false`; the supervisor then still catches the flight.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

__all__ = ["ENVELOPE", "StableRange", "envelope_violation", "check_controller_params", "check_fan_speed",
           "check_mission_envelope"]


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


ENVELOPE: dict[str, StableRange] = {
    "controller.params.varsigma": StableRange(0.0, 12.0, "1/s", "15 crashed: 78 deg tilt in setpoint and wind"),
    "controller.params.horizon": StableRange(10, 30, "steps", "8 tilted 39 deg in setpoint and crashed in wind"),
    "controller.params.track_weight": StableRange(1e5, 1e12, "1/m^2", "1e4 crashed: 79 deg tilt in setpoint"),
    "controller.params.smooth_weight": StableRange(1e-9, 5.0, "s^4/m^2", "50 crashed: 79 deg tilt in setpoint"),
    "controller.params.u_max": StableRange(10.0, 200.0, "m/s^2", "5 gave 144 mm end-effector error in setpoint"),
    "controller.params.d0": StableRange(0.0, 0.05, "m", "0.1 gave 60 mm end-effector error in setpoint"),
    "controller.params.pitch_rate_weight": StableRange(0.0, 3.0, "", "10 tilted the UAV 18 deg in setpoint"),
    "wind.fans.N.speed": StableRange(0.0, 8.0, "m/s", "10 gave 59 mm end-effector error in wind, 15 a 46 deg tilt"),
}
"""Stable range by `--set` path. Controller parameters apply to the MPC (`controller.name = "mpc"`)."""


def envelope_violation(path: str, value: Any) -> str | None:
    """The refusal's 'allowed' text if `value` of field `path` is outside its stable range, else None."""
    rng = ENVELOPE.get(path)
    if rng is None or rng.holds(value):
        return None
    return rng.allowed()


def check_controller_params(controller: str, params: dict[str, Any]) -> tuple[str, Any, str] | None:
    """(field, value, allowed) of the first MPC parameter outside the envelope, else None."""
    if controller != "mpc":
        return None
    for name, value in params.items():
        path = f"controller.params.{name}"
        why = envelope_violation(path, value)
        if why is not None:
            return path, value, why
    return None


def check_fan_speed(index: int, speed: Any) -> tuple[str, Any, str] | None:
    """(field, value, allowed) if fan `index`'s speed [m/s] is outside the envelope, else None."""
    why = envelope_violation("wind.fans.N.speed", speed)
    return None if why is None else (f"wind.fans.{index}.speed", speed, why)


def check_mission_envelope(mission: Any) -> tuple[str, Any, str] | None:
    """(field, value, allowed) of the first field of `mission` outside the envelope, else None."""
    refused = check_controller_params(mission.controller.name, mission.controller.params)
    if refused is not None:
        return refused
    for i, fan in enumerate(mission.wind.fans):
        refused = check_fan_speed(i, fan.speed)
        if refused is not None:
            return refused
    return None
