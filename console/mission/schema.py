"""Mission files: one TOML file describes one run. They map field by field onto frozen
dataclasses (the sim's and control's configs), so the CLI's `--set`, the web console and the files
share one schema, and every value is validated by the type that owns it.

Layout of a mission file (every table and key optional unless marked):

    name = "setpoint"              # required
    description = "..."
    duration = 40.0                # [s]
    seed = 0
    hover = [0.0, 0.0, 1.0]        # UAV hover setpoint, world frame [m]
    yaw = 0.0                      # [rad]
    scene = "lab.xml"              # MJCF scene in assets/ (lab_peg.xml: the peg-in-hole objects)
    [reference]                    # required; kind = setpoint | ellipse | circle | waypoints | peg-in-hole
    [controller]  name, [controller.params]
    [predictor]   name, [predictor.params]
    [metrics]     start, end       # metrics window [s]
    [autopilot] [sensors] [rotor_noise] [wind] [[wind.fans]] [[gain_schedule]] [servo]
    [lab]         realism = "ideal" | "paper", off = [mechanisms], the paper profile's magnitudes
    [supervisor]  enabled = true, the safe envelope and the hold (amc.control.supervisor)
"""

from __future__ import annotations

import math
import re
import tomllib
import types
import typing
from dataclasses import MISSING, asdict, dataclass, field, fields, is_dataclass, replace
from pathlib import Path
from typing import Any, Union

import numpy as np
import tomli_w

from amc.assets import asset_path, mission_dir
from amc.console.mission.envelope import check_mission_envelope
from amc.console.registry import CONTROLLERS, PREDICTORS, controller_names, predictor_names
from amc.control.arm.kinematics import ARM, IKError
from amc.control.frames import euler_to_mat, world_to_arm_base
from amc.control.predict.learned import LEARNED_PREDICTORS
from amc.control.reference.sequencer import PegInHoleRef
from amc.control.reference.trajectories import REFERENCE_KINDS, CircleRef, EllipseRef, SetpointRef, WaypointsRef
from amc.control.supervisor import SupervisorConfig
from amc.control.validate import ControlConfigError
from amc.sim.config import (
    AutopilotGains,
    GainPhase,
    LabConfig,
    RealismConfig,
    RotorNoiseConfig,
    SensorConfig,
    ServoConfig,
    SimConfigError,
    WindConfig,
)

__all__ = [
    "MissionError",
    "Mission",
    "ControllerSpec",
    "PredictorSpec",
    "MetricsWindow",
    "load_mission",
    "parse_mission",
    "mission_from_dict",
    "mission_to_dict",
    "mission_to_toml",
    "apply_overrides",
    "shipped_missions",
    "resolve_mission",
    "initial_joints",
]

Reference = Union[SetpointRef, EllipseRef, CircleRef, WaypointsRef]


class MissionError(ValueError):
    """A mission is malformed or invalid. `field` is the dotted path of the offending value."""

    def __init__(self, field: str, value: object, allowed: str, source: str = "") -> None:
        self.field = field
        self.value = value
        self.allowed = allowed
        self.source = source
        prefix = f"{source}: " if source else ""
        super().__init__(f"{prefix}{field} = {value!r}: {allowed}")


@dataclass(frozen=True)
class ControllerSpec:
    """Which arm controller flies the mission, and its parameters (validated by its config type)."""

    name: str = "hold"
    """The controller's name (`amc run --help` lists them)."""
    params: dict[str, Any] = field(default_factory=dict)
    """Its parameters, the fields of its config type."""


@dataclass(frozen=True)
class PredictorSpec:
    """Which UAV motion predictor feeds the controller ('none': current pose held)."""

    name: str = "none"
    params: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class MetricsWindow:
    """The part of the run the metrics are computed over."""

    start: float = 10.0
    """Window start [s] (after the vehicle has settled), in [0, duration)."""
    end: float | None = None
    """Window end [s], in (start, duration]; absent: the end of the run."""


