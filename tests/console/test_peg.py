"""The peg-in-hole mission end to end: mission files, the scene field, the runner's observe hook,
the task metrics, the trials summary and `amc run --trials`."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from amc.console.mission.schema import MissionError, load_mission, resolve_mission
from amc.console.studies.trials import format_table, run_trial, summarise, wilson95
from amc.control.reference.sequencer import PegInHoleRef


@pytest.fixture(scope="module")
def peg():
    return load_mission(resolve_mission("peg-in-hole"))


def test_shipped_peg_missions_load_and_match_the_scene(peg) -> None:
    import mujoco

    from amc.assets import asset_path

    wind = load_mission(resolve_mission("peg-in-hole-wind"))
    for m in (peg, wind):
        assert m.scene == "lab_peg.xml"
        assert isinstance(m.reference, PegInHoleRef)
        assert m.controller.params["tool_pitch"] == pytest.approx(0.0)      # the tool horizontal
    assert len(wind.wind.fans) == 2 and all(f.speed == 6.0 for f in wind.wind.fans)
    # the mission's pick and hole are where the scene puts the pen and the cylinder
    model = mujoco.MjModel.from_xml_path(str(asset_path(peg.scene)))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    ref = peg.reference
    tip = data.site("pen_tip").xpos
    assert np.allclose(np.asarray(ref.pick) - [0, 0, ref.tip_below_grasp], tip, atol=1e-9)
    assert np.allclose(ref.hole, data.body("hole").xpos, atol=1e-9)


def test_scene_field_defaults_and_is_validated(tmp_path) -> None:
    m = load_mission(resolve_mission("setpoint"))
    assert m.scene == "lab.xml"
    with pytest.raises(MissionError, match="scene"):
        load_mission(resolve_mission("setpoint"), ['scene="nope.xml"'])
    with pytest.raises(MissionError, match="scene"):
        load_mission(resolve_mission("setpoint"), ['scene="../lab.xml"'])


def test_initial_pose_holds_the_tool_horizontal_with_the_grasp_point_at_the_start(peg) -> None:
    from amc.console.mission.schema import initial_joints
    from amc.control.arm.kinematics import ARM
    from amc.control.frames import world_to_arm_base

    q = initial_joints(peg)
    assert float(q[1] + q[2] + q[3]) == pytest.approx(0.0, abs=1e-6)
    grasp = ARM.with_tool(peg.reference.grasp_point).position(q)
    assert np.allclose(grasp, world_to_arm_base(np.asarray(peg.reference.start), np.asarray(peg.hover), np.eye(3)),
                       atol=1e-6)


def test_wilson_interval() -> None:
    lo, hi = wilson95(19, 20)
    assert lo == pytest.approx(0.7639, abs=1e-3) and hi == pytest.approx(0.9911, abs=1e-3)
    assert wilson95(0, 0) == (0.0, 1.0)


def test_summary_counts_failures(peg) -> None:
    def r(seed, ok, fail):
        return {"seed": seed, "controller": "mpc", "predictor": "esn-rls", "wall_time_s": 1.0,
                "task": {"success": ok, "failure": fail, "phase_reached": "done", "insert_lateral_error_mm": 2.0,
                         "grasp_offset_mm": 1.0, "duration_s": 20.0}}

    s = summarise([r(0, True, None), r(1, False, "pen on the rim"), r(2, False, "pen on the rim")], 3.0, peg, 2)
    assert s["trials"] == 3 and s["successes"] == 1
    assert s["failures"] == {"pen on the rim": 2}
    assert "1/3 successes" in format_table(s)
    # no trial reached the insert (Baseline I in the wind): the medians are absent, not "nan mm"
    missed = [r(k, False, "grasp missed") for k in range(2)]
    for m in missed:
        m["task"]["insert_lateral_error_mm"] = None
    none = summarise(missed, 2.0, peg, 2)
    assert math.isnan(none["insert_lateral_error_mm"]["median"])
    line = format_table(none).splitlines()[-1]
    assert "median insert error -," in line and "nan" not in line


def test_a_trial_succeeds_reports_the_task_and_the_arm_never_passes_through_the_objects(peg, tmp_path) -> None:
    """The shipped mission flown with its own seed (0) by the proposed scheme: the pen ends in the bore."""
    m = run_trial(peg, tmp_path / "t")
    task = m["task"]
    assert task["success"], (task["failure"], task["detail"], task["phases"])
    assert task["grasp_offset_mm"] < 5.0 and task["insert_lateral_error_mm"] < 8.0
    saved = json.loads((tmp_path / "t" / "metrics.json").read_text())
    assert saved["task"]["phase_reached"] == task["phase_reached"]
    assert set(["success", "failure", "phase_reached", "grasp_offset_mm", "insert_lateral_error_mm",
                "duration_s"]) <= set(task)
    assert task["max_penetration_mm"] < 1.0
    # the referee's view of the sequencer's tip estimate when the align started
    assert 0.0 <= task["tip_estimate_error_mm"] < 4.5


def test_the_shipped_peg_missions_hover_with_the_tasks_in_the_middle_of_the_safe_region_along_x(peg) -> None:
    """The UAV's x swings reach about 9 cm in the wind: the objects are placed so that the end-effector
    works with at least 9 cm of the safe region (less the safe distance d0) on either side along x."""
    from amc.console.mission.workspace import compute_workspace
    from amc.control.frames import world_to_arm_base
    from amc.control.mpc.controller import MPCConfig

    region = compute_workspace().region
    d0 = MPCConfig().d0
    for name in ("peg-in-hole", "peg-in-hole-wind"):
        m = load_mission(resolve_mission(name))
        seq = m.reference.build()
        for phase in ("descend", "align"):
            ee = seq._targets[phase] + np.array([0.018, 0.0, 0.0])   # the end-effector point, tool horizontal
            for dx in (-0.09, 0.09):
                p = world_to_arm_base(ee, np.asarray(m.hover) + [dx, 0.0, 0.0], np.eye(3))
                assert region.distances(p).min() > d0, (name, phase, dx)


@pytest.mark.slow
def test_amc_run_trials_writes_each_trial_and_the_summary(tmp_path, capsys) -> None:
    from amc.console.cli import main

    out = tmp_path / "trials"
    rc = main(["run", "peg-in-hole", "--trials", "2", "--seed", "3", "--quiet", "--out", str(out)])
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["trials"] == 2 and summary["seeds"] == [3, 4]
    assert 0.0 <= summary["wilson95"][0] <= summary["wilson95"][1] <= 1.0
    assert sum(summary["failures"].values()) == 2 - summary["successes"]
    for s in (3, 4):
        m = json.loads((out / f"seed{s}" / "metrics.json").read_text())
        assert m["seed"] == s and "task" in m
    assert "successes" in capsys.readouterr().out


def test_trials_rejects_a_mission_without_the_task(capsys) -> None:
    from amc.console.cli import main

    assert main(["run", "setpoint", "--trials", "2", "--quiet"]) == 2
    assert "no peg-in-hole task" in capsys.readouterr().err


def test_an_unreachable_hole_is_refused_naming_the_field() -> None:
    with pytest.raises(MissionError, match=r"reference\.hole.*unreachable"):
        load_mission(resolve_mission("peg-in-hole"), ["reference.hole=[0.9, -0.06, 0.638]"])
    with pytest.raises(MissionError, match=r"reference\.pick.*unreachable"):
        load_mission(resolve_mission("peg-in-hole"), ["reference.pick=[0.9, 0.06, 0.77]"])
