"""The mission file described, from the dataclasses it maps onto: a JSON Schema (draft 2020-12) for
editors and checkers, and the Markdown list of every field (docs/missions.md). Both are generated
from one walk over the fields (`mission_fields`), so they cannot disagree.

What each field says comes from the code that owns it: the type from its annotation, the default
from the dataclass, the text and the unit (the first `[...]` of it) from its attribute docstring,
the allowed range from what its validator checks (`check_range` / `check_number` / `check_int`
calls in the class's `__post_init__`, recorded while a probe instance is built), and the stable
range of the operator fields from the flight envelope (envelope.py), which applies unless the
mission sets `envelope = false`.

    amc mission schema > assets/mission.schema.json      # the shipped schema
    amc mission docs > docs/missions.md                  # the field list
"""

from __future__ import annotations

import ast
import inspect
import json
import math
import re
import sys
import textwrap
import types
import typing
from dataclasses import MISSING, dataclass, fields, is_dataclass
from typing import Any, Iterator, Union

from amc.console.mission import schema as mission_schema
from amc.console.mission.envelope import CONTROLLER_RANGES, ENVELOPE, FIELD_RANGES
from amc.console.registry import CONTROLLERS, PREDICTORS
from amc.control import validate as control_validate
from amc.control.predict.learned import LEARNED_PREDICTORS, LearnedConfig
from amc.control.reference.trajectories import REFERENCE_KINDS
from amc.sim import config as sim_config

__all__ = ["SCHEMA_FILE", "SCHEMA_ID", "FieldInfo", "field_docs", "validator_ranges", "validator_choices",
           "mission_fields",
           "json_schema", "schema_text", "docs_markdown"]

SCHEMA_FILE = "mission.schema.json"
"""The schema's file name, in the installed package's assets and in `amc mission schema --out DIR`."""

SCHEMA_ID = "urn:amc:mission"
"""The schema's `$id`: a name only, never fetched (the missions point at the shipped file)."""


def field_docs(cls: type) -> dict[str, str]:
    """Attribute docstrings of a dataclass (the string right after each field), whitespace folded."""
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    except (OSError, TypeError, SyntaxError):
        return {}
    body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
    out: dict[str, str] = {}
    for a, b in zip(body, body[1:]):
        if isinstance(a, ast.AnnAssign) and isinstance(a.target, ast.Name) and isinstance(b, ast.Expr) \
                and isinstance(getattr(b, "value", None), ast.Constant) and isinstance(b.value.value, str):
            out[a.target.id] = " ".join(b.value.value.split())
    return out


# ---------------------------------------------------------------------------- validator ranges
@dataclass(frozen=True)
class Range:
    """What a validator allows for one field, or for one item of a list field (`index`)."""

    lo: float
    hi: float
    integer: bool = False
    index: int | None = None


_CHECKERS = {sim_config.check_range.__code__: False, control_validate.check_number.__code__: False,
             control_validate.check_int.__code__: True}
"""The leaf range checks of the sim's and control's configs, by code object: integer or not."""

_NAME = re.compile(r"(?:.*\.)?(\w+)(?:\[(\d+)\])?$")


def _checked_by(frame: Any) -> type | None:
    """The dataclass whose `__post_init__` is the innermost one running below `frame`."""
    f = frame.f_back
    while f is not None:
        if f.f_code.co_name == "__post_init__" and "self" in f.f_locals:
            return type(f.f_locals["self"])
        f = f.f_back
    return None


def validator_ranges(cls: type, probe: dict[str, Any] | None = None) -> dict[str, list[Range]]:
    """The ranges `cls`'s own `__post_init__` checks, by field: recorded from its check calls while
    an instance is built (required fields from `probe`, else a zero of their type)."""
    kwargs = {f.name: (probe or {}).get(f.name, _zero(_hints(cls)[f.name])) for f in fields(cls)
              if f.default is MISSING and f.default_factory is MISSING}
    kwargs.update(probe or {})
    names = {f.name for f in fields(cls)}
    seen: dict[str, list[Range]] = {}

    def hook(frame: Any, event: str, arg: Any) -> None:
        if event != "call" or frame.f_code not in _CHECKERS or _checked_by(frame) is not cls:
            return
        loc = frame.f_locals
        m = _NAME.match(str(loc.get("name", "")))
        if m and m.group(1) in names:
            index = int(m.group(2)) if m.group(2) is not None else None
            seen.setdefault(m.group(1), []).append(Range(float(loc["lo"]), float(loc["hi"]), _CHECKERS[frame.f_code],
                                                         index))

    old = sys.getprofile()
    sys.setprofile(hook)
    try:
        cls(**kwargs)
    finally:
        sys.setprofile(old)
    hints = _hints(cls)
    for f in fields(cls):       # checks written out by hand: the range their refusal names
        tp = _strip_none(hints[f.name])
        if f.name not in seen and tp in (int, float):
            found = _refused_range(cls, kwargs, f.name, 10**15 if tp is int else 1e15)
            if found is not None:
                seen[f.name] = [Range(found[0], found[1], tp is int)]
    return seen


