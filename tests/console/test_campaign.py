"""Campaigns (console/studies/campaign*.py): the file's validation and JSON Schema, the folder
(index, trial folders, recordings of failures), the statistics, a killed worker and a stop that
leave a resumable folder, and the local and Ray executors giving the same summary."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from amc.console.mission.schema import MissionError
from amc.console.studies.campaign_file import CampaignError, campaign_schema, load_campaign, parse_campaign, schema_text
from amc.console.studies.campaign_results import bootstrap_mean
from tests.console.test_signals import default_stop_signals

ROOT = Path(__file__).resolve().parents[2]

BASE = """
name = "t"
missions = ["setpoint"]
seeds = {start = 3, count = 2}
"""


def _bad(extra: str, base: str = BASE) -> str:
    with pytest.raises(CampaignError) as exc:
        parse_campaign(base + extra)
    return str(exc.value)


def test_a_campaign_expands_into_conditions_and_trials() -> None:
    c = parse_campaign(BASE + """
set = {duration = 2.0, "metrics.start" = 0.5}
[grid]
"rotor_noise.relative_std" = [0.02, 0.05]
[[variants]]
label = "proposed"
set = {controller = {name = "mpc"}, "predictor.name" = "esn-rls"}
[[variants]]
label = "hold"
set = {"controller.name" = "hold", "predictor.name" = "none"}
""")
    assert c.trials == 8 and c.seeds == (3, 4) and c.record == "none" and c.retries == 1
    assert [x.id for x in c.conditions][:2] == ["setpoint_proposed_relative_std-0.02", "setpoint_proposed_relative_std-0.05"]
    assert c.conditions[0].overrides == ("duration=2.0", "metrics.start=0.5", 'controller.name="mpc"', 'predictor.name="esn-rls"',
                                         "rotor_noise.relative_std=0.02")
    # `*`: every fan of the wind mission
    wind = parse_campaign(BASE.replace("setpoint", "peg-in-hole-wind") + '[grid]\n"wind.fans.*.speed" = [0, 4.5]\n')
    assert wind.conditions[1].overrides == ("wind.fans.0.speed=4.5", "wind.fans.1.speed=4.5")
    assert wind.conditions[1].values == {"wind.fans.*.speed": 4.5}


def test_bad_campaign_files_are_refused_naming_the_field_and_what_is_allowed() -> None:
    assert "record = \"some\": must be one of none, failures, all" in _bad('record = "some"\n')
    assert "statistics = [\"speed\"]: must be a non-empty list of success, ee, uav, failures" in \
        _bad('statistics = ["speed"]\n')
    assert "colour = 1: is not a campaign field" in _bad("colour = 1\n")
    assert "start = -1: must be an integer in [0, 2.14748e+09]" in _bad("", BASE.replace("start = 3", "start = -1"))
    assert "missions.0 = \"nope\": must be a shipped mission" in _bad("", BASE.replace('"setpoint"', '"nope"'))
    assert "grid.wind.fans.0.speed = 3: must be a non-empty list" in _bad('[grid]\n"wind.fans.0.speed" = 3\n')
    assert "`*` stands for every item of a list" in _bad('[grid]\n"wind.fans.*.speed" = [1.0]\n')
    assert "variants.1.label = \"a\": must differ" in _bad('[[variants]]\nlabel = "a"\n[[variants]]\nlabel = "a"\n')
    # an override the mission refuses: the mission's own message, naming the condition and the field
    with pytest.raises(MissionError, match=r"condition 'setpoint, a'.*controller\.params\.horizon = 1: must be"):
        parse_campaign(BASE + '[[variants]]\nlabel = "a"\nset = {"controller.params.horizon" = 1}\n')


def test_the_shipped_schema_is_current_and_checks_the_shipped_campaigns() -> None:
    import tomllib

    import jsonschema

    assert (ROOT / "assets" / "campaigns" / "campaign.schema.json").read_text() == schema_text()
    validator = jsonschema.Draft202012Validator(campaign_schema())
    for name in ("peg-vs-wind", "table6"):
        path = ROOT / "assets" / "campaigns" / f"{name}.toml"
        doc = tomllib.loads(path.read_text())
        assert not list(validator.iter_errors(doc)), name
        assert path.read_text().startswith("#:schema campaign.schema.json")
        load_campaign(name)    # by its shipped name
        assert not list(validator.iter_errors(doc)), name
    assert list(validator.iter_errors({"name": "x", "missions": ["hold"], "seeds": {"count": 1}, "record": "some"}))


def test_the_bootstrap_interval_is_seeded_and_holds_the_mean() -> None:
    values = [1.0, 2.0, 3.0, 4.0, 10.0]
    a = bootstrap_mean(values, 2000, np.random.default_rng([0, 1]))
    b = bootstrap_mean(values, 2000, np.random.default_rng([0, 1]))
    assert a == b and a["mean"] == 4.0 and a["ci95"][0] < 4.0 < a["ci95"][1] and a["n"] == 5
    # the percentile interval of a mean of 5 draws: within the range of the values, and wide here
    assert 1.0 <= a["ci95"][0] < 3.0 and 5.0 < a["ci95"][1] <= 10.0
    assert bootstrap_mean([2.5], 100, np.random.default_rng(0))["ci95"] == [2.5, 2.5]
    assert bootstrap_mean([None, float("nan")], 100, np.random.default_rng(0))["n"] == 0


SMALL = """name = "small"
missions = ["setpoint"]
seeds = {{start = 0, count = {count}}}
record = "{record}"
set = {{duration = 1.5, "metrics.start" = 0.5, "controller.name" = "hold", "predictor.name" = "none"}}
[grid]
"supervisor.ee_error_max" = {grid}
"""
"""A campaign of short flights: the joint hold's uncompensated error (about 80 mm here) trips a 30 mm
supervisor limit (a failure, recorded) and not the default 200 mm one (a success)."""


def _amc(*args: str, **kw) -> subprocess.Popen:
    # the child's stop signals at their defaults: started from a background job (SIGINT ignored, which
    # a child keeps), the Ctrl-C below would be lost and the campaign fly to its end
    return subprocess.Popen([sys.executable, "-m", "amc.console.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=default_stop_signals, **kw)


@pytest.mark.slow
def test_the_local_and_ray_executors_give_the_same_summary_and_failures_keep_their_recording(tmp_path) -> None:
    pytest.importorskip("ray", reason="the cluster extra (pip install '.[cluster]') is not installed")
    from amc.console.studies.campaign import read_index, run_campaign
    from amc.console.studies.executor import LocalExecutor

    f = tmp_path / "small.toml"
    f.write_text(SMALL.format(count=1, grid="[0.03, 0.2]", record="failures"))
    campaign = load_campaign(f)
    with LocalExecutor(2, isolate=True) as ex:
        local = run_campaign(campaign, tmp_path / "local", ex)
    ray = _amc("campaign", str(f), "--out", str(tmp_path / "ray"), "--executor", "ray", "--workers", "2", "--quiet")
    out, err = ray.communicate(timeout=240)
    assert ray.returncode == 0, err
    remote = json.loads((tmp_path / "ray" / "summary.json").read_text())
    assert remote["run"]["executor"].startswith("ray") and local["run"]["executor"].startswith("local")
    assert json.loads(json.dumps(local["conditions"])) == remote["conditions"]
    tight, loose = local["conditions"]
    assert (tight["successes"], loose["successes"]) == (0, 1)
    assert list(tight["failures"]) == ["supervisor: ee_error"]
    fail = tight["failed_trials"][0]
    assert fail["recording"] and 0.2 < fail["failure_t"] < 1.5
    for d in ("local", "ray"):       # the failure is recorded, the success is not; both keep their mission
        rows = {r["id"]: r for r in read_index(tmp_path / d)}
        assert rows[fail["id"]]["failure_t"] == fail["failure_t"]
        folder = tmp_path / d / fail["folder"]
        assert (folder / "telemetry.mcap").is_file() and (folder / "scene.viser").is_file()
        ok = tmp_path / d / "trials" / loose["trial_ids"][0]
        assert not (ok / "telemetry.mcap").exists() and (ok / "mission.toml").is_file()
    for name in ("table.md", "table.csv", "plot_supervisor.ee_error_max.png"):
        assert (tmp_path / "local" / name).is_file()
    assert "| setpoint | - | 0.03 | 0/1 |" in (tmp_path / "local" / "table.md").read_text()


def _children(pid: int) -> list[int]:
    with open(f"/proc/{pid}/task/{pid}/children") as fh:
        return [int(x) for x in fh.read().split()]


def _wait_lines(index: Path, n: int, proc: subprocess.Popen, timeout: float = 120.0) -> list[dict]:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        rows = [json.loads(x) for x in index.read_text().splitlines()] if index.is_file() else []
        if len(rows) >= n:
            return rows
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.1)
    raise AssertionError(f"{index}: fewer than {n} lines after {timeout} s")


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="finds the worker process through /proc")
def test_a_killed_worker_and_a_stop_leave_a_folder_that_resumes(tmp_path) -> None:
    f = tmp_path / "small.toml"
    f.write_text(SMALL.format(count=12, grid="[0.2]", record="none"))   # enough left to fly when Ctrl-C comes
    out = tmp_path / "out"
    env = dict(os.environ, COLUMNS="100")
    proc = _amc("campaign", str(f), "--out", str(out), "--workers", "1", "--quiet", env=env)
    try:
        _wait_lines(out / "index.jsonl", 1, proc)
        os.kill(_children(proc.pid)[0], signal.SIGKILL)      # the worker, in the middle of the second trial
        rows = _wait_lines(out / "index.jsonl", 3, proc)
        proc.send_signal(signal.SIGINT)                       # Ctrl-C
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 3, err
    assert "--resume` continues" in err
    crashed = [r for r in rows if r["status"] == "crashed"]
    assert len(crashed) == 1 and "SIGKILL" in crashed[0]["error"] and crashed[0]["attempt"] == 1
    partial = json.loads((out / "summary.json").read_text())
    assert not partial["complete"] and 1 <= partial["trials_done"] < 12
    resumed = _amc("campaign", str(f), "--out", str(out), "--resume", "--workers", "2", "--quiet")
    _, err = resumed.communicate(timeout=180)
    assert resumed.returncode == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] and summary["trials_done"] == 12 and summary["conditions"][0]["successes"] == 12
    oks = [json.loads(x)["id"] for x in (out / "index.jsonl").read_text().splitlines() if '"status": "ok"' in x]
    assert sorted(oks) == sorted(set(oks)) and len(oks) == 12      # no trial flown twice
    assert summary["run"]["trials_flown_now"] == 12 - partial["trials_done"]
    # another campaign file is not resumed into this folder
    f.write_text(SMALL.format(count=13, grid="[0.2]", record="none"))
    other = _amc("campaign", str(f), "--out", str(out), "--resume", "--quiet")
    _, err = other.communicate(timeout=60)
    assert other.returncode == 2 and "holds another campaign" in err


def test_replay_at_refuses_a_negative_time(tmp_path, capsys) -> None:
    from amc.console.cli import main

    assert main(["replay", str(tmp_path), "--at", "-1"]) == 2
    assert "--at = -1.0: must be a time >= 0 s" in capsys.readouterr().err


def test_campaign_serve_refuses_a_folder_without_a_summary(tmp_path, capsys) -> None:
    from amc.console.cli import main

    assert main(["campaign", "serve", str(tmp_path), "--port", "0"]) == 2
    assert "no summary.json (not a campaign folder?" in capsys.readouterr().err


def test_the_served_table_heads_a_swept_key_with_its_unit_from_the_mission_docs() -> None:
    from amc.console.web.campaign_app import swept_label

    assert swept_label("wind.fans.*.speed") == "wind.fans.*.speed [m/s]"
    assert swept_label("wind.fans.1.speed") == "wind.fans.1.speed [m/s]"
    assert swept_label("controller.params.horizon") == "controller.params.horizon [steps]"
    assert swept_label("controller.name") == "controller.name"          # no unit: the name alone
    assert swept_label("no.such.field") == "no.such.field"
