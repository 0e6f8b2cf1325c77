"""The Foxglove-native topics of a session recording (/tf, /scene, /scene/paths, /log) read back
with the `mcap` package's reader and checked against Foxglove's published JSON schemas (themselves
cross-checked against the foxglove-sdk's protobuf definitions); the frames against MuJoCo's own
site positions; the amc.* topics against their schemas (required fields, NaN as null); the
layout file against a recording."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Iterator

import jsonschema
import mujoco
import numpy as np
import pytest
from mcap.reader import make_reader

from amc.console.record.foxglove import FOXGLOVE_TOPICS, LOG_LEVELS, foxglove_schemas, log_message, stamp
from amc.console.record.mcap_io import encode_json
from amc.console.record.recorder import SessionRecorder
from amc.console.record.topics import PLOT_TOPIC, TOPICS
from amc.console.run.runner import Runner
from tests.conftest import mission as shipped

LAYOUT = Path(__file__).resolve().parents[2] / "docs" / "foxglove-layout.json"


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """A 1 s setpoint flight recorded inline, read back with the mcap package's indexed reader:
    {'topics': {topic: [(log_time_ns, message)]}, 'schemas': {topic: (name, encoding, JSON schema)},
    'runner': the Runner}."""
    from amc.console.mission.workspace import compute_workspace

    ws = compute_workspace()
    r = Runner(shipped("setpoint", "duration=1.0", "metrics.start=0.25"), safe_region=ws.region)
    rec = SessionRecorder(scene=False, background=False, workspace=ws)
    folder = tmp_path_factory.mktemp("fox") / "s"
    assert rec.start(folder, r)
    for _ in range(250):
        r.tick()
    rec.event("operator", "fan 1 on")
    rec.event("qp_fallback", "the MPC held its last feasible plan")
    r.run()
    rec.stop()
    assert rec.error is None
    topics: dict[str, list[tuple[int, Any]]] = {}
    schemas: dict[str, tuple[str, str, dict[str, Any]]] = {}
    with open(folder / "telemetry.mcap", "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(log_time_order=True):
            schemas.setdefault(channel.topic, (schema.name, schema.encoding, json.loads(schema.data)))
            assert channel.message_encoding == "json"
            topics.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data)))
    return {"topics": topics, "schemas": schemas, "runner": r}


# ------------------------------------------------------------------------------ Foxglove's schemas
def test_every_foxglove_message_validates_against_the_published_schema(recording) -> None:
    published = foxglove_schemas()
    for topic, (name, _) in FOXGLOVE_TOPICS.items():
        sname, encoding, schema = recording["schemas"][topic]
        assert (sname, encoding) == (name, "jsonschema") and schema == published[name], topic
        validator = jsonschema.Draft202012Validator(schema)
        msgs = recording["topics"][topic]
        assert msgs, topic
        for t, m in msgs:
            errors = list(validator.iter_errors(m))
            assert not errors, f"{topic} at {t} ns: {errors[0].message[:200]} at {list(errors[0].path)}"
    broken = dict(recording["topics"]["/tf"][0][1])
    broken["transforms"] = [{**broken["transforms"][0], "rotation": {"x": 0, "y": 0, "z": 0}}]   # no w
    assert not jsonschema.Draft202012Validator(published["foxglove.FrameTransforms"]).is_valid(broken)


def _fields(b: bytes) -> Iterator[tuple[int, Any]]:
    """The (field number, value) pairs of one protobuf message (varints and length-delimited)."""
    def varint(i: int) -> tuple[int, int]:
        r = s = 0
        while True:
            c = b[i]
            r, s, i = r | (c & 0x7F) << s, s + 7, i + 1
            if c < 0x80:
                return r, i

    i = 0
    while i < len(b):
        key, i = varint(i)
        wire = key & 7
        if wire == 0:
            v, i = varint(i)
        elif wire == 2:
            n, i = varint(i)
            v, i = b[i:i + n], i + n
        else:
            n = 8 if wire == 1 else 4
            v, i = b[i:i + n], i + n
        yield key >> 3, v


def _proto_messages(descriptor_set: bytes) -> dict[str, list[tuple[str, int, int, str]]]:
    """Message name -> [(field, label, type, type name)] of a FileDescriptorSet."""
    out = {}
    for num, file in _fields(descriptor_set):
        if num != 1:
            continue
        parts = list(_fields(file))
        pkg = next((v.decode() for k, v in parts if k == 2), "")
        for _, mt in (p for p in parts if p[0] == 4):
            mparts = list(_fields(mt))
            name = next(v.decode() for k, v in mparts if k == 1)
            flds = []
            for _, fd in (p for p in mparts if p[0] == 2):
                d = dict(_fields(fd))
                flds.append((d[1].decode(), d.get(4, 1), d.get(5, 0), d.get(6, b"").decode()))
            out[f"{pkg}.{name}"] = flds
    return out


def test_the_copied_json_schemas_match_the_foxglove_sdks_definitions() -> None:
    """Every field (names, nesting, repeated vs single) of the JSON schemas in
    assets/foxglove_schemas.json against the foxglove-sdk package's protobuf descriptors."""
    from foxglove import messages

    _TIME = {"google.protobuf.Timestamp": "time", "google.protobuf.Duration": "duration"}

    def check(name: str, js: dict[str, Any], protos: dict[str, list[tuple[str, int, int, str]]], where: str) -> int:
        assert js.get("title") == _TIME.get(name, name), where
        if name in _TIME:
            assert set(js["properties"]) == {"sec", "nsec"}, where
            return 1
        fields = protos[name]
        assert set(js["properties"]) == {f[0] for f in fields}, where
        n = 1
        for fname, label, ftype, tname in fields:
            p = js["properties"][fname]
            if label == 3 and ftype != 12:   # repeated (bytes travel as one base64 string)
                assert p["type"] == "array", f"{where}.{fname}"
                p = p["items"]
            if ftype == 11:   # a message
                n += check(tname.lstrip("."), p, protos, f"{where}.{fname}")
        return n

    seen = 0
    for name, schema in foxglove_schemas().items():
        cls = getattr(messages, name.split(".", 1)[1])
        seen += check(name, schema, _proto_messages(cls.get_schema().data), name)
    assert seen > 30   # nested message types checked


