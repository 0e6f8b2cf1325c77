"""Training data and `amc train` (paper Section IV-A, data collection and Table III).

Protocol: the end-effector follows a 6 cm circle while the UAV hovers (the shipped mission
`collect`, flown with the MPC and predictor 'none'), the circle's angular rate rising through the
stages 0, 0.2, 0.45, 0.7, 1.0, 1.2, 1.3, 1.5 rad/s. Each stage lasts `stage_seconds` in total,
split over two passes of the whole schedule: one with the circle in the horizontal plane, one in
the vertical x-z plane (half a stage each), each pass with its own sim seed (seed, seed + 1).
The first `settle` seconds of each pass (the take-over from the reset) are not used.

Split: the 0.45-1.2 rad/s stages train, the 0, 0.2, 1.3, 1.5 rad/s stages test (paper Table III).
The ESN readout (ridge regression, Algorithm 1) and the AR coefficients are fitted on the training
ticks; every predictor is then replayed over each pass, tick by tick through its online code path
(ESN-RLS adapting all along the pass from the offline weights), and its forecasts are scored
against the *true* UAV pose h ticks later (as the runner's metrics do): mean absolute error per
axis at 5, 10, 15 and 20 steps [mm] and [deg].

The model file stores only deterministic content (no wall times), so the same arguments give the
same file bit for bit.
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
from threadpoolctl import threadpool_limits

from amc.console.kernels import kernel_signature
from amc.console.paths import OutputPathError, fresh_output, prepare_output
from amc.console.progress import phase_progress
from amc.control.frames import mat_to_euler, quat_to_mat
from amc.control.predict.base import HoldConfig, HoldPose, Predictor, PredictorContext
from amc.control.predict.classic import (
    AR_LAGS,
    ARConfig,
    ARPredictor,
    LinearizedConfig,
    LinearizedPredictor,
    ar_targets,
    fit_ar,
)
from amc.control.predict.esn import (
    TRAINED_MODEL_FILE,
    ESNConfig,
    ESNHyper,
    ESNModel,
    ESNPredictor,
    ESNRLSConfig,
    ESNRLSPredictor,
    ridge_readout,
)
from amc.control.predict.features import N_FEATURES, StateFeatures
from amc.control.types import Forecast, Measurement

__all__ = ["STAGE_RATES", "TRAIN_RATES", "TEST_RATES", "PLANES", "DEFAULT_STAGE_SECONDS", "EVAL_HORIZONS",
           "Flight", "collect", "fit_model", "evaluate", "train", "TrainResult", "format_tables", "default_train_folder"]

STAGE_RATES = (0.0, 0.2, 0.45, 0.7, 1.0, 1.2, 1.3, 1.5)
"""Angular rate of the circle in each stage [rad/s] (paper Table III)."""
TRAIN_RATES = (0.45, 0.7, 1.0, 1.2)
TEST_RATES = (0.0, 0.2, 1.3, 1.5)
PLANES = ("horizontal", "vertical-xz")
DEFAULT_STAGE_SECONDS = 30.0
"""Default seconds per stage. The paper flies 120 s per stage (`--stage-seconds 120`: 16 min of
sim, about 6 min wall on an idle 2-core machine, over 30 min when it is shared); 30 s keeps the
default training at a few minutes and already gives sub-millimetre forecasts."""
EVAL_HORIZONS = (5, 10, 15, 20)
PREDICTOR_ORDER = ("esn-rls", "esn", "ar", "linearized", "none")


# ---------------------------------------------------------------------------- flights
@dataclass
class Flight:
    """One recorded pass: what the companion computer measured each tick and the truth."""

    plane: str
    seed: int
    stage_duration: float
    """Duration of each stage within this pass [s]."""
    settle: float
    """Initial part not used [s]."""
    arrays: dict[str, np.ndarray]
    """Per tick: t (T,), pos, vel, rpy, omega (T, 3), rot (T, 3, 3), q, qd (T, 4), gripper (T,),
    true_pos (T, 3), true_quat (T, 4)."""

    def __len__(self) -> int:
        return len(self.arrays["t"])

    def measurement(self, i: int) -> Measurement:
        a = self.arrays
        return Measurement(t=float(a["t"][i]), uav_pos=a["pos"][i], uav_vel=a["vel"][i], uav_rot=a["rot"][i],
                           uav_rpy=a["rpy"][i], uav_omega=a["omega"][i], q=a["q"][i], qd=a["qd"][i],
                           gripper=float(a["gripper"][i]))

    def stage_index(self) -> np.ndarray:
        """Stage of each tick, shape (T,) (index into STAGE_RATES)."""
        k = np.floor(self.arrays["t"] / self.stage_duration + 1e-9).astype(int)
        return np.clip(k, 0, len(STAGE_RATES) - 1)

    def usable(self) -> np.ndarray:
        """Ticks after the settling time, shape (T,) bool."""
        return self.arrays["t"] >= self.settle - 1e-9


class _Recorder:
    """Stands in for the runner's predictor ('none') and records every Measurement it is given."""

    name = "none"
    causal = True

    def __init__(self, n: int, dt: float) -> None:
        self.inner = HoldPose(HoldConfig(), PredictorContext(dt=dt))
        self.k = 0
        self.a = {"t": np.zeros(n), "pos": np.zeros((n, 3)), "vel": np.zeros((n, 3)), "rot": np.zeros((n, 3, 3)),
                  "rpy": np.zeros((n, 3)), "omega": np.zeros((n, 3)), "q": np.zeros((n, 4)), "qd": np.zeros((n, 4)),
                  "gripper": np.zeros(n)}

    def reset(self, meas: Measurement) -> None:
        self.inner.reset(meas)

    def update(self, meas: Measurement) -> None:
        a, k = self.a, self.k
        a["t"][k] = meas.t
        a["pos"][k] = meas.uav_pos
        a["vel"][k] = meas.uav_vel
        a["rot"][k] = meas.uav_rot
        a["rpy"][k] = meas.uav_rpy
        a["omega"][k] = meas.uav_omega
        a["q"][k] = meas.q
        a["qd"][k] = meas.qd
        a["gripper"][k] = meas.gripper
        self.k += 1
        self.inner.update(meas)

    def forecast(self, n: int) -> Forecast:
        return self.inner.forecast(n)

    def stats(self) -> dict[str, Any]:
        return {}


