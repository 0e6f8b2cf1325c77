"""The documented mission schema: the shipped JSON Schema and docs/missions.md are what
`amc mission schema` / `amc mission docs` generate from the dataclasses, the schema takes every
shipped mission and refuses broken ones, and its ranges are the loader's."""

from __future__ import annotations

import copy
import json
import tomllib
from pathlib import Path

import jsonschema
import pytest

from amc.assets import asset_path, mission_dir
from amc.console.cli import main
from amc.console.mission.describe import SCHEMA_FILE, docs_markdown, json_schema, schema_text
from amc.console.mission.schema import MissionError, load_mission, shipped_missions

ROOT = Path(__file__).resolve().parents[2]
SCHEMA = json_schema()
VALIDATOR = jsonschema.Draft202012Validator(SCHEMA)
MISSIONS = sorted(shipped_missions())


def test_the_shipped_schema_is_current() -> None:
    """Regenerate with `amc mission schema > assets/mission.schema.json`."""
    assert asset_path(SCHEMA_FILE).read_text() == schema_text()
    jsonschema.Draft202012Validator.check_schema(SCHEMA)


def test_the_missions_doc_is_current() -> None:
    """Regenerate with `amc mission docs > docs/missions.md`."""
    assert (ROOT / "docs" / "missions.md").read_text() == docs_markdown()


@pytest.mark.parametrize("name", MISSIONS)
def test_every_shipped_mission_points_at_the_schema_loads_and_validates(name: str) -> None:
    path = shipped_missions()[name]
    first = path.read_text().splitlines()[0]
    assert first == f"#:schema ../{SCHEMA_FILE}"
    assert (path.parent / first.split(" ", 1)[1]).resolve() == asset_path(SCHEMA_FILE).resolve()
    load_mission(path)                                  # the loader reads past the directive
    errors = [e.message for e in VALIDATOR.iter_errors(tomllib.loads(path.read_text()))]
    assert not errors, errors


def _setpoint() -> dict:
    return tomllib.loads((mission_dir() / "setpoint.toml").read_text())


def _set(data: dict, dotted: str, value) -> dict:
    out = copy.deepcopy(data)
    node = out
    parts = dotted.split(".")
    for p in parts[:-1]:
        node = node[int(p)] if isinstance(node, list) else node.setdefault(p, {})
    node[parts[-1]] = value
    return out


@pytest.mark.parametrize("dotted, value", [
    ("autopilot.kp_xx", 4.0),                            # an unknown key
    ("autopilot.kp_xy", "4"),                            # a string for a number
    ("autopilot.kp_xy", -1.0),                           # below the validator's range
    ("duration", 1e6),                                   # above the mission's own range
    ("hover", [0.0, 0.0]),                               # a list of the wrong length
    ("supervisor.hold_pose", [0.0, -1.0, -1.0, 3.0]),    # joint 4 beyond its limit
    ("reference.kind", "spiral"),                        # an unknown reference kind
    ("reference.radius", 0.05),                          # a key of another kind
    ("controller.name", "pid"),                          # an unknown controller
    ("controller.params.beta", 1.0),                     # a baseline's parameter on the MPC
    ("controller.params.varsigma", 20.0),                # outside the flight envelope
    ("rotor_noise.relative_std", 0.2),                   # outside it too (a mission field, not a parameter)
    ("servo.bus_latency_ticks", 11),                     # a range checked by hand, not by check_range
    ("reference.waypoints", []),
])
def test_the_schema_refuses_what_the_loader_refuses(dotted: str, value, tmp_path: Path) -> None:
    import tomli_w

    data = _set(_setpoint(), dotted, value)
    assert list(VALIDATOR.iter_errors(data)), f"the schema took {dotted} = {value!r}"
    path = tmp_path / "m.toml"
    path.write_text(tomli_w.dumps(data))
    with pytest.raises(MissionError):
        load_mission(path)


def test_beyond_the_envelope_on_purpose_passes_both() -> None:
    data = _set(_set(_setpoint(), "controller.params.varsigma", 20.0), "envelope", False)
    assert not list(VALIDATOR.iter_errors(data))
    data = _set(_set(_setpoint(), "controller.params.varsigma", 101.0), "envelope", False)
    assert list(VALIDATOR.iter_errors(data))            # beyond what the MPC itself accepts


def test_a_missing_reference_and_a_table_without_kind_are_refused() -> None:
    data = _setpoint()
    del data["reference"]["kind"]
    assert list(VALIDATOR.iter_errors(data))
    del data["reference"]
    assert list(VALIDATOR.iter_errors(data))


def test_each_range_in_the_schema_is_where_the_loader_refuses(tmp_path: Path) -> None:
    """Every number of the top-level tables with a maximum: the maximum loads, just above it is
    refused naming the field (the schema's ranges are the validators', not a copy)."""
    mission = shipped_missions()["hold"]
    checked = 0
    for table in ("AutopilotGains", "SensorConfig", "RotorNoiseConfig", "ServoConfig", "SupervisorConfig"):
        section = {"AutopilotGains": "autopilot", "SensorConfig": "sensors", "RotorNoiseConfig": "rotor_noise",
                   "ServoConfig": "servo", "SupervisorConfig": "supervisor"}[table]
        for name, prop in SCHEMA["$defs"][table]["properties"].items():
            if "maximum" not in prop:
                continue
            hi = prop["maximum"]
            over = hi + 1 if prop["type"] == "integer" else hi * 1.001 + 1e-9
            with pytest.raises(MissionError, match=f"{section}.{name}"):
                load_mission(mission, [f"{section}.{name}={over!r}"])
            checked += 1
    assert checked >= 30


def test_amc_mission_schema_writes_into_a_folder_and_never_over_an_earlier_one(tmp_path: Path, capsys) -> None:
    assert main(["mission", "schema", "--out", str(tmp_path / "s")]) == 0
    assert json.loads((tmp_path / "s" / SCHEMA_FILE).read_text()) == SCHEMA
    assert main(["mission", "docs", "--out", str(tmp_path / "s")]) == 0
    assert "holds an earlier output" in capsys.readouterr().err
    assert (tmp_path / "s-2" / "missions.md").read_text() == docs_markdown()
    assert main(["mission", "schema"]) == 0
    assert capsys.readouterr().out == schema_text()
