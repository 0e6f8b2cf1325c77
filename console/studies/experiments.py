"""`amc experiments`: the paper's Tables III-VII regenerated in simulation, each beside the
paper's figures (Markdown + CSV), and the figures 6, 7(d), 8 and 9(c) as PNG and SVG
(console/studies/figures.py).

What each table is here:

- Table III (prediction at i = 20 per rate stage): the circle data-collection passes of
  console/studies/train.py (`collect`), replayed tick by tick through each predictor's online code path
  (console/studies/train.py's protocol; ESN-RLS adapts along each pass from the offline weights). The
  paper's "MSE" column is in mm and behaves like a mean error, so ours is stated explicitly: the
  *mean Euclidean error* ||P_b forecast(t + 20 | t) - P_b(t + 20)|| of the UAV position [mm] and its
  standard deviation, against the true pose. GPR / SVR (control/predict/learned.py, with the optional
  scikit-learn) are fitted here on the flights' training stages, a seeded subsample of them.
- Table IV (time to estimate the UAV motion for one second of data): 500 ticks (1 s at 500 Hz)
  of update + 20-step forecast on recorded measurements, min/mean/max over repeats [ms].
- Table V (per-axis forecast MAE of ESN-RLS at N = 5, 10, 15, 20, on the 1.5 rad/s stage).
- Table VI (Experiments I and II): EE kappa/mu/sigma of the proposed stack (MPC + ESN-RLS) vs
  Baseline I vs Baseline II, with the improvement percentages as the paper prints them
  ((baseline - proposed) / baseline), plus MPC + none and MPC + oracle (non-causal), over seeds.
- Table VII (Experiment III): per gain-schedule phase, UAV (vs the hover setpoint) and EE
  kappa/mu/sigma of the proposed stack, from the telemetry windows of each phase.

Modes: the full run (`full_config`) flies the missions as shipped (40 s Experiment I/II runs,
the 110 s gain schedule), several seeds, and fits the ESN/AR model afresh from 30 s stages (the
`amc train` default: it reproduces the shipped model). `--quick` (`quick_config`) flies shorter
runs, fewer seeds, 6 s stages, compressed gain-schedule phases, and evaluates the shipped model
(assets/esn_default.npz) without training, on flights of another seed than it was trained on.

Wall time on the shared 2-core development machine: the full run (`amc experiments`, 3 seeds)
818 s (about 14 min: Tables III-V 1.5 min, Table VI 11 min of which the oracle rows take 7,
Table VII 1 min); `--quick` 2.5-4.5 min (272 s wall with the machine busy); the tests' smoke
configuration about 20 s. Each experiments.md records its own wall time.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any, Sequence

from amc.console.paths import OutputPathError, fresh_output
from amc.console.studies.figures import fig6_forecast, fig7d_errors, fig8_ellipse
from amc.console.studies.flight_tables import table6, table6_runs, table7, table7_runs
from amc.console.studies.paper import TABLES, ExperimentConfig, Log, full_config, quick_config, stderr_log, write_csv
from amc.console.studies.prediction_tables import prediction_study, table3, table4, table5

__all__ = ["run_experiments", "main_experiments", "smoke_config"]

# ---------------------------------------------------------------------------- the whole run
class _Results:
    """What `run_experiments` writes into `out`, gathered table by table."""

    def __init__(self, out: Path, cfg: ExperimentConfig) -> None:
        self.out = out
        self.sections: list[str] = []
        """Each table's Markdown, in experiments.md's order."""
        self.data: dict[str, Any] = {"config": asdict(cfg), "tables": {}, "files": [], "timings_s": {}}
        """results.json; timings_s are wall times [s]."""
        self.files: list[Path] = []

    def emit(self, name: str, result: tuple[str, list[str], list[list[Any]], dict[str, Any]]) -> None:
        """Write table `name`'s .md and .csv from (markdown, CSV header, CSV rows, data)."""
        md, header, rows, d = result
        (self.out / f"{name}.md").write_text(md + "\n")
        write_csv(self.out / f"{name}.csv", header, rows)
        self.files.extend([self.out / f"{name}.md", self.out / f"{name}.csv"])
        self.sections.append(md)
        self.data["tables"][name] = d


def _prediction_tables(res: _Results, which: list[str], cfg: ExperimentConfig, log: Log) -> None:
    """Tables III-V, from one prediction study, and the GPR / SVR models it fitted."""
    study = prediction_study(cfg, bool({"table3", "table5"} & set(which)), log)
    res.data["prediction_info"] = study["info"]
    if study["learned"]:  # the fitted GPR / SVR, for `--set predictor.params.model_path=...` (not pickles)
        (res.out / "models").mkdir(exist_ok=True)
        for name, lm in study["learned"].items():
            lm.save(res.out / "models" / f"{name}.npz")
            res.files.append(res.out / "models" / f"{name}.npz")
    if "table3" in which:
        res.emit("table3", table3(study))
    if "table4" in which:
        res.emit("table4", table4(study))
    if "table5" in which:
        res.emit("table5", table5(study))


def _table6_and_figures(res: _Results, cfg: ExperimentConfig, log: Log, executor: Any = None) -> None:
    """Table VI (its flights through `executor`) and, from its flights' telemetry, figures 6,
    7(d), 9(c) and 8."""
    out = res.out
    t6 = table6_runs(cfg, log, executor)
    res.emit("table6", table6(t6, cfg))
    tel = t6["telemetry"]
    if "setpoint" in tel and "proposed" in tel["setpoint"]:
        res.files.extend(fig6_forecast(tel["setpoint"]["proposed"], out / "fig6_forecast", cfg.figure_seconds))
    if "setpoint" in tel:
        res.files.extend(fig7d_errors(tel["setpoint"], out / "fig7d_errors", "setpoint", "Experiment I (setpoint)"))
    if "wind" in tel:
        res.files.extend(fig7d_errors(tel["wind"], out / "fig9c_errors_wind", "wind", "Experiment II (wind)"))
    if "ellipse" in tel:
        res.files.extend(fig8_ellipse(tel["ellipse"], out / "fig8_ellipse", cfg.figure_seconds))