_INTERVAL = re.compile(r"in \[(-?[\d.e+-]+), (-?[\d.e+-]+)\]")
_ONE_OF = re.compile(r"must be one of ([\w, .-]+)$")
_QUOTED = re.compile(r"must be '[^']*'(?:, '[^']*')* or '[^']*'")


def _refusal(cls: type, kwargs: dict[str, Any], name: str, value: Any) -> str | None:
    """What `cls` says of `value` in field `name` (its error's `allowed`), or None if it takes it."""
    try:
        cls(**{**kwargs, name: value})
    except (sim_config.SimConfigError, control_validate.ControlConfigError) as exc:
        if _NAME.match(exc.field) and _NAME.match(exc.field).group(1) == name:
            return exc.allowed
    return None


def _refused_range(cls: type, kwargs: dict[str, Any], name: str, value: Any) -> tuple[float, float] | None:
    m = _INTERVAL.search(_refusal(cls, kwargs, name, value) or "")
    return (float(m.group(1)), float(m.group(2))) if m else None


def validator_choices(cls: type, probe: dict[str, Any] | None = None) -> dict[str, list[str]]:
    """The closed sets of `cls`'s string fields, as their refusals list them (`must be one of a, b`)."""
    kwargs = {f.name: (probe or {}).get(f.name, _zero(_hints(cls)[f.name])) for f in fields(cls)
              if f.default is MISSING and f.default_factory is MISSING}
    kwargs.update(probe or {})
    out = {}
    for f in fields(cls):
        if _strip_none(_hints(cls)[f.name]) is str and f.name != "kind":
            said = _refusal(cls, kwargs, f.name, "\x00") or ""
            m = _ONE_OF.search(said)
            if m:
                out[f.name] = [c.strip() for c in m.group(1).split(",")]
            elif _QUOTED.fullmatch(said):       # must be 'open', 'close' or ''
                out[f.name] = re.findall(r"'([^']*)'", said)
    return out


def _zero(tp: Any) -> Any:
    """A plain value of type `tp` for a probe instance."""
    tp = _strip_none(tp)
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is tuple:
        return (_zero(args[0]),) if len(args) == 2 and args[1] is Ellipsis else tuple(_zero(a) for a in args)
    if is_dataclass(tp):
        return tp(**{f.name: _zero(_hints(tp)[f.name]) for f in fields(tp)
                     if f.default is MISSING and f.default_factory is MISSING})
    return {float: 0.0, int: 0, bool: False, str: ""}.get(tp, None)


def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _strip_none(tp: Any) -> Any:
    if typing.get_origin(tp) in (Union, types.UnionType):
        rest = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(rest) == 1:
            return rest[0]
    return tp


# ---------------------------------------------------------------------------- the field walk
@dataclass(frozen=True)
class FieldInfo:
    """One field of the mission file, as the docs list it."""

    path: str
    """Dotted path as `--set` takes it (`[]` for a list's items, `(kind = ...)` for a variant)."""
    type: str
    unit: str
    default: Any
    """The default (MISSING for a required field, None for "absent")."""
    ranges: tuple[Range, ...]
    stable: tuple[float, float] | None
    """The flight envelope's stable range, where one applies (unless `envelope = false`)."""
    doc: str
    choices: tuple[str, ...] = ()


OPEN_SETS = {("MPCConfig", "backend"): ("proxqp",)}
"""String fields whose choices depend on what is installed (the QP backends: proxqp with proxsuite),
with their optional choices: not enforced by the schema, and the docs list the optional ones as
such, so that neither shipped file depends on the machine."""

