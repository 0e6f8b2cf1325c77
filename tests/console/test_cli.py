"""The `amc` command line: exit codes (0 ok, 2 invalid input, 3 aborted run), outputs, messages."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from amc.console.cli import main

METRIC_KEYS = {"mission", "controller", "predictor", "seed", "status", "sim_time_s", "wall_time_s",
               "realtime_factor", "ee_mm", "uav_mm", "uav_tilt_deg", "timing_us"}


def test_run_writes_metrics_and_telemetry(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    code = main(["run", "setpoint", "--duration", "2", "--set", "metrics.start=0.5", "--out", str(tmp_path),
                 "--quiet"])
    assert code == 0
    line = capsys.readouterr().out.strip()
    assert line.startswith("setpoint [mpc, seed 0] ok: EE kappa/mu/sigma")
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert METRIC_KEYS <= set(m)
    assert m["status"] == "ok" and m["sim_time_s"] == pytest.approx(2.0)
    for key in ("ee_mm", "uav_mm"):
        assert set(m[key]) == {"kappa", "mu", "sigma"} and m[key]["mu"] > 0
    assert set(m["timing_us"]["tick"]) == {"median", "p99"}
    tel = np.load(tmp_path / "telemetry.npz")
    assert tel["t"].shape == (1000,) and tel["ee_pos"].shape == (1000, 3)


def test_missions_lists_the_shipped_ones(capsys: pytest.CaptureFixture) -> None:
    assert main(["missions"]) == 0
    out = capsys.readouterr().out
    for name in ("hold", "setpoint", "ellipse", "wind", "gain-schedule"):
        assert name in out
    assert "INVALID" not in out


@pytest.mark.parametrize("args, message", [
    (["run", "nosuch"], "mission = 'nosuch': is neither a shipped mission"),
    (["run", "setpoint", "--set", "autopilot.kp_xy=nan"], "autopilot.kp_xy = nan"),
    (["run", "setpoint", "--set", "reference.position=[2.0, 0.0, 0.7]"], "unreachable"),
    (["run", "setpoint", "--controller", "pid"], "--controller = 'pid'"),
    (["run", "setpoint", "--duration", "-1"], "duration = -1.0"),
    (["run", "setpoint", "--predictor", "crystal-ball"], "predictor.name = 'crystal-ball': must be one of"),
    (["run", "setpoint", "--controller", "baseline1", "--set", "controller.params.beta=-1"],
     "controller.params.beta = -1: must be a finite number in [0, 10000]"),
    (["run", "setpoint", "--controller", "mpc", "--set", "controller.params.horizon_steps=3"],
     "controller.params.horizon_steps = 3: unknown parameter"),
])
def test_invalid_input_exits_2_with_one_message(args: list[str], message: str, tmp_path: Path,
                                                capsys: pytest.CaptureFixture) -> None:
    assert main(args + ["--out", str(tmp_path / "o"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert message in err
    assert "Traceback" not in err


def test_a_bad_mission_file_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n[reference]\nkind = "setpoint"\nposition = [0.35, 0.03, "low"]\n')
    assert main(["run", str(bad), "--quiet", "--out", str(tmp_path / "o")]) == 2
    assert "reference.position[2] = 'low': must be a number" in capsys.readouterr().err


def test_a_diverging_run_exits_3_and_keeps_its_telemetry(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    code = main(["run", "hold", "--duration", "4", "--set", "autopilot.kd_att=0.001", "--set", "metrics.start=0",
                 "--out", str(tmp_path), "--quiet"])
    assert code == 3
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["status"] == "aborted" and "crash" in m["reason"]
    tel = np.load(tmp_path / "telemetry.npz")
    assert 0 < len(tel["t"]) < 2000
    assert np.isfinite(tel["uav_pos"]).all()


def test_console_script_entry_point(tmp_path: Path) -> None:
    r = subprocess.run([sys.executable, "-m", "amc.console.cli", "run", "hold", "--duration", "0.5", "--set",
                        "metrics.start=0", "--out", str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "100%" in r.stderr  # progress is shown


def test_same_seed_same_mission_gives_bit_identical_telemetry(tmp_path: Path) -> None:
    args = ["run", "ellipse", "--controller", "mpc", "--duration", "1.5", "--set", "metrics.start=0.5", "--quiet"]
    assert main(args + ["--out", str(tmp_path / "a")]) == 0
    assert main(args + ["--out", str(tmp_path / "b")]) == 0
    a, b = np.load(tmp_path / "a" / "telemetry.npz"), np.load(tmp_path / "b" / "telemetry.npz")
    timing = {"tick_us", "controller_us", "predictor_us"}
    for key in set(a.files) - timing:
        assert np.array_equal(a[key], b[key], equal_nan=True), key


def test_predictor_flag_and_non_causal_label(tmp_path: Path) -> None:
    args = ["run", "setpoint", "--controller", "mpc", "--duration", "1", "--set", "metrics.start=0.2", "--quiet"]
    assert main(args + ["--predictor", "esn-rls", "--out", str(tmp_path / "a")]) == 0
    m = json.loads((tmp_path / "a" / "metrics.json").read_text())
    assert m["predictor"] == "esn-rls" and m["predictor_causal"] is True
    assert set(m["prediction_mm"]) == {"5", "10", "15", "20"}
    assert main(args + ["--predictor", "oracle", "--out", str(tmp_path / "b")]) == 0
    m = json.loads((tmp_path / "b" / "metrics.json").read_text())
    assert m["predictor"] == "oracle" and m["predictor_causal"] is False


def test_naming_the_missions_own_controller_keeps_its_parameters(tmp_path) -> None:
    """`--controller mpc` on a mission flown by the MPC keeps the mission's MPC parameters
    (peg-in-hole's tool_pitch); another controller starts from its defaults."""
    from amc.console.cli import main

    assert main(["run", "peg-in-hole", "--controller", "mpc", "--predictor", "esn-rls", "--duration", "0.2",
                 "--quiet", "--out", str(tmp_path / "a")]) == 0
    m = json.loads((tmp_path / "a" / "metrics.json").read_text())
    assert m["controller_params"] == {"tool_pitch": 0.0}
    assert main(["run", "peg-in-hole", "--controller", "baseline2", "--duration", "0.2", "--quiet",
                 "--out", str(tmp_path / "b")]) == 0
    m = json.loads((tmp_path / "b" / "metrics.json").read_text())
    assert m["controller"] == "baseline2" and m["controller_params"] == {}


@pytest.mark.parametrize("content, expected", [
    (b'name = "x\xff"\n', "is not UTF-8 text"),
    (("a = " + "[" * 500 + "]" * 500 + "\n").encode(), "nests tables or arrays too deeply"),
    (("[" + ".".join(["a"] * 2000) + "]\n").encode(), "nests tables or arrays too deeply"),
])
def test_a_malformed_mission_file_exits_2_with_one_message(tmp_path: Path, capsys, content: bytes,
                                                            expected: str) -> None:
    path = tmp_path / "m.toml"
    path.write_bytes(content)
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert expected in err and "Traceback" not in err


@pytest.mark.parametrize("argv, expected", [
    (["run", "setpoint", "--duration", "1", "--set", "predictor.params.model_path=missing.npz"],
     "create it with `amc train --out DIR` (it writes DIR/model.npz)"),
    (["analyze", "workspace", "--samples", "-5"], "--samples = -5: must be an integer in [1, 1000000]"),
    (["bench-ui", "--clients", "0"], "--clients = 0: must be an integer in [1, 16]"),
])
def test_bad_options_exit_2_naming_the_field(tmp_path: Path, capsys, argv: list[str], expected: str) -> None:
    if argv[0] == "run":
        argv = argv + ["--out", str(tmp_path / "out")]
    assert main(argv) == 2
    assert expected in capsys.readouterr().err


def test_a_run_whose_recording_failed_exits_5_with_its_metrics(tmp_path: Path, capsys, monkeypatch) -> None:
    """The flight is kept (metrics.json, telemetry.npz) but the exit status says the recording
    is not whole. The failure is injected where the recorder reports it (a full disk at stop)."""
    from amc.console.record.recorder import SessionRecorder

    real_stop = SessionRecorder.stop

    def failing_stop(self, metrics):
        folder = real_stop(self, metrics)
        self.error = "OSError: [Errno 28] No space left on device"
        return folder

    monkeypatch.setattr(SessionRecorder, "stop", failing_stop)
    code = main(["run", "setpoint", "--duration", "0.5", "--quiet", "--out", str(tmp_path / "o"),
                 "--record", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert code == 5 and "recording failed: OSError: [Errno 28] No space left on device" in err
    m = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert m["status"] == "ok" and "No space left" in m["recording_error"]
    assert (tmp_path / "o" / "telemetry.npz").is_file()


def test_recording_repair_from_the_command_line(tmp_path: Path, capsys) -> None:
    from tests.console.test_repair import _cut_short

    _cut_short(tmp_path / "telemetry.mcap")
    assert main(["recording", "repair", str(tmp_path)]) == 0
    assert "repaired (153 messages: /ee 150, /events 3)" in capsys.readouterr().out
    assert main(["recording", "repair", str(tmp_path)]) == 0
    assert "complete already" in capsys.readouterr().out
    assert main(["recording", "repair", str(tmp_path / "none")]) == 2
    assert "no telemetry.mcap there" in capsys.readouterr().err


# ---------------------------------------------------------------------------- conventions
def _help(argv: list[str], capsys) -> str:
    with pytest.raises(SystemExit) as exc:
        main(argv + ["--help"])
    assert exc.value.code == 0
    return capsys.readouterr().out


def test_version_is_the_installed_distributions(capsys) -> None:
    from importlib.metadata import version

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"amc {version('aerial-manipulation-console')}"


def test_help_lists_the_choices_of_every_closed_set(capsys) -> None:
    from amc.console.registry import controller_names
    from amc.console.studies.envelope import FIELDS
    from amc.control.predict.learned import LEARNED_PREDICTORS

    predictors = ["none", "esn", "esn-rls", "ar", "linearized", "oracle", *LEARNED_PREDICTORS]
    for argv in (["run"], ["bench-ui"]):
        text = " ".join(_help(argv, capsys).split())        # unwrapped
        for name in controller_names() + predictors:
            assert f" {name}," in text or f" {name} " in text or f" {name})" in text, (argv, name)
    text = " ".join(_help(["analyze"], capsys).split())
    assert all(f.path in text for f in FIELDS) and "{servo,amplification,workspace,envelope,loop}" in text
    assert "{table3,table4,table5,table6,table7,all}" in _help(["experiments"], capsys)
    assert "{schema,docs}" in _help(["mission"], capsys)


def test_every_help_text_and_the_missions_list_fit_100_columns(capsys, monkeypatch) -> None:
    from amc.console.cli import build_parser

    monkeypatch.setenv("COLUMNS", "250")                  # a wide terminal: still 100 at most
    commands = list(build_parser()._subparsers._group_actions[0].choices)
    assert {"run", "train", "analyze", "mission", "experiments"} <= set(commands)
    for argv in [[]] + [[c] for c in commands]:
        for line in _help(argv, capsys).splitlines():
            assert len(line) <= 100, (argv, line)
    assert main(["missions"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) > len(commands) // 2 and all(len(line) <= 100 for line in lines)


def test_an_earlier_output_is_never_overwritten(tmp_path: Path, capsys) -> None:
    """The one policy: a folder that holds an earlier output is left as it is and the output goes
    into <folder>-2 (then -3), which the command says; an empty folder is used as it is."""
    args = ["run", "hold", "--duration", "0.2", "--set", "metrics.start=0", "--quiet", "--out", str(tmp_path / "r")]
    assert main(args) == 0
    first = (tmp_path / "r" / "metrics.json").read_bytes()
    capsys.readouterr()
    assert main(args) == 0
    out = capsys.readouterr()
    assert f"--out '{tmp_path / 'r'}' holds an earlier output, left as it is; writing into " \
           f"'{tmp_path / 'r-2'}'" in out.err and out.out.rstrip().endswith(f"-> {tmp_path / 'r-2'}")
    assert (tmp_path / "r" / "metrics.json").read_bytes() == first and (tmp_path / "r-2" / "metrics.json").is_file()
    assert main(args) == 0 and (tmp_path / "r-3" / "metrics.json").is_file()


def test_the_default_output_folder_is_suffixed_too(tmp_path: Path, capsys, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    args = ["run", "hold", "--duration", "0.2", "--set", "metrics.start=0", "--quiet"]
    assert main(args) == 0 and main(args) == 0
    assert (tmp_path / "runs" / "hold-hold-seed0" / "metrics.json").is_file()
    assert (tmp_path / "runs" / "hold-hold-seed0-2" / "metrics.json").is_file()
    assert "holds an earlier output" in capsys.readouterr().err


@pytest.mark.parametrize("argv, expected", [
    (["analyze", "amplification", "--out", "plot.png"], "--out = 'plot.png': must be a folder (the output is "
                                                        "written as FOLDER/amplification.png)"),
    (["train", "--out", "m.npz"], "--out = 'm.npz': must be a folder (the model is written as FOLDER/model.npz)"),
    (["mission", "schema", "--out", "s.json"], "must be a folder"),
])
def test_out_names_a_folder(argv: list[str], expected: str, capsys) -> None:
    assert main(argv) == 2
    assert expected in capsys.readouterr().err


def test_train_never_writes_into_the_installed_package(tmp_path: Path, capsys, monkeypatch) -> None:
    """Without --out the model goes to runs/train-stage<S>-seed<N>/model.npz under the current
    folder, and the command says how to fly it; the installed assets stay as they were."""
    import hashlib

    import amc.console.studies.train as train
    from amc.assets import asset_path
    from amc.control.predict.esn import ESNModel, default_model_path

    def fake_train(stage_seconds, seed, flights=None, progress=None):   # the fit itself is test_train's
        return train.TrainResult(ESNModel.load(default_model_path()), {}, [], {"collect_s": 0.0, "fit_s": 0.0,
                                                                            "evaluate_s": 0.0})

    assets = {p: (p.stat().st_mtime_ns, hashlib.sha256(p.read_bytes()).hexdigest())
              for p in asset_path("").rglob("*") if p.is_file()}
    monkeypatch.setattr(train, "train", fake_train)
    monkeypatch.chdir(tmp_path)
    assert main(["train", "--quiet"]) == 0
    out = capsys.readouterr().out
    model = Path("runs") / "train-stage30-seed0" / "model.npz"
    assert (tmp_path / model).is_file()
    assert f"--set predictor.params.model_path={model}" in out
    after = {p: (p.stat().st_mtime_ns, hashlib.sha256(p.read_bytes()).hexdigest())
             for p in asset_path("").rglob("*") if p.is_file()}
    assert after == assets
    assert main(["run", "hold", "--duration", "0.2", "--quiet", "--predictor", "esn-rls",
                 "--set", f"predictor.params.model_path={model}"]) == 0


@pytest.mark.slow
def test_a_recorded_run_is_the_unrecorded_run_bit_for_bit_and_snapshots_are_opt_in(tmp_path: Path) -> None:
    """Recording watches the flight; only --snapshots (which clears the QP's warm start at each
    snapshot) may touch its bits, and only it writes snapshots/."""
    base = ["run", "setpoint", "--duration", "5", "--quiet", "--seed", "3"]
    assert main([*base, "--out", str(tmp_path / "plain")]) == 0
    assert main([*base, "--out", str(tmp_path / "rec"), "--record", str(tmp_path / "r1")]) == 0
    assert main([*base, "--out", str(tmp_path / "snap"), "--record", str(tmp_path / "r2"), "--snapshots"]) == 0
    with np.load(tmp_path / "plain" / "telemetry.npz") as a, np.load(tmp_path / "rec" / "telemetry.npz") as b:
        assert set(a.files) == set(b.files)
        flown = [n for n in a.files if not n.endswith("_us")]       # not the wall times of the ticks
        assert len(flown) > 20
        for name in flown:
            assert np.array_equal(a[name], b[name], equal_nan=True), name
    assert not (tmp_path / "r1" / "snapshots").exists()
    assert list((tmp_path / "r2" / "snapshots").glob("snapshot-*.npz"))       # t = 0 at least