# ------------------------------------------------------------------------------ what the topics say
def _compose(parent: dict[str, Any], child: dict[str, Any]) -> np.ndarray:
    """World position of a child frame's origin: parent (x, y, z, w) rotation applied to the child's offset."""
    q = parent["rotation"]
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, np.array([q["w"], q["x"], q["y"], q["z"]]))
    t = lambda v: np.array([v["x"], v["y"], v["z"]])  # noqa: E731
    return t(parent["translation"]) + m.reshape(3, 3) @ t(child["translation"])


def test_tf_puts_the_end_effector_where_mujoco_has_it(recording) -> None:
    """The ee frame (a fixed offset below its body, composed with the body's x-y-z-w rotation)
    lands on MuJoCo's site position at every frame; every body has a frame."""
    model = recording["runner"].lab.model
    frames = dict(recording["topics"]["/scene/frame"])
    tfs = recording["topics"]["/tf"]
    assert len(tfs) == len(frames) >= 25   # the scene's 30 Hz of simulated time
    for t, msg in tfs:
        by_child = {tf["child_frame_id"]: tf for tf in msg["transforms"]}
        assert {model.body(b).name for b in range(1, model.nbody)} <= set(by_child)
        ee = by_child["ee"]
        assert ee["parent_frame_id"] == model.body(int(model.site_bodyid[model.site("ee").id])).name
        np.testing.assert_allclose(_compose(by_child[ee["parent_frame_id"]], ee), frames[t]["ee"], atol=1e-5)
        np.testing.assert_allclose([by_child["ee_desired"]["translation"][k] for k in "xyz"], frames[t]["ee_desired"],
                                   atol=1e-6)
        assert {"uav_forecast", "mpc_plan_end", "arm_base"} <= set(by_child)
        assert by_child["uav"]["timestamp"] == stamp(t * 1e-9)


