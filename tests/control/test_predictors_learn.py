"""The scikit-learn comparison predictors (gpr, svr-linear, svr-rbf) on synthetic data with known
answers, checked against scikit-learn's own `predict`; and the clear error without scikit-learn."""

from __future__ import annotations

import sys
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from amc.control.frames import euler_to_mat
from amc.control.predict.base import MAX_HORIZON, PredictorContext
from amc.control.predict.features import N_FEATURES
from amc.control.predict.learned import (
    LEARNED_PREDICTORS,
    LearnedConfig,
    LearnedHyper,
    LearnedModel,
    LearnedPredictor,
    MissingDependencyError,
    fit_arrays,
    fit_components,
    registry_entries,
    require_sklearn,
    sklearn_available,
)
from amc.control.predict.registry import PREDICTORS, make_predictor
from amc.control.types import Measurement
from amc.control.validate import ControlConfigError

pytest.importorskip("sklearn")
# the GP optimiser warns when a hyperparameter reaches a bound (a linear system: an infinite length scale)
pytestmark = pytest.mark.filterwarnings("ignore::sklearn.exceptions.ConvergenceWarning")

DT = 0.002
CTX = PredictorContext(dt=DT)
H = MAX_HORIZON
KINDS = tuple(LEARNED_PREDICTORS)
STEPS = np.arange(1, H + 1) / H


