"""Moving the peg-in-hole objects from the console and from the mission (issue #5): a SetTarget
for the pick or the hole moves the mission's point and the physical object together, before the
approach only; a refused one moves neither; `--set reference.hole=[...]` places the objects for a
headless run; the web scene draws them where they now are."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from amc.console.live.commands import Reset, SetTarget, Start
from amc.console.live.session import Session
from amc.console.live.targets import targets
from amc.console.mission.schema import MissionError, load_mission, resolve_mission
from amc.console.run.runner import Runner

PICK, HOLE = 0, 1


def _mission(*overrides: str):
    return load_mission(resolve_mission("peg-in-hole"), list(overrides))


@pytest.fixture(scope="module")
def workspace():
    from amc.console.mission.workspace import compute_workspace

    return compute_workspace()


@pytest.fixture
def session(workspace) -> Session:
    return Session(_mission(), safe_region=workspace.region, paced=False)


def _world(s: Session) -> tuple[np.ndarray, np.ndarray]:
    """(grasp point, rim centre) as the simulated world has them [m]."""
    d = s.runner.lab.data
    tip = s.mission.reference.tip_below_grasp
    return d.site("pen_tip").xpos + (0.0, 0.0, tip), d.site("hole_rim").xpos.copy()


def _frozen(s: Session) -> tuple:
    m, d = s.runner.lab.model, s.runner.lab.data
    return s.mission, m.body_pos.copy(), m.geom_size.copy(), d.qpos.copy()


def _unchanged(s: Session, before: tuple) -> None:
    mission, body_pos, geom_size, qpos = before
    assert s.mission == mission and s.runner.mission == mission
    m, d = s.runner.lab.model, s.runner.lab.data
    assert np.array_equal(m.body_pos, body_pos) and np.array_equal(m.geom_size, geom_size)
    assert np.array_equal(d.qpos, qpos)


def _errors(s: Session) -> list[str]:
    return [n.text for n in s.notices if n.level == "error"]


def test_targets_are_the_pick_and_the_hole(session) -> None:
    ref = session.mission.reference
    assert targets(session.mission) == [tuple(ref.pick), tuple(ref.hole)]
    pick, hole = _world(session)
    np.testing.assert_allclose(pick, ref.pick, atol=1e-9)        # the shipped scene matches its missions
    np.testing.assert_allclose(hole, ref.hole, atol=1e-9)


def test_moving_the_hole_moves_the_mission_the_sequencer_and_the_cylinder(session) -> None:
    s = session
    layout = s.snapshot.layout
    new = tuple(float(v) for v in np.round(np.asarray(s.mission.reference.hole) + (-0.005, -0.015, -0.005), 6))
    s.submit(SetTarget(HOLE, new))
    s.advance(0)
    assert _errors(s) == []
    assert tuple(s.mission.reference.hole) == new and s.runner.mission is s.mission
    np.testing.assert_allclose(_world(s)[1], new, atol=1e-6)
    seq = s.runner.trajectory
    np.testing.assert_allclose(seq.hole, new)                                   # the sequencer flies there
    assert s.runner._observe == seq.observe                                     # and is the one fed
    hole_body = s.runner.lab.model.body("hole").id
    assert s.snapshot.layout > layout                                           # the scene redraws the stands
    np.testing.assert_allclose(s.snapshot.xpos[hole_body], new, atol=1e-6)
    # the pick too: the bracket and the pen move, the pen stays upright on it
    pick = tuple(float(v) for v in np.round(np.asarray(s.mission.reference.pick) + (0.005, 0.01, 0.005), 6))
    s.submit(SetTarget(PICK, pick))
    s.advance(0)
    assert _errors(s) == []
    np.testing.assert_allclose(_world(s)[0], pick, atol=1e-6)
    np.testing.assert_allclose(s.runner.trajectory.pick, pick)
    # a Reset starts from t = 0 with the objects where they were put
    s.submit(Reset())
    s.advance(0)
    got_pick, got_hole = _world(s)
    np.testing.assert_allclose(got_pick, pick, atol=1e-6)
    np.testing.assert_allclose(got_hole, new, atol=1e-6)


@pytest.mark.parametrize("shift, words", [
    ((0.3, 0.0, 0.0), "outside the arm's safe workspace"),       # out of reach
    ("onto the pick", "overlap the pen's bracket"),              # the two stands in one place
])
def test_a_refused_move_reports_why_and_moves_nothing(session, shift, words) -> None:
    s = session
    ref = s.mission.reference
    p = tuple(np.asarray(ref.pick) + (0.0, -0.02, -0.1)) if shift == "onto the pick" else \
        tuple(np.asarray(ref.hole) + shift)
    before = _frozen(s)
    s.submit(SetTarget(HOLE, p))
    s.advance(0)
    (text,) = _errors(s)
    assert text.startswith("hole at [") and words in text, text        # the operator's words, not a field name
    assert "the hole stays at [" in text, text                                  # and where the hole is now
    _unchanged(s, before)


def test_a_refused_spot_during_a_drag_is_silent_and_its_end_reports_it(session) -> None:
    s = session
    before = _frozen(s)
    far = tuple(np.asarray(s.mission.reference.hole) + (0.3, 0.0, 0.0))
    s.submit(SetTarget(HOLE, far, dragging=True))
    s.advance(0)
    assert _errors(s) == []
    _unchanged(s, before)
    s.submit(SetTarget(HOLE, far))
    s.advance(0)
    assert len(_errors(s)) == 1


def test_moves_are_taken_while_settling_and_refused_after_the_approach_started(session) -> None:
    s = session
    s.submit(Start())
    s.advance(500)                                  # 1 s: the vehicle settles at the start point
    assert s.runner.trajectory.phase == "settle" and "task: settle" in s.status.phase
    hole = tuple(float(v) for v in np.round(np.asarray(s.mission.reference.hole) + (0.0, -0.01, 0.0), 6))
    s.submit(SetTarget(HOLE, hole))
    s.advance(0)
    assert _errors(s) == [] and tuple(s.mission.reference.hole) == hole
    np.testing.assert_allclose(_world(s)[1], hole, atol=1e-6)
    while s.runner.trajectory.phase == "settle" and s.runner.lab.t < 12.0:
        s.advance(100)
    assert s.runner.trajectory.phase == "approach"
    before = _frozen(s)
    s.submit(SetTarget(HOLE, tuple(np.asarray(hole) + (0.0, -0.01, 0.0))))
    s.advance(0)
    (text,) = _errors(s)
    assert "only before the approach starts (now: approach)" in text and "Reset" in text
    _unchanged(s, before)


def test_a_set_override_places_the_objects_for_a_headless_run(workspace) -> None:
    shipped = _mission().reference
    hole = np.round(np.asarray(shipped.hole) + (0.0, -0.01, -0.003), 6)
    pick = np.round(np.asarray(shipped.pick) + (0.0, 0.005, 0.0), 6)
    m = _mission(f"reference.hole={hole.tolist()}", f"reference.pick={pick.tolist()}", "duration=2.0",
                 "metrics.start=1.0")
    r = Runner(m, safe_region=workspace.region)
    d = r.lab.data
    np.testing.assert_allclose(d.site("hole_rim").xpos, hole, atol=1e-6)
    np.testing.assert_allclose(d.site("pen_tip").xpos + (0.0, 0.0, shipped.tip_below_grasp), pick, atol=1e-6)
    result = r.run()
    assert result.ok and r.trajectory.phase == "settle" and r.trajectory.failure is None
    # the pen still stands on its bracket, where the mission put it
    np.testing.assert_allclose(d.site("pen_tip").xpos + (0.0, 0.0, shipped.tip_below_grasp), pick, atol=5e-4)
    np.testing.assert_allclose(d.site("hole_rim").xpos, hole, atol=1e-9)


def test_a_set_override_that_overlaps_is_an_invalid_mission(workspace, tmp_path, capsys) -> None:
    from amc.console.cli import main

    shipped = _mission().reference
    hole = np.round(np.asarray(shipped.pick) + (0.0, -0.03, -0.1), 6).tolist()
    m = _mission(f"reference.hole={hole}")       # reachable: the mission file's own checks pass
    with pytest.raises(MissionError, match=r"reference\.hole = .*overlap the pen's bracket"):
        Runner(m, safe_region=workspace.region)
    rc = main(["run", "peg-in-hole", "--set", f"reference.hole={hole}", "--duration", "0.2", "--quiet",
               "--out", str(tmp_path / "run")])
    assert rc != 0 and "reference.hole" in capsys.readouterr().err


# ------------------------------------------------------------------------------ the web scene
@pytest.fixture
def server():
    from amc.console.web.server import make_server

    srv = make_server("127.0.0.1", 0)
    yield srv
    srv.stop()


def _drag(gizmo, phase: str, p) -> None:
    """Run a transform gizmo's callbacks as viser does for a client's drag."""
    ev = SimpleNamespace(client=None, client_id=None, phase=phase, target=SimpleNamespace(position=np.array(p)))
    for cb in list(gizmo._impl_aux.update_cb):
        cb(ev)


def _group_of(app, body: int):
    return next(g for g in app.bodies.groups if body in g.bodies)


def test_dragging_the_hole_in_the_console_moves_the_drawn_cylinder(server, workspace) -> None:
    from amc.console.web.app import ConsoleApp

    s = Session(_mission(), safe_region=workspace.region, paced=False)
    app = ConsoleApp(server, s, workspace)
    names = [f.label for _, f in app.target_handles]
    assert names == ["pick (pen grasp point) x, y, z [m]", "hole (rim centre) x, y, z [m]"]
    gizmo, field = app.target_handles[HOLE]
    model = s.runner.lab.model
    hole_body, bracket_body = model.body("hole").id, model.body("bracket").id
    start = np.asarray(s.mission.reference.hole)
    new = tuple(float(v) for v in np.round(start + (0.0, -0.02, -0.005), 6))
    _drag(gizmo, "start", tuple(start))
    _drag(gizmo, "update", tuple(start + (0.0, -0.01, 0.0)))
    _drag(gizmo, "end", new)
    s.advance(0)
    app.tick_ui()
    assert tuple(s.mission.reference.hole) == new
    grp = _group_of(app, hole_body)
    i = grp.bodies.index(hole_body)
    for h in grp.handles:
        np.testing.assert_allclose(h.batched_positions[i], new, atol=1e-5)
    np.testing.assert_allclose(field.value, new, atol=1e-6)
    # the stand's post was drawn anew, down to the floor: its mesh spans rim to floor
    mesh = grp.geometry.opaque
    assert mesh.bounds[0, 2] + new[2] == pytest.approx(0.0, abs=1e-6)
    # the bracket did not move
    bgrp = _group_of(app, bracket_body)
    np.testing.assert_allclose(bgrp.handles[0].batched_positions[bgrp.bodies.index(bracket_body)],
                               model.body_pos[bracket_body], atol=1e-6)
    # a drag out of reach: the cylinder stays, the gizmo snaps back to it, the operator is told
    _drag(gizmo, "start", new)
    _drag(gizmo, "end", tuple(np.asarray(new) + (0.3, 0.0, 0.0)))
    s.advance(0)
    app.tick_ui()
    assert tuple(s.mission.reference.hole) == new
    assert app.messages[-1][0] == "error" and "the hole stays at" in app.messages[-1][2]
    np.testing.assert_allclose(gizmo.position, new, atol=1e-6)
    # typed out of reach and applied: refused, and the field shows where the cylinder is again
    field.value = tuple(np.asarray(new) + (0.3, 0.0, 0.0))
    for cb in list(app.handles["targets_apply"]._impl.update_cb):
        cb(SimpleNamespace(client=None, client_id=None, target=app.handles["targets_apply"]))
    s.advance(0)
    app.tick_ui()
    app.tick_ui()
    assert tuple(s.mission.reference.hole) == new and "safe workspace" in app.messages[-1][2]
    np.testing.assert_allclose(field.value, new, atol=1e-6)


def test_loading_a_mission_on_another_scene_redraws_the_world(server, workspace) -> None:
    from amc.console.live.commands import LoadMission
    from amc.console.web.app import ConsoleApp

    s = Session(load_mission(resolve_mission("setpoint")), safe_region=workspace.region, paced=False)
    app = ConsoleApp(server, s, workspace)
    assert not any("/pen" in n for n in app.bodies.node_names)
    s.submit(LoadMission(_mission()))
    s.advance(0)
    app.tick_ui()
    assert any("/pen" in n for n in app.bodies.node_names) and any("/hole" in n for n in app.bodies.node_names)
    s.submit(LoadMission(load_mission(resolve_mission("setpoint"))))
    s.advance(0)
    frames = app.frames
    app.tick_ui()                                 # the world drawn again: no body index left over
    assert app.frames == frames + 1
    assert not any("/pen" in n for n in app.bodies.node_names)
