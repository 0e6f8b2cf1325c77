"""The paper's learned comparison predictors of Table III, fitted with scikit-learn: `gpr`
(Gaussian process regression), `svr-linear` and `svr-rbf` (epsilon-support vector regression with a
linear or a radial basis function kernel; the paper used LIBSVM and GPML, scikit-learn wraps LIBSVM).

scikit-learn is optional (the `experiments` extra, also in `test`). It is needed only to *fit* a
model; the registry lists these three names only when it is installed (checked without importing
it: `import sklearn` alone takes over a second, every `amc` command would pay it), and asking for one
without it raises `MissingDependencyError`, naming the package and the extra.

What they learn, as the ESN readout does (control/predict/esn.py): from the measured state features of
control/predict/features.py at tick t (30 numbers, normalised with the training mean and standard deviation),
the pose increments at steps 1..H ahead (heading-frame position [m], roll/pitch/yaw [rad]; direct
multi-horizon), on the training stages (0.45-1.2 rad/s) of the circle collection flights. They have
no reservoir: whatever memory they use is what the features carry (the quadratic fit's velocity and
acceleration, the filtered joint accelerations).

Targets: SVR has one output, and a forecast has 6 H = 120. Per axis, the H-step increment curve is
projected on its K = 3 leading principal directions (SVD of the training targets), each component
standardised: 6 K = 18 regressions. On the collection flights, projecting the least-squares forecast
this way changes its i = 20 error by less than 0.001 mm (the curves are smooth in the step; what is
dropped is the motion-capture noise of the measured increments).

- `gpr`: one GP over the 18 outputs (a shared kernel C RBF(l) + White, isotropic on the normalised
  features; prior mean 0 on the standardised components). Exact GPR costs O(n^3) to fit and O(n) per
  forecast, so it is trained on a seeded subsample: the hyperparameters maximise the log marginal
  likelihood on `hyper_points` (500) ticks, then the GP is conditioned, hyperparameters fixed, on
  `points` (3000) ticks (the first 500 included): optimising the likelihood costs one O(n^3) fit
  per evaluation, and a larger optimisation subsample gives the same kernel within a few per cent.
- `svr-linear`: 18 LIBSVM epsilon-SVRs (C = 0.1, epsilon = 0.1) with the linear kernel on `points`
  ticks. A linear kernel's decision function is exactly w.x + b, so the forecast is one (120, 30)
  matrix-vector product (the paper attributes its SVRs' 80 ms per second of data to several
  thousand support vectors).
- `svr-rbf`: 18 LIBSVM epsilon-SVRs (C = 10, epsilon = 0.1, gamma = 1 / (d var(x)), scikit-learn's
  'scale') on `points` ticks; a forecast evaluates the kernel against the union of the support
  vectors (up to `points`, several thousand as in the paper).

The forecast is computed in numpy from the fitted parameters, the same numbers scikit-learn's
`predict` gives (tests/control/test_predictors_learn.py checks it), without its per-call input
validation (tens of microseconds, more than the arithmetic here). The subsample comes from a seeded
generator, LIBSVM and the GP optimiser (no restarts) are deterministic, and the fit runs on one BLAS
thread (threadpoolctl): same data and seed, same model, whatever the machine's core count. (With
two OpenBLAS threads on the shared 2-core machine the GPR fit took 14 s instead of 3 s.)

Model files are .npz (`LearnedModel.save`, no pickles); `amc experiments` fits the three on its
collection flights and writes them next to its tables (`models/<name>.npz`), usable with
`--set predictor.params.model_path=...`. They are 0.01-1.3 MB and not shipped.
"""

from __future__ import annotations

import importlib.util
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from amc.control.predict.base import MAX_HORIZON, PredictorContext, forecast_origin
from amc.control.predict.classic import ar_targets
from amc.control.predict.features import N_FEATURES, StateFeatures, forecast_from_increments, heading_rot
from amc.control.predict.models import hyper_arrays, hyper_from_arrays, save_arrays
from amc.control.types import Forecast, Measurement
from amc.control.validate import ControlConfigError
from amc.control.validate import check_int as _check_int
from amc.control.validate import check_number as _check

