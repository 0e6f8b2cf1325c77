"""The flight envelope: the stable range of each field an operator can type, enforced where a
mission is loaded (`amc run --set`, a mission file, the console's upload) and where the console
changes a flying mission (MPC weights, fans, gain scales).

The ranges are what `amc analyze envelope` found by flying the shipped missions over a grid of
each field (console/studies/envelope.py; the README's "Flight envelope" table has every figure):
inside them the coupled arm and UAV stayed stable, beyond them they crashed or lost millimetre
tracking. They are narrower than what each configuration class accepts (`MPCConfig` takes
varsigma up to 100), which is what the classes' code can compute, not what flies. A mission that
must go beyond them on purpose (an experiment on the instability itself) sets
`supervisor.envelope = false`; the supervisor then still catches the flight.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

__all__ = ["ENVELOPE", "StableRange", "envelope_violation", "check_controller_params"]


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
                f"({self.beyond}); supervisor.envelope = false flies beyond it on purpose")


ENVELOPE: dict[str, StableRange] = {
    "controller.params.varsigma": StableRange(0.0, 12.0, "1/s", "15 crashed: 78 deg tilt in setpoint and wind"),
    "controller.params.horizon": StableRange(10, 30, "steps", "8 tilted 39 deg in setpoint and crashed in wind"),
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