def collect(stage_seconds: float = DEFAULT_STAGE_SECONDS, seed: int = 0,
            progress: Callable[[str, float, float], None] | None = None, workers: int | None = None) -> list[Flight]:
    """Fly the data-collection passes (one per plane) and record them.

    Args:
        stage_seconds: total duration of each rate stage over both passes [s].
        seed: sim seed of the first pass (the second uses seed + 1).
        progress: called as progress(label, sim_time, duration) during each pass (in one process),
            or as each pass ends (on workers).
        workers: local worker processes flying the passes side by side (default: every core; the
            same bits as one after the other: each pass is its own seeded flight).
    """
    from amc.console.studies.executor import LocalExecutor

    jobs = [(stage_seconds, seed, i) for i in range(len(PLANES))]
    ex = LocalExecutor(workers)
    if ex.workers <= 1:
        return [_collect_pass(job, progress) for job in jobs]
    flights: list[Flight | None] = [None] * len(jobs)
    with ex:
        for i, flight in ex.map(_collect_pass, jobs):
            flights[i] = flight
            if progress is not None:
                duration = float(flight.arrays["t"][-1])
                progress(f"pass {i + 1}/{len(PLANES)} ({flight.plane})", duration, duration)
    return [f for f in flights if f is not None]


def _collect_pass(job: tuple[float, int, int], progress: Callable[[str, float, float], None] | None = None) -> Flight:
    """One collection pass: (stage_seconds, seed, plane index) -> its recorded Flight."""
    from amc.console.mission.schema import load_mission, resolve_mission
    from amc.console.run.runner import Runner

    stage_seconds, seed, i = job
    plane = PLANES[i]
    per_pass = stage_seconds / len(PLANES)
    duration = per_pass * len(STAGE_RATES)
    settle = min(2.0, 0.5 * per_pass)
    mission = load_mission(resolve_mission("collect"), [
        f'reference.plane="{plane}"', f"reference.stage_duration={per_pass!r}",
        f"reference.rates={list(STAGE_RATES)!r}", f"duration={duration!r}", f"seed={seed + i}",
        'controller.name="mpc"', 'predictor.name="none"', f"metrics.start={min(settle, 0.5 * duration)!r}",
    ])
    runner = Runner(mission)
    rec = _Recorder(runner.n_ticks, runner.dt)
    runner.predictor = rec
    label = f"pass {i + 1}/{len(PLANES)} ({plane})"
    result = runner.run(None if progress is None else (lambda t, d: progress(label, t, d)))
    if not result.ok:
        raise RuntimeError(f"data collection {label} aborted: {result.metrics.get('reason')}")
    tel = runner.telemetry.trimmed()
    k = rec.k
    arrays = {name: v[:k].copy() for name, v in rec.a.items()}
    arrays["true_pos"] = tel["uav_pos"][:k].copy()
    arrays["true_quat"] = tel["uav_quat"][:k].copy()
    return Flight(plane=plane, seed=seed + i, stage_duration=per_pass, settle=settle, arrays=arrays)


