"""The flight envelope: the sweep's verdicts and ranges, and one real sweep across a known edge."""

from __future__ import annotations

import math

import pytest

from amc.console.studies.envelope import EnvelopeField, classify, format_table, stable_range, sweep


def _m(status="ok", tilt=3.0, ee=8.0, uav=45.0, reason=""):
    return {"status": status, "reason": reason, "uav_tilt_deg": {"max": tilt}, "ee_mm": {"kappa": ee},
            "uav_mm": {"kappa": uav}}


@pytest.mark.parametrize("metrics, stable, why", [
    (_m(), True, ""),
    (_m(status="aborted", reason="vehicle tilted 78 deg (crash)"), False, "aborted: vehicle tilted 78 deg (crash)"),
    (_m(tilt=16.0), False, "tilt 16 deg"),
    (_m(ee=51.0), False, "end-effector error 51 mm"),
    (_m(uav=2569.0), False, "UAV 2569 mm from hover"),
    (_m(ee=math.nan), False, "end-effector error nan mm"),
])
def test_a_flight_is_stable_only_inside_every_limit(metrics, stable, why):
    assert classify(metrics) == (stable, why)


def test_the_stable_range_is_the_run_around_the_default():
    f = EnvelopeField("x", "x", 10.0, (0.0, 2.0, 5.0, 10.0, 12.0, 15.0, 20.0))
    assert stable_range(f, [False, True, True, True, True, False, True]) == (2.0, 12.0)
    assert stable_range(f, [True] * 7) == (0.0, 20.0)
    assert stable_range(f, [True, True, True, False, True, True, True]) is None


@pytest.mark.slow
def test_a_sweep_across_the_horizon_edge_finds_it(tmp_path):
    """A 4-step MPC horizon crashes the coupled vehicle within 8 s (the envelope's sweep saw 5 and
    below crash in 20 s flights); the default 15 flies: the sweep finds the edge between them."""
    from amc.console.studies.envelope import write

    f = EnvelopeField("controller.params.horizon", "MPC horizon N [steps]", 15, (4, 15), missions=("setpoint",),
                      integer=True)
    res = sweep([f], duration=8.0, workers=1)
    assert res[0]["stable_range"] == [15, 15]
    low = res[0]["values"][0]
    assert not low["stable"] and "setpoint" in low["why"], low
    write(res, tmp_path)
    table = (tmp_path / "envelope.md").read_text()
    assert "| MPC horizon N [steps] (`controller.params.horizon`) | 15 | [15, 15] | 4 (setpoint: " in table
    assert table.strip() == format_table(res)


def test_a_mission_outside_the_envelope_is_refused_naming_the_stable_range(capsys):
    from amc.console.cli import main
    from amc.console.mission.schema import MissionError, load_mission, resolve_mission

    path = resolve_mission("setpoint")
    with pytest.raises(MissionError, match=r"controller.params.varsigma = 20: must be in \[0, 15\] 1/s, the stable"):
        load_mission(path, ["controller.params.varsigma=20"])
    with pytest.raises(MissionError, match=r"controller.params.horizon = 8: must be in \[10, 30\] steps"):
        load_mission(path, ["controller.params.horizon=8"])
    with pytest.raises(MissionError, match=r"controller.params.correction_lead = 0.2: must be in \[0, 0.1\] s"):
        load_mission(path, ["controller.params.correction_lead=0.2"])
    with pytest.raises(MissionError, match=r"gain_schedule.0.translational = 0.5: must be in \[0.7, 2\]"):
        load_mission(path, ["gain_schedule=[{start = 5.0, translational = 0.5}]"])
    with pytest.raises(MissionError, match=r"rotor_noise.relative_std = 0.2: must be in \[0, 0.1\] x hover"):
        load_mission(path, ["rotor_noise.relative_std=0.2"])
    with pytest.raises(MissionError, match=r"controller.params.k = 2.0: must be in \[0, 1\] m/s"):
        load_mission(path, ['controller.name="baseline2"', "controller.params={k = 2.0}"])
    with pytest.raises(MissionError, match=r"sensors.gyro_noise = 1.0: must be in \[0, 0.3\] rad/s"):
        load_mission(path, ["sensors.gyro_noise=1.0"])
    assert load_mission(path, ["controller.params.varsigma=15"]).controller.params["varsigma"] == 15
    assert load_mission(path, ["controller.params.varsigma=20", "envelope=false"]).envelope is False
    # a baseline's parameters are not the MPC's
    assert load_mission(path, ['controller.name="baseline1"', "controller.params={}"]).controller.name == "baseline1"
    assert load_mission(resolve_mission("gain-schedule")).gain_schedule      # the shipped phases fly inside
    assert main(["run", "setpoint", "--duration", "1", "--set", "controller.params.varsigma=20"]) == 2
    assert "stable range" in capsys.readouterr().err


def test_the_console_refuses_live_changes_outside_the_envelope():
    from amc.console.live.commands import SetGainScale, SetRotorNoise, UpdateMPC
    from amc.console.live.session import Session
    from amc.console.mission.schema import load_mission, resolve_mission
    from amc.console.mission.workspace import compute_workspace

    s = Session(load_mission(resolve_mission("setpoint")), safe_region=compute_workspace().region, paced=False)
    s.submit(UpdateMPC((("varsigma", 20.0),), None))
    s.submit(SetGainScale(0.5, 1.0))
    s.submit(SetRotorNoise(True, 0.3))
    s.advance(0)
    notes = [n.text for n in s.notices if n.level == "error"]
    assert any("varsigma = 20" in t and "stable range" in t for t in notes), notes
    assert any("gain_schedule.N.translational = 0.5" in t and "[0.7, 2]" in t for t in notes), notes
    assert any("rotor_noise.relative_std = 0.3" in t and "[0, 0.1]" in t for t in notes), notes
    assert s.mpc_config.varsigma == 10.0 and s.gain_scale == (1.0, 1.0)
    assert s.mission.rotor_noise.relative_std == 0.05
    s.submit(UpdateMPC((("varsigma", 15.0),), None))
    s.submit(SetGainScale(0.7, 1.5))
    s.submit(SetRotorNoise(True, 0.1))
    s.advance(0)
    assert s.mpc_config.varsigma == 15.0 and s.gain_scale == (0.7, 1.5)
    assert s.mission.rotor_noise.relative_std == 0.1


def test_an_interrupted_sweep_resumes_from_its_log(tmp_path):
    """Every flight lands in the log as it ends; a second sweep with the log flies only the
    missing ones (here: none, and a torn last line is skipped) and gives the same verdicts."""
    f = EnvelopeField("controller.params.horizon", "MPC horizon N [steps]", 15, (15, 20), missions=("setpoint",),
                      integer=True)
    log = tmp_path / "flights.jsonl"
    first = sweep([f], duration=1.0, workers=1, log=log)
    assert len(log.read_text().splitlines()) == 2
    with log.open("a") as fh:
        fh.write('{"mission": "setpoint", "overr')          # a kill in the middle of a write
    flown: list[int] = []
    again = sweep([f], duration=1.0, workers=1, log=log, progress=lambda done, total: flown.append(done))
    assert flown == [] and again == first
    log.write_text(log.read_text().splitlines()[0] + "\n")  # one flight lost: only it is flown again
    third = sweep([f], duration=1.0, workers=1, log=log, progress=lambda done, total: flown.append(done))
    assert flown == [2] and third == first
