"""The supervisor in flight: the unstable settings of issue 13 are caught (the vehicle stays up,
tilt under 30 deg, status `degraded` with the reason), the shipped missions at their defaults never
trip, a flight without a trip is bit for bit the unsupervised one, the operator can resume, and
the trip reaches metrics.json, the CLI's exit status, the recording's /events and the console."""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

from amc.assets import ROBOT_XML
from amc.console.cli import EXIT_DEGRADED, main
from amc.console.mission.schema import initial_joints, shipped_missions
from amc.console.run.runner import Runner
from amc.control.metrics import tilt_deg
from amc.control.mpc.controller import MPCConfig
from amc.control.supervisor import SupervisorConfig
from tests.conftest import mission


@pytest.fixture(scope="module")
def region():
    from amc.console.mission.workspace import compute_workspace

    return compute_workspace().region


def fly_until(runner: Runner, after_trip: float, limit: float) -> None:
    """Tick until `after_trip` [s] past the first trip, or `limit` [s] of sim time, or the end."""
    while runner.tick():
        trips = runner.supervisor.trips
        if (trips and runner.lab.t > trips[0].t + after_trip) or runner.lab.t >= limit:
            break


def max_tilt(runner: Runner) -> float:
    return float(tilt_deg(runner.telemetry.trimmed()["uav_quat"]).max())


PLAIN = "controller.params.correction_lead=0.0"
"""The paper's eq. 28 without the lead: unstable from varsigma = 13 (`amc analyze loop`)."""