def save_flights(flights: list[Flight], path: Path | str) -> None:
    """Store recorded passes (npz) to reuse them (`amc train --data`)."""
    out: dict[str, np.ndarray] = {"n": np.array(len(flights))}
    for i, f in enumerate(flights):
        out[f"f{i}_info"] = np.array(json.dumps({"plane": f.plane, "seed": f.seed, "stage_duration": f.stage_duration,
                                                 "settle": f.settle}))
        for k, v in f.arrays.items():
            out[f"f{i}_{k}"] = v
    with open(path, "wb") as fh:
        np.savez(fh, **out)


def load_flights(path: Path | str) -> list[Flight]:
    """Read passes stored by save_flights."""
    with np.load(path, allow_pickle=False) as z:
        flights = []
        for i in range(int(z["n"])):
            info = json.loads(str(z[f"f{i}_info"]))
            arrays = {k[len(f"f{i}_"):]: z[k] for k in z.files if k.startswith(f"f{i}_") and not k.endswith("_info")}
            flights.append(Flight(info["plane"], info["seed"], info["stage_duration"], info["settle"], arrays))
    return flights


# ---------------------------------------------------------------------------- fitting
def flight_features(f: Flight, dt: float, qdd_corner_hz: float, window: int) -> tuple[np.ndarray, np.ndarray]:
    """The measured-state features (T, d) and pose vectors (T, 6) of a pass, through the same
    StateFeatures the online predictors use."""
    sf = StateFeatures(dt, qdd_corner_hz, window)
    n = len(f)
    feats = np.empty((n, N_FEATURES))
    poses = np.empty((n, 6))
    sf.reset(f.measurement(0))
    for i in range(n):
        feats[i] = sf.step(f.measurement(i))
        poses[i] = sf.pose
    return feats, poses


@dataclass
class PreparedFlights:
    feats: list[np.ndarray]
    poses: list[np.ndarray]
    train_masks: list[np.ndarray]


def prepare_flights(flights: list[Flight], dt: float, qdd_corner_hz: float, window: int) -> PreparedFlights:
    train_idx = [STAGE_RATES.index(r) for r in TRAIN_RATES]
    feats, poses, masks = [], [], []
    for f in flights:
        x, p = flight_features(f, dt, qdd_corner_hz, window)
        feats.append(x)
        poses.append(p)
        masks.append(np.isin(f.stage_index(), train_idx) & f.usable())
    return PreparedFlights(feats, poses, masks)


@threadpool_limits.wrap(limits=1)
def fit_model(flights: list[Flight], hyper: ESNHyper, dt: float, qdd_corner_hz: float = 15.0, window: int = 40,
              meta: dict[str, Any] | None = None, prepared: PreparedFlights | None = None) -> ESNModel:
    """Fit the ESN readout (ridge, Algorithm 1) and the AR coefficients on the training ticks.

    On one BLAS thread: OpenBLAS's sums depend on its thread count (the Gram matrix differed in
    the last bits between one and two threads), and the model must be the same on any machine.

    Args:
        qdd_corner_hz, window: the feature builder's joint-acceleration filter corner [Hz] and
            position-fit window [samples] (control/predict/features.py), stored in the model.
    """
    prep = prepared if prepared is not None else prepare_flights(flights, dt, qdd_corner_hz, window)
    h = hyper.horizon
    train_x = np.concatenate([x[m] for x, m in zip(prep.feats, prep.train_masks)])
    mean = train_x.mean(axis=0)
    scale = train_x.std(axis=0)
    scale[scale < 1e-9] = 1.0
    model0 = ESNModel(hyper, np.zeros((6 * h, 1 + N_FEATURES + hyper.n)), mean, scale,
                      np.eye(1 + N_FEATURES + hyper.n), qdd_corner_hz, window)
    dim = 1 + N_FEATURES + hyper.n
    gram = np.zeros((dim, dim))
    cross = np.zeros((6 * h, dim))
    count = 0
    for x, p, m in zip(prep.feats, prep.poses, prep.train_masks):
        res = model0.reservoir()
        u = (x - mean) * (1.0 / scale)
        g = res.run(u)
        xi = np.concatenate([np.ones((len(u), 1)), u, g], axis=1)
        y = ar_targets(p, h).reshape(len(p), 6 * h)
        use = m & np.all(np.isfinite(y), axis=1)
        xi_u, y_u = xi[use], y[use]
        gram += xi_u.T @ xi_u
        cross += y_u.T @ xi_u
        count += int(use.sum())
    mean_gram = gram / count
    w_out = ridge_readout(gram, cross, hyper.ridge * count * float(np.trace(mean_gram)) / dim)
    coef = fit_ar(list(zip(prep.poses, prep.train_masks)), AR_LAGS, h)
    return ESNModel(hyper, w_out, mean, scale, mean_gram, qdd_corner_hz, window,
                    extra={"ar_coef": coef, "ar_lags": np.array(AR_LAGS)}, meta=dict(meta or {}))