_UNIT = re.compile(r"\[([^\[\],]{1,24})\]")

MISSION_PROBE = {"name": "probe"}
PROBES: dict[type, dict[str, Any]] = {
    REFERENCE_KINDS["peg-in-hole"]: {"pick": (0.33, 0.06, 0.77), "hole": (0.33, -0.06, 0.638)},   # peg-in-hole.toml
}
"""Required values of a probe instance where a zero would not pass the class's own checks."""


def _choices(cls: type, name: str, choices: dict[str, list[str]]) -> tuple[str, ...]:
    """A field's choices as the docs list them: an open set's optional ones marked, installed or not."""
    optional = OPEN_SETS.get((cls.__name__, name))
    found = tuple(choices.get(name, ()))
    if optional is None:
        return found
    return tuple(c for c in found if c not in optional) + tuple(f"{c} (if installed)" for c in optional)


def _unit(doc: str) -> str:
    m = _UNIT.search(doc)
    return m.group(1) if m else ""


def _type_text(tp: Any) -> str:
    tp = _strip_none(tp)
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"list of {_type_text(args[0])}"
        return f"list of {len(args)} {_type_text(args[0])}"
    if origin is dict or tp is dict:
        return "table"
    if is_dataclass(tp):
        return "table"
    return {float: "number", int: "integer", bool: "boolean", str: "string"}.get(tp, str(tp))


def _class_fields(cls: type, prefix: str, ranges: dict[str, list[Range]] | None = None,
                  skip: tuple[str, ...] = ()) -> Iterator[FieldInfo]:
    """The fields of dataclass `cls` under `prefix`, nested tables and lists of tables expanded."""
    docs, hints = field_docs(cls), _hints(cls)
    ranges = ranges if ranges is not None else validator_ranges(cls, PROBES.get(cls))
    choices = validator_choices(cls, PROBES.get(cls))
    for f in fields(cls):
        if f.name in skip:
            continue
        tp = _strip_none(hints[f.name])
        path = f"{prefix}{f.name}"
        default = f.default if f.default is not MISSING else (f.default_factory() if f.default_factory is not MISSING
                                                               else MISSING)
        inner = typing.get_args(tp)[0] if typing.get_origin(tp) is tuple and typing.get_args(tp) else None
        if is_dataclass(tp):
            yield from _class_fields(tp, path + ".")
        elif inner is not None and is_dataclass(inner):
            yield from _class_fields(inner, path + "[].")
        else:
            doc = docs.get(f.name, "")
            yield FieldInfo(path, _type_text(tp), _unit(doc), default, tuple(ranges.get(f.name, ())),
                            _stable(path), doc, _choices(cls, f.name, choices))


def _stable(path: str) -> tuple[float, float] | None:
    key = path.replace("[].", ".N.").replace(" (mpc)", "")
    rng = ENVELOPE.get(key)
    return None if rng is None else (rng.lo, rng.hi)


def _mission_ranges() -> dict[str, list[Range]]:
    """Mission's top-level ranges: the mission's own checks and the sim's LabConfig ones."""
    lab = validator_ranges(sim_config.LabConfig)
    own = {name: [Range(lo, hi, integer)] for name, (lo, hi, integer) in mission_schema.MISSION_RANGES.items()}
    return {**{k: v for k, v in lab.items() if k in {f.name for f in fields(mission_schema.Mission)}}, **own}


def controller_configs() -> dict[str, type]:
    """Parameter type of every controller, by name."""
    return {name: info.config_type for name, info in CONTROLLERS.items()}


def predictor_configs() -> dict[str, type]:
    """Parameter type of every predictor, by name (the scikit-learn ones whether installed or not)."""
    out = {name: info.config_type for name, info in PREDICTORS.items() if name not in LEARNED_PREDICTORS}
    return out | {name: LearnedConfig for name in LEARNED_PREDICTORS}     # the same order either way


