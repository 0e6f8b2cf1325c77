"""Typed commands from the web console to the simulation thread.

GUI callbacks (viser's thread pool) never touch MuJoCo, the runner or the controllers: they
validate what the user typed, build one of these small frozen dataclasses and enqueue it with
`Session.submit`. The simulation thread drains the queue between two control ticks and applies
each command (console/live/session.py); a command that still fails there is reported back as a
notification and never stops the simulation.

`client` is the viser client id of whoever sent the command (None: the server itself, a test or
the CLI): replies about that command go to that client only; state changes reach every client
through the shared GUI handles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Union

from amc.console.mission.schema import Mission

__all__ = [
    "Command",
    "CommandError",
    "Refusal",
    "Start",
    "Pause",
    "Step",
    "Reset",
    "ResumeArm",
    "SetSpeed",
    "LoadMission",
    "SetTarget",
    "SwitchController",
    "SwitchPredictor",
    "SetPredictorFlag",
    "UpdateMPC",
    "SetFan",
    "SetRotorNoise",
    "SetSensorNoise",
    "SetGainScale",
    "SetRealism",
    "GoBack",
    "finite",
    "SPEED_RANGE",
    "describe_command",
    "refusal_title",
    "TakeControls",
    "ReleaseControls",
    "AskForControls",
    "PILOT_COMMANDS",
]

SPEED_RANGE = (0.05, 4.0)
"""Allowed speed factors: simulated seconds per wall second [-]."""


class CommandError(ValueError):
    """A command's argument is invalid; the message names the field, the value and the range."""

    def __init__(self, field: str, value: object, allowed: str) -> None:
        self.field = field
        self.value = value
        self.allowed = allowed
        super().__init__(f"{field} = {value!r}: {allowed}")


class Refusal(CommandError):
    """A refusal told in a whole sentence for the operator (`text`), naming `field` for code."""

    def __init__(self, text: str, field: str = "", value: object = None) -> None:
        super().__init__(field, value, text)
        self.args = (text,)

    def __str__(self) -> str:
        return str(self.args[0])


def finite(field: str, value: Any, lo: float = -math.inf, hi: float = math.inf) -> float:
    """`value` as a float if it is a finite number in [lo, hi]; else CommandError naming `field`."""
    if isinstance(value, bool):
        raise CommandError(field, value, "must be a number")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise CommandError(field, value, "must be a number") from None
    if not math.isfinite(v):
        raise CommandError(field, value, "must be a finite number")
    if not lo <= v <= hi:
        raise CommandError(field, value, f"must be in [{lo:g}, {hi:g}]")
    return v


@dataclass(frozen=True)
class Start:
    """Run (paced to real time times the speed factor)."""

    client: int | None = None


@dataclass(frozen=True)
class Pause:
    """Stop stepping; the state is kept."""

    client: int | None = None


@dataclass(frozen=True)
class Step:
    """Advance `ticks` control ticks now, then stay paused."""

    ticks: int = 1
    client: int | None = None

    def __post_init__(self) -> None:
        if isinstance(self.ticks, bool) or not isinstance(self.ticks, int) or not 1 <= self.ticks <= 50_000:
            raise CommandError("ticks", self.ticks, "must be an integer in [1, 50000]")


@dataclass(frozen=True)
class Reset:
    """Restart from t = 0, paused: the mission as edited (targets, controller, weights, disturbances
    kept), or with `as_file` the mission as its file gives it (every edit dropped)."""

    client: int | None = None
    as_file: bool = False


@dataclass(frozen=True)
class ResumeArm:
    """Give the arm back to the controller after the supervisor took it into its hold."""

    client: int | None = None


@dataclass(frozen=True)
class SetSpeed:
    """Speed factor: simulated seconds per wall second [-]."""

    factor: float
    client: int | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "factor", finite("speed", self.factor, *SPEED_RANGE))


@dataclass(frozen=True)
class LoadMission:
    """Replace the mission (already parsed and validated) and reset, paused."""

    mission: Mission
    client: int | None = None


@dataclass(frozen=True)
class SetTarget:
    """Move one target of the reference: index 0 for a setpoint or an ellipse/circle centre,
    the waypoint index for waypoints, 0 (pick) or 1 (hole) for the peg-in-hole task (its
    objects move with it). Position in the world frame [m]."""

    index: int
    position: tuple[float, float, float]
    client: int | None = None
    dragging: bool = False
    """Sent while a gizmo is being dragged (not its last position): a peg-in-hole object that
    cannot go there stays where it is without a notification; the drag's end reports it."""

    def __post_init__(self) -> None:
        if isinstance(self.index, bool) or not isinstance(self.index, int) or self.index < 0:
            raise CommandError("target index", self.index, "must be a non-negative integer")
        if len(self.position) != 3:
            raise CommandError("target position", self.position, "must be 3 numbers [m]")
        p = tuple(finite(f"target position[{i}]", v, -20.0, 20.0) for i, v in enumerate(self.position))
        object.__setattr__(self, "position", p)


