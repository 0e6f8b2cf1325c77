"""`amc train` (data collection, fitting, evaluation), the shipped model and the 'oracle'."""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from amc.console.cli import main
from amc.console.registry import PREDICTORS, make_predictor
from amc.console.studies.train import (
    EVAL_HORIZONS,
    PLANES,
    STAGE_RATES,
    default_builders,
    evaluate,
    fit_model,
    format_tables,
    load_flights,
    save_flights,
    train,
)
from amc.control.predict.base import PredictorContext
from amc.control.predict.esn import ESNHyper, ESNModel, default_model_path
from tests.conftest import mission


@pytest.fixture(scope="module")
def short_training():
    """Two trainings from scratch on 1 s stages (0.5 s per plane)."""
    return [train(stage_seconds=1.0, seed=3, hyper=ESNHyper(n=30, seed=3), evaluate_all=False) for _ in range(2)]


def test_training_is_deterministic(short_training, tmp_path) -> None:
    a, b = short_training
    for f, g in zip(a.flights, b.flights):
        assert f.arrays.keys() == g.arrays.keys()
        for k in f.arrays:
            np.testing.assert_array_equal(f.arrays[k], g.arrays[k])
    arrays_a, arrays_b = a.model.arrays(), b.model.arrays()
    assert arrays_a.keys() == arrays_b.keys()
    for k in arrays_a:
        np.testing.assert_array_equal(arrays_a[k], arrays_b[k])
    a.model.save(tmp_path / "a.npz")
    b.model.save(tmp_path / "b.npz")
    assert _digest(tmp_path / "a.npz") == _digest(tmp_path / "b.npz")


def test_flights_cover_the_protocol(short_training, tmp_path) -> None:
    flights = short_training[0].flights
    assert [f.plane for f in flights] == list(PLANES)
    for f in flights:
        assert len(f) == round(len(STAGE_RATES) * 0.5 / 0.002)
        assert set(np.unique(f.stage_index())) == set(range(len(STAGE_RATES)))
        assert np.all(np.isfinite(f.arrays["pos"])) and np.all(np.isfinite(f.arrays["true_quat"]))
        # what was measured is close to the truth (sub-millimetre motion capture)
        assert np.max(np.abs(f.arrays["pos"] - f.arrays["true_pos"])) < 2e-3
    save_flights(flights, tmp_path / "f.npz")
    back = load_flights(tmp_path / "f.npz")
    for f, g in zip(flights, back):
        assert (f.plane, f.seed, f.stage_duration, f.settle) == (g.plane, g.seed, g.stage_duration, g.settle)
        np.testing.assert_array_equal(f.arrays["q"], g.arrays["q"])


def test_evaluation_tables(short_training) -> None:
    r = short_training[0]
    model = fit_model(r.flights, ESNHyper(n=30, seed=3), 0.002)
    scores = evaluate(r.flights, default_builders(model, 0.002), train_stride=10)
    assert set(scores) == {"esn-rls", "esn", "ar", "linearized", "none"}
    for name, groups in scores.items():
        assert {"train", "test", "1.5"} <= set(groups)
        for h in EVAL_HORIZONS:
            assert all(np.isfinite(groups["test"]["pos_mm"][str(h)]))
    # any learned predictor beats holding the pose at 20 steps on the training stages
    assert np.mean(scores["esn"]["train"]["pos_mm"]["20"]) < np.mean(scores["none"]["train"]["pos_mm"]["20"])
    text = format_tables(scores)
    assert "esn-rls" in text and "linearized" in text


def test_invalid_options_exit_2(capsys) -> None:
    assert main(["train", "--stage-seconds", "0.1"]) == 2
    assert "--stage-seconds" in capsys.readouterr().err