def mission_fields() -> list[FieldInfo]:
    """Every field of a mission file, in file order; the variants (reference kinds, controllers'
    and predictors' parameters) each under its own heading path."""
    M = mission_schema.Mission
    fs = list(_class_fields(M, "", _mission_ranges(), skip=("reference", "controller", "predictor")))
    out = [f for f in fs if "." not in f.path and "[" not in f.path]      # the top level first
    out += [FieldInfo("reference.kind", "string", "", MISSING, (), None, "Which reference: the tables below.",
                      tuple(REFERENCE_KINDS))]
    for section, configs, default in (("controller", controller_configs(), "hold"),
                                      ("predictor", predictor_configs(), "none")):
        out.append(FieldInfo(f"{section}.name", "string", "", default, (), None,
                             f"Which {section}; its parameters go in `{section}.params`.", tuple(configs)))
    out += [f for f in fs if f not in out]
    for kind, cls in REFERENCE_KINDS.items():
        out += [f for f in _class_fields(cls, f"reference (kind = {kind}).") if not f.path.endswith(".kind")]
    for section, configs in (("controller", controller_configs()), ("predictor", predictor_configs())):
        for name, cls in configs.items():
            out += list(_class_fields(cls, f"{section}.params ({name})."))
    return out


# ---------------------------------------------------------------------------- JSON Schema
def _json_default(v: Any) -> Any:
    if isinstance(v, tuple):
        return [_json_default(x) for x in v]
    if isinstance(v, dict):
        return {k: _json_default(x) for k, x in v.items()}
    if is_dataclass(v):
        return {f.name: _json_default(getattr(v, f.name)) for f in fields(v) if getattr(v, f.name) is not None}
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _number(r: list[Range]) -> dict[str, Any]:
    whole = [x for x in r if x.index is None]
    if not whole:
        return {}
    lo, hi = max(x.lo for x in whole), min(x.hi for x in whole)
    return {"minimum": _num(lo), "maximum": _num(hi)}


def _num(v: float) -> float | int:
    return int(v) if float(v).is_integer() and abs(v) < 2**53 else v


class _Builder:
    """Builds the schema's `$defs`, one per dataclass."""

    def __init__(self) -> None:
        self.defs: dict[str, Any] = {}
        self.names: dict[type, str] = {}

    def _name(self, cls: type) -> str:
        """The class's `$defs` name: its own, or with its package's where another class has it."""
        if cls not in self.names:
            name = cls.__name__
            if name in self.names.values():
                name = f"{cls.__module__.split('.')[-2]}.{name}"
            self.names[cls] = name
        return self.names[cls]

    def ref(self, cls: type, extra: dict[str, Any] | None = None,
            ranges: dict[str, list[Range]] | None = None, skip: tuple[str, ...] = ()) -> dict[str, Any]:
        name = self._name(cls)
        if name not in self.defs:
            self.defs[name] = {}            # recursion guard
            self.defs[name] = self.object(cls, extra or {}, ranges, skip)
        return {"$ref": f"#/$defs/{name}"}

    def object(self, cls: type, extra: dict[str, Any], ranges: dict[str, list[Range]] | None,
               skip: tuple[str, ...]) -> dict[str, Any]:
        docs, hints = field_docs(cls), _hints(cls)
        ranges = ranges if ranges is not None else validator_ranges(cls, PROBES.get(cls))
        choices = validator_choices(cls, PROBES.get(cls))
        props: dict[str, Any] = {}
        required = []
        for f in fields(cls):
            if f.name in skip:
                continue
            s = self.value(hints[f.name], ranges.get(f.name, []))
            if f.name in choices and (cls.__name__, f.name) not in OPEN_SETS:
                s["enum"] = choices[f.name]
            if docs.get(f.name):
                s["description"] = docs[f.name]
            if f.default is not MISSING and f.default is not None:
                s["default"] = _json_default(f.default)
            elif f.default_factory is not MISSING:
                d = _json_default(f.default_factory())
                if d not in ({}, []):
                    s["default"] = d
            elif f.default is MISSING:
                required.append(f.name)
            props[f.name] = s
        props.update(extra)
        out: dict[str, Any] = {"type": "object"}
        doc = inspect.getdoc(cls)
        if doc and not doc.startswith(f"{cls.__name__}("):
            out["description"] = " ".join(doc.split("\n\n")[0].split())
        out["properties"] = props
        if required:
            out["required"] = required
        out["additionalProperties"] = False
        return out

    def value(self, tp: Any, r: list[Range]) -> dict[str, Any]:
        tp = _strip_none(tp)      # TOML has no null: an optional field is one left out
        origin, args = typing.get_origin(tp), typing.get_args(tp)
        if is_dataclass(tp):
            return self.ref(tp)
        if origin is tuple:
            if len(args) == 2 and args[1] is Ellipsis:
                return {"type": "array", "items": self.value(args[0], [Range(x.lo, x.hi, x.integer)
                                                                        for x in r if x.index is not None])}
            items = [self.value(a, [Range(x.lo, x.hi, x.integer) for x in r if x.index == i])
                     for i, a in enumerate(args)]
            if all(it == items[0] for it in items):
                return {"type": "array", "items": items[0], "minItems": len(args), "maxItems": len(args)}
            return {"type": "array", "prefixItems": items, "items": False, "minItems": len(args)}
        if origin is dict or tp is dict:
            value_type = args[1] if len(args) == 2 else Any
            return {"type": "object"} if value_type is Any else {"type": "object",
                                                                  "additionalProperties": self.value(value_type, [])}
        if tp is bool:
            return {"type": "boolean"}
        if tp is str:
            return {"type": "string"}
        if tp is int or (tp is float and r and all(x.integer for x in r)):
            return {"type": "integer", **_number(r)}
        if tp is float:
            return {"type": "number", **_number(r)}
        return {}

    def variants(self, key: str, configs: dict[str, type], default: str) -> dict[str, Any]:
        """A `key`-tagged union of {name, params} tables (the default name may be left out)."""
        options = []
        for name, cls in configs.items():
            params = self.ref(cls)
            option: dict[str, Any] = {"properties": {"name": {"const": name}, "params": params}}
            if name != default:
                option["required"] = [key]
            options.append(option)
        return {"type": "object", "properties": {key: {"enum": list(configs), "default": default},
                                                  "params": {"type": "object"}},
                "additionalProperties": False, "oneOf": options}