@dataclass(frozen=True)
class Mission:
    """One run, as a mission file describes it."""

    name: str
    """Mission name, 1 to 64 letters, digits, spaces and . _ - + ( ): it names the run's folders."""
    reference: Reference
    """What the end-effector follows: a table tagged by its `kind`."""
    description: str = ""
    """What the mission flies, in a sentence or two (`amc missions` lists it)."""
    duration: float = 40.0
    """Simulated duration [s]."""
    seed: int = 0
    """Seed of every random draw of the run (noise, gusts) [-]."""
    hover: tuple[float, float, float] = (0.0, 0.0, 1.0)
    """UAV hover setpoint, world frame [m]."""
    yaw: float = 0.0
    """UAV hover yaw [rad]."""
    controller: ControllerSpec = field(default_factory=ControllerSpec)
    predictor: PredictorSpec = field(default_factory=PredictorSpec)
    metrics: MetricsWindow = field(default_factory=MetricsWindow)
    autopilot: AutopilotGains = field(default_factory=AutopilotGains)
    sensors: SensorConfig = field(default_factory=SensorConfig)
    rotor_noise: RotorNoiseConfig = field(default_factory=RotorNoiseConfig)
    wind: WindConfig = field(default_factory=WindConfig)
    gain_schedule: tuple[GainPhase, ...] = ()
    servo: ServoConfig = field(default_factory=ServoConfig)
    nominal_mass_error: float = 0.0
    """Relative error of the autopilot's nominal mass [-]."""
    scene: str = "lab.xml"
    """MJCF scene the sim loads: a file name in assets/ (e.g. lab_peg.xml for the peg-in-hole task)."""
    supervisor: SupervisorConfig = field(default_factory=SupervisorConfig)
    """The failsafe's envelope and hold; `enabled = false` flies unsupervised (experiments)."""
    lab: RealismConfig = field(default_factory=RealismConfig)
    """The lab's realism profile: `realism = "paper"` adds a real lab's imperfections (sim/realism.py)."""
    envelope: bool = True
    """Refuse operator settings outside the flight envelope (console/mission/envelope.py, the
    README's "Flight envelope"); false flies beyond it on purpose (experiments on the instability)."""

    @property
    def metrics_end(self) -> float:
        """End of the metrics window [s] (the run's end unless the mission sets one)."""
        return self.metrics.end if self.metrics.end is not None else self.duration

    def in_metrics_window(self, t: np.ndarray) -> np.ndarray:
        """Which of the times t [s] lie in the metrics window, both ends included (boolean mask)."""
        return (t >= self.metrics.start) & (t <= self.metrics_end + 1e-9)

    def lab_config(self, q0: np.ndarray) -> LabConfig:
        """The sim's configuration for this mission with the arm starting at q0 [rad]."""
        return LabConfig(
            hover=self.hover, yaw=self.yaw, q0=tuple(float(v) for v in q0), seed=self.seed,
            autopilot=self.autopilot, sensors=self.sensors, rotor_noise=self.rotor_noise, wind=self.wind,
            gain_schedule=self.gain_schedule, servo=self.servo, nominal_mass_error=self.nominal_mass_error,
            realism=self.lab,
        )


# ---------------------------------------------------------------------------- dict -> dataclass
_NUMBER = "a number"


def _type_name(tp: Any) -> str:
    if tp is float:
        return _NUMBER
    if tp is int:
        return "an integer"
    if tp is bool:
        return "true or false"
    if tp is str:
        return "a string"
    return getattr(tp, "__name__", str(tp))


