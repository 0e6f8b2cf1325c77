"""Mission files: every shipped mission validates, bad input gets one clear message naming the
field, the value and what is allowed, and `--set` goes through the same validation."""

from __future__ import annotations

import json
import math
import tomllib

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from amc.console.mission.schema import (
    MissionError,
    load_mission,
    mission_from_dict,
    mission_to_toml,
    parse_mission,
    resolve_mission,
    shipped_missions,
)

SHIPPED = ["ellipse", "gain-schedule", "hold", "setpoint", "wind"]

BASE = """
name = "t"
duration = 20.0
[reference]
kind = "setpoint"
position = [0.35, 0.03, 0.74]
"""


def test_the_shipped_missions_are_there_and_valid() -> None:
    names = shipped_missions()
    for name in SHIPPED:
        assert name in names
    for name, path in names.items():
        m = load_mission(path)
        assert m.name == name


def test_round_trip_through_toml() -> None:
    for name in SHIPPED:
        m = load_mission(resolve_mission(name))
        assert parse_mission(mission_to_toml(m)) == m


def test_gain_schedule_has_the_papers_ten_phases() -> None:
    m = load_mission(resolve_mission("gain-schedule"))
    labels = [p.label for p in m.gain_schedule]
    assert labels == ["I", "II", "III", "IV", "III", "II", "I", "V", "VI", "VII"]
    assert [p.translational for p in m.gain_schedule[:4]] == [1.0, 1.1, 1.2, 1.3]
    assert [p.translational for p in m.gain_schedule[7:]] == [0.9, 0.8, 0.7]
    assert [p.start for p in m.gain_schedule] == [10.0 + 10 * i for i in range(10)]


@pytest.mark.parametrize("text, field, allowed", [
    ("speed = 3\n" + BASE, "speed", "unknown key"),
    (BASE + "speed = 3\n", "reference.speed", "unknown key"),
    (BASE.replace("duration = 20.0", 'duration = "long"'), "duration", "must be a number"),
    (BASE.replace("duration = 20.0", "duration = nan"), "duration", "finite"),
    (BASE.replace("duration = 20.0", "duration = -5.0"), "duration", r"\[0.1, 36000\]"),
    (BASE.replace("[0.35, 0.03, 0.74]", "[0.35, 0.03]"), "reference.position", "list of 3"),
    (BASE.replace("[0.35, 0.03, 0.74]", "[0.9, 0.0, 0.74]"), "reference.position", "unreachable"),
    (BASE.replace('kind = "setpoint"', 'kind = "spiral"'), "reference.kind", "setpoint, ellipse"),
    (BASE + "[autopilot]\nkp_xy = -1.0\n", "autopilot.kp_xy", r"\[0.001, 10000\]"),
    (BASE + "[[wind.fans]]\nposition = [0.1, 0.0, 1.0]\ntarget = [1.0, 0.0, 1.0]\n", "wind.fans[0].position",
     "fan inside the vehicle"),
    (BASE + "[[wind.fans]]\nposition = [0.0, -1.0, 1.0]\nspeed = 40.0\n", "wind.fans[0].speed", r"\[0, 15\]"),
    (BASE + '[controller]\nname = "pid"\n', "controller.name", "must be one of"),
    (BASE + "[metrics]\nstart = 30.0\n", "metrics.start", "duration"),
    (BASE.replace('name = "t"\n', ""), "name", "required"),
    ("name = [", "toml", "not valid TOML"),
])
def test_bad_missions_get_one_clear_message(text: str, field: str, allowed: str) -> None:
    with pytest.raises(MissionError, match=allowed) as info:
        parse_mission(text, "m.toml")
    assert info.value.field == field
    assert str(info.value).startswith("m.toml: ")


def test_overrides_are_validated_like_the_file() -> None:
    path = resolve_mission("setpoint")
    assert load_mission(path, ["seed=5", "autopilot.kp_xy=5"]).autopilot.kp_xy == 5.0
    m = load_mission(path, ["wind.fans.0.position=[0.0, -1.0, 1.0]", 'controller.name="hold"'])
    assert len(m.wind.fans) == 1
    with pytest.raises(MissionError, match=r"autopilot.kp_xy = nan: must be a finite number"):
        load_mission(path, ["autopilot.kp_xy=nan"])
    with pytest.raises(MissionError, match="unknown key"):
        load_mission(path, ["autopilot.kq=1"])
    with pytest.raises(MissionError, match="dotted.key=value"):
        load_mission(path, ["seed"])


@settings(max_examples=40, deadline=None)
@given(st.floats(allow_nan=True, allow_infinity=True))
def test_any_duration_is_accepted_or_rejected_with_the_field_named(value: float) -> None:
    data = tomllib.loads(BASE)
    data["duration"] = value
    data["metrics"] = {"start": 0.0}
    try:
        m = mission_from_dict(data)
    except MissionError as exc:
        assert exc.field == "duration"
    else:
        assert math.isfinite(m.duration) and 0.1 <= m.duration <= 36000.0


def test_naming_another_controller_drops_the_old_ones_parameters() -> None:
    path = resolve_mission("setpoint")
    assert load_mission(path).controller.params == {"lead_steps": 5}
    m = load_mission(path, ['controller.name="baseline1"'])
    assert m.controller.name == "baseline1" and m.controller.params == {}
    m = load_mission(path, ['controller.name="baseline1"', "controller.params.beta=100"])
    assert m.controller.params == {"beta": 100}
    assert load_mission(path, ['controller.name="mpc"']).controller.params == {"lead_steps": 5}


def test_a_learned_predictor_without_scikit_learn_names_the_missing_package(monkeypatch) -> None:
    from amc.console import registry

    for name in ("gpr", "svr-linear", "svr-rbf"):
        monkeypatch.delitem(registry.PREDICTORS, name, raising=False)
    with pytest.raises(MissionError, match=r"predictor.name = 'gpr': needs scikit-learn.*pip install"):
        load_mission(resolve_mission("setpoint"), ['predictor.name="gpr"'])


_SHIPPED_TEXT = resolve_mission("setpoint").read_bytes()


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.tuples(st.integers(0, len(_SHIPPED_TEXT)), st.integers(0, 40), st.binary(max_size=12)),
                min_size=1, max_size=4))
def test_a_mutated_mission_file_loads_or_is_refused_with_a_mission_error(tmp_path_factory, edits) -> None:
    """Byte-level mutations of a shipped mission (cuts, insertions, odd bytes): load_mission gives a
    mission or a MissionError naming the field, never another exception."""
    data = bytearray(_SHIPPED_TEXT)
    for at, cut, insert in edits:
        data[at: at + cut] = insert
    path = tmp_path_factory.mktemp("fuzz") / "m.toml"
    path.write_bytes(bytes(data))
    try:
        load_mission(path)
    except MissionError as exc:
        assert str(exc) and exc.field


@pytest.mark.parametrize("name", ["x" * 65, "runs/../etc", "a\\b", "tab\there", "nul\x00"])
def test_a_mission_name_that_cannot_name_a_folder_is_refused(name):
    with pytest.raises(MissionError, match="name .*must be 1 to 64 characters"):
        load_mission(resolve_mission("setpoint"), [f"name={json.dumps(name)}"])


def test_names_with_spaces_unicode_and_brackets_are_fine():
    m = load_mission(resolve_mission("setpoint"), ['name="Pick (wind) ü-2.5+x"'])
    assert m.name == "Pick (wind) ü-2.5+x"
