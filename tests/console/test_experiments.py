"""`amc experiments`: the paper's tables regenerated (a seconds-long configuration of --quick)."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from amc.console.cli import main
from amc.console.studies.experiments import main_experiments, run_experiments, smoke_config
from amc.console.studies.paper import PAPER_TABLE3, TABLES, improvement
from amc.console.studies.prediction_tables import paired_mae_difference
from tests.figure_checks import check_figure


def test_improvement_as_the_paper_prints_it() -> None:
    # Table VI, Experiment I setpoint, Baseline I kappa: 5.33 cm -> 2.08 cm is "61 %"
    assert round(improvement(5.33, 2.08)) == 61
    assert math.isnan(improvement(0.0, 1.0))


def test_the_paired_difference_and_its_interval() -> None:
    rng = np.random.default_rng(3)
    b = rng.normal(0.0, 1e-4, size=(20000, 4, 3))
    # a constant 1 um more error on every tick: the difference is exact and its interval has no width
    a = b + np.sign(b) * 1e-6
    out = paired_mae_difference(a, b, block=100)
    np.testing.assert_allclose(out, 1.0, rtol=1e-6)
    assert np.all(np.isnan(paired_mae_difference(a[:0], b[:0])))   # a stage without samples
    # independent errors of the same size: no difference beyond about 3 standard errors, and the
    # interval has the closed-form width 2 * 1.96 * sd(|a| - |b|) / sqrt(K) (independent ticks,
    # so blocks change nothing)
    a = rng.normal(0.0, 1e-4, size=b.shape)
    out = paired_mae_difference(a, b, block=50)
    assert np.all(np.abs(out[..., 0]) < 1.6 * (out[..., 2] - out[..., 1]) / 2)
    sd = np.std((np.abs(a) - np.abs(b)) * 1e6, axis=0)
    width = out[..., 2] - out[..., 1]
    np.testing.assert_allclose(width, 2 * 1.96 * sd / math.sqrt(len(b)), rtol=0.15)
    # errors correlated over 200 ticks: 1-tick blocks understate the spread, 1000-tick blocks do not
    walk = np.repeat(rng.normal(0.0, 1e-4, size=(40, 4, 3)), 200, axis=0)
    narrow = paired_mae_difference(walk + 1e-4, b[:8000], block=1, resamples=500)
    wide = paired_mae_difference(walk + 1e-4, b[:8000], block=1000, resamples=500)
    assert np.all(wide[..., 2] - wide[..., 1] > 3.0 * (narrow[..., 2] - narrow[..., 1]))


def test_invalid_choices_exit_2(tmp_path, capsys) -> None:
    assert main_experiments("table9", out=str(tmp_path)) == 2
    assert main_experiments("table3", seeds=0, out=str(tmp_path)) == 2
    with pytest.raises(SystemExit) as exc:
        main(["experiments", "table9"])
    assert exc.value.code == 2


@pytest.mark.slow
def test_smoke_run_writes_every_table_and_keeps_the_ordering(tmp_path) -> None:
    data = run_experiments(TABLES, smoke_config(), tmp_path, log=lambda msg: None)
    for name in TABLES:
        md = (tmp_path / f"{name}.md").read_text()
        assert "paper" in md
        with open(tmp_path / f"{name}.csv") as fh:
            rows = list(csv.reader(fh))
        assert len(rows) > 2 and any("paper" in h for h in rows[0])
    check_figure(tmp_path / "fig6_forecast", "x - hover x [mm]", "||forecast - truth|| [mm]", "simulated time t [s]",
                 "ESN-RLS forecast", "truth", "paper (Table V, i = 10) 0.63 mm")
    check_figure(tmp_path / "fig7d_errors", "||error|| [mm]", "Proposed", "Baseline I", "Baseline II",
                 "paper mu", "paper kappa", "end-effector: distance from its reference")
    check_figure(tmp_path / "fig9c_errors_wind", "||error|| [mm]", "paper mu")
    check_figure(tmp_path / "fig8_ellipse", "end-effector x [mm]", "error z [mm]", "UAV y - hover y [mm]",
                 "simulated time t [s]", "desired", "(paper 11.0 mm)")
    summary = (tmp_path / "experiments.md").read_text()
    assert all(f"## Table {n}" in summary for n in ("III", "IV", "V", "VI", "VII"))
    assert "mean Euclidean error" in summary
    json.loads((tmp_path / "results.json").read_text())

    t3 = data["tables"]["table3"]
    assert set(PAPER_TABLE3) - set(t3) == set()          # the scikit-learn ones run (the test extra has it)
    for name in ("gpr", "svr-linear", "svr-rbf"):
        assert (tmp_path / "models" / f"{name}.npz").is_file()
        assert all(np.isfinite(c["mean_mm"]) for c in t3[name].values())
    # the learned forecast beats holding the pose at i = 20 on every stage
    for stage, cell in t3["esn-rls"].items():
        assert cell["mean_mm"] < t3["none"][stage]["mean_mm"], stage
    t5 = data["tables"]["table5"]["esn-rls"]
    assert np.all(np.isfinite(t5["20"])) and t5["20"][0] > t5["5"][0] > 0  # error grows with the horizon
    diff = data["tables"]["table5"]["esn-rls_minus_esn_um"]
    assert set(diff) == {"1.3", "1.5"}
    for cells in diff.values():
        v = np.array([cells[str(h)] for h in (5, 10, 15, 20)])   # (4, 3 axes, [diff, low, high])
        assert v.shape == (4, 3, 3) and np.all(np.isfinite(v)) and np.all(v[..., 1] < v[..., 2])
    t4 = data["tables"]["table4"]
    assert t4["esn-rls"]["mean_ms"] > t4["none"]["mean_ms"] > 0

    sp = data["tables"]["table6"]["setpoint"]
    mu = {k: sp[k]["ee_mm"]["mu"]["mean"] for k in ("proposed", "baseline1", "baseline2")}
    assert mu["proposed"] < mu["baseline2"] < mu["baseline1"], mu
    assert all(v > 0 for v in sp["baseline1"]["improvement_pct"])

    t7 = data["tables"]["table7"]
    assert list(t7) == ["I", "II", "III", "IV", "V", "VI", "VII"]
    for phase in t7.values():  # the arm keeps the end-effector well inside the UAV's excursion
        assert phase["ee"]["mu"]["mean"] < phase["uav"]["mu"]["mean"]
        assert phase["ee"]["mu"]["mean"] < 20.0


def test_table6_runs_do_not_depend_on_the_worker_count() -> None:
    """Two worker processes fly the same seeded runs as one process, collected in the table's order."""
    from dataclasses import replace

    from amc.console.studies.flight_tables import table6_runs

    cfg = replace(smoke_config(), missions=("setpoint",), seeds=(0, 1), run_duration=2.0, metrics_start=1.0)
    one = table6_runs(replace(cfg, workers=1), lambda msg: None)
    two = table6_runs(replace(cfg, workers=2), lambda msg: None)
    assert one["runs"].keys() == two["runs"].keys()
    for key, runs in one["runs"]["setpoint"].items():
        assert [r["ee_mm"] for r in runs] == [r["ee_mm"] for r in two["runs"]["setpoint"][key]], key
        assert [r["seed"] for r in runs] == [r["seed"] for r in two["runs"]["setpoint"][key]]
    for key, tel in one["telemetry"]["setpoint"].items():
        np.testing.assert_array_equal(tel["ee_pos"], two["telemetry"]["setpoint"][key]["ee_pos"])
