"""`amc experiments`: the paper's Tables III-VII regenerated in simulation, each beside the
paper's figures (Markdown + CSV), and the figures 6, 7(d) and 8 as PNG.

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

import csv
import gc
import json
import math
import sys
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from amc.console.paths import OutputPathError, prepare_output
from amc.control.metrics import error_stats

__all__ = ["TABLES", "ExperimentConfig", "full_config", "quick_config", "run_experiments", "main_experiments",
           "PAPER_TABLE3", "PAPER_TABLE4", "PAPER_TABLE5", "PAPER_TABLE6_CM", "PAPER_TABLE7_CM"]

TABLES = ("table3", "table4", "table5", "table6", "table7")

# ---------------------------------------------------------------------------- the paper's figures
STAGES = (0.0, 0.2, 0.45, 0.7, 1.0, 1.2, 1.3, 1.5)
PAPER_TABLE3 = {  # "MSE" and STD [mm] at i = 20 per stage (rad/s) in STAGES order
    "ar": [(2.33, 1.63), (2.35, 1.08), (2.63, 1.46), (2.88, 1.52), (2.98, 2.63), (3.69, 2.08), (3.85, 1.88), (4.47, 2.87)],
    "gpr": [(1.05, 0.56), (1.14, 0.52), (1.11, 0.67), (1.14, 0.61), (1.07, 0.60), (1.39, 0.81), (1.44, 0.71), (1.74, 0.84)],
    "linearized": [(1.42, 1.07), (1.66, 0.79), (2.13, 1.02), (2.36, 1.31), (2.45, 1.82), (2.82, 1.49), (2.97, 1.01),
                   (3.13, 1.67)],
    "svr-linear": [(1.01, 0.57), (1.06, 0.51), (1.19, 0.69), (1.25, 0.68), (1.12, 0.67), (1.47, 0.86), (1.46, 0.82),
                   (1.49, 0.75)],
    "svr-rbf": [(9.27, 4.46), (8.24, 7.54), (0.23, 0.28), (0.18, 0.17), (0.18, 0.21), (0.64, 0.70), (5.75, 6.21),
                (9.82, 7.08)],
    "esn": [(0.92, 0.46), (1.09, 0.46), (1.08, 0.61), (1.15, 0.60), (1.11, 0.58), (1.50, 0.78), (1.39, 0.76), (1.44, 0.73)],
    "esn-rls": [(0.49, 0.33), (0.57, 0.31), (0.68, 0.46), (0.79, 0.43), (0.64, 0.42), (1.11, 0.59), (0.88, 0.53),
                (0.92, 0.48)],
}
PAPER_TABLE4 = {  # min, mean, max [ms] for one second of data
    "esn": (0.88, 0.99, 1.17), "esn-rls": (4.53, 4.65, 4.95), "ar": (8.36, 8.56, 8.9), "gpr": (28.84, 29.26, 30.07),
    "svr-linear": (80.30, 83.08, 86.06), "svr-rbf": (86.21, 86.86, 87.26), "linearized": (6.29, 6.78, 7.84),
}
PAPER_TABLE5 = {  # x, y, z [mm], roll, pitch, yaw [deg] at 1.5 rad/s
    5: (0.49, 0.38, 0.21, 0.46, 0.22, 0.23), 10: (0.63, 0.53, 0.31, 0.55, 0.29, 0.26),
    15: (0.79, 0.65, 0.39, 0.58, 0.32, 0.28), 20: (0.99, 0.78, 0.47, 0.59, 0.33, 0.30),
}
PAPER_TABLE6_CM = {  # kappa, mu, sigma [cm]
    "setpoint": {"proposed": (2.08, 0.70, 0.36), "baseline1": (5.33, 2.82, 0.90), "baseline2": (6.00, 1.53, 0.91)},
    "ellipse": {"proposed": (3.74, 1.10, 0.88), "baseline1": (14.03, 7.86, 4.01), "baseline2": (11.52, 4.10, 2.46)},
    "wind": {"proposed": (3.51, 1.29, 0.75), "baseline1": (7.07, 2.86, 1.37), "baseline2": (10.72, 2.70, 2.57)},
}
PAPER_TABLE6_IMPROVEMENT = {  # kappa, mu, sigma [%] exactly as the paper prints them (its rounding)
    "setpoint": {"baseline1": (61, 76, 60), "baseline2": (66, 55, 61)},
    "ellipse": {"baseline1": (73, 86, 78), "baseline2": (68, 73, 62)},
    "wind": {"baseline1": (51, 55, 46), "baseline2": (68, 52, 71)},
}
PAPER_TABLE7_CM = {  # phase: (UAV kappa, mu, sigma), (EE kappa, mu, sigma) [cm]. The extracted table's
    # row labels are garbled; its 14 rows are read as UAV / end-effector pairs of phases I..VII in order.
    "I": ((4.83, 1.94, 0.88), (1.87, 0.77, 0.35)), "II": ((5.15, 2.17, 1.11), (2.41, 0.85, 0.43)),
    "III": ((4.78, 2.59, 0.94), (2.84, 1.00, 0.44)), "IV": ((6.28, 3.75, 1.44), (2.25, 0.92, 0.46)),
    "V": ((4.78, 2.42, 0.84), (1.86, 0.93, 0.41)), "VI": ((5.14, 2.24, 1.23), (2.00, 0.65, 0.32)),
    "VII": ((5.82, 2.04, 0.85), (1.87, 0.82, 0.34)),
}

PREDICTOR_LABELS = {"ar": "AR", "gpr": "GPR", "linearized": "Model linearization", "svr-linear": "SVR (Linear)",
                    "svr-rbf": "SVR (Rbf)", "esn": "ESN", "esn-rls": "ESN-RLS", "none": "none (pose held)"}
TABLE3_ORDER = ("ar", "gpr", "linearized", "svr-linear", "svr-rbf", "esn", "esn-rls", "none")
EXTRA_PREDICTORS = ("gpr", "svr-linear", "svr-rbf")
"""Paper predictors run only when scikit-learn is installed and a predictor of that name is registered."""

T6_MISSIONS = (("setpoint", "Experiment I setpoint"), ("ellipse", "Experiment I ellipse"),
               ("wind", "Experiment II setpoint (wind)"))
T6_ROWS = (  # key, label, controller, predictor (the baselines ignore forecasts: 'none' runs them cheapest)
    ("proposed", "Proposed (MPC + ESN-RLS)", "mpc", "esn-rls"),
    ("baseline1", "Baseline I", "baseline1", "none"),
    ("baseline2", "Baseline II", "baseline2", "none"),
    ("mpc-none", "MPC + none (no prediction)", "mpc", "none"),
    ("mpc-oracle", "MPC + oracle (non-causal)", "mpc", "oracle"),
)
HORIZONS = (5, 10, 15, 20)


# ---------------------------------------------------------------------------- configuration
@dataclass(frozen=True)
class ExperimentConfig:
    """How big the experiments are."""

    mode: str
    seeds: tuple[int, ...]
    """Sim seeds of every Table VI / VII cell."""
    run_duration: float | None
    """Duration of the Experiment I/II runs [s]; None: the missions' own (40 s)."""
    metrics_start: float | None
    """Start of their metrics window [s]; None: the missions' own (10 s)."""
    stage_seconds: float
    """Seconds per rate stage of the Table III-V collection flights (over both planes)."""
    collect_seed: int
    """Sim seed of the collection flights (the second plane uses collect_seed + 1)."""
    train: bool
    """Fit the ESN/AR model on the training stages of the flights (else: the shipped model)."""
    timing_repeats: int
    """Table IV repeats of 500 ticks."""
    phase_seconds: float
    """Gain-schedule phase length [s] (the paper's and the mission's: 10)."""
    phase_settle: float
    """Start of the first gain-schedule phase [s] (the mission's: 10)."""
    oracle_seeds: int
    """How many of the seeds also fly MPC + oracle (it simulates 20 ticks ahead every tick: slow)."""
    missions: tuple[str, ...] = tuple(m for m, _ in T6_MISSIONS)
    figure_seconds: float = 4.0
    """Length of the time windows drawn in Figs. 6 and 8 [s]."""
    learn_points: int = 3000
    """GPR / SVR: training ticks kept (seeded subsample of the training stages) [-]."""
    learn_hyper_points: int = 500
    """GPR: ticks of those on which the kernel hyperparameters are optimised [-]."""
    workers: int = 2
    """Processes that fly the Table VI runs side by side (as `amc run --trials` does); 1: in this
    process. The runs are independent and seeded: the tables do not depend on it."""

    def describe(self) -> str:
        runs = ("the missions' own duration (40 s), metrics from 10 s" if self.run_duration is None
                else f"{self.run_duration:g} s runs, metrics from {self.metrics_start:g} s")
        model = ("ESN/AR model fitted on the flights' training stages (0.45-1.2 rad/s)" if self.train
                 else "the shipped model assets/esn_default.npz (no training)")
        return (f"mode **{self.mode}**; seeds {list(self.seeds)} (oracle: the first {self.oracle_seeds}); "
                f"Tables VI: {runs}, {self.workers} run(s) at a time; "
                f"Table VII: phases of {self.phase_seconds:g} s from {self.phase_settle:g} s; "
                f"Tables III-V: collection flights of {self.stage_seconds:g} s per stage (both planes), "
                f"sim seeds {self.collect_seed}/{self.collect_seed + 1}, {model}; GPR/SVR (if scikit-learn is "
                f"installed) fitted on {self.learn_points} ticks of the training stages; "
                f"Table IV: {self.timing_repeats} repeats")