def _convert(tp: Any, value: Any, path: str) -> Any:
    """Convert a TOML value to the annotated type, raising MissionError naming the path."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if tp is Any:
        return value
    if origin in (Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        if path == "reference" or all(is_dataclass(a) for a in args if a is not type(None)):
            return _reference(value, path)
        non_none = [a for a in args if a is not type(None)]
        return _convert(non_none[0], value, path)
    if is_dataclass(tp):
        if not isinstance(value, dict):
            raise MissionError(path, value, f"must be a table of {tp.__name__} fields")
        return _build(tp, value, path)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise MissionError(path, value, "must be a list")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{path}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise MissionError(path, value, f"must be a list of {len(args)} {_type_name(args[0])}s")
        return tuple(_convert(a, v, f"{path}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
    if origin is dict or tp is dict:
        if not isinstance(value, dict):
            raise MissionError(path, value, "must be a table")
        return dict(value)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise MissionError(path, value, "must be a number")
        if not math.isfinite(value):
            raise MissionError(path, value, "must be a finite number")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise MissionError(path, value, "must be an integer")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise MissionError(path, value, "must be true or false")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise MissionError(path, value, "must be a string")
        return value
    raise MissionError(path, value, f"has an unsupported type {tp!r}")  # pragma: no cover


def _reference(value: Any, path: str) -> Any:
    if not isinstance(value, dict):
        raise MissionError(path, value, "must be a table with a 'kind'")
    kind = value.get("kind")
    if kind not in REFERENCE_KINDS:
        raise MissionError(f"{path}.kind", kind, f"must be one of {', '.join(REFERENCE_KINDS)}")
    return _build(REFERENCE_KINDS[kind], value, path)


def _build(cls: type, data: dict[str, Any], path: str) -> Any:
    hints = typing.get_type_hints(cls)
    names = [f.name for f in fields(cls)]
    for key in data:
        if key not in names:
            where = path or "the mission"
            raise MissionError(f"{path + '.' if path else ''}{key}", data[key],
                               f"unknown key in {where}; allowed keys: {', '.join(names)}")
    kwargs = {}
    for f in fields(cls):
        sub = f"{path}.{f.name}" if path else f.name
        if f.name in data:
            kwargs[f.name] = _convert(hints[f.name], data[f.name], sub)
        elif f.default is MISSING and f.default_factory is MISSING:
            raise MissionError(sub, None, "is required")
    try:
        return cls(**kwargs)
    except (SimConfigError, ControlConfigError) as exc:
        # the config types name fields as "<section>.<field>": re-root them at this table's path
        inner = exc.field.split(".", 1)[-1]
        raise MissionError(f"{path}.{inner}" if path else exc.field, exc.value, exc.allowed) from exc


# ---------------------------------------------------------------------------- validation
def initial_joints(mission: Mission) -> np.ndarray:
    """Joint pose [rad] putting the end-effector on the reference at t = 0 at nominal hover."""
    traj = mission.reference.build()
    p0 = traj.sample(np.zeros(1))[0][0]
    rot = euler_to_mat(0.0, 0.0, mission.yaw)
    # a reference may ask for a tool pitch (q2 + q3 + q4) at the start, e.g. the tool horizontal for
    # a pick, and be for a point of the tool other than the end-effector (ReferenceWindow.tool)
    pitch = getattr(mission.reference, "tool_pitch", None)
    arm = ARM.with_tool(getattr(traj, "tool_point", None))
    return arm.ik(world_to_arm_base(p0, np.asarray(mission.hover), rot), q_init=np.zeros(4), tool_pitch=pitch)


MAX_NAME = 64
"""Longest mission name [characters]: run and recording folders are named after it."""
NAME_RE = re.compile(r"[\w .+()-]+")
"""Characters a mission name may hold: none that a file system reads as a path or a control."""


MISSION_RANGES: dict[str, tuple[float, float, bool]] = {
    "duration": (0.1, 36000.0, False),
    "seed": (0, 2**32 - 1, True),
}
"""The mission's own ranges, field -> (lo, hi, integer); the configs it nests check theirs."""


