"""Placing the peg-in-hole objects (sim/peg_scene.py): the pen's grasp point and the rim where they
are asked for, the pen resting on the moved bracket, the posts on the floor, a reset keeping them,
and errors that name the field and leave the world as it was."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from amc.assets import asset_path
from amc.sim.config import LabConfig, SimConfigError
from amc.sim.lab import Lab
from amc.sim.peg_scene import CLEARANCE, PegObjects, has_task_objects, place_task_objects
from amc.sim.task import TaskGeometry

PEG_XML = asset_path("lab_peg.xml")
TIP = 0.122
"""Pen below the grasp point in the shipped missions [m]."""


def _clamped() -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The peg lab with the UAV fixed at its hover point (no free joint): physics without a pilot."""
    spec = mujoco.MjSpec.from_file(str(PEG_XML))
    for j in list(spec.body("uav").joints):
        spec.delete(j)
    m = spec.compile()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    return m, d


def _where(m: mujoco.MjModel, d: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
    """(grasp point, rim centre) as the scene has them now [m]."""
    return d.site("pen_tip").xpos + (0.0, 0.0, TIP), d.site("hole_rim").xpos.copy()


def _state(m: mujoco.MjModel, d: mujoco.MjData) -> tuple[np.ndarray, ...]:
    return (m.body_pos.copy(), m.geom_size.copy(), m.geom_pos.copy(), m.qpos0.copy(), d.qpos.copy(),
            d.xpos.copy())


# moved from where the MJCF puts them: the pen 1 cm further out, 2 cm aside and 4 cm lower; the
# cylinder 1 cm in, 3 cm further aside and 2 cm higher
PICK_SHIFT = np.array([0.01, 0.02, -0.04])
HOLE_SHIFT = np.array([-0.01, -0.03, 0.02])


def test_placement_puts_the_grasp_point_at_pick_and_the_rim_at_hole() -> None:
    m, d = _clamped()
    pick0, hole0 = _where(m, d)
    pick, hole = pick0 + PICK_SHIFT, hole0 + HOLE_SHIFT
    obj = place_task_objects(m, d, tuple(pick), tuple(hole), TIP)
    tip = d.site("pen_tip").xpos
    np.testing.assert_allclose(tip + (0.0, 0.0, TIP), pick, atol=1e-6)
    np.testing.assert_allclose(d.site("hole_rim").xpos, hole, atol=1e-6)
    np.testing.assert_allclose(d.site("bracket_top").xpos, tip, atol=1e-6)     # standing on the bracket
    np.testing.assert_allclose(d.xmat[obj.pen].reshape(3, 3)[:, 2], (0, 0, 1), atol=1e-12)   # upright
    # the posts still reach the floor, and their tops still meet their plates
    for post, plate in (("bracket_post", "bracket_plate"), ("hole_post", "hole_floor")):
        g, p = m.geom(post).id, m.geom(plate).id
        assert d.geom_xpos[g, 2] - m.geom_size[g, 2] == pytest.approx(obj.floor_z, abs=1e-9)
        assert d.geom_xpos[g, 2] + m.geom_size[g, 2] == pytest.approx(d.geom_xpos[p, 2] - m.geom_size[p, 2], abs=1e-9)
        assert m.geom_rbound[g] == pytest.approx(float(np.linalg.norm(m.geom_size[g])))


def test_placing_them_where_the_scene_has_them_changes_nothing() -> None:
    m, d = _clamped()
    before = _state(m, d)
    place_task_objects(m, d, *(tuple(v) for v in _where(m, d)), TIP)
    for a, b in zip(before, _state(m, d)):
        assert np.array_equal(a, b)            # bit for bit: shipped runs stay reproducible


def test_the_pen_rests_on_the_moved_bracket_for_a_second() -> None:
    m, d = _clamped()
    pick0, hole0 = _where(m, d)
    place_task_objects(m, d, tuple(pick0 + PICK_SHIFT), tuple(hole0 + HOLE_SHIFT), TIP)
    pen = m.body("pen").id
    tip0 = d.site("pen_tip").xpos.copy()
    for _ in range(int(round(1.0 / m.opt.timestep))):
        mujoco.mj_step(m, d)
    mujoco.mj_forward(m, d)
    assert np.linalg.norm(d.site("pen_tip").xpos - tip0) < 2e-4     # settles by a contact's softness, no more
    tilt = math.degrees(math.acos(min(1.0, float(d.xmat[pen].reshape(3, 3)[2, 2]))))
    assert tilt < 0.1
    v = d.qvel[m.jnt_dofadr[m.joint("pen_free").id]:][:6]
    # at rest: the elliptic friction cone of lab_peg.xml leaves a rocking jitter of ~1 mrad/s
    assert np.linalg.norm(v[:3]) < 1e-3 and np.linalg.norm(v[3:]) < 5e-3
    plate = m.geom("bracket_plate").id
    assert any({int(c.geom1), int(c.geom2)} == {m.geom("pen").id, plate} for c in d.contact[: d.ncon])


def test_a_reset_keeps_the_placed_objects() -> None:
    lab = Lab(LabConfig(), PEG_XML)
    m, d = lab.model, lab.data
    pick0, hole0 = _where(m, d)
    place_task_objects(m, d, tuple(pick0 + PICK_SHIFT), tuple(hole0 + HOLE_SHIFT), TIP)
    for _ in range(100):
        lab.step(np.zeros(4))
    lab.reset()
    pick, hole = _where(m, d)
    np.testing.assert_allclose(pick, pick0 + PICK_SHIFT, atol=1e-9)
    np.testing.assert_allclose(hole, hole0 + HOLE_SHIFT, atol=1e-9)
    mujoco.mj_resetData(m, d)                    # MuJoCo's own reset too (model.qpos0 carries the pen)
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(_where(m, d)[0], pick0 + PICK_SHIFT, atol=1e-9)


def test_the_referee_built_after_the_placement_sees_the_moved_objects() -> None:
    m, d = _clamped()
    pick0, hole0 = _where(m, d)
    hole = hole0 + HOLE_SHIFT
    place_task_objects(m, d, tuple(pick0 + PICK_SHIFT), tuple(hole), TIP)
    geo = TaskGeometry.of(m)
    np.testing.assert_allclose(geo.rim, hole, atol=1e-9)
    assert geo.bracket_top == pytest.approx(float(pick0[2] + PICK_SHIFT[2] - TIP), abs=1e-9)


@pytest.mark.parametrize("change, field, words", [
    (lambda p, h, t: ((p[0], p[1], t + 0.01), h, t), "reference.pick", "above the floor"),   # plate 1 cm up
    (lambda p, h, t: (p, h - (0, 0, h[2] - 0.05), t), "reference.hole", "above the floor"),
    (lambda p, h, t: (p, (p[0] + 0.02, p[1] - 0.03, h[2]), t), "reference.hole", "overlap the pen's bracket"),
    (lambda p, h, t: (p, h, 0.2), "reference.tip_below_grasp", "[0, 0.14]"),
    (lambda p, h, t: (p, h, 0.0), "reference.tip_below_grasp", "on the pen"),
    (lambda p, h, t: (p, (h[0], math.nan, h[2]), t), "reference.hole[1]", "finite"),
    (lambda p, h, t: (p, (h[0], h[1]), t), "reference.hole", "3 numbers"),
])
def test_bad_positions_are_refused_naming_the_field(change, field, words) -> None:
    m, d = _clamped()
    pick0, hole0 = _where(m, d)
    before = _state(m, d)
    pick, hole, tip = change(pick0, hole0, TIP)
    with pytest.raises(SimConfigError) as err:
        place_task_objects(m, d, tuple(pick), tuple(hole), tip)
    assert err.value.field == field and str(err.value).startswith(f"{field} = ")
    assert words in str(err.value), str(err.value)
    for a, b in zip(before, _state(m, d)):
        assert np.array_equal(a, b)            # nothing moved


def test_objects_on_the_vehicle_are_refused_and_nothing_moves() -> None:
    lab = Lab(LabConfig(), PEG_XML)             # the vehicle at its start pose
    m, d = lab.model, lab.data
    pick0, hole0 = _where(m, d)
    before = _state(m, d)
    pad = d.geom("finger_left_pad").xpos.copy()
    with pytest.raises(SimConfigError, match=r"reference\.pick = .*the pen would be inside the vehicle's finger_left"):
        place_task_objects(m, d, tuple(pad), tuple(hole0), TIP)
    for a, b in zip(before, _state(m, d)):
        assert np.array_equal(a, b)
    # the grasp point 10 cm below the pad: the pen's top 8 cm below it, clear
    obj = PegObjects.of(m)
    assert len(obj.robot_geoms) > 20 and obj.pen not in m.geom_bodyid[obj.robot_geoms]
    low = pad - (0.0, 0.0, 0.10)
    place_task_objects(m, d, tuple(low), tuple(hole0), TIP)
    np.testing.assert_allclose(_where(m, d)[0], low, atol=1e-9)
    # the pen's top 3 mm below the pad's lowest point: within CLEARANCE, refused
    bottom = float(d.geom_xpos[m.geom("finger_left_pad").id, 2]) - _half_height(m, d, "finger_left_pad")
    near = (pad[0], pad[1], bottom - 0.003 - (obj.pen_length - TIP))
    assert 0.003 < CLEARANCE
    with pytest.raises(SimConfigError, match=r"the pen would be \d\.\d mm from the vehicle's finger_left_pad"):
        place_task_objects(m, d, near, tuple(hole0), TIP)


def _half_height(m: mujoco.MjModel, d: mujoco.MjData, geom: str) -> float:
    """Vertical half-extent of a box geom as it stands [m]."""
    g = m.geom(geom).id
    return float(np.abs(d.geom_xmat[g].reshape(3, 3)[2]) @ m.geom_size[g])


def test_a_scene_without_the_objects() -> None:
    m = mujoco.MjModel.from_xml_path(str(asset_path("lab.xml")))
    assert not has_task_objects(m) and PegObjects.of(m) is None
    with pytest.raises(ValueError, match="no peg-in-hole task objects"):
        place_task_objects(m, mujoco.MjData(m), (0.3, 0.06, 0.6), (0.3, -0.06, 0.5), TIP)