def test_scene_draws_every_visible_geom_on_a_frame_tf_knows(recording) -> None:
    model = recording["runner"].lab.model
    (t0, scene), = recording["topics"]["/scene"]   # one reference, so one whole scene
    frames = {tf["child_frame_id"] for tf in recording["topics"]["/tf"][0][1]["transforms"]} | {"world"}
    ents = {e["id"]: e for e in scene["entities"]}
    T = mujoco.mjtGeom
    from amc.console.record.scene import idle_fan_bodies

    idle = idle_fan_bodies(model, len(recording["runner"].mission.wind.fans))    # no fan: not drawn
    for b in range(model.nbody):
        geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == b and model.geom_group[g] <= 2
                 and model.geom_rgba[g][3] > 0]
        if not geoms:
            continue
        if b in idle:
            assert f"body/{model.body(b).name}" not in ents
            continue
        e = ents[f"body/{model.body(b).name or 'world'}"]
        assert e["frame_locked"] and e["frame_id"] in frames
        kinds = [int(model.geom_type[g]) for g in geoms]
        assert len(e["cylinders"]) == sum(k in (T.mjGEOM_CYLINDER, T.mjGEOM_CAPSULE) for k in kinds)
        assert len(e["spheres"]) == sum(2 if k == T.mjGEOM_CAPSULE else k in (T.mjGEOM_SPHERE, T.mjGEOM_ELLIPSOID)
                                        for k in kinds)
        assert len(e["cubes"]) == sum(k in (T.mjGEOM_BOX, T.mjGEOM_PLANE) for k in kinds)
    assert len(ents["workspace"]["spheres"]) == 2000 and len(ents["reference"]["lines"][0]["points"]) > 10
    paths = recording["topics"]["/scene/paths"]
    assert 14 <= len(paths) <= 17   # 15 Hz over 1 s
    last = {e["id"]: e for e in paths[-1][1]["entities"]}
    plan = np.array([[p[k] for k in "xyz"] for p in last["plan"]["lines"][0]["points"]])
    np.testing.assert_allclose(plan, dict(recording["topics"]["/scene/frame"])[paths[-1][0]]["plan"], atol=1e-6)


def test_log_carries_the_events_with_levels(recording) -> None:
    logs = [m for _, m in recording["topics"]["/log"]]
    events = [m for _, m in recording["topics"]["/events"]]
    for e in events:
        assert any(m["name"] == e["kind"] and m["message"] == e["text"] for m in logs), e
    by_name = {m["name"]: m["level"] for m in logs}
    assert by_name["qp_fallback"] == LOG_LEVELS["WARNING"] and by_name["operator"] == LOG_LEVELS["INFO"]
    assert {m["name"] for m in logs} >= {"start", "stop", "phase"}
    assert log_message(2.5, "failure", "tilt over 60 deg")["level"] == LOG_LEVELS["ERROR"]
    assert log_message(2.5, "failure", "x")["timestamp"] == {"sec": 2, "nsec": 500_000_000}


def test_plot_numbers_equal_the_nested_positions(recording) -> None:
    hover = np.asarray(recording["runner"].mission.hover)
    ee, uav, plot = (recording["topics"][k] for k in ("/ee", "/uav/state", "/plot"))
    assert len(plot) == len(ee) == len(uav) == 500
    for (t, p), (_, e), (_, u) in list(zip(plot, ee, uav))[::50]:
        dev = (np.asarray(e["actual"]) - np.asarray(e["desired"])) * 1000.0
        np.testing.assert_allclose([p[f"ee_error_{k}_mm"] for k in "xyz"], dev, atol=2e-4)
        assert p["ee_error_mm"] == pytest.approx(e["error_mm"], abs=2e-4)
        dev = (np.asarray(u["true"]["position"]) - hover) * 1000.0
        np.testing.assert_allclose([p[f"uav_hover_error_{k}_mm"] for k in "xyz"], dev, atol=2e-4)
        assert p["uav_hover_error_mm"] == pytest.approx(np.linalg.norm(dev), abs=2e-4) and p["t"] == u["t"]