__all__ = ["LEARNED_PREDICTORS", "LearnedHyper", "LearnedModel", "LearnedConfig", "LearnedPredictor",
           "MissingDependencyError", "sklearn_available", "require_sklearn", "fit_learned", "fit_arrays",
           "fit_components", "INSTALL_HINT"]

LEARNED_PREDICTORS = {
    "gpr": "Gaussian process regression on the measured state (scikit-learn, optional)",
    "svr-linear": "support vector regression, linear kernel, on the measured state (scikit-learn, optional)",
    "svr-rbf": "support vector regression, RBF kernel, on the measured state (scikit-learn, optional)",
}
"""Name -> registry description."""

INSTALL_HINT = "pip install 'aerial-manipulation-console[experiments]' (in a checkout: pip install -e '.[experiments]')"

MODEL_FORMAT = 1
"""Version of the model file layout."""

EXPERIMENTS_COMMAND = "amc experiments table3"
"""The command that fits these models (and writes them as models/<name>.npz in its --out folder)."""


class MissingDependencyError(ControlConfigError):
    """A learned predictor was asked for without scikit-learn installed."""

    def __init__(self, what: str) -> None:
        super().__init__("predictor", what, f"needs scikit-learn, which is not installed (the optional "
                                            f"'experiments' extra): {INSTALL_HINT}")


def sklearn_available() -> bool:
    """Whether scikit-learn can be imported, without importing it (import time: over a second)."""
    if "sklearn" in sys.modules:
        return sys.modules["sklearn"] is not None  # None: an import blocked on purpose (tests)
    try:
        return importlib.util.find_spec("sklearn") is not None
    except (ImportError, ValueError):
        return False


def require_sklearn(what: str) -> None:
    """Import scikit-learn or raise MissingDependencyError naming `what` (a predictor name)."""
    try:
        import sklearn  # noqa: F401
    except ImportError as exc:
        raise MissingDependencyError(what) from exc




@dataclass(frozen=True)
class LearnedHyper:
    """How the GPR / SVR models are fitted (module docstring)."""

    points: int = 3000
    """Training ticks kept (seeded subsample) for every method [-]."""
    hyper_points: int = 500
    """GPR: ticks on which the kernel hyperparameters are optimised (the first of `points`) [-]."""
    components: int = 3
    """Principal components kept per axis of the H-step increment curve [-]."""
    horizon: int = MAX_HORIZON
    """Forecast steps H [-]."""
    seed: int = 0
    """Seed of the subsample."""
    svr_linear_c: float = 0.1
    """C of the linear SVR (on standardised targets) [-]."""
    svr_rbf_c: float = 10.0
    """C of the RBF SVR [-]."""
    svr_epsilon: float = 0.1
    """Width of the SVRs' insensitive tube, in standard deviations of each component [-]."""
    gpr_length_scale: float = 5.0
    """Initial RBF length scale, on the normalised features [-]."""
    gpr_noise: float = 0.1
    """Initial white-noise level, in variances of the standardised components [-]."""

    def __post_init__(self) -> None:
        _check_int("learned.points", self.points, 2, 100_000)
        _check_int("learned.hyper_points", self.hyper_points, 2, 5000)
        _check_int("learned.horizon", self.horizon, 1, MAX_HORIZON)
        _check_int("learned.components", self.components, 1, self.horizon)
        _check_int("learned.seed", self.seed, 0, 2**32 - 1)
        _check("learned.svr_linear_c", self.svr_linear_c, 1e-6, 1e6)
        _check("learned.svr_rbf_c", self.svr_rbf_c, 1e-6, 1e6)
        _check("learned.svr_epsilon", self.svr_epsilon, 0.0, 10.0)
        _check("learned.gpr_length_scale", self.gpr_length_scale, 1e-2, 1e3)
        _check("learned.gpr_noise", self.gpr_noise, 1e-6, 10.0)