@dataclass(frozen=True)
class SwitchController:
    """Fly on with another registered controller, started from the current measurement."""

    name: str
    client: int | None = None


@dataclass(frozen=True)
class SwitchPredictor:
    """Predict with another registered predictor, started from the current measurement."""

    name: str
    client: int | None = None


@dataclass(frozen=True)
class SetPredictorFlag:
    """Set a boolean attribute of the running predictor (e.g. `rls`: online learning on/off)."""

    name: str
    value: bool
    client: int | None = None


@dataclass(frozen=True)
class UpdateMPC:
    """Change MPC config fields (`MPCConfig` names and values); applied at the next tick."""

    changes: tuple[tuple[str, Any], ...]
    client: int | None = None

    def __post_init__(self) -> None:
        changes = self.changes
        if isinstance(changes, dict):           # {name: value}: the same changes as pairs
            changes = tuple(changes.items())
        try:
            pairs = tuple((k, v) for k, v in changes)
        except (TypeError, ValueError):
            pairs = None
        if pairs is None or not all(isinstance(k, str) for k, _ in pairs):
            raise CommandError("MPC settings", changes, "must be (field name, value) pairs, e.g. "
                                                        "(('track_weight', 1e8),)")
        object.__setattr__(self, "changes", pairs)


@dataclass(frozen=True)
class SetFan:
    """Switch fan `index` on or off and set its speed at the target point [m/s]."""

    index: int
    enabled: bool
    speed: float
    client: int | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "speed", finite(f"wind.fans[{self.index}].speed", self.speed, 0.0, 15.0))


@dataclass(frozen=True)
class SetRotorNoise:
    """Rotor thrust noise on/off and its size relative to hover thrust [-]."""

    enabled: bool
    relative_std: float
    client: int | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "relative_std", finite("rotor_noise.relative_std", self.relative_std, 0.0, 0.3))


@dataclass(frozen=True)
class SetSensorNoise:
    """Sensor noise on (the hardware's) or off (exact sensors)."""

    enabled: bool
    client: int | None = None


@dataclass(frozen=True)
class SetGainScale:
    """Scale the autopilot's translational and rotational loop gains [-] (in-flight retune)."""

    translational: float
    rotational: float
    client: int | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "translational", finite("translational gain scale", self.translational, 0.3, 2.0))
        object.__setattr__(self, "rotational", finite("rotational gain scale", self.rotational, 0.5, 1.5))


@dataclass(frozen=True)
class SetRealism:
    """Fly the lab under another realism profile (`lab.realism`: 'ideal' or 'paper'): the
    mission as edited is reset to t = 0 with it, paused (the lab is built with its profile)."""

    profile: str
    client: int | None = None

    def __post_init__(self) -> None:
        from amc.sim.config import REALISM_PROFILES

        if self.profile not in REALISM_PROFILES:
            raise CommandError("lab.realism", self.profile, f"must be one of {', '.join(REALISM_PROFILES)}")


@dataclass(frozen=True)
class SetRecording:
    """Start (True) or stop (False) recording the session to a folder under the recordings root."""

    on: bool
    client: int | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.on, bool):
            raise CommandError("record", self.on, "must be true or false")


@dataclass(frozen=True)
class GoBack:
    """Bring the flight back to time `t` of this run (the timeline: console/run/history.py) and
    pause there; Start flies on from that moment, with whatever the operator changes meanwhile."""

    t: float
    client: int | None = None

    def __post_init__(self) -> None:
        finite("timeline time", self.t, 0.0)


@dataclass(frozen=True)
class TakeControls:
    """The client takes the free controls (it becomes the pilot; the others watch)."""

    client: int | None = None


@dataclass(frozen=True)
class ReleaseControls:
    """The pilot gives the controls up (to the last client that asked, else free); `reason` says
    why in the log ('released', or 'left' for a pilot whose browser disconnected)."""

    client: int | None = None
    reason: str = "released"


@dataclass(frozen=True)
class AskForControls:
    """A watching client asks the pilot for the controls (takes them if they are free)."""

    client: int | None = None


PILOT_COMMANDS = (TakeControls, ReleaseControls, AskForControls)
"""The commands any client may send, pilot or not."""