# ---------------------------------------------------------------------------- evaluation
def _true_rpy(quat: np.ndarray) -> np.ndarray:
    return np.array([mat_to_euler(quat_to_mat(q)) for q in quat])


def _forecast_ticks(f: Flight, train_stride: int, hmax: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per tick of the flight: its stage index, int (n,); whether it is in a training stage, bool
    (n,); whether a forecast of `hmax` steps is made and scored there, bool (n,)."""
    n = len(f)
    stage = f.stage_index()
    usable = f.usable() & (np.arange(n) + hmax < n)
    is_train = np.isin(stage, [STAGE_RATES.index(r) for r in TRAIN_RATES])
    ask = usable & (~is_train | (np.arange(n) % train_stride == 0))
    return stage, is_train, ask


def _replay(pred: Predictor, meas: list[Measurement], ask: np.ndarray, progress: Callable[[str, float, float], None] | None,
            label: str, done: int, total: int) -> tuple[np.ndarray, np.ndarray]:
    """Update `pred` on every measurement and forecast max(EVAL_HORIZONS) steps where `ask` (bool
    (n,)) is set. Returns the forecasts at EVAL_HORIZONS: positions [m] and roll/pitch/yaw [rad],
    each shape (asked ticks, len(EVAL_HORIZONS), 3)."""
    hmax = max(EVAL_HORIZONS)
    rows = np.array(EVAL_HORIZONS) - 1
    pred.reset(meas[0])
    n_ask = int(np.count_nonzero(ask))
    fc_pos = np.empty((n_ask, len(rows), 3))
    fc_rpy = np.empty((n_ask, len(rows), 3))
    j = 0
    for i in range(len(meas)):
        pred.update(meas[i])
        if ask[i]:
            fc = pred.forecast(hmax)
            fc_pos[j] = fc.pos[rows]
            fc_rpy[j] = [mat_to_euler(fc.rot[r]) for r in rows]
            j += 1
        if progress is not None and i % 5000 == 0:
            progress(label, done + i, total)
    return fc_pos, fc_rpy


def _forecast_errors(fc_pos: np.ndarray, fc_rpy: np.ndarray, idx: np.ndarray, true_pos: np.ndarray,
                     true_rpy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Absolute per-axis errors of forecasts made at ticks `idx` (K,) (`_replay`'s arrays) against
    the true positions [m] and roll/pitch/yaw [rad], shape (n, 3): [mm] and [deg] (angles wrapped),
    each shape (K, len(EVAL_HORIZONS), 3)."""
    tgt = idx[:, None] + np.array(EVAL_HORIZONS)[None, :]
    e_pos = np.abs(fc_pos - true_pos[tgt]) * 1000.0
    d_rpy = fc_rpy - true_rpy[tgt]
    e_rpy = np.degrees(np.abs((d_rpy + math.pi) % (2 * math.pi) - math.pi))
    return e_pos, e_rpy


def _score_groups(stage: np.ndarray, is_train: np.ndarray) -> dict[str, np.ndarray]:
    """Which scored ticks (stage index and training flag, shape (K,)) belong to each group: 'train',
    'test' and one per stage rate, bool (K,) each."""
    groups = {"train": is_train, "test": ~is_train}
    for k, rate in enumerate(STAGE_RATES):
        groups[f"{rate:g}"] = stage == k
    return groups


def _mean_scores(sums: dict[str, dict[str, list[Any]]]) -> dict[str, Any]:
    """`evaluate`'s result from the per-group sums [position error mm, angle error deg, count]."""
    out: dict[str, Any] = {}
    for name, acc in sums.items():
        out[name] = {}
        for g, (sp, sr, c) in acc.items():
            if c == 0:
                continue
            out[name][g] = {"pos_mm": {str(h): (sp[j] / c).round(6).tolist() for j, h in enumerate(EVAL_HORIZONS)},
                            "rpy_deg": {str(h): (sr[j] / c).round(6).tolist() for j, h in enumerate(EVAL_HORIZONS)},
                            "count": c}
    return out


def evaluate(flights: list[Flight], builders: dict[str, Callable[[], Predictor]], train_stride: int = 5,
             progress: Callable[[str, float, float], None] | None = None) -> dict[str, Any]:
    """Replay every pass through each predictor and score its forecasts against the true pose.

    Forecasts are made on every usable tick of the test stages and on every `train_stride`-th of
    the training stages (every predictor is updated on every tick).

    Returns:
        {predictor: {group: {"pos_mm": {h: [x, y, z]}, "rpy_deg": {h: [r, p, y]}, "count": n}}}
        with groups 'train', 'test' and one per stage rate ('0', '0.2', ...).
    """
    n_rows = len(EVAL_HORIZONS)
    sums: dict[str, dict[str, list[Any]]] = {}
    total = sum(len(f) for f in flights) * len(builders)
    done = 0
    for f in flights:
        stage, is_train, ask = _forecast_ticks(f, train_stride, max(EVAL_HORIZONS))
        true_pos = f.arrays["true_pos"]
        true_rpy = _true_rpy(f.arrays["true_quat"])
        meas = [f.measurement(i) for i in range(len(f))]
        idx = np.nonzero(ask)[0]
        groups = _score_groups(stage[idx], is_train[idx])
        for name, build in builders.items():
            fc_pos, fc_rpy = _replay(build(), meas, ask, progress, f"evaluate {name} ({f.plane})", done, total)
            done += len(f)
            e_pos, e_rpy = _forecast_errors(fc_pos, fc_rpy, idx, true_pos, true_rpy)
            acc = sums.setdefault(name, {})
            for g, sel in groups.items():
                a = acc.setdefault(g, [np.zeros((n_rows, 3)), np.zeros((n_rows, 3)), 0])
                a[0] += e_pos[sel].sum(axis=0)
                a[1] += e_rpy[sel].sum(axis=0)
                a[2] += int(sel.sum())
    if progress is not None:
        progress("evaluate", total, total)
    return _mean_scores(sums)


def default_builders(model: ESNModel, dt: float, rls: ESNRLSConfig = ESNRLSConfig()) -> dict[str, Callable[[], Predictor]]:
    """The comparison set built around a fitted model (not read from a file)."""
    ctx = PredictorContext(dt=dt)
    coef, lags = model.extra["ar_coef"], tuple(int(v) for v in model.extra["ar_lags"])
    return {
        "esn-rls": lambda: ESNRLSPredictor(rls, ctx, model),
        "esn": lambda: ESNPredictor(ESNConfig(), ctx, model),
        "ar": lambda: ARPredictor(ARConfig(), ctx, coef, lags),
        "linearized": lambda: LinearizedPredictor(LinearizedConfig(), ctx),
        "none": lambda: HoldPose(HoldConfig(), ctx),
    }


def format_tables(scores: dict[str, Any], groups: tuple[str, ...] = ("train", "test", "1.3", "1.5")) -> str:
    """Mean absolute error tables: one line per predictor, group and horizon."""
    lines = [f"{'predictor':11s} {'stages':>6s} {'N':>3s} {'x mm':>7s} {'y mm':>7s} {'z mm':>7s} "
             f"{'roll deg':>9s} {'pitch deg':>9s} {'yaw deg':>8s}"]
    names = [n for n in PREDICTOR_ORDER if n in scores] + [n for n in scores if n not in PREDICTOR_ORDER]
    for g in groups:
        for name in names:
            s = scores[name].get(g)
            if s is None:
                continue
            for h in EVAL_HORIZONS:
                p, r = s["pos_mm"][str(h)], s["rpy_deg"][str(h)]
                lines.append(f"{name:11s} {g:>6s} {h:3d} {p[0]:7.3f} {p[1]:7.3f} {p[2]:7.3f} "
                             f"{r[0]:9.3f} {r[1]:9.3f} {r[2]:8.3f}")
        lines.append("")
    return "\n".join(lines)


# ---------------------------------------------------------------------------- the command
@dataclass
class TrainResult:
    model: ESNModel
    scores: dict[str, Any]
    flights: list[Flight] = field(repr=False)
    timings: dict[str, float] = field(default_factory=dict)


def train(stage_seconds: float = DEFAULT_STAGE_SECONDS, seed: int = 0, hyper: ESNHyper | None = None,
          flights: list[Flight] | None = None, evaluate_all: bool = True,
          progress: Callable[[str, float, float], None] | None = None) -> TrainResult:
    """Collect (unless `flights` are given), fit and evaluate. The reservoir seed is `seed`."""
    t0 = time.perf_counter()
    if flights is None:
        flights = collect(stage_seconds, seed, progress)
    t1 = time.perf_counter()
    dt = float(flights[0].arrays["t"][1] - flights[0].arrays["t"][0])
    dt = round(dt * 1e6) / 1e6
    hyper = hyper if hyper is not None else ESNHyper(seed=seed)
    meta = {"stage_seconds": stage_seconds, "seed": seed, "planes": list(PLANES), "stage_rates": list(STAGE_RATES),
            "train_rates": list(TRAIN_RATES), "test_rates": list(TEST_RATES), "dt": dt,
            "ticks": [len(f) for f in flights], "command": f"amc train --stage-seconds {stage_seconds:g} --seed {seed}",
            "kernels": kernel_signature()}
    model = fit_model(flights, hyper, dt, meta=meta)
    t2 = time.perf_counter()
    scores: dict[str, Any] = {}
    if evaluate_all:
        scores = evaluate(flights, default_builders(model, dt), progress=progress)
        model.meta["mae"] = scores
    t3 = time.perf_counter()
    return TrainResult(model, scores, flights, {"collect_s": t1 - t0, "fit_s": t2 - t1, "evaluate_s": t3 - t2})


def default_train_folder(stage_seconds: float, seed: int) -> Path:
    """Where `amc train` writes without --out: runs/train-stage<S>-seed<N> under the current folder
    (never the installed package: the shipped model stays what was shipped)."""
    return Path("runs") / f"train-stage{stage_seconds:g}-seed{seed}"


def main_train(stage_seconds: float = DEFAULT_STAGE_SECONDS, seed: int = 0, out: str | None = None,
               data: str | None = None, quiet: bool = False) -> int:
    """`amc train`: fly, fit and write OUT/model.npz (OUT: --out, or default_train_folder); returns
    the exit status (0, or 2 for an invalid option)."""
    if not (isinstance(stage_seconds, (int, float)) and math.isfinite(stage_seconds) and 1.0 <= stage_seconds <= 3600.0):
        print(f"amc: error: --stage-seconds = {stage_seconds!r}: must be a number in [1, 3600] s", file=sys.stderr)
        return 2
    if not 0 <= seed < 2**32 - 1:
        print(f"amc: error: --seed = {seed!r}: must be an integer in [0, 2^32 - 1)", file=sys.stderr)
        return 2
    if out is not None and Path(out).suffix == ".npz":
        print(f"amc: error: --out = {out!r}: must be a folder (the model is written as FOLDER/{TRAINED_MODEL_FILE})",
              file=sys.stderr)
        return 2
    try:    # before two minutes of flying, not after
        if data is not None and not Path(data).is_file():
            prepare_output(data, "--data", kind="file")
        folder, note = fresh_output(out if out is not None else default_train_folder(stage_seconds, seed))
    except OutputPathError as exc:
        print(f"amc: error: {exc}", file=sys.stderr)
        return 2
    if note:
        print(f"amc: {note}", file=sys.stderr)
    path = folder / TRAINED_MODEL_FILE
    progress = None if quiet else phase_progress()
    flights = None
    if data is not None and Path(data).is_file():
        flights = load_flights(data)
    result = train(stage_seconds, seed, flights=flights, progress=progress)
    if data is not None and not Path(data).is_file():
        save_flights(result.flights, data)
    result.model.save(path)
    print(format_tables(result.scores))
    size = path.stat().st_size
    t = result.timings
    print(f"model -> {path} ({size / 1024:.0f} KiB); collect {t['collect_s']:.0f} s, fit {t['fit_s']:.0f} s, "
          f"evaluate {t['evaluate_s']:.0f} s wall")
    print(f"fly it: amc run MISSION --predictor esn-rls --set predictor.params.model_path={path}")
    return 0