@dataclass
class LearnedModel:
    """A fitted GPR / SVR predictor (what a model file holds).

    The standardised components c (6 K,) of the normalised features u (d,) are either
    `weight @ u + bias` (svr-linear) or `coef.T @ exp(-gamma ||u - centres_i||^2) + bias` (gpr,
    svr-rbf); the increments at step h, axis a are target_mean[h, a] +
    sum_k (c[a K + k] comp_scale[a K + k] + comp_mean[a K + k]) basis[a, k, h].
    """

    kind: str
    hyper: LearnedHyper
    in_mean: np.ndarray
    """Feature mean subtracted, shape (d,)."""
    in_scale: np.ndarray
    """Feature standard deviation divided out, shape (d,)."""
    basis: np.ndarray
    """Principal directions of each axis' increment curve, shape (6, K, H)."""
    target_mean: np.ndarray
    """Mean increments, shape (H, 6) ([m], [rad])."""
    comp_mean: np.ndarray
    """Mean of each component, shape (6 K,)."""
    comp_scale: np.ndarray
    """Standard deviation of each component, shape (6 K,)."""
    bias: np.ndarray
    """Constant of each standardised component, shape (6 K,)."""
    weight: np.ndarray | None = None
    """svr-linear: shape (6 K, d)."""
    centres: np.ndarray | None = None
    """gpr: the conditioning ticks, svr-rbf: the support vectors; normalised features, shape (m, d)."""
    coef: np.ndarray | None = None
    """gpr: C alpha, svr-rbf: the dual coefficients (0 where not a support vector); shape (m, 6 K)."""
    gamma: float = 0.0
    """Kernel exp(-gamma ||u - u'||^2) [-] (gpr: 1 / (2 l^2))."""
    qdd_corner_hz: float = 15.0
    """Corner of the feature builder's joint-acceleration filters [Hz]."""
    fit_window: int = 40
    """Samples of the feature builder's position fit [-]."""
    meta: dict[str, Any] = field(default_factory=dict)
    """JSON-serialisable training information (kernel, support vectors, sizes)."""

    def __post_init__(self) -> None:
        if self.kind not in LEARNED_PREDICTORS:
            raise ControlConfigError("learned.kind", self.kind, f"must be one of {', '.join(LEARNED_PREDICTORS)}")
        if (self.weight is None) == (self.centres is None or self.coef is None):
            raise ControlConfigError("learned.model", self.kind, "needs either weight or centres and coef")

    @property
    def d(self) -> int:
        return len(self.in_mean)

    @property
    def horizon(self) -> int:
        return self.basis.shape[2]

    def components(self, u: np.ndarray) -> np.ndarray:
        """Standardised components for normalised features u, shape (T, d) -> (T, 6 K) (reference
        path, batched: the predictor has its own per-tick one)."""
        u = np.atleast_2d(u)
        if self.weight is not None:
            return u @ self.weight.T + self.bias
        d2 = (np.sum(u**2, axis=1)[:, None] - 2.0 * u @ self.centres.T + np.sum(self.centres**2, axis=1)[None, :])
        return np.exp(-self.gamma * np.maximum(d2, 0.0)) @ self.coef + self.bias

    def output_map(self) -> tuple[np.ndarray, np.ndarray]:
        """(R (6 H, 6 K), r0 (6 H,)) with increments.reshape(-1) = R c + r0 for standardised
        components c; rows ordered (step, axis) like the ESN readout's."""
        b, k_n, h_n = self.basis.shape[0], self.basis.shape[1], self.basis.shape[2]
        r = np.zeros((h_n, 6, 6 * k_n))
        r0 = self.target_mean.copy()
        for a in range(b):
            cols = slice(a * k_n, (a + 1) * k_n)
            r[:, a, cols] = self.basis[a].T * self.comp_scale[cols]
            r0[:, a] += self.basis[a].T @ self.comp_mean[cols]
        return r.reshape(6 * h_n, 6 * k_n), r0.reshape(-1)

    def increments(self, x: np.ndarray) -> np.ndarray:
        """Predicted pose increments for raw features x (T, d): shape (T, H, 6)."""
        u = (np.atleast_2d(x) - self.in_mean) / self.in_scale
        r, r0 = self.output_map()
        return (self.components(u) @ r.T + r0).reshape(len(u), self.horizon, 6)

    def arrays(self) -> dict[str, np.ndarray]:
        """Everything as named arrays (the npz layout)."""
        out: dict[str, np.ndarray] = {
            "format": np.array(MODEL_FORMAT), "kind": np.array(self.kind), "in_mean": self.in_mean,
            "in_scale": self.in_scale, "basis": self.basis, "target_mean": self.target_mean,
            "comp_mean": self.comp_mean, "comp_scale": self.comp_scale, "bias": self.bias,
            "gamma": np.array(self.gamma), "qdd_corner_hz": np.array(self.qdd_corner_hz),
            "fit_window": np.array(self.fit_window), "meta": np.array(json.dumps(self.meta, sort_keys=True)),
        }
        for name in ("weight", "centres", "coef"):
            v = getattr(self, name)
            if v is not None:
                out[name] = v
        out.update(hyper_arrays(self.hyper))
        return out

    def save(self, path: Path | str) -> None:
        """Write the model to an .npz file (uncompressed, no pickles)."""
        save_arrays(path, self.arrays())

    @staticmethod
    def load(path: Path | str) -> "LearnedModel":
        """Read a model file; ControlConfigError naming the command that writes one."""
        p = Path(path)
        how = f"`{EXPERIMENTS_COMMAND} --out DIR` writes DIR/models/<name>.npz"
        if not p.is_file():
            raise ControlConfigError("predictor.model_path", str(p), f"no such file; {how}")
        try:
            with np.load(p, allow_pickle=False) as z:
                a = {k: z[k] for k in z.files}
            if int(a["format"]) != MODEL_FORMAT:
                raise ValueError(f"format {int(a['format'])}, expected {MODEL_FORMAT}")
            hyper = hyper_from_arrays(LearnedHyper, a)
            return LearnedModel(kind=str(a["kind"]), hyper=hyper, in_mean=a["in_mean"], in_scale=a["in_scale"],
                                basis=a["basis"], target_mean=a["target_mean"], comp_mean=a["comp_mean"],
                                comp_scale=a["comp_scale"], bias=a["bias"], weight=a.get("weight"),
                                centres=a.get("centres"), coef=a.get("coef"), gamma=float(a["gamma"]),
                                qdd_corner_hz=float(a["qdd_corner_hz"]), fit_window=int(a["fit_window"]),
                                meta=json.loads(str(a["meta"])))
        except (OSError, ValueError, KeyError) as exc:
            raise ControlConfigError("predictor.model_path", str(p), f"not a GPR/SVR model file ({exc}); {how}") from exc