Command = Union[Start, Pause, Step, Reset, ResumeArm, SetSpeed, LoadMission, SetTarget, SwitchController, SwitchPredictor,
                SetPredictorFlag, UpdateMPC, SetFan, SetRotorNoise, SetSensorNoise, SetGainScale, SetRealism,
                SetRecording, TakeControls, ReleaseControls, AskForControls, GoBack]


TITLES: dict[str, tuple[str, str]] = {
    "Start": ("Not started", "start"), "Pause": ("Not paused", "pause"), "Step": ("Not stepped", "step"),
    "Reset": ("Not reset", "reset"), "ResumeArm": ("Arm not resumed", "resume the arm"),
    "SetSpeed": ("Speed refused", "speed"), "LoadMission": ("Mission not loaded", "load a mission"),
    "SetTarget": ("Target refused", "move a target"), "SwitchController": ("Controller not switched", "controller"),
    "SwitchPredictor": ("Predictor not switched", "predictor"),
    "SetPredictorFlag": ("Predictor switch refused", "predictor switch"),
    "UpdateMPC": ("MPC settings refused", "MPC settings"), "SetFan": ("Fan setting refused", "fan"),
    "SetRotorNoise": ("Rotor noise refused", "rotor noise"), "SetSensorNoise": ("Sensor noise refused", "sensor noise"),
    "SetGainScale": ("Gain scale refused", "autopilot gain scales"),
    "SetRealism": ("Lab realism not changed", "lab realism"), "SetRecording": ("Recording refused", "record"),
    "TakeControls": ("Controls not taken", "take the controls"),
    "ReleaseControls": ("Controls not released", "release the controls"),
    "AskForControls": ("Not asked", "ask for the controls"),
    "GoBack": ("Not gone back", "go back in time"),
}
"""Per command type: the title of its refusal for the operator, and what it does in a few words."""


def refusal_title(cmd: Command, failed: bool = False) -> str:
    """The notification title of a refused (or failed) command, in an operator's words."""
    title, what = TITLES.get(type(cmd).__name__, ("Input refused", "input"))
    return f"Could not {what}: console error" if failed else title


def _num(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def describe_command(cmd: Command) -> str:
    """What a command does, in a few words for the server's log (`controller -> baseline1`); never
    raises (a command with arguments it cannot read is named with them as given)."""
    try:
        return _describe(cmd)
    except Exception:   # noqa: BLE001 - the log line must not fail the drain
        return f"{TITLES.get(type(cmd).__name__, ('', type(cmd).__name__.lower()))[1]} ({cmd!r:.120})"


def _describe(cmd: Command) -> str:
    name = type(cmd).__name__
    if isinstance(cmd, Reset):
        return "reset to t = 0 " + ("as the mission file" if cmd.as_file else "as edited")
    if isinstance(cmd, (SwitchController, SwitchPredictor)):
        return f"{TITLES[name][1]} -> {cmd.name}"
    if isinstance(cmd, SetTarget):
        return f"target {cmd.index + 1} -> [{', '.join(f'{v:.3f}' for v in cmd.position)}] m"
    if isinstance(cmd, UpdateMPC):
        return "MPC " + ", ".join(f"{k} = {_num(v)}" for k, v in cmd.changes)
    if isinstance(cmd, SetFan):
        return f"fan {cmd.index + 1} {'on' if cmd.enabled else 'off'} at {cmd.speed:g} m/s"
    if isinstance(cmd, LoadMission):
        return f"load mission {cmd.mission.name}"
    if isinstance(cmd, SetSpeed):
        return f"speed x{cmd.factor:g}"
    if isinstance(cmd, SetRecording):
        return "record on" if cmd.on else "record off"
    if isinstance(cmd, SetRotorNoise):
        return f"rotor noise {'on' if cmd.enabled else 'off'} at {cmd.relative_std:g} x hover thrust"
    if isinstance(cmd, SetSensorNoise):
        return f"sensor noise {'on' if cmd.enabled else 'off'}"
    if isinstance(cmd, SetGainScale):
        return f"autopilot gains x{cmd.translational:g} / x{cmd.rotational:g}"
    if isinstance(cmd, SetRealism):
        return f"lab realism -> {cmd.profile}"
    if isinstance(cmd, SetPredictorFlag):
        return f"predictor {cmd.name} {'on' if cmd.value else 'off'}"
    if isinstance(cmd, ReleaseControls) and cmd.reason == "left":
        return "browser left (its hold on the controls, if any, released)"
    if isinstance(cmd, Step):
        return f"step {cmd.ticks} ticks"
    if isinstance(cmd, GoBack):
        return f"back to t = {cmd.t:.2f} s"
    return TITLES.get(name, ("", name.lower()))[1]
