"""What the console's Disturb tab changes in a flying run: the fans, the rotor thrust noise and the
sensor noise, applied to the runner's lab and written into the mission (so that a saved mission
has them)."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from amc.console.live.commands import CommandError, SetFan, SetRotorNoise, SetSensorNoise
from amc.console.mission.schema import Mission
from amc.sim.config import RotorNoiseConfig

__all__ = ["set_fan", "set_rotor_noise", "set_sensor_noise"]


def set_fan(runner: Any, mission: Mission, cmd: SetFan) -> Mission:
    """Switch fan `cmd.index` of the lab on or off at `cmd.speed` [m/s]. Returns the mission with
    it. Raises CommandError for a fan the mission does not have."""
    fans = runner.lab.wind.fans
    if not 0 <= cmd.index < len(fans):
        raise CommandError("fan", cmd.index, f"this mission has {len(fans)} fan(s)")
    fans[cmd.index].enabled = bool(cmd.enabled)
    fans[cmd.index].speed = float(cmd.speed)
    wind = mission.wind
    cfgs = list(wind.fans)
    cfgs[cmd.index] = replace(cfgs[cmd.index], enabled=bool(cmd.enabled), speed=float(cmd.speed))
    return replace(mission, wind=replace(wind, fans=tuple(cfgs)))


def set_rotor_noise(runner: Any, mission: Mission, cmd: SetRotorNoise) -> Mission:
    """Rotor thrust noise on or off at `cmd.relative_std` (of hover thrust [-]), the mission's
    corner frequency kept. Returns the mission with it."""
    cfg = RotorNoiseConfig(enabled=bool(cmd.enabled), relative_std=cmd.relative_std,
                           corner_hz=mission.rotor_noise.corner_hz)
    runner.lab.set_rotor_noise(cfg)
    return replace(mission, rotor_noise=cfg)


def set_sensor_noise(runner: Any, mission: Mission, cmd: SetSensorNoise) -> Mission:
    """Sensor noise on (the mission's sensor settings) or off (exact sensors). Returns the mission
    with it."""
    cfg = replace(mission.sensors, enabled=bool(cmd.enabled))
    runner.lab.set_sensors(cfg)
    return replace(mission, sensors=cfg)