# ---------------------------------------------------------------------------- fitting
def fit_components(kind: str, z: np.ndarray, t: np.ndarray, hyper: LearnedHyper) -> tuple[dict[str, Any], list[Any]]:
    """Fit one method on normalised features z (n, d) and standardised targets t (n, m).

    Returns the parameters of LearnedModel's regression ({"weight"} or {"centres", "coef", "gamma"},
    and "bias", "meta") and the fitted scikit-learn estimators (one GP, or one SVR per target
    column), for checks against their own `predict`. GPR optimises on the first `hyper_points`
    rows and is conditioned on all of them.
    """
    require_sklearn(kind)
    n, m = t.shape
    if kind == "gpr":
        from sklearn.gaussian_process import GaussianProcessRegressor
        from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

        kernel = (ConstantKernel(1.0, (1e-3, 1e3)) * RBF(hyper.gpr_length_scale, (1e-2, 1e3))
                  + WhiteKernel(hyper.gpr_noise, (1e-6, 10.0)))
        hp = min(hyper.hyper_points, n)
        opt = GaussianProcessRegressor(kernel, normalize_y=False, n_restarts_optimizer=0,
                                       random_state=hyper.seed).fit(z[:hp], t[:hp])
        gp = GaussianProcessRegressor(opt.kernel_, optimizer=None, normalize_y=False).fit(z, t)
        amp = float(gp.kernel_.k1.k1.constant_value)
        ls = float(gp.kernel_.k1.k2.length_scale)
        alpha = np.asarray(gp.alpha_, float).reshape(n, m)
        return ({"centres": np.array(z, float), "coef": amp * alpha, "gamma": 1.0 / (2.0 * ls**2), "bias": np.zeros(m),
                 "meta": {"kernel": str(gp.kernel_), "hyper_points": hp, "points": n,
                          "log_marginal_likelihood": float(opt.log_marginal_likelihood_value_)}}, [gp])
    from sklearn.svm import SVR

    if kind == "svr-linear":
        ests = [SVR(kernel="linear", C=hyper.svr_linear_c, epsilon=hyper.svr_epsilon).fit(z, t[:, j]) for j in range(m)]
        weight = np.stack([np.asarray(e.coef_, float).reshape(-1) for e in ests])
        return ({"weight": weight, "bias": np.array([float(e.intercept_[0]) for e in ests]),
                 "meta": {"points": n, "support_vectors": [int(len(e.support_)) for e in ests]}}, ests)
    if kind == "svr-rbf":
        var = float(np.var(z))
        gamma = 1.0 / (z.shape[1] * var) if var > 0.0 else 1.0
        ests = [SVR(kernel="rbf", C=hyper.svr_rbf_c, epsilon=hyper.svr_epsilon, gamma=gamma).fit(z, t[:, j])
                for j in range(m)]
        union = np.unique(np.concatenate([e.support_ for e in ests]))
        pos = np.searchsorted(union, np.arange(n))
        coef = np.zeros((len(union), m))
        for j, e in enumerate(ests):
            coef[pos[e.support_], j] = np.asarray(e.dual_coef_, float).reshape(-1)
        return ({"centres": np.array(z[union], float), "coef": coef, "gamma": gamma,
                 "bias": np.array([float(e.intercept_[0]) for e in ests]),
                 "meta": {"points": n, "support_vectors": [int(len(e.support_)) for e in ests],
                          "support_union": int(len(union)), "gamma": gamma}}, ests)
    raise ControlConfigError("learned.kind", kind, f"must be one of {', '.join(LEARNED_PREDICTORS)}")