def _foxglove_parses(schema: dict[str, Any], where: str = "") -> None:
    """What Foxglove's and Lichtblick's JSON schema parser (@foxglove/mcap-support
    parseJsonSchema) accepts: objects with properties; each property a single type string (no
    type lists, no "null"), an enum as oneOf of number consts, arrays of scalars or objects (no
    arrays of arrays). Raises AssertionError where it would throw, so the channel would be dropped."""
    assert schema.get("type") == "object" and isinstance(schema.get("properties"), dict), where
    for name, f in schema["properties"].items():
        at = f"{where}.{name}"
        if isinstance(f.get("oneOf"), list):
            assert all(isinstance(a.get("const"), (int, float)) for a in f["oneOf"]), at
        elif f.get("type") == "object":
            _foxglove_parses(f, at)
        elif f.get("type") == "array":
            items = f.get("items", {})
            assert items.get("type") in ("boolean", "string", "number", "integer", "object"), at
            if items["type"] == "object":
                _foxglove_parses(items, at)
        else:
            assert f.get("type") in ("boolean", "string", "number", "integer"), at


def test_foxglove_reads_the_plot_and_the_foxglove_topics(recording) -> None:
    for topic in list(FOXGLOVE_TOPICS) + ["/plot"]:
        _foxglove_parses(recording["schemas"][topic][2], topic)
    with pytest.raises(AssertionError):   # what made Foxglove drop every amc.* channel: a type list
        _foxglove_parses(recording["schemas"]["/ee"][2])


# ------------------------------------------------------------------------------ the amc.* topics
def test_every_amc_message_validates_and_nan_is_null(recording) -> None:
    for topic, (name, schema, _) in {**TOPICS, PLOT_TOPIC[0]: PLOT_TOPIC[1:]}.items():
        sname, _, sch = recording["schemas"][topic]
        assert sname == name and sch == json.loads(encode_json(schema))
        assert set(sch["required"]) == ({"t"} if topic == "/plot" else set(sch["properties"])), topic
        v = jsonschema.Draft202012Validator(sch)
        for t, m in recording["topics"].get(topic, []):
            errors = list(v.iter_errors(m))
            assert not errors, f"{topic} at {t} ns: {errors[0].message[:200]}"
    assert encode_json(math.nan) == b"null"
    v = jsonschema.Draft202012Validator(recording["schemas"]["/uav/state"][2])
    m = dict(recording["topics"]["/uav/state"][-1][1])
    m["true"] = {**m["true"], "position": [math.nan, 0.0, 1.0]}
    m["hover_error_mm"] = math.nan
    assert v.is_valid(json.loads(encode_json(m)))           # a NaN, written as null, is valid
    del m["wind"]
    assert not v.is_valid(json.loads(encode_json(m)))       # a missing field is not
    m = dict(recording["topics"]["/uav/state"][-1][1], t="soon")
    assert not v.is_valid(m)                                # nor a string for a number
    # /plot leaves a NaN out (its numbers are plain numbers, for Foxglove): a row without a QP
    from amc.console.record.topics import TelemetryEncoder

    rows = np.array([[1.0, 0.5, -0.5, 0.5, 20.0, 1.0, 2.0, 3.0, math.nan, 80.0, 30.0, 400.0]])
    plot = json.loads(TelemetryEncoder._plot_rows([0.25], rows)[0])
    v = jsonschema.Draft202012Validator(PLOT_TOPIC[2])
    assert "qp_solve_us" not in plot and plot["tick_us"] == 400.0 and v.is_valid(plot)
    assert not v.is_valid({**plot, "qp_solve_us": None}) and not v.is_valid({"ee_error_mm": 1.0})