# Each case: the mission and its --set overrides (flown with envelope=false: the flight envelope
# refuses them), the seconds to fly past the trip, a limit, and the checks the trip may come from.
# Without the supervisor every one of them crashes (79 deg) or ends far off (763 mm, 47 deg tilt)
# within 20 s (the far reach within 60 s, the fans within 21 s). The varsigma and far-reach cases
# fly the paper's plain eq. 28 (PLAIN): with the correction's lead they hold.
UNSTABLE = {
    "varsigma 15": (("setpoint", "controller.params.varsigma=15", PLAIN), 4.0, 20.0, {"joint_rate", "oscillation"}),
    "varsigma 20": (("setpoint", "controller.params.varsigma=20", PLAIN), 4.0, 20.0, {"joint_rate", "oscillation"}),
    "horizon 1": (("setpoint", "controller.params.horizon=1"), 4.0, 20.0, {"ee_error", "joint_rate"}),
    "far reach 0.39 m": (("setpoint", "controller.name=mpc", "predictor.name=none", "seed=1",
                          "reference.position=[0.39, 0.0, 0.73]", PLAIN), 4.0, 40.0, {"oscillation"}),
    "fans 12 m/s": (("wind", "wind.fans.0.speed=12", "wind.fans.1.speed=12"), 18.0, 24.0,
                    {"joint_rate", "oscillation", "geofence", "tilt"}),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", list(UNSTABLE))
def test_unstable_settings_are_caught_and_the_vehicle_stays_up(case: str, region) -> None:
    (name, *overrides), after, limit, reasons = UNSTABLE[case]
    r = Runner(mission(name, *overrides, f"duration={limit}", "metrics.start=0.0", "envelope=false"),
               safe_region=region)
    fly_until(r, after, limit)
    assert r.status == "ok", r.reason                          # not aborted: no crash, no divergence
    trips = r.supervisor.trips
    assert trips and trips[0].reason in reasons, [t.text for t in trips]
    assert r.lab.t >= trips[0].t + min(after, limit - trips[0].t - 0.01)   # flown on in the hold
    assert max_tilt(r) < 30.0
    m = r.metrics(1.0)
    assert m["status"] == "degraded" and m["reason"].startswith("supervisor held the arm at")
    assert trips[0].text in m["reason"]
    block = m["supervisor"]
    assert block["enabled"] and block["trips"][0]["reason"] == trips[0].reason and block["hold_s"] > after - 0.01
    assert set(block["trips"][0]["values"]) >= {"ee_error_mm", "joint_rate_rad_s", "tilt_deg", "distance_m",
                                                "osc_rms_mm", "osc_hz"}


@pytest.mark.slow
def test_varsigma_100_is_caught_and_the_operator_resumes_with_a_sane_value(region) -> None:
    r = Runner(mission("setpoint", "controller.params.varsigma=100", PLAIN, "duration=20", "metrics.start=0.0",
                       "envelope=false"), safe_region=region)
    fly_until(r, 3.0, 20.0)
    (trip,) = r.supervisor.trips
    assert trip.t < 1.0 and max_tilt(r) < 30.0
    r.controller.update_config(MPCConfig(**{**r.controller_params, "varsigma": 10.0}))
    r.supervisor.resume()
    t_resume = r.lab.t
    while r.tick() and r.lab.t < t_resume + 9.0:
        pass
    assert r.status == "ok" and len(r.supervisor.trips) == 1 and r.supervisor.mode == "fly"
    a = r.telemetry.trimmed()
    late = a["t"] > a["t"][-1] - 2.0
    assert np.linalg.norm(a["ee_pos"][late] - a["ee_ref"][late], axis=1).max() < 0.02   # tracking again [m]
    m = r.metrics(1.0)
    assert m["status"] == "degraded" and len(m["supervisor"]["resumes"]) == 1


SHIPPED = ("setpoint", "ellipse", "wind", "peg-in-hole", "hold")


@pytest.mark.slow
@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_missions_never_trip(name: str, region) -> None:
    r = Runner(mission(name, "duration=12", "metrics.start=2.0"), safe_region=region)
    m = r.run().metrics
    assert m["status"] == "ok" and m["supervisor"]["trips"] == [] and m["supervisor"]["hold_s"] == 0.0
    assert "reason" not in m


def test_a_flight_without_a_trip_is_the_unsupervised_one_bit_for_bit(region) -> None:
    flights = [Runner(mission("wind", "duration=2", "metrics.start=0.5", f"supervisor.enabled={on}"),
                      safe_region=region) for on in ("true", "false")]
    a, b = (r.run().telemetry.trimmed() for r in flights)
    assert flights[0].supervisor.last is not None and flights[1].supervisor.last is None   # one was watched
    for k in a:
        if not k.endswith("_us"):
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_the_hold_path_from_every_shipped_start_touches_nothing() -> None:
    # the retraction is a straight line in joint space from where the arm is to the hold pose:
    # from each shipped mission's start pose no link touches the airframe on the way
    m = mujoco.MjModel.from_xml_path(str(ROBOT_XML))
    d = mujoco.MjData(m)
    adr = [m.jnt_qposadr[m.joint(f"joint{i}").id] for i in range(1, 5)]
    hold = np.array(SupervisorConfig().hold_pose)
    for name in shipped_missions():
        q0 = initial_joints(mission(name))
        for s in np.linspace(0.0, 1.0, 41):
            d.qpos[:] = 0.0
            d.qpos[2], d.qpos[3] = 1.0, 1.0
            d.qpos[adr] = q0 + s * (hold - q0)
            mujoco.mj_forward(m, d)
            assert d.ncon == 0, (name, s, [(m.geom(c.geom1).name, m.geom(c.geom2).name) for c in d.contact[: d.ncon]])


def test_cli_exits_degraded_with_the_reason(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    # a 20 mm geofence: the UAV's start transient leaves it within the first second
    code = main(["run", "setpoint", "--duration", "1.5", "--quiet", "--out", str(tmp_path),
                 "--set", "metrics.start=0.5", "--set", "supervisor.geofence_radius=0.02"])
    assert code == EXIT_DEGRADED == 4
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["status"] == "degraded" and "geofence" in m["reason"]
    assert m["supervisor"]["trips"][0]["reason"] == "geofence"
    assert "degraded" in capsys.readouterr().out


def test_the_trip_is_an_event_of_the_recording_and_a_console_notice(tmp_path: Path, region) -> None:
    from amc.console.live.commands import Start
    from amc.console.live.session import Session
    from amc.console.record.recorder import SessionRecorder
    from amc.console.record.session_files import read_telemetry

    tiny = ("duration=1.5", "metrics.start=0.5", "supervisor.geofence_radius=0.02")
    r = Runner(mission("setpoint", *tiny), safe_region=region)
    rec = SessionRecorder(scene=False, background=False)
    assert rec.start(tmp_path / "s", r)
    r.run()
    folder = rec.stop()
    events = read_telemetry(folder / "telemetry.mcap")["events"]
    (trip,) = [e for e in events if e["kind"] == "supervisor_trip"]
    assert "geofence" in trip["text"] and trip["t"] == pytest.approx(r.supervisor.trips[0].t)
    assert json.loads((folder / "metrics.json").read_text())["status"] == "degraded"

    s = Session(mission("setpoint", *tiny), safe_region=region, paced=False)
    s.submit(Start())
    s.advance(10**6)
    notes = [n for n in s.notices if n.title == "Supervisor: trip"]
    assert len(notes) == 1 and notes[0].level == "warning" and "geofence" in notes[0].text


def test_supervisor_section_in_missions_and_set(tmp_path: Path) -> None:
    from amc.console.mission.schema import MissionError, mission_to_toml, parse_mission

    m = mission("setpoint", "supervisor.enabled=false", "supervisor.tilt_max=12.5")
    assert m.supervisor == SupervisorConfig(enabled=False, tilt_max=12.5)
    assert parse_mission(mission_to_toml(m)) == m
    with pytest.raises(MissionError) as exc:
        mission("setpoint", "supervisor.tilt_max=0")
    assert exc.value.field == "supervisor.tilt_max" and "[1, 90]" in str(exc.value)
    with pytest.raises(MissionError) as exc:
        mission("setpoint", "supervisor.hold_rate=fast")
    assert exc.value.field == "supervisor.hold_rate"


def test_the_operator_resumes_the_arm_from_the_console(region) -> None:
    """A trip shows in the status line; Resume arm gives the arm back; a resume with nothing held
    is refused with a message."""
    from amc.console.live.commands import ResumeArm, Start
    from amc.console.live.session import Session

    s = Session(mission("setpoint", "duration=3", "metrics.start=0.5", "supervisor.geofence_radius=0.02"),
                safe_region=region, paced=False)
    s.submit(ResumeArm())
    s.advance(0)
    assert any("not holding the arm" in n.text for n in s.notices if n.level == "error")
    assert not s.status.arm_held
    s.submit(Start())
    while s.runner.supervisor.mode != "hold" and s.runner.tick():
        pass
    s.advance(1)
    assert "ARM HELD by the supervisor" in s.status.phase and "geofence" in s.status.phase
    assert s.status.arm_held           # the console shows Resume arm only now
    s.submit(ResumeArm())
    s.advance(1)
    assert s.runner.supervisor.mode in ("return", "fly", "hold")    # a tiny geofence may trip again
    assert len(s.runner.supervisor.report()["resumes"]) == 1