def fit_arrays(kind: str, x: np.ndarray, y: np.ndarray, hyper: LearnedHyper = LearnedHyper(),
               qdd_corner_hz: float = 15.0, fit_window: int = 40, meta: dict[str, Any] | None = None) -> LearnedModel:
    """Fit a learned predictor on training features and targets.

    Args:
        x: raw features (T, d) (normalised here with their own mean and standard deviation).
        y: pose increments at steps 1..H, shape (T, H, 6), H = hyper.horizon.
        qdd_corner_hz, fit_window: the feature builder the features came from (stored).
    Every tick sets the normalisation and the target basis; `hyper.points` of them (seeded
    subsample) train the regression.
    """
    require_sklearn(kind)
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    h, k = hyper.horizon, hyper.components
    if x.ndim != 2 or y.shape != (len(x), h, 6) or len(x) < 2:
        raise ControlConfigError("learned.data", (x.shape, y.shape), f"features (T, d) and targets (T, {h}, 6), T >= 2")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise ControlConfigError("learned.data", "non-finite", "features and targets must be finite")
    mean = x.mean(axis=0)
    scale = x.std(axis=0)
    scale[scale < 1e-9] = 1.0
    z = (x - mean) / scale
    target_mean = y.mean(axis=0)  # (H, 6)
    basis = np.zeros((6, k, h))
    comps = np.empty((len(x), 6 * k))
    for a in range(6):
        ya = y[:, :, a] - target_mean[:, a]
        _, _, vt = np.linalg.svd(ya, full_matrices=False)
        vt = vt[:k] * np.where(vt[:k].sum(axis=1, keepdims=True) < 0.0, -1.0, 1.0)  # sign fixed: reproducible
        basis[a, : len(vt)] = vt
        comps[:, a * k:(a + 1) * k] = ya @ basis[a].T
    comp_mean = comps.mean(axis=0)
    comp_scale = comps.std(axis=0)
    comp_scale[comp_scale < 1e-12] = 1.0
    t = (comps - comp_mean) / comp_scale
    rng = np.random.default_rng(hyper.seed)
    idx = rng.permutation(len(x))[: hyper.points]
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1):  # one BLAS thread: the same bits on any machine, and no oversubscription
        params, _ = fit_components(kind, z[idx], t[idx], hyper)
    info = dict(meta or {})
    info.update(params.pop("meta"))
    info["training_ticks"] = int(len(x))
    return LearnedModel(kind=kind, hyper=hyper, in_mean=mean, in_scale=scale, basis=basis, target_mean=target_mean,
                        comp_mean=comp_mean, comp_scale=comp_scale, qdd_corner_hz=qdd_corner_hz,
                        fit_window=fit_window, meta=info, **params)