def _validate(m: Mission, check_reach: bool = True) -> None:
    if not m.name or not isinstance(m.name, str):
        raise MissionError("name", m.name, "must be a non-empty string")
    if len(m.name) > MAX_NAME or not NAME_RE.fullmatch(m.name):
        raise MissionError("name", m.name, f"must be 1 to {MAX_NAME} characters: letters, digits, space, "
                           "and . _ - + ( ) (it names the run's folders)")
    lo, hi, _ = MISSION_RANGES["duration"]
    if not lo <= m.duration <= hi:
        raise MissionError("duration", m.duration, f"must be a duration in [{lo:g}, {hi:g}] s")
    if not MISSION_RANGES["seed"][0] <= m.seed <= MISSION_RANGES["seed"][1]:
        raise MissionError("seed", m.seed, "must be an integer in [0, 2^32)")
    if m.controller.name not in controller_names():
        raise MissionError("controller.name", m.controller.name, f"must be one of {', '.join(controller_names())}")
    if m.predictor.name not in predictor_names():
        if m.predictor.name in LEARNED_PREDICTORS:
            raise MissionError("predictor.name", m.predictor.name,
                               "needs scikit-learn, which is not installed: pip install '.[experiments]' "
                               f"(installed predictors: {', '.join(predictor_names())})")
        raise MissionError("predictor.name", m.predictor.name, f"must be one of {', '.join(predictor_names())}")
    _check_params("controller", CONTROLLERS[m.controller.name].config_type, m.controller.params)
    _check_params("predictor", PREDICTORS[m.predictor.name].config_type, m.predictor.params)
    if not 0.0 <= m.metrics.start < m.duration:
        raise MissionError("metrics.start", m.metrics.start, f"must be in [0, duration = {m.duration:g}) s")
    if m.metrics.end is not None and not m.metrics.start < m.metrics.end <= m.duration:
        raise MissionError("metrics.end", m.metrics.end,
                           f"must be in (metrics.start = {m.metrics.start:g}, duration = {m.duration:g}] s")
    try:
        m.lab_config(np.zeros(4))
    except SimConfigError as exc:
        raise MissionError(exc.field, exc.value, exc.allowed) from exc
    if not isinstance(m.envelope, bool):
        raise MissionError("envelope", m.envelope, "must be true or false")
    if m.envelope:
        refused = check_mission_envelope(m)
        if refused is not None:
            raise MissionError(*refused)
    if not isinstance(m.scene, str) or "/" in m.scene or not m.scene.endswith(".xml") or not asset_path(m.scene).is_file():
        shipped = ", ".join(sorted(p.name for p in asset_path("").glob("*.xml")))
        raise MissionError("scene", m.scene, f"must name a scene file in assets/ ({shipped})")
    if not check_reach:
        return
    # every point of the reference must be reachable from the nominal hover pose
    rot = euler_to_mat(0.0, 0.0, m.yaw)
    traj = m.reference.build()
    q = np.zeros(4)
    for i, p in enumerate(traj.key_points()):
        p_delta = world_to_arm_base(p, np.asarray(m.hover), rot)
        try:
            q = ARM.ik(p_delta, q_init=q)
        except IKError as exc:
            raise MissionError(_key_point_field(m.reference, i), [round(float(v), 4) for v in p],
                               f"unreachable from the hover pose {list(m.hover)}: {exc}") from exc


def _check_params(section: str, config_type: type, params: dict[str, Any]) -> None:
    """Validate a controller's or predictor's parameters with its own config type."""
    names = [f.name for f in fields(config_type)]
    for key, value in params.items():
        if key not in names:
            raise MissionError(f"{section}.params.{key}", value,
                               f"unknown parameter; allowed: {', '.join(names) or 'none'}")
    try:
        config_type(**params)
    except ControlConfigError as exc:
        raise MissionError(f"{section}.params.{exc.field.split('.', 1)[-1]}", exc.value, exc.allowed) from exc
    except TypeError as exc:
        raise MissionError(f"{section}.params", params, f"has a value of the wrong type ({exc})") from exc


def _key_point_field(ref: Reference, i: int) -> str:
    if isinstance(ref, SetpointRef):
        return "reference.position"
    if isinstance(ref, WaypointsRef):
        return f"reference.waypoints[{i}].position"
    if isinstance(ref, PegInHoleRef):   # key points: the phase targets, each from the start, pick or hole
        phase = list(ref.targets())[i]
        return {"settle": "reference.start", "approach": "reference.pick", "descend": "reference.pick",
                "lift": "reference.pick"}.get(phase, "reference.hole")
    return "reference.centre"


def mission_from_dict(data: dict[str, Any], source: str = "") -> Mission:
    """Build and validate a Mission from a parsed TOML table. Raises MissionError."""
    try:
        mission = _build(Mission, data, "")
        _validate(mission)
    except MissionError as exc:
        raise MissionError(exc.field, exc.value, exc.allowed, source) from exc
    return mission


MAX_NESTING = 16
"""Deepest nesting of tables and arrays a mission file may have (the schema needs 4)."""


def _depth(node: Any, limit: int) -> int:
    """Nesting depth of tables and arrays, counted up to `limit + 1` (no deeper recursion)."""
    if limit < 0 or not isinstance(node, (dict, list)):
        return 0
    children = node.values() if isinstance(node, dict) else node
    return 1 + max((_depth(c, limit - 1) for c in children), default=0)