def test_shipped_model_loads_and_is_small() -> None:
    path = default_model_path()
    assert path.is_file(), "assets/esn_default.npz is missing: run `amc train`"
    assert path.stat().st_size < 1024 * 1024
    m = ESNModel.load(path)
    assert m.meta["command"].startswith("amc train")
    assert {"ar_coef", "ar_lags"} <= set(m.extra)
    ctx = PredictorContext(dt=0.002)
    for name in ("esn", "esn-rls", "ar"):
        p = make_predictor(name, {}, ctx)
        assert p.name == name


# ---------------------------------------------------------------------------- oracle
def test_oracle_is_exact_with_a_held_command() -> None:
    from amc.console.oracle import OraclePredictor, attach_oracle
    from amc.console.run.runner import Runner

    assert "oracle" in PREDICTORS and not PREDICTORS["oracle"].causal
    runner = Runner(mission("setpoint", "duration=0.3", "metrics.start=0.05", 'controller.name="hold"'))
    attach_oracle(runner)
    assert isinstance(runner.predictor, OraclePredictor)
    result = runner.run()
    m = result.metrics
    assert m["predictor"] == "oracle"
    # 'hold' sends one command all along: the clone's future is the real one, bit for bit
    for h in ("5", "10", "15", "20"):
        assert m["prediction_mm"][h] == 0.0
        assert m["prediction_deg"][h] == [0.0, 0.0, 0.0]


def test_unattached_oracle_says_how_to_attach() -> None:

    from amc.control.types import Measurement

    p = make_predictor("oracle", {}, PredictorContext(dt=0.002))
    z = np.zeros(3)
    p.update(Measurement(t=0.0, uav_pos=z, uav_vel=z, uav_rot=np.eye(3), uav_rpy=z, uav_omega=z, q=np.zeros(4),
                         qd=np.zeros(4), gripper=0.02))
    with pytest.raises(RuntimeError, match="attach_oracle"):
        p.forecast(5)


@pytest.mark.slow
def test_amc_train_writes_a_model_and_prints_tables(tmp_path, capsys) -> None:
    out = tmp_path / "model" / "model.npz"
    assert main(["train", "--stage-seconds", "2", "--seed", "1", "--out", str(out.parent), "--quiet"]) == 0
    text = capsys.readouterr().out
    for name in ("esn-rls", "esn", "ar", "linearized", "none"):
        assert name in text
    m = ESNModel.load(out)
    assert m.meta["seed"] == 1 and "mae" in m.meta
    p = make_predictor("esn-rls", {"model_path": str(out)}, PredictorContext(dt=0.002))
    assert p.horizon == 20


