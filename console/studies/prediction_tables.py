"""Tables III-V of the paper in simulation: UAV motion prediction, replayed on the circle flights."""

from __future__ import annotations

import gc
import math
import time
from typing import Any, Callable, Sequence

import numpy as np

from amc.console.progress import phase_progress
from amc.console.studies.paper import (
    EXTRA_PREDICTORS,
    HORIZONS,
    PAPER_TABLE3,
    PAPER_TABLE4,
    PAPER_TABLE5,
    PREDICTOR_LABELS,
    STAGES,
    TABLE3_ORDER,
    ExperimentConfig,
    Log,
    extras_status,
    fmt,
    md_table,
)


# ---------------------------------------------------------------------------- Tables III-V
def prediction_study(cfg: ExperimentConfig, replay_needed: bool, log: Log) -> dict[str, Any]:
    """Collect the circle flights, (fit the model,) replay every predictor, time them."""
    from amc.console.studies.train import collect, default_builders, fit_model, prepare_flights
    from amc.control.predict.base import PredictorContext
    from amc.control.predict.esn import ESNHyper, ESNModel, default_model_path

    t0 = time.perf_counter()
    log(f"Tables III-V: collecting the circle flights ({cfg.stage_seconds:g} s per stage, seed {cfg.collect_seed})")
    flights = collect(cfg.stage_seconds, cfg.collect_seed, phase_progress())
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
    status = extras_status()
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
    from amc.control.frames import mats_to_euler, quats_to_euler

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
                cells.append(f"{p} · **{fmt(d['mean_mm'])}/{fmt(d['std_mm'])}**")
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
        md_table(md_header, md_rows),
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
        md_rows.append([PREDICTOR_LABELS[name], fmt(p[0]), f"**{fmt(o[0])}**", fmt(p[1]), f"**{fmt(o[1])}**", fmt(p[2]),
                        f"**{fmt(o[2])}**", note])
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
        md_table(["method", "paper min", "**ours min**", "paper mean", "**ours mean**", "paper max", "**ours max**",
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
    if "esn" in data and "esn-rls" in data:       # on both fast test stages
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
        md_table(["horizon"] + names, md_rows),
        "",
        "ESN (fixed readout), ours:",
        "",
        md_table(["horizon"] + names, esn_rows) if esn_rows else "(not run)",
        "",
        f"ESN-RLS minus ESN, position MAE [µm] with a 95 % paired block-bootstrap interval ({BOOTSTRAP_BLOCK} "
        "ticks per block: forecast errors are correlated over many ticks); an interval that contains 0 "
        "is no difference this stage can resolve:",
        "",
        md_table(["stage [rad/s]", "horizon", "X [µm]", "Y [µm]", "Z [µm]"], diff_rows) if diff_rows else "(not run)",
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


