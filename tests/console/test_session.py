"""The live session behind the web console: commands, pacing, snapshots, and that flying from the
console gives the same metrics as `amc run`."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest

from amc.console.live.commands import (
    CommandError,
    LoadMission,
    Pause,
    Reset,
    SetFan,
    SetGainScale,
    SetRotorNoise,
    SetSensorNoise,
    SetSpeed,
    SetTarget,
    Start,
    Step,
    SwitchController,
    SwitchPredictor,
    UpdateMPC,
)
from amc.console.live.session import Session
from amc.console.live.targets import target_is_safe, targets
from amc.console.live.views import comparable_metrics
from amc.console.mission.schema import load_mission, mission_to_toml, parse_mission, resolve_mission
from amc.console.run.runner import Runner


def _mission(name: str = "setpoint", *overrides: str):
    return load_mission(resolve_mission(name), list(overrides))


@pytest.fixture(scope="module")
def region():
    from amc.console.mission.workspace import compute_workspace

    return compute_workspace().region


def _session(region, name: str = "setpoint", *overrides: str, **kw) -> Session:
    return Session(_mission(name, *overrides), safe_region=region, paced=False, **kw)


def test_metrics_equal_amc_run(region) -> None:
    m = _mission("setpoint", "duration=1.5", "metrics.start=0.5", 'controller.name="mpc"')
    s = Session(m, safe_region=region, paced=False)
    s.submit(Start())
    assert s.advance(10**6) == int(round(1.5 / s.runner.dt))
    assert s.status.state == "finished"
    headless = Runner(m, safe_region=region).run().metrics
    assert json.dumps(comparable_metrics(s.metrics()), sort_keys=True) == \
        json.dumps(comparable_metrics(headless), sort_keys=True)


def test_command_constructors_validate() -> None:
    with pytest.raises(CommandError, match="speed = nan: must be a finite number"):
        SetSpeed(float("nan"))
    with pytest.raises(CommandError, match=r"speed = 100.0: must be in \[0.05, 4\]"):
        SetSpeed(100.0)
    with pytest.raises(CommandError, match=r"target position\[1\]"):
        SetTarget(0, (0.3, float("inf"), 0.7))
    with pytest.raises(CommandError, match="ticks"):
        Step(0)
    with pytest.raises(CommandError, match="fans"):
        SetFan(0, True, -1.0)
    with pytest.raises(CommandError, match="translational gain scale"):
        SetGainScale(5.0, 1.0)


def test_bad_commands_are_reported_and_the_run_goes_on(region) -> None:
    s = _session(region)
    s.submit(Start())
    s.advance(10)
    for cmd in (UpdateMPC((("track_weight", -1.0),)), UpdateMPC((("no_such_field", 1.0),)),
                SwitchController("nope"), SwitchPredictor("nope"), SetFan(3, True, 1.0), SetTarget(7, (0.3, 0, 0.7)),
                UpdateMPC((("horizon", 3.5),))):
        s.submit(cmd)
    assert s.advance(10) == 10
    texts = [n.text for n in s.notices if n.level == "error"]
    assert any("mpc.track_weight = -1.0" in t for t in texts)
    assert any("mpc.no_such_field" in t for t in texts)
    assert any("controller = 'nope'" in t for t in texts)
    assert any("predictor = 'nope'" in t for t in texts)
    assert any("fan = 3" in t for t in texts)
    assert any("target index = 7" in t for t in texts)
    assert any("mpc.horizon = 3.5" in t for t in texts)
    assert s.status.state == "running" and s.runner.telemetry.k == 20


def test_mpc_changes_as_a_dict_are_described_and_garbage_is_refused_by_name() -> None:
    """UpdateMPC takes (name, value) pairs; a dict of them is the same changes (described in the log
    as pairs are); anything else is refused when the command is made, naming the field."""
    from amc.console.live.commands import describe_command

    as_dict = UpdateMPC({"track_weight": 2e8, "horizon": 12})
    assert as_dict.changes == (("track_weight", 2e8), ("horizon", 12))
    assert describe_command(as_dict) == describe_command(UpdateMPC((("track_weight", 2e8), ("horizon", 12))))
    assert "track_weight" in describe_command(as_dict) and "horizon" in describe_command(as_dict)
    for bad in ("track_weight", ((1, 2.0),), (("track_weight",),), 5):
        with pytest.raises(CommandError, match=r"MPC settings = .*: must be \(field name, value\) pairs"):
            UpdateMPC(bad)


def test_target_inside_is_taken_outside_is_clamped(region) -> None:
    s = _session(region)
    s.submit(SetTarget(0, (0.36, 0.03, 0.74)))
    s.advance(1)
    assert targets(s.mission) == [(0.36, 0.03, 0.74)]
    np.testing.assert_allclose(s.runner.trajectory.sample(np.zeros(1))[0][0], [0.36, 0.03, 0.74])
    s.submit(SetTarget(0, (1.5, 0.0, 0.7), client=3))
    s.advance(1)
    (p,) = targets(s.mission)
    assert target_is_safe(s.mission, region)
    assert 0.36 < p[0] < 1.5            # moved towards the request, stopped at the border
    n = s.notices[-1]
    assert n.level == "warning" and n.client == 3 and "outside the arm's safe workspace" in n.text
    # the saved mission carries the edited target and reloads
    again = parse_mission(mission_to_toml(s.mission))
    assert targets(again) == targets(s.mission)


def test_ellipse_centre_keeps_the_whole_ellipse_inside(region) -> None:
    s = _session(region, "ellipse")
    s.submit(SetTarget(0, (0.33, 0.0, 0.3)))
    s.advance(1)
    assert target_is_safe(s.mission, region)
    assert s.notices[-1].level == "warning"


def test_drag_updates_are_coalesced(region) -> None:
    s = _session(region)
    for x in np.linspace(0.34, 0.36, 50):
        s.submit(SetTarget(0, (float(x), 0.03, 0.74)))
    s.advance(1)
    assert targets(s.mission) == [(0.36, 0.03, 0.74)]
    assert not [n for n in s.notices if n.level != "info"]


def test_switch_controller_in_flight_without_a_jump(region) -> None:
    s = _session(region, "setpoint", 'controller.name="hold"', 'predictor.name="none"')
    s.submit(Start())
    s.advance(500)                                # 1 s on the joint hold: the servos have settled
    before = s.runner.last_command.q.copy()
    s.submit(SwitchController("mpc"))
    s.advance(1)
    assert s.runner.controller_name == "mpc" and type(s.runner.controller).__name__ == "MPCController"
    assert np.max(np.abs(s.runner.last_command.q - before)) < 0.02
    s.submit(SwitchPredictor("none"))
    assert s.advance(50) == 50
    assert s.mission.controller.name == "mpc"
    m = s.metrics()
    assert m["controller"] == "mpc" and m["qp"]["solves"] == 51


def test_mpc_config_reaches_the_controller_at_the_next_tick(region) -> None:
    s = _session(region, "setpoint", 'controller.name="mpc"')
    s.submit(Start())
    s.advance(5)
    s.submit(UpdateMPC((("track_weight", 2.5e6), ("horizon", 10))))
    s.advance(1)
    cfg = s.runner.controller.cfg
    assert cfg.track_weight == 2.5e6 and cfg.horizon == 10
    assert s.mission.controller.params == {"track_weight": 2.5e6, "horizon": 10, "lead_steps": 5}   # + the mission's
    assert s.settings.mpc.track_weight == 2.5e6
    # a reset keeps the edited weights (they are part of the mission now)
    s.submit(Reset())
    s.advance(1)
    assert s.runner.controller.cfg.track_weight == 2.5e6 and s.status.t == 0.0 and s.status.state == "paused"


def test_disturbances_and_gains_reach_the_lab(region) -> None:
    s = _session(region, "wind")
    s.submit(Start())
    s.submit(SetFan(1, False, 3.0))
    s.submit(SetRotorNoise(True, 0.1))
    s.submit(SetSensorNoise(False))
    s.submit(SetGainScale(1.2, 0.9))
    s.advance(5)
    lab = s.runner.lab
    assert not lab.wind.fans[1].enabled and lab.wind.fans[1].speed == 3.0
    assert lab.rotor_noise.std == pytest.approx(0.1 * lab.hover_thrust)
    assert not lab.sensors.cfg.enabled
    assert (lab.autopilot.trans_scale, lab.autopilot.rot_scale) == (1.2, 0.9)
    assert s.mission.wind.fans[1].speed == 3.0 and s.mission.rotor_noise.relative_std == 0.1
    assert not s.snapshot.fans[1][2]


def test_step_pause_load(region) -> None:
    s = _session(region)
    s.submit(Step(7))
    s.advance(0)
    assert s.runner.telemetry.k == 7 and s.status.state == "paused"
    s.submit(Start())
    s.advance(3)
    s.submit(Pause())
    assert s.advance(100) == 0
    s.submit(LoadMission(_mission("ellipse")))
    s.advance(0)
    assert s.mission.name == "ellipse" and s.runner.telemetry.k == 0


def test_a_failing_tick_is_reported_and_reset_recovers(region) -> None:
    s = _session(region)
    s.submit(Start())
    s.advance(2)

    def boom(*a):
        raise RuntimeError("injected failure")

    s.runner.controller.step = boom
    assert s.advance(5) == 0
    assert s.status.state == "error" and "injected failure" in s.notices[-1].text
    s.submit(Reset())
    s.submit(Start())
    assert s.advance(5) == 5


def test_snapshot_and_plots(region) -> None:
    s = _session(region, "setpoint", 'controller.name="mpc"')
    s.submit(Start())
    s.advance(300)
    snap = s.snapshot
    assert snap.xpos.shape == (s.runner.lab.model.nbody, 3) and snap.t == pytest.approx(0.6)
    assert snap.plan is not None and snap.plan.shape == (15, 3) and snap.reference_tf.shape == (15, 3)
    assert np.linalg.norm(snap.plan[0] - snap.ee_pos) < 0.02
    assert len(snap.trace_actual) > 10 and snap.forecast_pos.shape == (20, 3)
    p = s.plots
    assert len(p.t) > 100 and np.all(np.isfinite(p.solve_us))
    st = s.status
    assert math.isfinite(st.ee_err_mm) and st.qp_status == "ok" and st.controller == "mpc"


def test_paced_thread_keeps_real_time(region) -> None:
    # the pacing, not the machine's speed: the cheap joint hold keeps up with 2x on a loaded machine
    s = Session(_mission("setpoint", 'controller.name="hold"', 'predictor.name="none"'), safe_region=region,
                paced=True)
    s.start()
    try:
        s.submit(SetSpeed(2.0))
        s.submit(Start())
        time.sleep(1.0)
        t = s.status.t
        st = s.status
    finally:
        s.stop()
    assert 1.4 < t < 2.2, t                 # 2x real time for about one second
    assert st.state == "running" and math.isfinite(st.rtf) and st.rtf > 1.0, st.rtf   # measured, not NaN
    assert not s.alive


def test_go_back_flies_on_as_before_and_branches_with_edits(region, monkeypatch) -> None:
    import amc.console.live.session as session_module
    from amc.console.live.commands import GoBack

    monkeypatch.setattr(session_module, "HISTORY_EVERY_S", 0.5)
    s = _session(region, "setpoint", "duration=4", "metrics.start=0")
    s.submit(Start())
    s.advance(1000)                                     # 2 s
    tel = s.runner.telemetry
    first = tel.column("ee_pos", 0, 1000)
    s.submit(GoBack(1.3))
    s.advance(0)
    assert s.state == "paused" and tel.k == 650 and abs(s.status.t - 1.3) < 1e-9
    assert s.ghost is not None and s.ghost[0] == pytest.approx(1.3) and len(s.ghost[1]) == 350
    np.testing.assert_array_equal(s.ghost[1], first[650:])
    assert s.timeline == (0.0, pytest.approx(1.3))
    assert any(n.title == "Back in time" for n in s.notices)
    s.submit(GoBack(1.8))                               # on the ghost, ahead of the flight: refused by name
    s.advance(0)
    assert tel.k == 650 and "is on the grey ghost, ahead of the flight (now at 1.30 s)" in s.notices[-1].text
    s.submit(Start())
    s.advance(350)
    np.testing.assert_array_equal(tel.column("ee_pos", 0, 1000), first)   # the same flight, bit for bit
    # back again, with another tracking weight: a new branch from 1.5 s
    s.submit(GoBack(1.5))
    s.submit(UpdateMPC((("track_weight", 3.0 * s.mpc_config.track_weight),)))
    s.submit(Start())
    s.advance(250)
    again = tel.column("ee_pos", 0, 1000)
    np.testing.assert_array_equal(again[:750], first[:750])
    assert not np.array_equal(again[760:], first[760:])


def test_go_back_refuses_what_it_cannot_do(region, monkeypatch) -> None:
    import amc.console.live.session as session_module
    from amc.console.live.commands import GoBack

    monkeypatch.setattr(session_module, "HISTORY_EVERY_S", 0.5)
    s = _session(region, "setpoint", "duration=4", "metrics.start=0", 'predictor.name="none"')
    s.submit(Start())
    s.advance(300)
    s.notices.clear()
    s.submit(GoBack(2.5))                               # ahead of the flight
    s.advance(0)
    n = s.notices[-1]
    assert n.level == "error" and "timeline time = 2.5: must be in [0.00, 0.60] s" in n.text
    with pytest.raises(CommandError, match="timeline time"):
        GoBack(float("nan"))
    # several GoBack in one drain (a slider drag): only the last is applied
    s.submit(GoBack(0.2))
    s.submit(GoBack(0.4))
    s.advance(0)
    assert s.runner.telemetry.k == 200
    # the end of the run is no dead end: back before it, and Start flies on instead of restarting
    s.submit(Start())
    s.advance(10**6)
    assert s.state == "finished"
    s.submit(GoBack(3.0))
    s.submit(Start())
    s.advance(10)
    assert s.state == "running" and s.runner.telemetry.k == 1510


def test_the_pilot_lock_refuses_watchers_moves_on_release_and_logs_who(region) -> None:
    import io

    from amc.console.live.commands import AskForControls, ReleaseControls, TakeControls

    s = _session(region)
    s.log_stream = log = io.StringIO()
    s.submit(TakeControls(1))
    s.submit(SetSpeed(2.0, client=2))               # a watcher's edit: refused, told, nothing changes
    s.advance(0)
    assert s.pilot.holder == 1 and s.speed == 1.0
    assert s.notices[-1].client == 2 and "client 1 holds the controls; you are watching" in s.notices[-1].text
    s.submit(TakeControls(2))                        # taking held controls is refused too
    s.submit(AskForControls(2))
    s.submit(ReleaseControls(1))                     # handed to the one who asked
    s.submit(SetSpeed(0.5, client=1))
    s.submit(SetSpeed(2.0, client=2))
    s.submit(SetSpeed(3.0))                          # the server itself is never refused
    s.advance(0)
    assert s.pilot.holder == 2 and s.speed == 3.0 and s.settings.pilot == 2
    s.submit(ReleaseControls(2, reason="left"))      # its browser went
    s.advance(0)
    assert s.pilot.holder is None
    text = log.getvalue()
    for line in ("client 1: take the controls", "client 2: refused speed x2", "client 2: refused take the controls",
                 "client 2: ask for the controls", "client 1: release the controls", "client 1: refused speed x0.5",
                 "client 2: speed x2", "server: speed x3", "client 2: browser left"):
        assert line in text, (line, text)


def test_start_and_reset_say_which_edits_they_keep_or_drop(region) -> None:
    s = _session(region, "setpoint", "duration=0.1", "metrics.start=0.05")
    s.submit(SwitchController("baseline1"))
    s.submit(Start())
    s.advance(60)
    assert s.state == "finished"
    s.submit(Start())
    s.advance(0)
    assert "with your edits: controller.name baseline1" in s.notices[-1].text
    s.submit(Reset(as_file=True))
    s.advance(0)
    assert "edits dropped: controller.name baseline1" in s.notices[-1].text and s.runner.controller_name == "mpc"
    s.submit(Reset())
    s.advance(0)
    assert "no edits" in s.notices[-1].text


def test_the_lab_realism_switch_resets_the_edited_mission_under_the_other_profile(region) -> None:
    """The console's Lab realism switch: the mission as edited, at t = 0 and paused, in a lab built
    with the chosen profile; the file's profile comes back with Reset as the mission file."""
    from amc.console.live.commands import SetRealism

    with pytest.raises(CommandError, match="lab.realism = 'harsh': must be one of ideal, paper"):
        SetRealism("harsh")
    s = _session(region)
    s.submit(Start())
    s.submit(SetGainScale(1.2, 1.0))
    s.advance(10)
    assert s.runner.lab.realism is None
    s.submit(SetRealism("paper"))
    s.advance(0)
    assert s.mission.lab.realism == "paper" and s.runner.lab.realism is not None
    assert s.status.state == "paused" and s.runner.telemetry.k == 0 and s.status.realism == "paper"
    (notice,) = [n for n in s.notices if n.title == "Lab realism: paper"]
    assert "at t = 0, paused, in the paper's lab" in notice.text and "lab.realism paper" in notice.text
    s.submit(Start())
    assert s.advance(20) == 20 and s.status.state == "running"
    s.submit(Reset(as_file=True))
    s.advance(0)
    assert s.mission.lab.realism == "ideal" and s.runner.lab.realism is None
