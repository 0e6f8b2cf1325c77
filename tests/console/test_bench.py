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


def test_amc_bench_json_is_one_object(capsys) -> None:
    assert main(["bench", "--json", "--seconds", "0.1"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"mpc", "loop", "predictor"} <= set(out)
    assert math.isfinite(out["mpc"]["ours"]["median_us"])


def test_amc_bench_refuses_a_bad_duration_naming_it(capsys) -> None:
    for bad in ("nan", "-1", "1000"):
        assert main(["bench", "--seconds", bad]) == 2
        assert "--seconds" in capsys.readouterr().err