def fit_learned(kind: str, feats: Sequence[np.ndarray], poses: Sequence[np.ndarray], masks: Sequence[np.ndarray],
                hyper: LearnedHyper = LearnedHyper(), qdd_corner_hz: float = 15.0, fit_window: int = 40,
                meta: dict[str, Any] | None = None) -> LearnedModel:
    """Fit on recorded passes: per pass, the features (T, d) and pose vectors (T, 6) of
    control/predict/features.py (console/studies/train.py's `flight_features`) and which ticks train (T,) bool;
    the targets are the pose increments 1..H ahead within each pass (as the ESN's)."""
    require_sklearn(kind)
    xs, ys = [], []
    for x, p, m in zip(feats, poses, masks):
        y = ar_targets(p, hyper.horizon)
        use = np.asarray(m, bool) & np.all(np.isfinite(y), axis=(1, 2)) & np.all(np.isfinite(x), axis=1)
        xs.append(x[use])
        ys.append(y[use])
    return fit_arrays(kind, np.concatenate(xs), np.concatenate(ys), hyper, qdd_corner_hz, fit_window, meta)


# ---------------------------------------------------------------------------- the predictor
@dataclass(frozen=True)
class LearnedConfig:
    """'gpr', 'svr-linear', 'svr-rbf': a fitted model file."""

    model_path: str | None = None
    """Model file (.npz) written by `amc experiments` (its --out folder's models/<name>.npz); required."""


