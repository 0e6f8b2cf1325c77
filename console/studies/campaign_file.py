"""A campaign file: which missions, which settings, which seeds, what to record and which statistics
(TOML, validated here; its JSON Schema is `campaign_schema()`, shipped as
assets/campaigns/campaign.schema.json).

    #:schema campaign.schema.json
    name = "peg-vs-wind"
    description = "peg-in-hole success against fan speed"
    missions = ["peg-in-hole-wind"]            # shipped names, or paths relative to this file
    seeds = {start = 1000, count = 20}
    record = "failures"                        # none | failures | all
    statistics = ["success", "ee", "uav", "failures"]
    set = {duration = 40.0}                    # overrides every trial gets (--set dotted names)

    [grid]                                     # every combination of these values
    "wind.fans.*.speed" = [0.0, 2.0, 4.0, 6.0] # `*`: every item of that list (both fans)

    [[variants]]                               # and each of these, with its label
    label = "proposed"
    set = {"controller.name" = "mpc", "predictor.name" = "esn-rls"}

A condition is one mission x one variant x one grid point; a trial is one condition x one seed.
Override keys are the `--set` dotted names (README, "Command line"); a nested table is the same
as its dotted keys (`set = {controller = {name = "mpc"}}`). Every override is checked by loading
each condition's mission before anything flies, so a typo is refused with the mission's own
message naming the field.
"""

from __future__ import annotations

import itertools
import json
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from amc.console.mission.schema import MissionError, apply_overrides, load_mission, resolve_mission, shipped_missions

__all__ = ["Campaign", "CampaignError", "Condition", "RECORD", "STATISTICS", "campaign_schema", "load_campaign",
           "parse_campaign", "schema_text", "shipped_campaigns", "toml_value"]

RECORD = ("none", "failures", "all")
"""What a campaign records: no trial, the failed trials (a recording of every trial, kept when it
failed), every trial."""

STATISTICS = ("success", "ee", "uav", "failures")
"""The statistics a campaign can ask for: successes with Wilson 95 % intervals, the end-effector's
and the UAV's kappa/mu/sigma with bootstrap 95 % intervals, the failure reasons counted."""

MAX_TRIALS = 100_000
"""Most trials one campaign may hold."""

MAX_SEED = 2**31 - 1
"""Largest seed a mission takes."""

KEYS = ("name", "description", "missions", "seeds", "record", "statistics", "set", "grid", "variants",
        "timeout_s", "retries", "bootstrap")
"""The top-level keys of a campaign file."""

NAME_RE = re.compile(r"[\w.+-]{1,64}")


MISSING = "(missing)"
"""How a required field that is absent is shown."""


class CampaignError(ValueError):
    """An invalid campaign file; the message names the field, the value and what is allowed."""

    def __init__(self, where: str, value: Any, allowed: str, source: str = "") -> None:
        self.field, self.value, self.allowed = where, value, allowed
        shown = value if value == MISSING else json.dumps(value, default=str)
        if len(shown) > 80:
            shown = shown[:77] + "..."
        super().__init__(f"{source + ': ' if source else ''}{where} = {shown}: {allowed}")


@dataclass(frozen=True)
class Condition:
    """One mission flown with one set of overrides (a variant and a grid point)."""

    id: str
    """A short name, unique in the campaign, usable as a folder name."""
    mission: str
    """The mission as the file names it (a shipped name or a path)."""
    mission_path: str
    """Its file."""
    variant: str
    """The variant's label ("" without variants)."""
    values: dict[str, Any]
    """The grid point: each swept key's value."""
    overrides: tuple[str, ...]
    """Every `--set` item of this condition, in the order applied (campaign, variant, grid)."""

    @property
    def label(self) -> str:
        parts = [Path(self.mission).stem, self.variant] + [f"{k} = {_short(v)}" for k, v in self.values.items()]
        return ", ".join(p for p in parts if p)