def full_config(seeds: int | None = None) -> ExperimentConfig:
    """The missions as shipped, 3 seeds, model fitted from 30 s stages (the `amc train` default)."""
    n = 3 if seeds is None else seeds
    return ExperimentConfig(mode="full", seeds=tuple(range(n)), run_duration=None, metrics_start=None,
                            stage_seconds=30.0, collect_seed=0, train=True, timing_repeats=20, phase_seconds=10.0,
                            phase_settle=10.0, oracle_seeds=n)


def quick_config(seeds: int | None = None) -> ExperimentConfig:
    """Minutes, not a quarter of an hour: 20 s runs, 2 seeds (oracle on one), 8 s stages, the shipped
    model, 4 s gain-schedule phases."""
    n = 2 if seeds is None else seeds
    return ExperimentConfig(mode="quick", seeds=tuple(range(n)), run_duration=20.0, metrics_start=5.0,
                            stage_seconds=8.0, collect_seed=100, train=False, timing_repeats=10, phase_seconds=4.0,
                            phase_settle=5.0, oracle_seeds=1)


# ---------------------------------------------------------------------------- helpers
Log = Callable[[str], None]


def _stderr_log() -> Log:
    t0 = time.perf_counter()

    def log(msg: str) -> None:
        sys.stderr.write(f"[{time.perf_counter() - t0:6.0f} s] {msg}\n")
        sys.stderr.flush()

    return log


def _f(v: Any, digits: int = 2) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    return f"{v:.{digits}f}"


def _mean_spread(values: Sequence[float]) -> tuple[float, float]:
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], float)
    if v.size == 0:
        return math.nan, math.nan
    return float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else math.nan


def _pm(mean: float, spread: float, digits: int = 2) -> str:
    if not math.isfinite(mean):
        return "—"
    return f"{mean:.{digits}f}" + (f" ± {spread:.{digits}f}" if math.isfinite(spread) else "")