def _parse_toml(text: str, source: str) -> dict[str, Any]:
    """The TOML table of a mission file; MissionError for invalid TOML or too deep a nesting."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise MissionError("toml", source, f"is not valid TOML: {exc}", source) from exc
    except RecursionError:
        raise MissionError("toml", source, f"nests tables or arrays too deeply (at most {MAX_NESTING})",
                           source) from None
    if _depth(data, MAX_NESTING) > MAX_NESTING:
        raise MissionError("toml", source, f"nests tables or arrays too deeply (at most {MAX_NESTING})", source)
    return data


def parse_mission(text: str, source: str = "<mission>") -> Mission:
    """Parse and validate mission TOML text. Raises MissionError."""
    return mission_from_dict(_parse_toml(text, source), source)


def load_mission(path: Path | str, overrides: list[str] | None = None) -> Mission:
    """Load a mission file, apply `--set`-style overrides, validate. Raises MissionError."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise MissionError("mission", str(path), f"cannot be read ({exc.strerror})") from exc
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise MissionError("mission", str(path), f"is not UTF-8 text (byte {exc.start}: {exc.reason})") from None
    data = _parse_toml(text, str(path))
    if overrides:
        data = apply_overrides(data, overrides)
    return mission_from_dict(data, str(path))


# ---------------------------------------------------------------------------- overrides
def _parse_value(text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Return a copy of `data` with each 'dotted.key=value' applied (value in TOML syntax; a bare
    word is a string; list items by index, e.g. wind.fans.0.speed=3). Naming another controller
    or predictor (controller.name=...) drops the old one's params."""
    import copy

    out = copy.deepcopy(data)
    for item in overrides:
        if "=" not in item:
            raise MissionError("--set", item, "must look like dotted.key=value")
        key, text = item.split("=", 1)
        parts = key.strip().split(".")
        if not all(parts):
            raise MissionError("--set", item, "must look like dotted.key=value")
        node: Any = out
        for j, part in enumerate(parts[:-1]):
            nxt = parts[j + 1]
            if isinstance(node, list):
                idx = _index(node, part, key, allow_append=True)
                if idx == len(node):  # one past the end appends a new table, e.g. a first fan
                    node.append([] if nxt.isdigit() else {})
                node = node[idx]
                continue
            if part not in node:
                node[part] = [] if nxt.isdigit() else {}
            node = node[part]
        last = parts[-1]
        value = _parse_value(text.strip())
        if (len(parts) == 2 and parts[0] in ("controller", "predictor") and last == "name" and isinstance(node, dict)
                and node.get("name") != value):
            # another controller or predictor starts from its own defaults (the old one's parameters
            # mean nothing to it); later items may still set its parameters
            node.pop("params", None)
        if isinstance(node, list):
            node[_index(node, last, key)] = value
        elif isinstance(node, dict):
            node[last] = value
        else:
            raise MissionError(key, node, "is not a table, so it has no keys to set")
    return out


def _index(node: list[Any], part: str, key: str, allow_append: bool = False) -> int:
    top = len(node) if allow_append else len(node) - 1
    if not part.isdigit() or int(part) > top:
        raise MissionError(key, part, f"list index must be an integer in [0, {top}]")
    return int(part)


# ---------------------------------------------------------------------------- saving
def _plain(v: Any) -> Any:
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items() if x is not None}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    return v


def mission_to_dict(m: Mission) -> dict[str, Any]:
    """The mission as a TOML-ready table (round-trips through mission_from_dict)."""
    return _plain(asdict(m))


def mission_to_toml(m: Mission) -> str:
    """The mission as TOML text."""
    return tomli_w.dumps(mission_to_dict(m))


# ---------------------------------------------------------------------------- shipped missions
def shipped_missions() -> dict[str, Path]:
    """Shipped mission names and their files."""
    return {p.stem: p for p in sorted(mission_dir().glob("*.toml"))}


def resolve_mission(name_or_path: str) -> Path:
    """A shipped mission's file by name, or the given path. Raises MissionError."""
    shipped = shipped_missions()
    if name_or_path in shipped:
        return shipped[name_or_path]
    p = Path(name_or_path)
    if p.is_file():
        return p
    raise MissionError("mission", name_or_path, f"is neither a shipped mission ({', '.join(shipped)}) nor a file")


def with_overrides(m: Mission, check_reach: bool = True, **changes: Any) -> Mission:
    """A validated copy of a mission with top-level fields replaced. `check_reach=False` skips
    the inverse-kinematics check of every reference point (a few ms each), for callers that have
    already kept the points inside the safe workspace, which lies inside the reachable one."""
    new = replace(m, **changes)
    _validate(new, check_reach)
    return new