# ------------------------------------------------------------------------------ the layout
def test_the_layout_opens_a_3d_panel_and_plots_fields_a_recording_has(recording) -> None:
    layout = json.loads(LAYOUT.read_text())
    panels = layout["configById"]

    def leaves(node: Any) -> list[str]:
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])

    assert sorted(leaves(layout["layout"])) == sorted(panels)
    three = [cfg for pid, cfg in panels.items() if pid.startswith("3D!")]
    assert len(three) == 1
    frames = {tf["child_frame_id"] for tf in recording["topics"]["/tf"][0][1]["transforms"]}
    assert three[0]["followTf"] in frames
    assert set(three[0]["topics"]) <= set(recording["topics"]) and "/scene" in three[0]["topics"]
    plotted = 0
    for pid, cfg in panels.items():
        for p in cfg.get("paths", []) if pid.startswith("Plot!") else []:
            topic = next(t for t in sorted(recording["topics"], key=len, reverse=True) if p["value"].startswith(t + "."))
            value: Any = recording["topics"][topic][-1][1]
            for key in p["value"][len(topic) + 1:].split("."):
                value = value[key]
            assert isinstance(value, float), p["value"]
            plotted += 1
        if pid.startswith("RosOut!"):
            assert cfg["topicToRender"] in recording["topics"]
    assert plotted >= 2 and any("hover_error" in p["value"] for c in panels.values() for p in c.get("paths", []))
    for topic in {p["value"].split(".")[0] for c in panels.values() for p in c.get("paths", [])} | set(three[0]["topics"]):
        _foxglove_parses(recording["schemas"][topic][2], topic)   # Foxglove can read what the layout shows


def test_meshes_planes_and_ellipsoids_become_valid_primitives() -> None:
    """Geom kinds the shipped lab lacks: a mesh as a triangle list (its vertices and faces), an
    ellipsoid as a scaled sphere, a finite plane as a thin cube; each posed in its body's frame."""
    from amc.console.record.foxglove import FoxgloveScene

    model = mujoco.MjModel.from_xml_string("""
    <mujoco><asset><mesh name="tet" vertex="0 0 0  0.1 0 0  0 0.1 0  0 0 0.1"/></asset>
      <worldbody><geom type="plane" size="2 3 0.1"/>
        <body name="thing" pos="0 0 1"><freejoint/>
          <geom type="mesh" mesh="tet" pos="0.2 0 0" rgba="0 1 0 1"/>
          <geom type="ellipsoid" size="0.1 0.2 0.3" euler="0 0 90"/>
          <geom type="box" size="0.1 0.1 0.1" group="4"/>
        </body></worldbody></mujoco>""")
    fox = FoxgloveScene(model, [model.body(b).name for b in range(model.nbody)])
    scene = fox.scene(0.0, None)
    jsonschema.validate(scene, foxglove_schemas()["foxglove.SceneUpdate"])
    ents = {e["id"]: e for e in scene["entities"]}
    (tri,) = ents["body/thing"]["triangles"]
    assert len(tri["points"]) == model.mesh_vertnum[0] and len(tri["indices"]) == 3 * model.mesh_facenum[0]
    assert tri["color"] == {"r": 0.0, "g": 1.0, "b": 0.0, "a": 1.0}
    (ell,) = ents["body/thing"]["spheres"]
    assert ell["size"] == pytest.approx({"x": 0.2, "y": 0.4, "z": 0.6})
    assert ell["pose"]["orientation"]["z"] == pytest.approx(math.sqrt(0.5))   # x, y, z, w order
    assert ents["body/thing"]["cubes"] == []                                 # group 4: not drawn
    (plane,) = ents["body/world"]["cubes"]
    assert plane["size"] == pytest.approx({"x": 4.0, "y": 6.0, "z": 0.002})
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    tf = fox.transforms(0.0, data.xpos, data.xquat, np.zeros(3), np.zeros((0, 3)), None, np.zeros((0, 3)))
    jsonschema.validate(tf, foxglove_schemas()["foxglove.FrameTransforms"])
    assert [t["child_frame_id"] for t in tf["transforms"]] == ["thing", "ee_desired"]