class LearnedPredictor:
    """'gpr', 'svr-linear', 'svr-rbf': the pose increments 1..N ahead regressed on this tick's
    measured state (module docstring). The regression runs in `forecast` (once per tick)."""

    causal = True

    def __init__(self, kind: str, cfg: LearnedConfig, ctx: PredictorContext, model: LearnedModel | None = None) -> None:
        if kind not in LEARNED_PREDICTORS:
            raise ControlConfigError("predictor", kind, f"must be one of {', '.join(LEARNED_PREDICTORS)}")
        self.name = kind
        self.dt = ctx.dt
        if model is None:
            if cfg.model_path is None:
                raise ControlConfigError(f"predictor.{kind}.model_path", None,
                                         f"a fitted model file is needed: `{EXPERIMENTS_COMMAND} --out DIR` fits "
                                         f"GPR/SVR on the collection flights and writes DIR/models/{kind}.npz")
            model = LearnedModel.load(cfg.model_path)
        if model.kind != kind:
            raise ControlConfigError(f"predictor.{kind}.model_path", cfg.model_path, f"holds a {model.kind!r} model")
        if model.d != N_FEATURES:
            raise ControlConfigError(f"predictor.{kind}.model_path", cfg.model_path,
                                     f"model has {model.d} inputs, this version builds {N_FEATURES}; refit it")
        self.model = model
        self.horizon = model.horizon
        self.features = StateFeatures(ctx.dt, model.qdd_corner_hz, model.fit_window)
        r, r0 = model.output_map()
        self._mean = np.array(model.in_mean, float)
        self._inv_scale = 1.0 / np.array(model.in_scale, float)
        if model.weight is not None:  # linear: fold everything into one affine map of the features
            w = r @ model.weight * self._inv_scale
            self._w = np.ascontiguousarray(w)
            self._b = r @ model.bias + r0 - w @ self._mean
        else:
            self._r = np.ascontiguousarray(r)
            self._r0 = r @ model.bias + r0
            self._centres = np.ascontiguousarray(model.centres)
            self._coef_t = np.ascontiguousarray(model.coef.T)
            self._neg_g_csq = -model.gamma * np.sum(model.centres**2, axis=1)
            self._k = np.empty(len(model.centres))
            self._c = np.empty(model.coef.shape[1])
        self._u = np.empty(model.d)
        self._inc = np.empty(6 * self.horizon)
        self._rpy_buf = np.empty((MAX_HORIZON, 3))
        self._fresh = False
        self._meas: Measurement | None = None
        self._started = False
        self._ref_rot = np.eye(3)

    def reset(self, meas: Measurement) -> None:
        self.features.reset(meas)
        self._ref_rot = heading_rot(self.features.ref_yaw)
        self._meas = None
        self._started = True

    def update(self, meas: Measurement) -> None:
        if not self._started:
            self.reset(meas)
        self.features.step(meas)
        self._meas = meas
        self._fresh = False

    def increments(self, n: int) -> np.ndarray:
        """Predicted pose increments at steps 1..n for the last update, shape (n, 6) (heading-frame
        position [m], roll/pitch/yaw [rad])."""
        if not self._fresh:
            x = self.features.x
            inc = self._inc
            if self.model.weight is not None:
                np.dot(self._w, x, out=inc)
                inc += self._b
            else:
                u = self._u
                np.subtract(x, self._mean, out=u)
                u *= self._inv_scale
                k = self._k
                np.dot(self._centres, u, out=k)  # exp(-g |u - c|^2) = exp(2 g c.u - g |c|^2 - g |u|^2)
                k *= 2.0 * self.model.gamma
                k += self._neg_g_csq
                k -= self.model.gamma * float(u @ u)
                np.minimum(k, 0.0, out=k)
                np.exp(k, out=k)
                np.dot(self._coef_t, k, out=self._c)
                np.dot(self._r, self._c, out=inc)
                inc += self._r0
            self._fresh = True
        return self._inc[: 6 * n].reshape(n, 6)

    def forecast(self, n: int) -> Forecast:
        m = forecast_origin(self._meas, n, self.horizon)
        return forecast_from_increments(m, self.increments(n), self._ref_rot, self.dt, self._rpy_buf[:n])

    def stats(self) -> dict[str, Any]:
        return {}


def registry_entries() -> dict[str, tuple[str, type, Any]]:
    """name -> (description, config type, build(cfg, ctx)) for control/predict/registry.py, empty
    without scikit-learn."""
    if not sklearn_available():
        return {}
    return {name: (desc, LearnedConfig, (lambda cfg, ctx, k=name: LearnedPredictor(k, cfg, ctx)))
            for name, desc in LEARNED_PREDICTORS.items()}


__all__ += ["registry_entries"]