def _md_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def _write_csv(path: Path, header: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for r in rows:
            w.writerow(["" if (isinstance(c, float) and not math.isfinite(c)) else
                        (round(c, 6) if isinstance(c, float) else c) for c in r])


def _improvement(baseline: float, proposed: float) -> float:
    """The paper's "↑ x %": how much lower the proposed figure is, relative to the baseline's."""
    return 100.0 * (baseline - proposed) / baseline if baseline and math.isfinite(baseline) else math.nan


def _extras_status() -> dict[str, str]:
    """Why each of GPR / SVR is or is not run."""
    from amc.console.registry import PREDICTORS

    try:
        import sklearn  # noqa: F401
        have = True
    except ImportError:
        have = False
    out = {}
    for name in EXTRA_PREDICTORS:
        if not have:
            out[name] = "not run: scikit-learn is not installed (pip install '.[experiments]')"
        elif name not in PREDICTORS:
            out[name] = f"not run: no '{name}' predictor is registered in control/predict/registry.py"
        else:
            out[name] = "run"
    return out


# ---------------------------------------------------------------------------- Tables III-V
def prediction_study(cfg: ExperimentConfig, replay_needed: bool, log: Log) -> dict[str, Any]:
    """Collect the circle flights, (fit the model,) replay every predictor, time them."""
    from amc.console.studies.train import collect, default_builders, fit_model, prepare_flights
    from amc.control.predict.base import PredictorContext
    from amc.control.predict.esn import ESNHyper, ESNModel, default_model_path

    t0 = time.perf_counter()
    log(f"Tables III-V: collecting the circle flights ({cfg.stage_seconds:g} s per stage, seed {cfg.collect_seed})")
    flights = collect(cfg.stage_seconds, cfg.collect_seed)
    dt = round(float(flights[0].arrays["t"][1] - flights[0].arrays["t"][0]) * 1e6) / 1e6
    shipped = ESNModel.load(default_model_path())
    info: dict[str, Any] = {"collect_s": time.perf_counter() - t0, "ticks": [len(f) for f in flights]}
    prep = prepare_flights(flights, dt, 15.0, 40)  # features of fit_model's defaults, once for every fit
    if cfg.train:
        log("Tables III-V: fitting the ESN readout and the AR model on the training stages")
        model = fit_model(flights, ESNHyper(seed=cfg.collect_seed), dt,
                          meta={"stage_seconds": cfg.stage_seconds, "seed": cfg.collect_seed}, prepared=prep)
        info["model"] = f"fitted on these flights' training stages ({cfg.stage_seconds:g} s stages)"
        info["same_as_shipped"] = bool(np.array_equal(model.w_out, shipped.w_out))
    else:
        model = shipped
        info["model"] = "shipped assets/esn_default.npz (" + str(shipped.meta.get("command", "amc train")) + ")"
    builders = default_builders(model, dt)
    status = _extras_status()
    ctx = PredictorContext(dt=dt)
    learned = fit_learned_predictors([n for n in EXTRA_PREDICTORS if status[n] == "run"], prep, cfg, log)
    if learned:
        from amc.control.predict.learned import LearnedConfig, LearnedPredictor

        for name, lm in learned.items():
            builders[name] = (lambda lm=lm: LearnedPredictor(lm.kind, LearnedConfig(), ctx, lm))
    info["extras"] = status
    info["learned"] = {name: {k: v for k, v in lm.meta.items() if k != "support_vectors"} for name, lm in learned.items()}
    out: dict[str, Any] = {"info": info, "dt": dt, "learned": learned}
    if replay_needed:
        t1 = time.perf_counter()
        out["replay"] = replay(flights, builders, log)
        info["replay_s"] = time.perf_counter() - t1
    t2 = time.perf_counter()
    log("Table IV: timing 500-tick blocks of update + forecast")
    out["timing"] = time_predictors(flights, builders, cfg.timing_repeats)
    info["timing_s"] = time.perf_counter() - t2
    return out


def fit_learned_predictors(names: Sequence[str], prep: Any, cfg: ExperimentConfig, log: Log) -> dict[str, Any]:
    """Fit the GPR / SVR predictors (control/predict/learned.py) on the training stages of the
    prepared flights (console/studies/train.py's `prepare_flights`: the features, poses and training masks the
    ESN is fitted on). Returns {name: LearnedModel}; the fit time is in each model's meta."""
    from amc.control.predict.learned import LearnedHyper, fit_learned

    hyper = LearnedHyper(points=cfg.learn_points, hyper_points=min(cfg.learn_hyper_points, cfg.learn_points),
                         seed=cfg.collect_seed)
    out = {}
    for name in names:
        t0 = time.perf_counter()
        model = fit_learned(name, prep.feats, prep.poses, prep.train_masks, hyper)
        model.meta["fit_s"] = round(time.perf_counter() - t0, 1)
        log(f"Tables III-V: fitted {name} on {min(cfg.learn_points, model.meta['training_ticks'])} of "
            f"{model.meta['training_ticks']} training ticks ({model.meta['fit_s']:.0f} s)")
        out[name] = model
    return out


def replay(flights: list[Any], builders: dict[str, Callable[[], Any]], log: Log) -> dict[str, Any]:
    """Every predictor through every pass, forecasting on every usable tick; errors against the
    true pose h ticks later. Returns {predictor: {"stage": (K,), "d_pos": (K, 4, 3) [m],
    "d_rpy": (K, 4, 3) [rad]}} (forecast - truth, yaw wrapped)."""
    from amc.console.run.runner import quats_to_euler
    from amc.control.frames import mats_to_euler

    hmax = max(HORIZONS)
    rows = np.array(HORIZONS) - 1
    acc: dict[str, dict[str, list[np.ndarray]]] = {}
    for f in flights:
        n = len(f)
        ask = f.usable() & (np.arange(n) + hmax < n)
        idx = np.nonzero(ask)[0]
        tgt = idx[:, None] + np.array(HORIZONS)[None, :]
        true_pos = f.arrays["true_pos"][tgt]
        true_rpy = quats_to_euler(f.arrays["true_quat"])[tgt]
        stage = f.stage_index()[idx]
        meas = [f.measurement(i) for i in range(n)]
        for name, build in builders.items():
            log(f"  replay {name} over the {f.plane} pass ({n} ticks)")
            pred = build()
            pred.reset(meas[0])
            fc_pos = np.empty((len(idx), len(rows), 3))
            fc_rot = np.empty((len(idx), len(rows), 3, 3))
            j = 0
            for i in range(n):
                pred.update(meas[i])
                if ask[i]:
                    fc = pred.forecast(hmax)
                    fc_pos[j] = fc.pos[rows]
                    fc_rot[j] = fc.rot[rows]
                    j += 1
            d_rpy = mats_to_euler(fc_rot) - true_rpy
            d_rpy = (d_rpy + math.pi) % (2 * math.pi) - math.pi
            a = acc.setdefault(name, {"stage": [], "d_pos": [], "d_rpy": []})
            a["stage"].append(stage)
            a["d_pos"].append(fc_pos - true_pos)
            a["d_rpy"].append(d_rpy)
    return {name: {k: np.concatenate(v) for k, v in a.items()} for name, a in acc.items()}


def time_predictors(flights: list[Any], builders: dict[str, Callable[[], Any]], repeats: int,
                    block: int = 500) -> dict[str, list[float]]:
    """Wall time [ms] of `block` ticks of update + 20-step forecast, per repeat, on recorded
    measurements (the predictor is reset, untimed, at the start of each block)."""
    f = flights[-1]
    n = len(f)
    meas = [f.measurement(i) for i in range(n)]
    span = max(1, n - block)
    out: dict[str, list[float]] = {}
    for name, build in builders.items():
        pred = build()
        times = []
        gc.collect()
        gc.disable()
        try:
            for r in range(repeats + 1):  # the first block warms the caches up and is not counted
                start = (r * block) % span
                pred.reset(meas[start])
                t0 = time.perf_counter_ns()
                for i in range(start, min(n, start + block)):
                    pred.update(meas[i])
                    pred.forecast(20)
                if r > 0:
                    times.append((time.perf_counter_ns() - t0) * 1e-6)
        finally:
            gc.enable()
        out[name] = times
    return out


def table3(study: dict[str, Any]) -> tuple[str, list[str], list[list[Any]], dict[str, Any]]:
    from amc.console.studies.train import TRAIN_RATES

    rep = study.get("replay", {})
    j = HORIZONS.index(20)
    header = ["method", "stage [rad/s]", "split", "paper 'MSE' [mm]", "paper STD [mm]", "ours mean [mm]",
              "ours std [mm]", "samples", "note"]
    rows: list[list[Any]] = []
    data: dict[str, Any] = {}
    extras = study["info"]["extras"]
    for name in TABLE3_ORDER:
        paper = PAPER_TABLE3.get(name)
        for k, rate in enumerate(STAGES):
            split = "training" if rate in TRAIN_RATES else "testing"
            pm, ps = paper[k] if paper else (math.nan, math.nan)
            if name in rep:
                r = rep[name]
                sel = r["stage"] == k
                e = np.linalg.norm(r["d_pos"][sel, j], axis=1) * 1000.0
                mean = float(e.mean()) if e.size else math.nan
                std = float(e.std(ddof=1)) if e.size > 1 else math.nan
                rows.append([PREDICTOR_LABELS[name], f"{rate:g}", split, pm, ps, mean, std, int(e.size), ""])
                data.setdefault(name, {})[f"{rate:g}"] = {"mean_mm": mean, "std_mm": std, "n": int(e.size)}
            else:
                note = extras.get(name, "not run")
                rows.append([PREDICTOR_LABELS[name], f"{rate:g}", split, pm, ps, math.nan, math.nan, 0, note])
    # Markdown: one line per method, stages across, "paper / ours" per cell
    md_header = ["method"] + [f"{r:g}{' (train)' if r in TRAIN_RATES else ''}" for r in STAGES]
    md_rows = []
    for name in TABLE3_ORDER:
        paper = PAPER_TABLE3.get(name)
        cells = [PREDICTOR_LABELS[name]]
        if name not in rep:
            cells += [(f"{paper[k][0]:.2f}/{paper[k][1]:.2f}" if paper else "—") + " · not run" for k in range(len(STAGES))]
        else:
            for k, rate in enumerate(STAGES):
                d = data[name][f"{rate:g}"]
                p = f"{paper[k][0]:.2f}/{paper[k][1]:.2f}" if paper else "—"
                cells.append(f"{p} · **{_f(d['mean_mm'])}/{_f(d['std_mm'])}**")
        md_rows.append(cells)
    notes = [f"- {PREDICTOR_LABELS[n]}: {extras[n]}" for n in EXTRA_PREDICTORS if extras.get(n) != "run"]
    learned = study["info"].get("learned", {})
    for n, d in learned.items():
        what = d.get("kernel") or (f"{d['support_union']} support vectors" if "support_union" in d else "linear kernel")
        notes.append(f"- {PREDICTOR_LABELS[n]}: fitted here with scikit-learn ({d['fit_s']:.1f} s) on {d['points']} of the "
                     f"{d['training_ticks']} training-stage ticks of these flights (seeded subsample); {what}.")
    if learned:
        notes.append("- GPR / SVR regress the increments 1..20 ahead on the same measured-state features as the ESN, "
                     "without a reservoir (control/predict/learned.py). Their training-stage columns are in-sample"
                     + (", while the ESN here is the shipped model, fitted on other flights." if "shipped" in
                        study["info"]["model"] else ", as the ESN's are."))
    md = "\n".join([
        "## Table III: UAV motion prediction at i = 20 ahead, per rate stage [mm]",
        "",
        "Each cell: paper 'MSE'/STD · **ours mean/std**. The paper's 'MSE' is in mm and behaves like a mean "
        "error, so ours is defined explicitly: the **mean Euclidean error** ||P̂_b(t+20|t) − P_b(t+20)|| of the "
        "UAV position forecast 20 ticks (40 ms) ahead against the *true* position, and the standard deviation of "
        "that error, over every usable tick of the stage (both planes). Predictors replayed tick by tick through "
        "their online code path over the circle collection flights (ESN-RLS adapting from the offline weights "
        f"along each pass). Model: {study['info']['model']}.",
        "",
        _md_table(md_header, md_rows),
        "",
        *notes,
    ])
    return md, header, rows, data


def table4(study: dict[str, Any]) -> tuple[str, list[str], list[list[Any]], dict[str, Any]]:
    timing = study["timing"]
    extras = study["info"]["extras"]
    header = ["method", "paper min [ms]", "ours min [ms]", "paper mean [ms]", "ours mean [ms]", "paper max [ms]",
              "ours max [ms]", "repeats", "note"]
    rows, md_rows, data = [], [], {}
    for name in ("esn", "esn-rls", "ar", "gpr", "svr-linear", "svr-rbf", "linearized", "none"):
        p = PAPER_TABLE4.get(name, (math.nan,) * 3)
        t = timing.get(name)
        if t:
            o = (min(t), float(np.mean(t)), max(t))
            note = ""
            data[name] = {"min_ms": o[0], "mean_ms": o[1], "max_ms": o[2], "repeats": len(t)}
        else:
            o = (math.nan,) * 3
            note = extras.get(name, "not run")
        rows.append([PREDICTOR_LABELS[name], p[0], o[0], p[1], o[1], p[2], o[2], len(t or []), note])
        md_rows.append([PREDICTOR_LABELS[name], _f(p[0]), f"**{_f(o[0])}**", _f(p[1]), f"**{_f(o[1])}**", _f(p[2]),
                        f"**{_f(o[2])}**", note])
    learned = study["info"].get("learned", {})
    sizes = [f"{PREDICTOR_LABELS[n]} {learned[n][k]} {what}" for n, k, what in
             (("gpr", "points", "kernel centres"), ("svr-rbf", "support_union", "support vectors")) if n in learned]
    learned_note = ("" if not learned else
                    " GPR / SVR: our numpy evaluation of the fitted models, no scikit-learn call per tick"
                    + (f" ({', '.join(sizes)})" if sizes else "") + "; a linear kernel collapses to one weight "
                    "matrix, so our SVR (Linear) is a matrix-vector product where the paper's LIBSVM sums over its "
                    "support vectors.")
    md = "\n".join([
        "## Table IV: computation time to estimate the UAV motion for one second of data [ms]",
        "",
        "Ours: wall time of 500 ticks (1 s at 500 Hz) of `update` + 20-step `forecast` on recorded measurements, "
        "one Python process on a shared 2-core machine (numpy), min/mean/max over the repeats; the paper's: "
        "MATLAB on an i7-12700H. The non-causal oracle (it simulates the lab 20 ticks ahead) is not a "
        "predictor one could deploy and is not timed here." + learned_note,
        "",
        _md_table(["method", "paper min", "**ours min**", "paper mean", "**ours mean**", "paper max", "**ours max**",
                   "note"], md_rows),
    ])
    return md, header, rows, data


def table5(study: dict[str, Any]) -> tuple[str, list[str], list[list[Any]], dict[str, Any]]:
    rep = study.get("replay", {})
    k = STAGES.index(1.5)
    names = ["X [mm]", "Y [mm]", "Z [mm]", "Roll [deg]", "Pitch [deg]", "Yaw [deg]"]
    header = ["predictor", "N"] + [f"paper {c}" for c in names] + [f"ours {c}" for c in names]
    rows, md_rows, data = [], [], {}
    for name in ("esn-rls", "esn"):
        if name not in rep:
            continue
        r = rep[name]
        sel = r["stage"] == k
        for j, h in enumerate(HORIZONS):
            pos = np.mean(np.abs(r["d_pos"][sel, j]), axis=0) * 1000.0
            rpy = np.degrees(np.mean(np.abs(r["d_rpy"][sel, j]), axis=0))
            ours = [*pos.tolist(), *rpy.tolist()]
            paper = list(PAPER_TABLE5[h])
            rows.append([name, h, *paper, *ours])
            data.setdefault(name, {})[str(h)] = ours
            if name == "esn-rls":
                md_rows.append([f"N = {h}"] + [f"{p:.2f} · **{o:.3f}**" for p, o in zip(paper, ours)])
    esn_rows = [[f"N = {h}"] + [f"{v:.3f}" for v in data["esn"][str(h)]] for h in HORIZONS] if "esn" in data else []
    diff_rows = []
    if "esn" in data and "esn-rls" in data:       # on both fast test stages (the target)
        for rate in DIFF_STAGES:
            sel = rep["esn-rls"]["stage"] == STAGES.index(rate)
            diff = paired_mae_difference(rep["esn-rls"]["d_pos"][sel], rep["esn"]["d_pos"][sel], block=BOOTSTRAP_BLOCK)
            data.setdefault("esn-rls_minus_esn_um", {})[f"{rate:g}"] = \
                {str(h): diff[j].tolist() for j, h in enumerate(HORIZONS)}
            diff_rows += [[f"{rate:g}", f"N = {h}"] + [f"{d:+.2f} [{lo:+.2f}, {hi:+.2f}]" for d, lo, hi in diff[j]]
                          for j, h in enumerate(HORIZONS)]
    md = "\n".join([
        "## Table V: mean absolute forecast error per axis, 1.5 rad/s stage",
        "",
        "Each cell: paper · **ours (ESN-RLS)**; position of the UAV in the world frame [mm], attitude "
        "roll/pitch/yaw [deg], against the true pose N ticks later (N = 20: 40 ms ahead). The paper's title "
        "says 'using ESN model' and its text reads it as the learned predictor's; ESN without RLS below.",
        "",
        _md_table(["horizon"] + names, md_rows),
        "",
        "ESN (fixed readout), ours:",
        "",
        _md_table(["horizon"] + names, esn_rows) if esn_rows else "(not run)",
        "",
        f"ESN-RLS minus ESN, position MAE [µm] with a 95 % paired block-bootstrap interval ({BOOTSTRAP_BLOCK} "
        "ticks per block: forecast errors are correlated over many ticks); an interval that contains 0 "
        "is no difference this stage can resolve:",
        "",
        _md_table(["stage [rad/s]", "horizon", "X [µm]", "Y [µm]", "Z [µm]"], diff_rows) if diff_rows else "(not run)",
    ])
    return md, header, rows, data


BOOTSTRAP_BLOCK = 500
"""Block length of the paired bootstrap in Table V [ticks] (1 s at 500 Hz)."""
DIFF_STAGES = (1.3, 1.5)
"""Test stages [rad/s] on which Table V compares ESN-RLS with ESN, with intervals."""


def paired_mae_difference(a: np.ndarray, b: np.ndarray, block: int = BOOTSTRAP_BLOCK, resamples: int = 2000,
                          seed: int = 0) -> np.ndarray:
    """MAE(a) - MAE(b) per horizon and axis with a 95 % moving-block bootstrap interval, for
    forecast errors a, b of shape (K, H, 3) [m] made on the same K ticks (paired), in [µm].
    Returns (H, 3, 3): [difference, low, high] per horizon and axis (NaN without samples). Blocks
    of consecutive ticks keep the errors' correlation in time (shortened to K / 20 on a short
    stage); seeded, so the table is reproducible."""
    d = (np.abs(a) - np.abs(b)) * 1e6                        # (K, H, 3) per-tick difference [µm]
    k = len(d)
    if k == 0:
        return np.full(d.shape[1:] + (3,), math.nan)
    block = max(1, min(block, k // 20))                      # at least 20 blocks: a short stage gets short blocks
    starts = np.arange(k - block + 1)
    csum = np.concatenate([np.zeros((1,) + d.shape[1:]), np.cumsum(d, axis=0)])
    block_sums = csum[starts + block] - csum[starts]         # (k - block + 1, H, 3)
    per = -(-k // block)                                     # blocks per resample: about K ticks
    rng = np.random.default_rng(seed)
    boot = np.empty((resamples,) + d.shape[1:])
    for i in range(0, resamples, 64):                        # in chunks: (64, per, H, 3) at a time
        picks = rng.integers(0, len(starts), size=(min(64, resamples - i), per))
        boot[i: i + len(picks)] = block_sums[picks].sum(axis=1) / (per * block)
    lo, hi = np.percentile(boot, [2.5, 97.5], axis=0)
    return np.stack([d.mean(axis=0), lo, hi], axis=-1)


# ---------------------------------------------------------------------------- Tables VI, VII
def _overrides(cfg: ExperimentConfig, seed: int) -> list[str]:
    out = [f"seed={seed}"]
    if cfg.run_duration is not None:
        out += [f"duration={cfg.run_duration!r}", f"metrics.start={cfg.metrics_start!r}"]
    return out


def _fly(mission_name: str, overrides: list[str], controller: str, predictor: str) -> tuple[dict[str, Any], Any]:
    from amc.console.mission.schema import load_mission, resolve_mission
    from amc.console.run.runner import Runner

    mission = load_mission(resolve_mission(mission_name), overrides)
    runner = Runner(mission, controller=controller, predictor=predictor)
    result = runner.run()
    return result.metrics, runner


def _keep_telemetry(runner: Any) -> dict[str, np.ndarray]:
    a = runner.telemetry.trimmed()
    keep = ("t", "ee_ref", "ee_pos", "uav_pos", "forecast_pos")
    m = runner.mission
    out = {k: a[k].copy() for k in keep}
    out["hover"] = np.asarray(m.hover, float)
    out["window"] = np.array([m.metrics.start, m.metrics_end])
    return out


def _t6_flight(job: tuple[str, list[str], str, str, bool]) -> tuple[dict[str, Any], dict[str, np.ndarray] | None, float]:
    """One Table VI run (a worker's job): (kept metrics, telemetry if asked, wall seconds)."""
    mname, overrides, ctrl, pred, want_telemetry = job
    t0 = time.perf_counter()
    metrics, runner = _fly(mname, overrides, ctrl, pred)
    keep = {k: metrics[k] for k in ("status", "seed", "ee_mm", "uav_mm", "prediction_mm", "timing_us",
                                    "sim_time_s", "wall_time_s", "predictor_causal") if k in metrics}
    if metrics["status"] != "ok":
        keep["reason"] = metrics.get("reason", "")
    return keep, (_keep_telemetry(runner) if want_telemetry else None), time.perf_counter() - t0


def table6_runs(cfg: ExperimentConfig, log: Log) -> dict[str, Any]:
    """Fly every Table VI cell, `cfg.workers` runs at a time; keep the first seed's telemetry for
    the figures."""
    from amc.console.studies.trials import in_workers

    cells: list[tuple[str, str, str]] = []   # (mission, row key, label) per job
    jobs: list[tuple[str, list[str], str, str, bool]] = []
    for mname in cfg.missions:
        for key, label, ctrl, pred in T6_ROWS:
            for seed in (cfg.seeds[: cfg.oracle_seeds] if pred == "oracle" else cfg.seeds):
                cells.append((mname, key, label))
                jobs.append((mname, _overrides(cfg, seed), ctrl, pred, seed == cfg.seeds[0]))
    # the slow oracle runs first, so that the two workers finish together
    order = sorted(range(len(jobs)), key=lambda i: jobs[i][3] != "oracle")
    done: dict[int, tuple[dict[str, Any], dict[str, np.ndarray] | None, float]] = {}

    def note(i: int, r: tuple[dict[str, Any], Any, float]) -> None:
        done[i] = r
        mname, _, label = cells[i]
        log(f"Table VI: {mname} {label} seed {r[0]['seed']}: {r[0]['status']}, EE mu {r[0]['ee_mm']['mu']:.2f} mm "
            f"({r[2]:.0f} s)")

    for j, r in in_workers(_t6_flight, [jobs[i] for i in order], cfg.workers):
        note(order[j], r)   # logged as each run ends
    runs: dict[str, dict[str, list[dict[str, Any]]]] = {}
    telemetry: dict[str, dict[str, dict[str, np.ndarray]]] = {}
    for i, (mname, key, _) in enumerate(cells):   # in the table's order, whatever the workers did
        keep, tel, _ = done[i]
        runs.setdefault(mname, {}).setdefault(key, []).append(keep)
        if tel is not None:
            telemetry.setdefault(mname, {})[key] = tel
    return {"runs": runs, "telemetry": telemetry}


def _cell(runs: list[dict[str, Any]], body: str, index: str) -> tuple[float, float]:
    return _mean_spread([r[body][index] for r in runs if r["status"] == "ok"])


def table6(t6: dict[str, Any], cfg: ExperimentConfig) -> tuple[str, list[str], list[list[Any]], dict[str, Any]]:
    runs = t6["runs"]
    header = ["experiment", "method", "paper kappa [mm]", "ours kappa mean [mm]", "ours kappa spread [mm]",
              "paper mu [mm]", "ours mu mean [mm]", "ours mu spread [mm]", "paper sigma [mm]",
              "ours sigma mean [mm]", "ours sigma spread [mm]", "paper kappa/mu/sigma improvement [%]",
              "ours kappa/mu/sigma improvement [%]", "ours UAV mu mean [mm]", "seeds ok", "seeds"]
    rows: list[list[Any]] = []
    md_rows: list[list[str]] = []
    data: dict[str, Any] = {}
    titles = dict(T6_MISSIONS)
    for mname in cfg.missions:
        cells = runs.get(mname, {})
        paper = PAPER_TABLE6_CM.get(mname, {})
        stats = {key: {i: _cell(cells.get(key, []), "ee_mm", i) for i in ("kappa", "mu", "sigma")}
                 for key, *_ in T6_ROWS}
        for key, label, _, _ in T6_ROWS:
            rs = cells.get(key, [])
            if not rs:
                continue
            s = stats[key]
            p = tuple(10.0 * v for v in paper[key]) if key in paper else (math.nan,) * 3
            imp_paper = list(PAPER_TABLE6_IMPROVEMENT.get(mname, {}).get(key, ()))
            imp_ours = ([_improvement(s[i][0], stats["proposed"][i][0]) for i in ("kappa", "mu", "sigma")]
                        if key.startswith("baseline") else [])
            uav = _cell(rs, "uav_mm", "mu")
            ok = sum(r["status"] == "ok" for r in rs)
            rows.append([titles[mname], label, p[0], *s["kappa"], p[1], *s["mu"], p[2], *s["sigma"],
                         "/".join(f"{v:.0f}" for v in imp_paper), "/".join(f"{v:.0f}" for v in imp_ours),
                         uav[0], ok, len(rs)])
            data.setdefault(mname, {})[key] = {"ee_mm": {i: {"mean": s[i][0], "spread": s[i][1]} for i in s},
                                               "uav_mu_mm": uav[0], "seeds_ok": ok, "seeds": len(rs),
                                               "improvement_pct": imp_ours, "paper_improvement_pct": imp_paper}

            def cell(j: int, idx: str) -> str:
                txt = _pm(*s[idx])
                if imp_ours:
                    txt += f" ↑{imp_ours[j]:.0f}%"
                ptxt = _f(p[j]) + (f" ↑{imp_paper[j]:.0f}%" if imp_paper else "")
                return f"{ptxt} · **{txt}**"

            md_rows.append([titles[mname] if key == "proposed" else "", label, cell(0, "kappa"), cell(1, "mu"),
                            cell(2, "sigma"), _f(uav[0], 1), f"{ok}/{len(rs)}"])
    aborted = [f"- {titles[m]}, {k}, seed {r['seed']}: {r.get('reason', r['status'])}"
               for m, cells in runs.items() for k, rs in cells.items() for r in rs if r["status"] != "ok"]
    md = "\n".join([
        "## Table VI: end-effector tracking, Experiments I and II [mm]",
        "",
        "Each cell: paper (cm × 10) · **ours, mean ± spread (sample std) over the seeds**. ↑x% as the paper "
        "prints it: how much lower the proposed figure is than the baseline's, (baseline − proposed) / baseline, "
        "on the means. Baselines fly with predictor 'none' (they use no forecast). MPC + none and MPC + oracle "
        "are not in the paper: the first removes the prediction, the second is **non-causal** (it simulates the "
        "lab's future: an upper bound on what prediction can give, not a deployable method). UAV μ: the UAV's "
        "distance from its hover setpoint.",
        "",
        _md_table(["experiment", "method", "κ", "μ", "σ", "UAV μ (ours)", "seeds ok"], md_rows),
        "",
        *(["Aborted runs (left out of the statistics):", *aborted] if aborted else []),
    ])
    return md, header, rows, data


def _phase_windows(m: Any) -> list[tuple[str, float, float, float, float]]:
    phases = sorted(m.gain_schedule, key=lambda p: p.start)
    out = []
    for i, p in enumerate(phases):
        end = phases[i + 1].start if i + 1 < len(phases) else m.duration
        out.append((p.label or str(i + 1), p.start, end, p.translational, p.rotational))
    return out


def table7_runs(cfg: ExperimentConfig, log: Log) -> dict[str, Any]:
    from amc.console.mission.schema import load_mission, resolve_mission
    from amc.console.run.runner import Runner

    base = load_mission(resolve_mission("gain-schedule"))
    n = len(base.gain_schedule)
    out: dict[str, Any] = {"segments": [], "runs": []}
    for seed in cfg.seeds:
        ov = [f"seed={seed}"]
        if cfg.phase_seconds != 10.0 or cfg.phase_settle != 10.0:
            ov += [f"gain_schedule.{i}.start={cfg.phase_settle + i * cfg.phase_seconds!r}" for i in range(n)]
            ov += [f"duration={cfg.phase_settle + n * cfg.phase_seconds!r}", f"metrics.start={cfg.phase_settle!r}"]
        mission = load_mission(resolve_mission("gain-schedule"), ov)
        t0 = time.perf_counter()
        runner = Runner(mission, controller="mpc", predictor="esn-rls")
        res = runner.run()
        a = runner.telemetry.trimmed()
        t = a["t"]
        hover = np.asarray(mission.hover, float)
        segs = []
        for label, start, end, tr, rot in _phase_windows(mission):
            w = (t >= start) & (t < end)
            segs.append({"label": label, "start": start, "end": end, "translational": tr, "rotational": rot,
                         "ee_err": np.linalg.norm(a["ee_ref"][w] - a["ee_pos"][w], axis=1),
                         "uav_err": np.linalg.norm(a["uav_pos"][w] - hover, axis=1)})
        out["runs"].append({"seed": seed, "status": res.metrics["status"], "segments": segs,
                            "reason": res.metrics.get("reason", "")})
        log(f"Table VII: gain schedule seed {seed}: {res.metrics['status']} ({time.perf_counter() - t0:.0f} s)")
    return out


def _stats_of_norms(e: np.ndarray) -> dict[str, float]:
    z = np.zeros((len(e), 1))
    return error_stats(z, e[:, None], scale=1.0)  # the norms themselves (already in mm): ||0 - e|| = e


def table7(t7: dict[str, Any], cfg: ExperimentConfig) -> tuple[str, list[str], list[list[Any]], dict[str, Any]]:
    header = ["phase", "translational gain scale", "rotational gain scale", "body", "paper kappa [mm]",
              "ours kappa [mm]", "ours kappa spread [mm]", "paper mu [mm]", "ours mu [mm]", "ours mu spread [mm]",
              "paper sigma [mm]", "ours sigma [mm]", "ours sigma spread [mm]", "seconds per seed", "seeds"]
    ok_runs = [r for r in t7["runs"] if r["status"] == "ok"]
    labels: list[str] = []
    gains: dict[str, tuple[float, float]] = {}
    for r in ok_runs[:1]:
        for s in r["segments"]:
            if s["label"] not in labels:
                labels.append(s["label"])
                gains[s["label"]] = (s["translational"], s["rotational"])
    rows, md_rows, data = [], [], {}
    for label in labels:
        for body, bkey, pj in (("The UAV", "uav_err", 0), ("The end-effector", "ee_err", 1)):
            per_seed = []
            secs = 0.0
            for r in ok_runs:
                e = np.concatenate([s[bkey] for s in r["segments"] if s["label"] == label]) * 1000.0
                secs = sum(s["end"] - s["start"] for s in r["segments"] if s["label"] == label)
                per_seed.append(_stats_of_norms(e))
            st = {i: _mean_spread([p[i] for p in per_seed]) for i in ("kappa", "mu", "sigma")}
            paper = PAPER_TABLE7_CM.get(label)
            p = tuple(10.0 * v for v in paper[pj]) if paper else (math.nan,) * 3
            tr, rot = gains[label]
            rows.append([label, tr, rot, body, p[0], *st["kappa"], p[1], *st["mu"], p[2], *st["sigma"], secs,
                         len(ok_runs)])
            data.setdefault(label, {})[bkey[:-4]] = {i: {"mean": st[i][0], "spread": st[i][1]} for i in st}
            md_rows.append([f"{label} ({tr - 1:+.0%}, {rot - 1:+.1%})" if pj == 0 else "", body,
                            *[f"{_f(p[j])} · **{_pm(*st[i])}**" for j, i in enumerate(("kappa", "mu", "sigma"))]])
    # each segment of the schedule, the first seed
    seg_rows = []
    if ok_runs:
        for s in ok_runs[0]["segments"]:
            u = _stats_of_norms(s["uav_err"] * 1000.0)
            e = _stats_of_norms(s["ee_err"] * 1000.0)
            seg_rows.append([s["label"], f"{s['start']:g}-{s['end']:g}", f"{_f(u['kappa'], 1)}/{_f(u['mu'], 1)}/"
                             f"{_f(u['sigma'], 1)}", f"{_f(e['kappa'], 1)}/{_f(e['mu'], 1)}/{_f(e['sigma'], 1)}"])
    aborted = [f"- seed {r['seed']}: {r['reason']}" for r in t7["runs"] if r["status"] != "ok"]
    md = "\n".join([
        "## Table VII: UAV and end-effector per gain-schedule phase, Experiment III [mm]",
        "",
        "Proposed stack (MPC + ESN-RLS). The autopilot's gains are rescaled in flight, phases I → II → III → IV → "
        "III → II → I → V → VI → VII (the label gives the translational, rotational scale change); a phase that "
        "occurs twice pools both of its windows. Statistics computed per phase from the telemetry (not the run's "
        "global metrics window), with control.metrics.error_stats: UAV distance from the hover setpoint, EE "
        "distance from its reference. Each cell: paper (cm × 10) · **ours, mean ± spread over the seeds**. The "
        "paper's extracted Table VII has garbled row labels; its 14 rows are read as UAV / end-effector pairs of "
        f"phases I..VII in order. Phases here last {cfg.phase_seconds:g} s (the paper's: 10 s).",
        "",
        _md_table(["phase (gains)", "body", "κ", "μ", "σ"], md_rows),
        "",
        "Each segment, first seed, κ/μ/σ [mm]:",
        "",
        _md_table(["phase", "t [s]", "UAV", "end-effector"], seg_rows),
        "",
        *(["Aborted runs:", *aborted] if aborted else []),
    ])
    return md, header, rows, data


# ---------------------------------------------------------------------------- figures
def fig6_forecast(tel: dict[str, np.ndarray], path: Path, seconds: float) -> Path:
    """UAV position forecast 10 ticks ahead vs the true position, x/y/z, over `seconds` of the
    setpoint mission (paper Fig. 6)."""
    from amc.console.studies.plots import COLOURS, Canvas, auto_limits

    h, j = 10, HORIZONS.index(10)
    t, pos, fc = tel["t"], tel["uav_pos"], tel["forecast_pos"][:, 3 * j: 3 * j + 3]
    start = float(tel["window"][0])
    sel = np.nonzero((t >= start) & (t <= start + seconds))[0]
    sel = sel[sel >= h]
    hover = tel["hover"]
    truth = (pos[sel] - hover) * 1000.0
    pred = (fc[sel - h] - hover) * 1000.0  # the forecast made h ticks earlier for this tick
    held = (pos[sel - h] - hover) * 1000.0  # what 'none' would have said
    err = np.linalg.norm(pred - truth, axis=1)
    err_hold = np.linalg.norm(held - truth, axis=1)
    cv = Canvas(1000, 700, "Fig. 6: online prediction of the UAV motion at i = 10 ahead, Experiment I (setpoint), "
                "MPC + ESN-RLS",
                f"true UAV position vs the forecast made 10 ticks (20 ms) earlier, minus the hover setpoint; mean "
                f"|error| over the window: ESN-RLS {err.mean():.3f} mm, pose held (none) {err_hold.mean():.3f} mm")
    xlim = (float(t[sel[0]]), float(t[sel[-1]]))
    for k, axis in enumerate("xyz"):
        p = cv.panel(70, 60 + k * 165, 900, 130, ylabel=f"{axis} [mm]")
        p.xlim = xlim
        p.ylim = auto_limits([truth[:, k], pred[:, k]], 0.08)
        p.frame()
        p.line(t[sel], held[:, k], COLOURS["grey"], 1, "held pose (none)", dashed=True)
        p.line(t[sel], truth[:, k], COLOURS["black"], 2, "truth")
        p.line(t[sel], pred[:, k], COLOURS["orange"], 1, "ESN-RLS forecast")
        if k == 0:
            p.draw_legend()
    p = cv.panel(70, 60 + 3 * 165, 900, 110, ylabel="||forecast - truth|| [mm]", xlabel="t [s]")
    p.xlim = xlim
    p.ylim = (0.0, float(max(np.percentile(err_hold, 99), np.percentile(err, 99))) * 1.1)
    p.frame()
    p.line(t[sel], err_hold, COLOURS["grey"], 1, "held pose (none)")
    p.line(t[sel], err, COLOURS["orange"], 1, "ESN-RLS")
    p.draw_legend()
    return cv.save(path)


def fig7d_errors(tels: dict[str, dict[str, np.ndarray]], path: Path, mission_title: str) -> Path:
    """Violin plots of the EE and UAV error norms per controller over the metrics window (Fig. 7(d))."""
    from amc.console.studies.plots import COLOURS, Canvas

    order = [(k, lab) for k, lab, *_ in T6_ROWS if k in tels]
    short = {"proposed": "Proposed", "baseline1": "Baseline I", "baseline2": "Baseline II", "mpc-none": "MPC+none",
             "mpc-oracle": "MPC+oracle*"}
    colours = [COLOURS[c] for c in ("orange", "blue", "green", "purple", "grey")]
    ee, uav = [], []
    for k, _ in order:
        tel = tels[k]
        w = (tel["t"] >= tel["window"][0]) & (tel["t"] <= tel["window"][1] + 1e-9)
        ee.append(np.linalg.norm(tel["ee_ref"][w] - tel["ee_pos"][w], axis=1) * 1000.0)
        uav.append(np.linalg.norm(tel["uav_pos"][w] - tel["hover"], axis=1) * 1000.0)
    cv = Canvas(1100, 520, f"Fig. 7(d): tracking error distributions, {mission_title}, first seed",
                "violin: kernel density of ||error|| over the metrics window; box: quartiles; line: 1st-99th "
                "percentile; dot and number: median [mm]. *oracle: non-causal")
    for i, (title, data) in enumerate((("UAV platform: distance from the hover setpoint [mm]", uav),
                                       ("end-effector: distance from its reference [mm]", ee))):
        p = cv.panel(70 + i * 530, 70, 480, 400, title=title)
        top = max(float(np.percentile(d, 99.5)) for d in data) if data else 1.0
        p.ylim = (0.0, top * 1.05)
        p.xlim = (0.0, float(max(1, len(data))))
        p.frame(xticks=False)
        p.violins(data, [short[k] for k, _ in order], colours[: len(order)])
    return cv.save(path)


def fig8_ellipse(tels: dict[str, dict[str, np.ndarray]], path: Path, seconds: float) -> Path:
    """Ellipse mission: desired vs actual EE per axis and the UAV's motion, for the three methods
    (Fig. 8)."""
    from amc.console.studies.plots import COLOURS, Canvas, auto_limits

    order = [(k, lab, c) for (k, lab, *_), c in zip(T6_ROWS[:3], ("orange", "blue", "green")) if k in tels]
    ref_tel = tels[order[0][0]]
    t = ref_tel["t"]
    end = float(ref_tel["window"][1])
    sel = (t >= end - seconds - 1e-9) & (t <= end + 1e-9)
    cv = Canvas(1200, 620, "Fig. 8: tracking performance on the ellipse (Experiment I), first seed",
                f"top: end-effector desired (black) vs actual per method [mm]; bottom: the UAV's displacement from "
                f"its hover setpoint [mm]; last {seconds:g} s of the run")
    for k, axis in enumerate("xyz"):
        top = cv.panel(70 + k * 380, 60, 330, 230, title=f"end-effector {axis}", xlabel="t [s]")
        bot = cv.panel(70 + k * 380, 360, 330, 230, title=f"UAV {axis}", xlabel="t [s]")
        series_ee = [ref_tel["ee_ref"][sel, k] * 1000.0] + [tels[key]["ee_pos"][sel, k] * 1000.0 for key, *_ in order]
        series_uav = [(tels[key]["uav_pos"][sel, k] - tels[key]["hover"][k]) * 1000.0 for key, *_ in order]
        for p, series in ((top, series_ee), (bot, series_uav)):
            p.xlim = (float(t[sel][0]), float(t[sel][-1]))
            p.ylim = auto_limits(series, 0.08)
            p.frame()
        top.line(t[sel], series_ee[0], COLOURS["black"], 2, "desired")
        for (key, lab, c), s_ee, s_uav in zip(order, series_ee[1:], series_uav):
            top.line(t[sel], s_ee, COLOURS[c], 1, lab)
            bot.line(t[sel], s_uav, COLOURS[c], 1, lab)
        if k == 0:
            top.draw_legend()
            bot.draw_legend()
    return cv.save(path)


# ---------------------------------------------------------------------------- the whole run
def run_experiments(which: Sequence[str], cfg: ExperimentConfig, out: Path | str, log: Log | None = None) -> dict[str, Any]:
    """Run the chosen tables, write tableN.md / tableN.csv, the figures and experiments.md +
    results.json into `out`. Returns the tables' data."""
    log = log or _stderr_log()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    which = [w for w in TABLES if w in which]
    t_start = time.perf_counter()
    sections: list[str] = []
    data: dict[str, Any] = {"config": asdict(cfg), "tables": {}, "files": [], "timings_s": {}}
    files: list[Path] = []

    def emit(name: str, result: tuple[str, list[str], list[list[Any]], dict[str, Any]]) -> None:
        md, header, rows, d = result
        (out / f"{name}.md").write_text(md + "\n")
        _write_csv(out / f"{name}.csv", header, rows)
        files.extend([out / f"{name}.md", out / f"{name}.csv"])
        sections.append(md)
        data["tables"][name] = d

    if {"table3", "table4", "table5"} & set(which):
        t0 = time.perf_counter()
        study = prediction_study(cfg, bool({"table3", "table5"} & set(which)), log)
        data["prediction_info"] = study["info"]
        if study["learned"]:  # the fitted GPR / SVR, for `--set predictor.params.model_path=...` (not pickles)
            (out / "models").mkdir(exist_ok=True)
            for name, lm in study["learned"].items():
                lm.save(out / "models" / f"{name}.npz")
                files.append(out / "models" / f"{name}.npz")
        if "table3" in which:
            emit("table3", table3(study))
        if "table4" in which:
            emit("table4", table4(study))
        if "table5" in which:
            emit("table5", table5(study))
        data["timings_s"]["tables_3_5"] = time.perf_counter() - t0
    if "table6" in which:
        t0 = time.perf_counter()
        t6 = table6_runs(cfg, log)
        emit("table6", table6(t6, cfg))
        tel = t6["telemetry"]
        if "setpoint" in tel and "proposed" in tel["setpoint"]:
            files.append(fig6_forecast(tel["setpoint"]["proposed"], out / "fig6_forecast.png", cfg.figure_seconds))
        if "setpoint" in tel:
            files.append(fig7d_errors(tel["setpoint"], out / "fig7d_errors.png", "Experiment I (setpoint)"))
        if "wind" in tel:
            files.append(fig7d_errors(tel["wind"], out / "fig9c_errors_wind.png", "Experiment II (wind)"))
        if "ellipse" in tel:
            files.append(fig8_ellipse(tel["ellipse"], out / "fig8_ellipse.png", cfg.figure_seconds))
        data["timings_s"]["table6"] = time.perf_counter() - t0
    if "table7" in which:
        t0 = time.perf_counter()
        emit("table7", table7(table7_runs(cfg, log), cfg))
        data["timings_s"]["table7"] = time.perf_counter() - t0
    wall = time.perf_counter() - t_start
    data["timings_s"]["total"] = wall
    figs = [f.name for f in files if f.suffix == ".png"]
    info = data.get("prediction_info", {})
    extra = []
    if "same_as_shipped" in info:
        extra.append(f"The model fitted here is {'identical to' if info['same_as_shipped'] else 'different from'} "
                     "the shipped assets/esn_default.npz.")
    head = "\n".join([
        "# Paper tables regenerated in simulation",
        "",
        f"`amc experiments {' '.join(which) if len(which) < len(TABLES) else 'all'}"
        f"{' --quick' if cfg.mode == 'quick' else ''} --seeds {len(cfg.seeds)}`: {cfg.describe()}.",
        f"Wall time {wall:.0f} s ({', '.join(f'{k} {v:.0f} s' for k, v in data['timings_s'].items() if k != 'total')}).",
        *extra,
        "",
        "Figures: " + (", ".join(f"[{f}]({f})" for f in figs) if figs else "none (they come with table6)"),
    ])
    (out / "experiments.md").write_text(head + "\n\n" + "\n\n".join(sections) + "\n")
    files.append(out / "experiments.md")
    data["files"] = [str(f) for f in files]
    from amc.console.run.runner import json_safe

    (out / "results.json").write_text(json.dumps(json_safe(data), indent=1, default=str) + "\n")
    log(f"done in {wall:.0f} s -> {out}")
    return data


def main_experiments(which: str = "all", quick: bool = False, out: str | None = None, seeds: int | None = None) -> int:
    """`amc experiments`: returns the exit status (0, or 2 for an invalid option)."""
    if which != "all" and which not in TABLES:
        print(f"amc: error: experiments {which!r}: must be one of {', '.join(TABLES)}, all", file=sys.stderr)
        return 2
    if seeds is not None and not 1 <= seeds <= 50:
        print(f"amc: error: --seeds = {seeds!r}: must be an integer in [1, 50]", file=sys.stderr)
        return 2
    cfg = quick_config(seeds) if quick else full_config(seeds)
    target = Path(out) if out else Path("runs") / ("experiments-quick" if quick else "experiments")
    try:
        prepare_output(target, "--out")
    except OutputPathError as exc:
        print(f"amc: error: {exc}", file=sys.stderr)
        return 2
    run_experiments(TABLES if which == "all" else (which,), cfg, target)
    print((target / "experiments.md").read_text())
    return 0


def smoke_config() -> ExperimentConfig:
    """The tests' configuration: seconds of sim per run, one seed, no oracle."""
    return replace(quick_config(1), mode="smoke", run_duration=6.0, metrics_start=2.0, stage_seconds=2.0,
                   timing_repeats=2, phase_seconds=1.0, phase_settle=2.0, oracle_seeds=0, learn_points=600,
                   learn_hyper_points=300)


__all__ += ["smoke_config"]