@dataclass(frozen=True)
class Campaign:
    """A validated campaign file."""

    name: str
    description: str
    source: str
    """The file it was read from."""
    text: str
    """The file's text (copied into the campaign's folder)."""
    missions: tuple[str, ...]
    seeds: tuple[int, ...]
    record: str
    statistics: tuple[str, ...]
    grid: dict[str, tuple[Any, ...]]
    conditions: tuple[Condition, ...]
    timeout_s: float
    """A trial still running after this long is killed (and retried once) [s wall]."""
    retries: int
    """How many times a crashed or timed-out trial is tried again."""
    bootstrap_resamples: int
    bootstrap_seed: int
    variants: tuple[str, ...] = field(default=())

    @property
    def trials(self) -> int:
        return len(self.conditions) * len(self.seeds)


def _short(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def toml_value(v: Any) -> str:
    """A value as TOML text (what `--set key=TEXT` takes)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"no TOML form for {type(v).__name__}")


def _flatten(table: dict[str, Any], where: str, src: str, prefix: str = "") -> dict[str, Any]:
    """{dotted key: value} of a table of overrides (nested tables become dotted keys; an empty
    table stays a value: `controller.params = {}`)."""
    out: dict[str, Any] = {}
    for k, v in table.items():
        key = f"{prefix}{k}"
        if not re.fullmatch(r"[\w*]+(\.[\w*]+)*", key):
            raise CampaignError(f"{where}.{key}", v, "must be a mission field's dotted name, e.g. wind.fans.0.speed",
                                src)
        if isinstance(v, dict) and v:
            out.update(_flatten(v, where, src, key + "."))
        else:
            out[key] = v
    return out


def _expand(data: dict[str, Any], key: str, where: str, src: str) -> list[str]:
    """The concrete keys a key with `*` stands for in the mission's table `data` (every item of
    the list there); the key itself without `*`."""
    if "*" not in key:
        return [key]
    parts = key.split(".")
    keys = [""]
    node_of: dict[str, Any] = {"": data}
    for part in parts:
        nxt: list[str] = []
        for k in keys:
            node = node_of.get(k)
            if part == "*":
                if not isinstance(node, list) or not node:
                    raise CampaignError(where, key, f"`*` stands for every item of a list, and {k or 'the mission'} "
                                        "is not a list with items in this mission", src)
                for i, item in enumerate(node):
                    kk = f"{k}.{i}" if k else str(i)
                    node_of[kk] = item
                    nxt.append(kk)
            else:
                kk = f"{k}.{part}" if k else part
                if isinstance(node, dict):
                    node_of[kk] = node.get(part)
                elif isinstance(node, list) and part.isdigit() and int(part) < len(node):
                    node_of[kk] = node[int(part)]
                else:
                    node_of[kk] = None
                nxt.append(kk)
        keys = nxt
    return keys


def _require(doc: dict[str, Any], key: str, types: tuple[type, ...], allowed: str, src: str, default: Any = None
             ) -> Any:
    v = doc.get(key, default)
    if v is None:
        raise CampaignError(key, MISSING, allowed, src)
    if not isinstance(v, types) or isinstance(v, bool) and bool not in types:
        raise CampaignError(key, v, allowed, src)
    return v


def _number(doc: dict[str, Any], key: str, lo: float, hi: float, default: float, src: str, integer: bool = False
            ) -> Any:
    v = doc.get(key, default)
    ok = isinstance(v, int) if integer else isinstance(v, (int, float))
    if isinstance(v, bool) or not ok or not (lo <= v <= hi):
        kind = "an integer" if integer else "a number"
        raise CampaignError(key, v, f"must be {kind} in [{lo:g}, {hi:g}]", src)
    return v


def _slug(text: str) -> str:
    s = re.sub(r"[^\w.+-]+", "-", text).strip("-")
    return s or "x"


def parse_campaign(text: str, source: str = "<campaign>", base: Path | None = None) -> Campaign:
    """Parse and validate a campaign's TOML text (mission paths relative to `base`). Raises
    CampaignError, or MissionError for an override that a mission refuses."""
    src = source
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CampaignError("toml", source, f"is not valid TOML: {exc}", src) from None
    unknown = [k for k in doc if k not in KEYS]
    if unknown:
        raise CampaignError(unknown[0], doc[unknown[0]], f"is not a campaign field; the fields are {', '.join(KEYS)}",
                            src)
    name = _require(doc, "name", (str,), "must be a name of 1-64 letters, digits, . + - _", src)
    if not NAME_RE.fullmatch(name):
        raise CampaignError("name", name, "must be a name of 1-64 letters, digits, . + - _", src)
    description = doc.get("description", "")
    if not isinstance(description, str):
        raise CampaignError("description", description, "must be a string", src)
    missions = _require(doc, "missions", (list,), "must be a list of shipped mission names "
                        f"({', '.join(shipped_missions())}) or mission files", src)
    if not missions or not all(isinstance(m, str) and m for m in missions):
        raise CampaignError("missions", missions, "must be a non-empty list of shipped mission names "
                            f"({', '.join(shipped_missions())}) or mission files", src)
    paths = []
    for i, m in enumerate(missions):
        p = Path(m)
        if m not in shipped_missions() and base is not None and not p.is_absolute():
            p = base / p
        try:
            paths.append(resolve_mission(m if m in shipped_missions() else str(p)))
        except MissionError:
            raise CampaignError(f"missions.{i}", m, f"must be a shipped mission ({', '.join(shipped_missions())}) "
                                "or a mission file (a path relative to the campaign file)", src) from None
    seeds_t = _require(doc, "seeds", (dict,), "must be a table {start = N, count = K}", src)
    if set(seeds_t) - {"start", "count"}:
        raise CampaignError("seeds", seeds_t, "must be a table {start = N, count = K} (no other keys)", src)
    start = _number(seeds_t, "start", 0, MAX_SEED, 0, src + " seeds", integer=True)
    count = _number(seeds_t, "count", 1, MAX_TRIALS, 1, src + " seeds", integer=True)
    if start + count - 1 > MAX_SEED:
        raise CampaignError("seeds.count", count, f"must keep the last seed at most {MAX_SEED}", src)
    record = doc.get("record", "none")
    if record not in RECORD:
        raise CampaignError("record", record, f"must be one of {', '.join(RECORD)}", src)
    stats = doc.get("statistics", list(STATISTICS))
    if not isinstance(stats, list) or not stats or any(s not in STATISTICS for s in stats):
        raise CampaignError("statistics", stats, f"must be a non-empty list of {', '.join(STATISTICS)}", src)
    common = doc.get("set", {})
    if not isinstance(common, dict):
        raise CampaignError("set", common, "must be a table of overrides, e.g. {duration = 40.0}", src)
    common = _flatten(common, "set", src)
    grid_t = doc.get("grid", {})
    if not isinstance(grid_t, dict):
        raise CampaignError("grid", grid_t, "must be a table of lists, e.g. {\"wind.fans.*.speed\" = [0, 2, 4]}", src)
    grid = _flatten(grid_t, "grid", src)
    for k, vals in grid.items():
        if not isinstance(vals, list) or not vals:
            raise CampaignError(f"grid.{k}", vals, "must be a non-empty list of the values to sweep", src)
    variants_t = doc.get("variants", [])
    if not isinstance(variants_t, list) or not all(isinstance(v, dict) for v in variants_t):
        raise CampaignError("variants", variants_t, "must be an array of tables [[variants]] with label and set",
                            src)
    variants: list[tuple[str, dict[str, Any]]] = []
    for i, v in enumerate(variants_t):
        extra = set(v) - {"label", "set"}
        if extra:
            raise CampaignError(f"variants.{i}.{sorted(extra)[0]}", v[sorted(extra)[0]],
                                "is not a variant field; a variant has label and set", src)
        label = v.get("label")
        if not isinstance(label, str) or not NAME_RE.fullmatch(label.replace(" ", "_")):
            raise CampaignError(f"variants.{i}.label", label, "must be a name of 1-64 letters, digits, spaces, "
                                ". + - _", src)
        if label in [x for x, _ in variants]:
            raise CampaignError(f"variants.{i}.label", label, "must differ from the other variants' labels", src)
        s = v.get("set", {})
        if not isinstance(s, dict):
            raise CampaignError(f"variants.{i}.set", s, "must be a table of overrides", src)
        variants.append((label, _flatten(s, f"variants.{i}.set", src)))
    timeout_s = float(_number(doc, "timeout_s", 10.0, 86400.0, 1800.0, src))
    retries = _number(doc, "retries", 0, 5, 1, src, integer=True)
    boot = doc.get("bootstrap", {})
    if not isinstance(boot, dict) or set(boot) - {"resamples", "seed"}:
        raise CampaignError("bootstrap", boot, "must be a table {resamples = B, seed = N}", src)
    resamples = _number(boot, "resamples", 100, 100_000, 2000, src + " bootstrap", integer=True)
    boot_seed = _number(boot, "seed", 0, MAX_SEED, 0, src + " bootstrap", integer=True)

    conditions: list[Condition] = []
    for m, path in zip(missions, paths):
        raw = tomllib.loads(Path(path).read_text())
        for label, vset in (variants or [("", {})]):
            for point in itertools.product(*grid.values()):
                values = dict(zip(grid, point))
                ov: list[str] = []
                for where, table in (("set", common), ("variants", vset), ("grid", values)):
                    for k, v in table.items():
                        for kk in _expand(apply_overrides(raw, ov), k, f"{where}.{k}", src):
                            ov.append(f"{kk}={toml_value(v)}")
                parts = [Path(m).stem, label.replace(" ", "-")] + [f"{k.rsplit('.', 1)[-1]}={_short(v)}"
                                                                     for k, v in values.items()]
                cid = _slug("_".join(p for p in parts if p))
                conditions.append(Condition(cid, m, str(path), label, values, tuple(ov)))
    ids = [c.id for c in conditions]
    for i, c in enumerate(conditions):      # the same short name twice: number them
        if ids.count(c.id) > 1:
            conditions[i] = Condition(f"{c.id}-{i}", c.mission, c.mission_path, c.variant, c.values, c.overrides)
    if len(conditions) * count > MAX_TRIALS:
        raise CampaignError("seeds.count", count, f"makes {len(conditions) * count} trials; at most {MAX_TRIALS}", src)
    for c in conditions:    # every condition's mission must load: a typo is refused before anything flies
        try:
            load_mission(c.mission_path, list(c.overrides) + [f"seed={start}"])
        except MissionError as exc:
            raise MissionError("campaign", source, f"condition {c.label!r}: {exc}") from None
    return Campaign(name, description, source, text, tuple(missions), tuple(range(start, start + count)), record,
                    tuple(stats), {k: tuple(v) for k, v in grid.items()}, tuple(conditions), timeout_s, retries,
                    resamples, boot_seed, tuple(label for label, _ in variants))


def shipped_campaigns() -> dict[str, Path]:
    """The shipped campaigns' names and files (assets/campaigns/)."""
    from amc.assets import campaign_dir

    return {p.stem: p for p in sorted(campaign_dir().glob("*.toml"))}