def linear_data(rng: np.random.Generator, n: int, system: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Features (n, 30) and increments (n, H, 6) of a linear system (fixed by `system`), smooth in
    the step: y[t, h, a] = s_h (A[a] x_t) + s_h^2 (B[a] x_t), s_h = h / H (rank 2 per axis)."""
    coef = np.random.default_rng(1000 + system)
    a = coef.standard_normal((6, N_FEATURES)) * 1e-3
    b = coef.standard_normal((6, N_FEATURES)) * 5e-4
    x = rng.standard_normal((n, N_FEATURES))
    y = STEPS[None, :, None] * (x @ a.T)[:, None, :] + STEPS[None, :, None] ** 2 * (x @ b.T)[:, None, :]
    return x, y


def smooth_data(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Two features, increments a smooth nonlinear function of them: y[t, h, a] = s_h g_a(x_t)."""
    x = rng.uniform(-2.0, 2.0, (n, 2))
    g = np.stack([np.sin(x[:, 0]), np.cos(x[:, 1]), x[:, 0] * x[:, 1] / 4, np.sin(x[:, 0] + x[:, 1]),
                  np.tanh(x[:, 1]), np.cos(x[:, 0]) * np.sin(x[:, 1])], axis=1) * 1e-3
    return x, STEPS[None, :, None] * g[:, None, :]


@pytest.fixture(scope="module")
def models() -> dict[str, LearnedModel]:
    """Each method fitted on 300 of 400 ticks of the linear system (30 features, as the predictor's;
    GPR optimised on 100 of them)."""
    x, y = linear_data(np.random.default_rng(1), 400)
    hyper = LearnedHyper(points=300, hyper_points=100)
    return {k: fit_arrays(k, x, y, hyper) for k in KINDS}


def test_registered_with_scikit_learn() -> None:
    assert sklearn_available()
    for name in KINDS:
        assert name in PREDICTORS and PREDICTORS[name].causal
    with pytest.raises(ControlConfigError, match="model_path.*amc experiments"):
        make_predictor("gpr", {}, CTX)  # a model file is needed, and the message says how to get one


def test_svr_linear_recovers_a_linear_system() -> None:
    rng = np.random.default_rng(2)
    x, y = linear_data(rng, 500)
    m = fit_arrays("svr-linear", x, y, LearnedHyper(points=500, svr_epsilon=0.01, svr_linear_c=1.0))
    xt, yt = linear_data(rng, 200)  # fresh points of the same system
    err = m.increments(xt) - yt
    assert np.max(np.abs(err)) < 0.02 * np.max(np.abs(yt))  # the epsilon tube: 1 % of each component's std


def test_gpr_interpolates_a_smooth_function() -> None:
    rng = np.random.default_rng(3)
    x, y = smooth_data(rng, 200)
    m = fit_arrays("gpr", x, y, LearnedHyper(points=200, hyper_points=100))
    xt, yt = smooth_data(rng, 200)
    rms = np.sqrt(np.mean((m.increments(xt) - yt) ** 2))
    assert rms < 0.02 * np.sqrt(np.mean(yt**2)), rms
    # a straight line cannot do it: the GP's gain over least squares is real
    a = np.c_[np.ones(len(x)), x]
    w = np.linalg.lstsq(a, y.reshape(len(x), -1), rcond=None)[0]
    rms_lin = np.sqrt(np.mean((np.c_[np.ones(len(xt)), xt] @ w - yt.reshape(len(xt), -1)) ** 2))
    assert rms < 0.1 * rms_lin


@pytest.mark.parametrize("kind", KINDS)
def test_numpy_inference_matches_scikit_learn_predict(kind: str) -> None:
    rng = np.random.default_rng(4)
    z = rng.standard_normal((150, 5))
    t = np.stack([np.sin(z[:, 0]) + 0.3 * z[:, 1], z[:, 2] * z[:, 3], 0.5 * z[:, 4]], axis=1)
    t = (t - t.mean(0)) / t.std(0)
    params, ests = fit_components(kind, z, t, LearnedHyper(hyper_points=80))
    params.pop("meta")
    sk_model = LearnedModel(kind=kind, hyper=LearnedHyper(), in_mean=np.zeros(5), in_scale=np.ones(5),
                            basis=np.zeros((6, 3, H)), target_mean=np.zeros((H, 6)), comp_mean=np.zeros(18),
                            comp_scale=np.ones(18), **params)
    zq = rng.standard_normal((40, 5))
    ref = ests[0].predict(zq) if kind == "gpr" else np.stack([e.predict(zq) for e in ests], axis=1)
    np.testing.assert_allclose(sk_model.components(zq), ref, rtol=1e-9, atol=1e-9)


def _meas(t: float, pos: np.ndarray, rpy: np.ndarray, q: np.ndarray) -> Measurement:
    return Measurement(t=t, uav_pos=pos, uav_vel=np.zeros(3), uav_rot=euler_to_mat(*rpy), uav_rpy=rpy,
                       uav_omega=np.zeros(3), q=q, qd=np.zeros(4), gripper=0.02)


def _flight(n: int = 60) -> list[Measurement]:
    t = np.arange(n) * DT
    return [_meas(float(ti), np.array([0.01 * np.sin(3 * ti), 0.0, 1.0 + 0.002 * ti]),
                  np.array([0.01, -0.02, 0.3 + 0.1 * ti]), np.full(4, 0.2 * np.sin(ti))) for ti in t]


@pytest.mark.parametrize("kind", KINDS)
def test_forecast_shapes_and_consistency(kind: str, models: dict[str, LearnedModel]) -> None:
    p = LearnedPredictor(kind, LearnedConfig(), CTX, models[kind])
    assert p.name == kind and p.causal
    flight = _flight()
    with pytest.raises(RuntimeError):
        p.forecast(1)
    p.reset(flight[0])
    for m in flight:
        p.update(m)
    full = p.forecast(H)
    ref = models[kind].increments(p.features.x)[0]  # the batched reference path
    np.testing.assert_allclose(p.increments(H), ref, rtol=1e-10, atol=1e-15)
    last = flight[-1]
    for n in range(1, H + 1):
        fc = p.forecast(n)
        assert fc.pos.shape == (n, 3) and fc.rot.shape == (n, 3, 3)
        assert fc.t0 == last.t and fc.dt == DT
        np.testing.assert_allclose(fc.pos, full.pos[:n], atol=1e-15)
        np.testing.assert_allclose(fc.rot, full.rot[:n], atol=1e-15)
        np.testing.assert_allclose(np.einsum("nij,nkj->nik", fc.rot, fc.rot), np.broadcast_to(np.eye(3), (n, 3, 3)),
                                   atol=1e-12)
    assert np.all(np.isfinite(full.pos)) and np.max(np.abs(full.pos - last.uav_pos)) < 0.5
    with pytest.raises(ControlConfigError, match="forecast n"):
        p.forecast(H + 1)


@pytest.mark.parametrize("kind", KINDS)
def test_training_is_deterministic_and_seeded(kind: str, models: dict[str, LearnedModel], tmp_path: Path) -> None:
    x, y = linear_data(np.random.default_rng(1), 400)
    hyper = models[kind].hyper
    again = fit_arrays(kind, x, y, hyper)
    for name, v in models[kind].arrays().items():
        np.testing.assert_array_equal(again.arrays()[name], v, err_msg=name)
    other = fit_arrays(kind, x, y, replace(hyper, seed=7))  # another subsample of the 400 ticks
    key = "weight" if kind == "svr-linear" else "coef"
    assert not np.array_equal(getattr(other, key), getattr(again, key))
    # a saved model flies the same forecasts
    path = tmp_path / f"{kind}.npz"
    again.save(path)
    a = make_predictor(kind, {"model_path": str(path)}, CTX)
    b = LearnedPredictor(kind, LearnedConfig(), CTX, models[kind])
    for m in _flight(30):
        a.update(m)
        b.update(m)
    np.testing.assert_array_equal(a.forecast(H).pos, b.forecast(H).pos)


def test_model_file_errors_name_the_field(tmp_path: Path, models: dict[str, LearnedModel]) -> None:
    with pytest.raises(ControlConfigError, match="no such file"):
        make_predictor("svr-rbf", {"model_path": str(tmp_path / "nope.npz")}, CTX)
    np.savez(tmp_path / "junk.npz", a=np.zeros(2))
    with pytest.raises(ControlConfigError, match="not a GPR/SVR model file"):
        make_predictor("svr-rbf", {"model_path": str(tmp_path / "junk.npz")}, CTX)
    models["gpr"].save(tmp_path / "gpr.npz")
    with pytest.raises(ControlConfigError, match="holds a 'gpr' model"):
        make_predictor("svr-rbf", {"model_path": str(tmp_path / "gpr.npz")}, CTX)
    with pytest.raises(ControlConfigError, match="learned.points"):
        LearnedHyper(points=0)


def test_without_scikit_learn_the_error_names_the_package_and_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "sklearn", None)  # `import sklearn` now raises ImportError
    assert not sklearn_available()
    assert registry_entries() == {}  # nothing would be registered
    for name in KINDS:
        monkeypatch.delitem(PREDICTORS, name)
        with pytest.raises(MissingDependencyError, match=r"scikit-learn.*\[experiments\]"):
            make_predictor(name, {}, CTX)
    with pytest.raises(MissingDependencyError, match="'svr-rbf'.*scikit-learn"):
        require_sklearn("svr-rbf")
    x, y = linear_data(np.random.default_rng(0), 10)
    with pytest.raises(MissingDependencyError, match="pip install"):
        fit_arrays("gpr", x, y)


def test_scikit_learn_is_in_the_test_and_experiments_extras() -> None:
    extras = tomllib.loads((Path(__file__).resolve().parents[2] / "pyproject.toml").read_text())["project"][
        "optional-dependencies"]
    for extra in ("test", "experiments"):
        assert any(r.startswith("scikit-learn") for r in extras[extra]), extra