def _envelope_else() -> dict[str, Any]:
    """The flight envelope's stable ranges, as constraints on top of the validators'."""
    props: dict[str, Any] = {}
    for path, rng in FIELD_RANGES.items():          # wind.fans.N.speed -> wind.fans[*].speed
        node = props
        *parents, leaf = path.split(".")
        for part, after in zip(parents, [*parents[1:], None]):
            if part == "N":
                node = node.setdefault("items", {}).setdefault("properties", {})
            else:
                node = node.setdefault(part, {})
                if after != "N":        # a table; before N, a list whose items follow
                    node = node.setdefault("properties", {})
        node[leaf] = {"minimum": _num(rng.lo), "maximum": _num(rng.hi)}
    branches = []
    for name, ranges in CONTROLLER_RANGES.items():
        bounds = {k: {"minimum": _num(r.lo), "maximum": _num(r.hi)} for k, r in ranges.items()}
        branches.append({"if": {"properties": {"name": {"const": name}}, "required": ["name"]},
                         "then": {"properties": {"params": {"properties": bounds}}}})
    props["controller"] = {"allOf": branches} if len(branches) > 1 else branches[0]
    return {"properties": props}


def json_schema() -> dict[str, Any]:
    """The mission file's JSON Schema (draft 2020-12)."""
    b = _Builder()
    refs = []
    for kind, cls in REFERENCE_KINDS.items():
        refs.append(b.ref(cls, {"kind": {"const": kind, "description": "Which reference this table is."}}))
        b.defs[b.names[cls]].setdefault("required", [])
        b.defs[b.names[cls]]["required"].insert(0, "kind")
    M = mission_schema.Mission
    variants = ("reference", "controller", "predictor")
    top = b.object(M, {}, _mission_ranges(), skip=variants)
    top["properties"]["reference"] = {"description": "What the end-effector follows: a table tagged by its `kind`.",
                                      "oneOf": refs}
    top["properties"]["controller"] = {"description": "The arm controller and its parameters.",
                                       **b.variants("name", controller_configs(), "hold")}
    top["properties"]["predictor"] = {"description": "The UAV motion predictor and its parameters.",
                                      **b.variants("name", predictor_configs(), "none")}
    top["properties"] = {f.name: top["properties"][f.name] for f in fields(M)}     # in the file's order
    top["required"] = [f.name for f in fields(M) if f.default is MISSING and f.default_factory is MISSING]
    for key in ("metrics", "autopilot", "sensors", "rotor_noise", "wind", "servo", "supervisor"):
        top["properties"][key].pop("default", None)     # a whole table's defaults: see its fields
    schema: dict[str, Any] = {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": SCHEMA_ID,
        "title": "amc mission file",
        "description": ("A mission of the aerial manipulation console (TOML). Generated from the dataclasses by "
                        "`amc mission schema`; every field with its unit, default and range: docs/missions.md."),
        **{k: v for k, v in top.items() if k != "description"},
        "if": {"properties": {"envelope": {"const": False}}, "required": ["envelope"]},
        "else": _envelope_else(),
        "$defs": dict(sorted(b.defs.items())),
    }
    schema["properties"] = {"$schema": {"type": "string", "description": "Editors' pointer to this schema."},
                            **schema["properties"]}
    return schema