def load_campaign(path: Path | str) -> Campaign:
    """Read and validate a campaign file (or a shipped campaign by name). Raises CampaignError (or
    MissionError)."""
    p = Path(path)
    if not p.exists() and str(path) in shipped_campaigns():
        p = shipped_campaigns()[str(path)]
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise CampaignError("campaign", str(p), f"cannot be read ({exc.strerror or exc}); give a campaign file or "
                            f"a shipped campaign ({', '.join(shipped_campaigns())})") from None
    except UnicodeDecodeError as exc:
        raise CampaignError("campaign", str(p), f"is not UTF-8 text ({exc.reason})") from None
    return parse_campaign(text, str(p), p.parent)


# ---------------------------------------------------------------------------- the JSON Schema
def _overrides_schema(desc: str) -> dict[str, Any]:
    return {"type": "object", "description": desc,
            "propertyNames": {"pattern": r"^[\w*]+(\.[\w*]+)*$"}}


def campaign_schema() -> dict[str, Any]:
    """The campaign file's JSON Schema (draft 2020-12), from the same constants the loader checks."""
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": "campaign.schema.json",
        "title": "amc campaign",
        "description": "A campaign of trials: missions x variants x grid points x seeds (amc campaign FILE).",
        "type": "object",
        "additionalProperties": False,
        "required": ["name", "missions", "seeds"],
        "properties": {
            "name": {"type": "string", "pattern": r"^[\w.+-]{1,64}$", "description": "the campaign's name"},
            "description": {"type": "string"},
            "missions": {"type": "array", "minItems": 1, "items": {"type": "string", "minLength": 1},
                         "description": "shipped mission names or mission files (relative to the campaign file)"},
            "seeds": {"type": "object", "additionalProperties": False, "required": ["count"],
                      "properties": {"start": {"type": "integer", "minimum": 0, "maximum": MAX_SEED, "default": 0},
                                     "count": {"type": "integer", "minimum": 1, "maximum": MAX_TRIALS}},
                      "description": "seeds start .. start + count - 1, each condition flown with each"},
            "record": {"enum": list(RECORD), "default": "none",
                       "description": "session recordings: none, the failed trials, or all"},
            "statistics": {"type": "array", "minItems": 1, "items": {"enum": list(STATISTICS)},
                           "default": list(STATISTICS),
                           "description": "success: Wilson 95 % intervals; ee, uav: kappa/mu/sigma with bootstrap "
                                          "95 % intervals; failures: the failure reasons counted"},
            "set": _overrides_schema("overrides every trial gets (--set dotted names)"),
            "grid": {"type": "object", "propertyNames": {"pattern": r"^[\w*]+(\.[\w*]+)*$"},
                     "additionalProperties": {"type": "array", "minItems": 1},
                     "description": "dotted names to sweep, each with its values; every combination is flown; "
                                    "`*` stands for every item of a list (wind.fans.*.speed)"},
            "variants": {"type": "array", "items": {
                "type": "object", "additionalProperties": False, "required": ["label"],
                "properties": {"label": {"type": "string", "pattern": r"^[\w .+-]{1,64}$"},
                               "set": _overrides_schema("this variant's overrides")}},
                "description": "settings flown side by side (controllers, predictors), each with a label"},
            "timeout_s": {"type": "number", "minimum": 10, "maximum": 86400, "default": 1800,
                          "description": "a trial running longer is killed and retried [s wall]"},
            "retries": {"type": "integer", "minimum": 0, "maximum": 5, "default": 1,
                        "description": "tries again of a crashed or timed-out trial"},
            "bootstrap": {"type": "object", "additionalProperties": False,
                          "properties": {"resamples": {"type": "integer", "minimum": 100, "maximum": 100000,
                                                       "default": 2000},
                                         "seed": {"type": "integer", "minimum": 0, "maximum": MAX_SEED,
                                                  "default": 0}},
                          "description": "the bootstrap of the kappa/mu/sigma intervals (seeded: the same "
                                         "trials give the same intervals)"},
        },
    }


def schema_text() -> str:
    """campaign_schema() as the shipped file's text."""
    return json.dumps(campaign_schema(), indent=2) + "\n"