def _digest(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _compare_models(new: ESNModel, shipped: ESNModel) -> None:
    """Equal within the tolerances that a change of CPU leaves (the README's promise): the readout
    and the input scaling within 1 % of their largest entry, the Table V errors within 5 %."""
    for name in ("w_out", "in_mean", "in_scale"):
        a, b = getattr(new, name), getattr(shipped, name)
        scale = float(np.max(np.abs(b)))
        worst = float(np.max(np.abs(a - b)))
        assert worst <= 0.01 * scale, f"{name}: differs by {worst:.3g}, more than 1 % of {scale:.3g}"
    for predictor in ("esn-rls", "esn"):
        for h in ("5", "20"):
            a = np.array(new.meta["mae"][predictor]["1.5"]["pos_mm"][h])
            b = np.array(shipped.meta["mae"][predictor]["1.5"]["pos_mm"][h])
            assert np.all(np.abs(a - b) <= 0.05 * b), f"{predictor} N={h}: {a} mm against the shipped {b} mm"


@pytest.mark.slow
def test_amc_train_reproduces_the_shipped_model(tmp_path) -> None:
    """The README's promise: `amc train` with the shipped model's own options writes the same bytes
    on a machine that runs the same kernels (the model's `kernels` signature), and an equally
    accurate model within the stated tolerances on any other. A stale asset (a change to what the
    collection flights fly: MPC, QP path, lab) fails both. `amc train` runs as its own process, so
    that its kernel pins apply as they do for a user."""
    shipped_path = default_model_path()
    shipped = ESNModel.load(shipped_path)
    meta = shipped.meta
    out = tmp_path / "model" / "model.npz"
    cmd = [sys.executable, "-c", "import sys; from amc.console.cli import main; sys.exit(main())", "train",
           "--stage-seconds", f"{meta['stage_seconds']:g}", "--seed", str(meta["seed"]), "--out", str(out.parent),
           "--quiet"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-2000:]
    new = ESNModel.load(out)
    hint = (f"assets/esn_default.npz is stale: regenerate it with `{meta['command']} --out DIR` and copy "
            "DIR/model.npz over it")
    if new.meta["kernels"] == meta.get("kernels"):
        assert _digest(out) == _digest(shipped_path), f"same kernels {meta['kernels']}, other bits: {hint}"
    else:
        _compare_models(new, shipped)


def test_the_model_comparison_sees_a_changed_readout() -> None:
    shipped = ESNModel.load(default_model_path())
    _compare_models(shipped, shipped)
    bent = ESNModel.load(default_model_path())
    bent.w_out = bent.w_out * 1.02
    with pytest.raises(AssertionError, match="w_out"):
        _compare_models(bent, shipped)


def test_the_circle_starts_at_its_start_angle() -> None:
    from amc.control.reference.trajectories import CircleRef
    from amc.control.validate import ControlConfigError

    c = (0.33, 0.0, 0.73)
    near = CircleRef(centre=c, plane="vertical-xz", start_angle=np.pi, stage_duration=10.0).build()
    far = CircleRef(centre=c, plane="vertical-xz", stage_duration=10.0).build()
    np.testing.assert_allclose(near.sample(np.array([0.0, 5.0]))[0], [[0.27, 0.0, 0.73]] * 2, atol=1e-12)
    np.testing.assert_allclose(far.sample(np.array([0.0]))[0], [[0.39, 0.0, 0.73]], atol=1e-12)
    # the stages continue the phase from the start angle: the same circle, half a turn on
    t = np.linspace(0.0, 80.0, 801)
    np.testing.assert_allclose(near.sample(t)[0] - c, -(far.sample(t)[0] - c), atol=1e-12)
    with pytest.raises(ControlConfigError, match="start_angle"):
        CircleRef(centre=c, start_angle=10.0)


@pytest.mark.slow
def test_the_collect_mission_holds_its_first_point_steadily() -> None:
    """The first stage (rate 0) holds the start point with the reactive MPC ('none': no model yet).
    The shipped collect mission starts at the circle's nearest point; started at the farthest
    (start_angle 0, arm stretched 0.39 m ahead) a 2.4 Hz arm/UAV pitch oscillation grew from 10 to
    110 mm over 48 s and the vehicle crashed at 58 s (seed 1), which a 120 s stage reaches."""
    from amc.console.run.runner import Runner

    r = Runner(mission("collect", "seed=1", "duration=40.0", "reference.stage_duration=40.0", "metrics.start=2.0"))
    result = r.run()
    assert result.ok, result.metrics.get("reason")
    a = r.telemetry.trimmed()
    late = a["t"] > 20.0
    err = np.linalg.norm(a["ee_pos"][late] - a["ee_ref"][late], axis=1)
    assert err.mean() < 0.008 and err.max() < 0.03, (err.mean(), err.max())


def test_the_fit_does_not_depend_on_blas_threads(short_training) -> None:
    """OpenBLAS's sums change in the last bits with its thread count: the fit runs on one thread,
    so a model is the same on any machine (n = 300 makes the Gram product big enough to thread)."""
    from threadpoolctl import threadpool_limits

    flights, hyper = short_training[0].flights, ESNHyper(n=300, seed=3)
    with threadpool_limits(2):
        two = fit_model(flights, hyper, 0.002)
    with threadpool_limits(1):
        one = fit_model(flights, hyper, 0.002)
    np.testing.assert_array_equal(one.gram, two.gram)
    np.testing.assert_array_equal(one.w_out, two.w_out)