def schema_text() -> str:
    """The schema as the shipped file holds it (2-space JSON, a final newline)."""
    return json.dumps(json_schema(), indent=2, ensure_ascii=False) + "\n"


# ---------------------------------------------------------------------------- Markdown
def _fmt(v: Any) -> str:
    if v is MISSING:
        return "required"
    if v is None:
        return "absent"
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (tuple, list)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_fmt(x)}" for k, x in v.items()) + "}" if v else "{}"
    return str(v)


def _range_text(r: tuple[Range, ...]) -> str:
    if not r:
        return ""
    whole = [x for x in r if x.index is None]
    if whole:
        return f"[{_fmt(max(x.lo for x in whole))}, {_fmt(min(x.hi for x in whole))}]"
    bounds = sorted({(x.lo, x.hi) for x in r})
    if len(bounds) == 1:
        return f"each in [{_fmt(bounds[0][0])}, {_fmt(bounds[0][1])}]"
    per = {x.index: x for x in r}
    return "; ".join(f"[{i}] in [{_fmt(per[i].lo)}, {_fmt(per[i].hi)}]" for i in sorted(per))


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def docs_markdown() -> str:
    """docs/missions.md: every field of a mission file with its unit, default and allowed range."""
    lines = [
        "# Mission files",
        "",
        "<!-- Generated by `amc mission docs` from the dataclasses (console/mission/describe.py); "
        "tests/console/test_mission_schema.py checks that it is current. Do not edit by hand. -->",
        "",
        "A mission is a TOML file; every key is optional unless its default says *required*. The same",
        "dotted names work with `amc run --set` (`--set wind.fans.0.speed=3`). `[]` marks the items of a",
        "list of tables (`[[wind.fans]]`). The reference is one of the tables below, chosen by its `kind`;",
        "`controller.params` and `predictor.params` hold the parameters of the controller or predictor",
        "named by `name`. **Allowed** is what the loader accepts; **stable** is the flight envelope",
        "(`amc analyze envelope`), enforced unless the mission sets `envelope = false`.",
        "",
        f"Editors complete and check fields with the JSON Schema `assets/{SCHEMA_FILE}` (written by",
        f"`amc mission schema`): a shipped mission's first line, `#:schema ../{SCHEMA_FILE}`, points",
        "Taplo and VS Code's Even Better TOML at it; a mission of your own can point at that file too.",
    ]
    section = None
    for f in mission_fields():
        head = _section(f.path)
        if head != section:
            section = head
            lines += ["", f"## {head}", "", "| field | type | unit | default | allowed | stable | description |",
                      "|---|---|---|---|---|---|---|"]
        stable = f"[{_fmt(f.stable[0])}, {_fmt(f.stable[1])}]" if f.stable else ""
        allowed = ", ".join(f'"{c}"' for c in f.choices) if f.choices else _range_text(f.ranges)
        lines.append("| " + " | ".join(_cell(x) for x in (
            f"`{f.path}`", f.type, f.unit, _fmt(f.default), allowed, stable, f.doc)) + " |")
    return "\n".join(lines) + "\n"


def _section(path: str) -> str:
    if path.startswith(("reference (", "controller.params (", "predictor.params (")):
        return path.rsplit(".", 1)[0]
    if path in ("reference.kind", "controller.name", "predictor.name"):
        return "which reference, controller and predictor"
    return path.split(".", 1)[0].split("[", 1)[0] if "." in path else "top level"