def _experiments_head(res: _Results, which: list[str], cfg: ExperimentConfig, wall: float) -> str:
    """experiments.md's head: the command, the wall time [s] (in total and per part), the figures."""
    data = res.data
    figs = [f.name for f in res.files if f.suffix == ".png"]
    info = data.get("prediction_info", {})
    extra = []
    if "same_as_shipped" in info:
        extra.append(f"The model fitted here is {'identical to' if info['same_as_shipped'] else 'different from'} "
                     "the shipped assets/esn_default.npz.")
    return "\n".join([
        "# Paper tables regenerated in simulation",
        "",
        f"`amc experiments {' '.join(which) if len(which) < len(TABLES) else 'all'}"
        f"{' --quick' if cfg.mode == 'quick' else ''} --seeds {len(cfg.seeds)}"
        f"{'' if cfg.realism == 'ideal' else ' --realism ' + cfg.realism}`: {cfg.describe()}.",
        f"Wall time {wall:.0f} s ({', '.join(f'{k} {v:.0f} s' for k, v in data['timings_s'].items() if k != 'total')}).",
        *extra,
        "",
        "Figures (PNG, and SVG beside each): " + (", ".join(f"[{f}]({f}) ([SVG]({Path(f).stem}.svg))" for f in figs)
                                                  if figs else "none (they come with table6)"),
    ])


def run_experiments(which: Sequence[str], cfg: ExperimentConfig, out: Path | str, log: Log | None = None,
                    executor: Any = None) -> dict[str, Any]:
    """Run the chosen tables, write tableN.md / tableN.csv, the figures and experiments.md +
    results.json into `out`. Table VI's flights go through `executor` (console/studies/executor.py;
    default `cfg.workers` local processes). Returns the tables' data."""
    log = log or stderr_log()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    which = [w for w in TABLES if w in which]
    t_start = time.perf_counter()
    res = _Results(out, cfg)
    timings = res.data["timings_s"]
    if {"table3", "table4", "table5"} & set(which):
        t0 = time.perf_counter()
        _prediction_tables(res, which, cfg, log)
        timings["tables_3_5"] = time.perf_counter() - t0
    if "table6" in which:
        t0 = time.perf_counter()
        _table6_and_figures(res, cfg, log, executor)
        timings["table6"] = time.perf_counter() - t0
    if "table7" in which:
        t0 = time.perf_counter()
        res.emit("table7", table7(table7_runs(cfg, log), cfg))
        timings["table7"] = time.perf_counter() - t0
    wall = time.perf_counter() - t_start
    timings["total"] = wall
    head = _experiments_head(res, which, cfg, wall)
    (out / "experiments.md").write_text(head + "\n\n" + "\n\n".join(res.sections) + "\n")
    res.files.append(out / "experiments.md")
    res.data["files"] = [str(f) for f in res.files]
    from amc.console.run.runner import json_safe

    (out / "results.json").write_text(json.dumps(json_safe(res.data), indent=1, default=str) + "\n")
    log(f"done in {wall:.0f} s -> {out}")
    return res.data


def main_experiments(which: str = "all", quick: bool = False, out: str | None = None, seeds: int | None = None,
                     executor: str = "local", workers: int | None = None, address: str | None = None,
                     realism: str = "ideal") -> int:
    """`amc experiments`: returns the exit status (0, or 2 for an invalid option). Table VI's
    flights go through the executor `executor` names (local processes, `workers` of them, by
    default the ExperimentConfig's; or Ray, console/studies/executor.py); `realism` is the lab's
    profile of the Table VI/VII flights."""
    from amc.console.studies.executor import ExecutorError, make_executor

    if which != "all" and which not in TABLES:
        print(f"amc: error: experiments {which!r}: must be one of {', '.join(TABLES)}, all", file=sys.stderr)
        return 2
    if seeds is not None and not 1 <= seeds <= 50:
        print(f"amc: error: --seeds = {seeds!r}: must be an integer in [1, 50]", file=sys.stderr)
        return 2
    cfg = replace(quick_config(seeds) if quick else full_config(seeds), realism=realism)
    if workers is not None and executor == "local":
        cfg = replace(cfg, workers=workers)
    try:
        ex = make_executor(executor, cfg.workers if executor == "local" else workers, address)
    except ExecutorError as exc:
        print(f"amc: error: {exc}", file=sys.stderr)
        return 2
    try:   # an earlier output is never written over (console/paths.py)
        target, note = fresh_output(out or Path("runs") / (("experiments-quick" if quick else "experiments")
                                                            + ("" if realism == "ideal" else f"-{realism}")))
    except OutputPathError as exc:
        ex.close()
        print(f"amc: error: {exc}", file=sys.stderr)
        return 2
    if note:
        print(f"amc: {note}", file=sys.stderr)
    with ex:
        run_experiments(TABLES if which == "all" else (which,), cfg, target, executor=ex)
    print((target / "experiments.md").read_text())
    return 0


def smoke_config() -> ExperimentConfig:
    """The tests' configuration: seconds of sim per run, one seed, no oracle."""
    return replace(quick_config(1), mode="smoke", run_duration=6.0, metrics_start=2.0, stage_seconds=2.0,
                   timing_repeats=2, phase_seconds=1.0, phase_settle=2.0, oracle_seeds=0, learn_points=600,
                   learn_hyper_points=300)


__all__ += ["smoke_config"]
