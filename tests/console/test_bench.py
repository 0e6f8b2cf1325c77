"""`amc bench`: the sections and keys the issue names, from a short run (timings themselves are
figures to read, not to assert: the machine is shared)."""

from __future__ import annotations

import json
import math

from amc.console.cli import main
from amc.console.studies.bench import format_bench, run_bench


def test_bench_reports_the_qp_backends_the_loop_and_the_predictor(capsys) -> None:
    b = run_bench(seconds=0.2, loop_seconds=0.3)
    mpc = b["mpc"]
    assert mpc["problems"] > 0 and mpc["ours"]["backend"] == "piqp"
    for key in ("ours", "qpsolvers_piqp", "daqp"):
        assert math.isfinite(mpc[key]["median_us"]) and mpc[key]["median_us"] > 0
        assert mpc[key]["failures"] == 0, (key, mpc[key])      # every logged problem is solved
    assert mpc["max_abs_diff"] < 1e-5                        # the backends solve the same problems
    assert b["loop"]["realtime_factor"] > 0 and b["loop"]["proposed_realtime_factor"] > 0
    pr = b["predictor"]
    assert pr["ticks"] == 150 and pr["horizon"] == 20
    assert pr["esn-rls"]["median_us"] > 0 and pr["mpc_step"]["median_us"] > 0
    text = format_bench(b)
    assert "ours vs qpsolvers-piqp" in text and "esn-rls update + forecast" in text


def test_bench_reports_each_stack_as_ratios_to_the_physics_of_the_same_run() -> None:
    b = run_bench(seconds=0.1, loop_seconds=0.3)
    stacks = b["stacks"]
    assert list(stacks) == ["lab", "mpc", "proposed"]
    assert (stacks["lab"]["controller"], stacks["proposed"]["predictor"]) == ("hold", "esn-rls")
    for name, s in stacks.items():
        assert s["ticks"] == 150, name
        for key in ("tick_us", "physics_us"):
            assert 0 < s[key]["median_us"] <= s[key]["p99_us"], (name, key)
        assert math.isclose(s["tick_over_physics"], s["tick_us"]["median_us"] / s["physics_us"]["median_us"])
        assert 0 <= s["predictor_share"] < 1 and 0 <= s["controller_share"] < 1
        assert s["predictor_share"] + s["controller_share"] < 1
        cpu = s["cpu"]                        # the same ratio in this thread's CPU time
        assert cpu["tick_us"] > 0 and cpu["physics_us"] > 0
        assert math.isclose(cpu["tick_over_physics"], cpu["tick_us"] / cpu["physics_us"])
    loop = b["loop"]                          # the old keys are the same runs' factors
    assert loop["lab_realtime_factor"] == stacks["lab"]["realtime_factor"]
    assert loop["realtime_factor"] == stacks["mpc"]["realtime_factor"]
    assert loop["proposed_realtime_factor"] == stacks["proposed"]["realtime_factor"]
    phys = stacks["proposed"]["physics_us"]["median_us"]
    assert math.isclose(b["predictor"]["esn-rls_over_physics"], b["predictor"]["esn-rls"]["median_us"] / phys)
    t = b["targets"]
    assert set(t) == {"lab_tick_over_physics", "proposed_tick_over_physics", "esn_rls_over_physics",
                      "piqp_speedup_vs_qpsolvers"}
    assert t["lab_tick_over_physics"]["value"] == stacks["lab"]["tick_over_physics"]
    assert t["piqp_speedup_vs_qpsolvers"]["met"] == (t["piqp_speedup_vs_qpsolvers"]["value"] >= 2.0)
    assert t["esn_rls_over_physics"]["met"] == (t["esn_rls_over_physics"]["value"] <= 2.5)
    assert "cpu ratio" in format_bench(b) and "tick us" in format_bench(b) and "target lab_tick_over_physics" in format_bench(b)


def test_amc_bench_json_is_one_object(capsys) -> None:
    assert main(["bench", "--json", "--seconds", "0.1"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"mpc", "loop", "stacks", "predictor", "targets"} <= set(out)
    assert math.isfinite(out["mpc"]["ours"]["median_us"])


def test_amc_bench_refuses_a_bad_duration_naming_it(capsys) -> None:
    for bad in ("nan", "-1", "1000"):
        assert main(["bench", "--seconds", bad]) == 2
        assert "--seconds" in capsys.readouterr().err
