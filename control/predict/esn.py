"""Echo state network predictors of the UAV motion (paper Section IV-A, Algorithms 1 and 2).

- `Reservoir`: W_in acting on [1; input], recurrent W scaled to the spectral radius rho_d,
  h(t) = tanh(W_in [1; u(t)] + W g(t-1)), g(t) = (1 - gamma) g(t-1) + gamma h(t) (eq. 19).
  W_in and W are regenerated from the seed, so a saved model stores only W_out, the input
  scaling and the hyperparameters.
- `ridge_readout`: W_out = Y Xi^T (Xi Xi^T + varpi I)^-1 on Xi = [1; u; g] (Algorithm 1, step 3),
  from the accumulated Gram matrices so training data never has to sit in memory at once.
- `RLS`: Algorithm 2 on all outputs at once (they share the regressor Xi, so the gain L and the
  auxiliary matrix Phi are common), rank-1 updates in preallocated arrays, Phi symmetrised and its
  trace bounded.
- `ESNPredictor` ('esn') and `ESNRLSPredictor` ('esn-rls'): the input is the measured state
  (control/predict/features.py: UAV position, velocity, attitude, rate; joint positions, velocities and
  filtered accelerations), normalised with the training mean and standard deviation; the output
  is the pose increment at every horizon step 1..H (direct multi-horizon): heading-frame
  position deltas [m] and roll/pitch/yaw deltas [rad], 6 H outputs ordered (step, axis).

ESN-RLS targets (Algorithm 2's Y(t)) are known only once the future has happened: at tick t the
predictor updates W_out with the regressor Xi(t - H) stored H ticks ago and the pose increments
observed since, pose(t - H + h) - pose(t - H) for h = 1..H (all H horizons in one update).

Where the offline readout is already right, RLS can only add variance: its a-priori errors look
better than they are (consecutive regressors are nearly equal and the unexplained motion is
correlated over many ticks, so a window of 1 / (1 - varphi) ticks holds far fewer independent
samples than ticks), and on an axis the circle hardly excites (y in the vertical x-z pass) it
fits noise. ESN-RLS therefore forecasts, per pose axis a, with the convex combination
W0 Xi + lambda_a (W_out - W0) Xi of the offline readout W0 and the adapted one (the combination
of a fixed and an adaptive filter), lambda_a in [0, 1] fitted by exponentially weighted least
squares on the errors of the forecasts both readouts actually made H ticks before each target
was observed (not the RLS a-priori errors), pooled over the H horizons. lambda_a = 1 is
Algorithm 2 as printed (`combine = False`).

Model files are .npz: `w_out` (6H, 1+d+n), `in_mean`, `in_scale` (d,), `gram` (1+d+n, 1+d+n, the
training regressors' mean outer product, used to start RLS), the hyperparameters, optional AR
coefficients (control/predict/classic.py) and a JSON `meta` string. `amc train` writes them.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from amc.control.predict.base import MAX_HORIZON, PredictorContext, forecast_origin
from amc.control.predict.features import N_FEATURES, StateFeatures, forecast_from_increments, heading_rot
from amc.control.predict.models import hyper_arrays, hyper_from_arrays, save_arrays
from amc.control.types import Forecast, Measurement
from amc.control.validate import ControlConfigError
from amc.control.validate import check_int as _check_int
from amc.control.validate import check_number as _check

__all__ = ["ESNHyper", "Reservoir", "ESNModel", "ridge_readout", "RLS", "ESNConfig", "ESNRLSConfig",
           "ESNPredictor", "ESNRLSPredictor", "ModelFileError", "default_model_path", "load_model",
           "TRAIN_COMMAND", "TRAINED_MODEL_FILE"]

TRAIN_COMMAND = "amc train"
"""The command that (re)creates the shipped model file."""

TRAINED_MODEL_FILE = "model.npz"
"""The model file's name in the folder `amc train --out DIR` writes."""

MODEL_FORMAT = 1
"""Version of the model file layout."""

_MIX_SEED = 1e-30
"""Initial value of both sums of the ESN-RLS combination weight (so lambda starts at 1, and the
denominator stays positive: once RLS has moved W_out it grows by about (1e-5 m)^2 a tick)."""


class ModelFileError(FileNotFoundError):
    """A predictor model file is missing or unreadable."""


def default_model_path() -> Path:
    """The shipped pre-trained model, assets/esn_default.npz."""
    from importlib import resources

    return Path(str(resources.files("amc.assets"))) / "esn_default.npz"


@dataclass(frozen=True)
class ESNHyper:
    """Manually selected ESN parameters (Algorithm 1, line 1)."""

    n: int = 100
    """Reservoir size n [-]."""
    spectral_radius: float = 0.9
    """Desired spectral radius rho_d of W [-]."""
    leak: float = 0.7
    """Mixing coefficient gamma of eq. 19 [-] (paper: 0.7)."""
    input_scaling: float = 0.3
    """W_in entries on the normalised inputs are uniform in [-s, s] [-]."""
    bias_scaling: float = 0.2
    """W_in entries on the constant input are uniform in [-s, s] [-]."""
    ridge: float = 1e-3
    """Regularisation varpi, relative: the ridge term is varpi N tr(G) / D for N training samples
    of the D-dimensional regressor with mean outer product G [-]."""
    seed: int = 0
    """Seed of W_in and W."""
    horizon: int = MAX_HORIZON
    """Forecast steps H the readout predicts [-]."""

    def __post_init__(self) -> None:
        _check_int("esn.n", self.n, 1, 2000)
        _check("esn.spectral_radius", self.spectral_radius, 0.0, 2.0)
        _check("esn.leak", self.leak, 1e-3, 1.0)
        _check("esn.input_scaling", self.input_scaling, 0.0, 10.0)
        _check("esn.bias_scaling", self.bias_scaling, 0.0, 10.0)
        _check("esn.ridge", self.ridge, 0.0, 1e6)
        _check_int("esn.seed", self.seed, 0, 2**32 - 1)
        _check_int("esn.horizon", self.horizon, 1, MAX_HORIZON)


class Reservoir:
    """The ESN reservoir (Algorithm 1, steps 1-2), regenerated from its seed.

    Args:
        hyper: the hyperparameters (n, rho_d, gamma, scalings, seed).
        d: input dimension (without the constant).
        w_in, w: explicit matrices, shapes (n, 1 + d) and (n, n), instead of the seeded ones
            (tests); w is used as given (not rescaled).
    """

    def __init__(self, hyper: ESNHyper, d: int, w_in: np.ndarray | None = None, w: np.ndarray | None = None) -> None:
        self.hyper = hyper
        self.d = d
        n = hyper.n
        if w_in is None or w is None:
            rng = np.random.default_rng(hyper.seed)
            w_in0 = rng.uniform(-1.0, 1.0, (n, 1 + d))
            w_in0[:, 0] *= hyper.bias_scaling
            w_in0[:, 1:] *= hyper.input_scaling
            w0 = rng.standard_normal((n, n))
            radius = float(np.max(np.abs(np.linalg.eigvals(w0))))
            w0 *= hyper.spectral_radius / radius  # Step 1: W = W rho_d / l(W)
        self.w_in = np.array(w_in if w_in is not None else w_in0, float, order="C")
        self.w = np.array(w if w is not None else w0, float, order="C")
        if self.w_in.shape != (n, 1 + d) or self.w.shape != (n, n):
            raise ControlConfigError("esn.reservoir", (self.w_in.shape, self.w.shape),
                                     f"W_in must be ({n}, {1 + d}) and W ({n}, {n})")
        self.bias = self.w_in[:, 0].copy()
        self.w_u = np.ascontiguousarray(self.w_in[:, 1:])
        for a in (self.w_in, self.w, self.bias, self.w_u):
            a.setflags(write=False)      # constants: a run's snapshot shares them (console/run/history.py)
        self.gamma = hyper.leak
        self.g = np.zeros(n)
        """Reservoir state g(t), shape (n,) (updated in place)."""
        self._h = np.empty(n)
        self._t = np.empty(n)

    def reset(self) -> None:
        """g = 0."""
        self.g[:] = 0.0

    def step(self, u: np.ndarray) -> np.ndarray:
        """One step with the (normalised) input u (d,): returns g(t) (the state array itself)."""
        h = self.activation(u)
        # g = (1 - gamma) g + gamma h  (eq. 19)
        self.g *= 1.0 - self.gamma
        h *= self.gamma
        self.g += h
        return self.g

    def activation(self, u: np.ndarray) -> np.ndarray:
        """h(t) = tanh(W_in [1; u] + W g(t-1)) for the (normalised) input u (d,), in a scratch
        array (overwritten by the next call); g is left alone (`step` mixes h into it)."""
        h, t = self._h, self._t
        np.dot(self.w_u, u, out=h)
        np.dot(self.w, self.g, out=t)
        h += t
        h += self.bias
        np.tanh(h, out=h)
        return h

    def run(self, u: np.ndarray) -> np.ndarray:
        """States for an input sequence u (T, d), from the current state: shape (T, n)."""
        out = np.empty((len(u), self.hyper.n))
        for i in range(len(u)):
            out[i] = self.step(u[i])
        return out


def ridge_readout(gram: np.ndarray, cross: np.ndarray, ridge: float) -> np.ndarray:
    """W_out = Y Xi^T (Xi Xi^T + varpi I)^-1 from gram = Xi Xi^T (D, D) and cross = Y Xi^T (m, D):
    shape (m, D). varpi is absolute here (callers scale it)."""
    a = gram + ridge * np.eye(len(gram))
    return np.linalg.solve(a, cross.T).T


_EMPTY = np.empty(0)
"""No next regressor for `rls_update` (no forecast fused into the update)."""


def _kernel():
    """control/predict/rls_kernel.py, imported on first use (it loads numba: about 0.3 s that a
    process flying no ESN-RLS does not pay), then kept (an import statement a tick costs more
    than a global's lookup)."""
    global _rls_kernel
    if _rls_kernel is None:
        from amc.control.predict import rls_kernel

        _rls_kernel = rls_kernel
    return _rls_kernel


_rls_kernel = None
"""control/predict/rls_kernel.py once `_kernel` has imported it."""


class RLS:
    """Recursive least squares on W_out (Algorithm 2), all outputs sharing one Phi.

    The arithmetic is control/predict/rls_kernel.py's `rls_update`: W_out is kept in Fortran
    order (its loops run over columns) and Phi exactly symmetric (its update is symmetric in
    the last bit), so no symmetrisation is needed.

    Args:
        w_out: initial weights (m, D) (copied).
        phi0: initial auxiliary matrix (D, D), symmetric positive definite (copied, and made
            exactly symmetric: (phi0 + phi0^T) / 2).
        forgetting: the forgetting rate varphi in (0, 1].
        trace_max: bound on trace(Phi): when exceeded, Phi is scaled back to it (no wind-up when
            the excitation fades).
    """

    def __init__(self, w_out: np.ndarray, phi0: np.ndarray, forgetting: float, trace_max: float) -> None:
        self.w = np.array(w_out, float, order="F")
        phi = np.array(phi0, float)
        self._phi = 0.5 * (phi + phi.T)
        self._scale = 1.0
        """Phi = _scale * _phi: the forgetting divides the scalar, not the matrix, each update."""
        self.forgetting = float(forgetting)
        self.trace_max = float(trace_max)
        d = self._phi.shape[0]
        self._px = np.empty(d)
        self._err = np.empty(self.w.shape[0])
        self.updates = 0
        self.clamps = 0
        self.skipped = 0

    @property
    def phi(self) -> np.ndarray:
        """The auxiliary matrix Phi (D, D) (a new array)."""
        return self._scale * self._phi

    def update(self, xi: np.ndarray, y: np.ndarray) -> None:
        """One update with regressor xi (D,) and target y (m,)."""
        done, tr = _kernel().rls_update(self.w, self._phi, np.ascontiguousarray(xi, float),
                                        np.ascontiguousarray(y, float), self._px, self._err, self.forgetting,
                                        self._scale, _EMPTY, _EMPTY)
        self.after_update(done, tr)

    def after_update(self, done: bool, trace: float) -> bool:
        """The bookkeeping of an update made by `rls_update` (returning `done`, `trace`): the
        forgetting into the scale, trace(Phi) bounded, the counters. Returns True if phi is as
        the update left it (False: no update, or phi rescaled), so that products of phi the update
        made (`rls_step`'s px_after) still hold."""
        if not done:
            self.skipped += 1  # Phi lost definiteness or the input is non-finite: skip, keep W_out
            return False
        s = self._scale / self.forgetting   # Phi(t) = (s / varphi) (phi - c px px^T)
        self.updates += 1
        tr = s * trace
        if tr > self.trace_max:
            s *= self.trace_max / tr
            self.clamps += 1
        kept = True
        if not 1e-6 < s < 1e6:           # keep the two factors in range (about every 9 min at 0.99995)
            self._phi *= s
            s = 1.0
            kept = False
        self._scale = s
        return kept


@dataclass
class ESNModel:
    """A trained ESN readout (what a model file holds)."""

    snapshot_shared = True
    """Never changed once loaded (predictors copy what they adapt): a run's snapshot shares it."""

    hyper: ESNHyper
    w_out: np.ndarray
    """Readout, shape (6 H, 1 + d + n): rows ordered (step, [dx, dy, dz, droll, dpitch, dyaw])."""
    in_mean: np.ndarray
    """Feature mean subtracted before the reservoir, shape (d,)."""
    in_scale: np.ndarray
    """Feature standard deviation divided out, shape (d,)."""
    gram: np.ndarray
    """Mean outer product of the training regressors Xi, shape (D, D) (RLS start)."""
    qdd_corner_hz: float = 15.0
    """Corner of the joint-acceleration filters used in training [Hz]."""
    fit_window: int = 40
    """Samples of the position fit of the features (control/predict/features.py) [-]."""
    extra: dict[str, np.ndarray] = field(default_factory=dict)
    """Further arrays stored alongside (the AR predictor's coefficients: keys 'ar_*')."""
    meta: dict[str, Any] = field(default_factory=dict)
    """JSON-serialisable training information."""

    @property
    def d(self) -> int:
        return len(self.in_mean)

    def reservoir(self) -> Reservoir:
        """The reservoir regenerated from the seed."""
        return Reservoir(self.hyper, self.d)

    def arrays(self) -> dict[str, np.ndarray]:
        """Everything as named arrays (the npz layout)."""
        out: dict[str, np.ndarray] = {
            "format": np.array(MODEL_FORMAT), "w_out": self.w_out, "in_mean": self.in_mean,
            "in_scale": self.in_scale, "gram": self.gram, "qdd_corner_hz": np.array(self.qdd_corner_hz),
            "fit_window": np.array(self.fit_window),
            "meta": np.array(json.dumps(self.meta, sort_keys=True)),
        }
        out.update(hyper_arrays(self.hyper))
        out.update(self.extra)
        return out

    def save(self, path: Path | str) -> None:
        """Write the model to an .npz file (uncompressed: the bytes depend only on the arrays)."""
        save_arrays(path, self.arrays())

    @staticmethod
    def load(path: Path | str) -> "ESNModel":
        """Read a model file. Raises ModelFileError naming the command that creates it."""
        a = load_model(path)
        hyper = hyper_from_arrays(ESNHyper, a)
        known = {"format", "w_out", "in_mean", "in_scale", "gram", "qdd_corner_hz", "fit_window", "meta"}
        known |= set(hyper_arrays(hyper))
        return ESNModel(hyper=hyper, w_out=a["w_out"], in_mean=a["in_mean"], in_scale=a["in_scale"], gram=a["gram"],
                        qdd_corner_hz=float(a["qdd_corner_hz"]), fit_window=int(a["fit_window"]), meta=json.loads(str(a["meta"])),
                        extra={k: v for k, v in a.items() if k not in known})


def load_model(path: Path | str | None) -> dict[str, np.ndarray]:
    """The arrays of a model file (None: the shipped one). Raises ModelFileError."""
    p = default_model_path() if path is None else Path(path)
    if not p.is_file():
        which = "the shipped predictor model" if path is None else "predictor model file"
        out = f" --out {p.parent}`" if p.name == TRAINED_MODEL_FILE else f" --out DIR` (it writes DIR/{TRAINED_MODEL_FILE})"
        raise ModelFileError(f"{which} {str(p)!r} does not exist; "
                             + ("reinstall the package" if path is None else f"create it with `{TRAIN_COMMAND}{out}"))
    try:
        with np.load(p, allow_pickle=False) as z:
            a = {k: z[k] for k in z.files}
    except (OSError, ValueError) as exc:
        raise ModelFileError(f"predictor model file {str(p)!r} cannot be read ({exc}); recreate it with "
                             f"`{TRAIN_COMMAND}`") from exc
    if int(a.get("format", np.array(-1))) != MODEL_FORMAT:
        raise ModelFileError(f"predictor model file {str(p)!r} has format {a.get('format')}, expected "
                             f"{MODEL_FORMAT}; recreate it with `{TRAIN_COMMAND}`")
    return a


_MODEL_CACHE: dict[tuple[str, int], ESNModel] = {}


def _cached_model(path: str | None) -> ESNModel:
    """Load a model file once per (path, modification time)."""
    p = default_model_path() if path is None else Path(path)
    if not p.is_file():
        load_model(path)  # raises ModelFileError with the command to run
    key = (str(p.resolve()), p.stat().st_mtime_ns)
    if key not in _MODEL_CACHE:
        _MODEL_CACHE[key] = ESNModel.load(p)
    return _MODEL_CACHE[key]


@dataclass(frozen=True)
class ESNConfig:
    """'esn': the offline-trained readout, fixed."""

    model_path: str | None = None
    """Model file (.npz from `amc train`); None: the shipped assets/esn_default.npz."""


@dataclass(frozen=True)
class ESNRLSConfig:
    """'esn-rls': the offline readout adapted online by RLS (Algorithm 2)."""

    model_path: str | None = None
    """Model file (.npz from `amc train`); None: the shipped assets/esn_default.npz."""
    forgetting: float = 0.9999
    """Forgetting rate varphi [-] (memory about 1 / (1 - varphi) ticks)."""
    phi0_scale: float = 1.0
    """Phi(0) = phi0_scale (L (G + varpi tr(G) / D I))^-1 with G the training regressors' mean
    outer product, L = 1 / (1 - varphi) and varpi the model's ridge: RLS starts as if it had seen
    one forgetting window of training-like data (a small Phi(0): no jump from the offline W_out)."""
    trace_bound: float = 100.0
    """trace(Phi) is kept below trace_bound * trace(Phi(0)) [-]."""
    combine: bool = True
    """Forecast with the per-axis combination of the offline and the adapted readout (module
    docstring); False: the adapted readout alone (Algorithm 2 as printed)."""
    combine_forgetting: float = 0.998
    """Forgetting rate of the combination's error statistics [-] (memory about 1 / (1 - rate)
    ticks: 0.998 is 1 s at 500 Hz, a twentieth of the RLS memory, so the weight follows a change of
    regime that W_out has not caught up with yet). Chosen on the training stages (0.45-1.2 rad/s)
    of `collect` flights of sim seeds 100 and 7: mean forecast error over x, y, z and N = 5..20
    lowest at 0.995-0.998, 0.3-0.6 % above that at 0.999-0.9995."""

    def __post_init__(self) -> None:
        _check("predictor.esn-rls.forgetting", self.forgetting, 0.9, 1.0)
        _check("predictor.esn-rls.phi0_scale", self.phi0_scale, 1e-6, 1e6)
        _check("predictor.esn-rls.trace_bound", self.trace_bound, 1.0, 1e9)
        if not isinstance(self.combine, bool):
            raise ControlConfigError("predictor.esn-rls.combine", self.combine, "must be true or false")
        _check("predictor.esn-rls.combine_forgetting", self.combine_forgetting, 0.9, 1.0)


class ESNPredictor:
    """'esn': Algorithm 1's network with the readout fixed (see the module docstring)."""

    name = "esn"
    causal = True

    def __init__(self, cfg: ESNConfig, ctx: PredictorContext, model: ESNModel | None = None) -> None:
        self.cfg = cfg
        self.dt = ctx.dt
        self.model = model if model is not None else _cached_model(cfg.model_path)
        m = self.model
        if m.d != N_FEATURES:
            raise ModelFileError(f"model has {m.d} inputs, this version builds {N_FEATURES}; recreate it with "
                                 f"`{TRAIN_COMMAND}`")
        self.horizon = m.hyper.horizon
        self.features = StateFeatures(ctx.dt, m.qdd_corner_hz, m.fit_window)
        self.reservoir = m.reservoir()
        self.w_out = np.array(m.w_out, float)
        d, n = m.d, m.hyper.n
        self.xi = np.zeros(1 + d + n)
        """The current regressor Xi(t) = [1; u(t); g(t)]."""
        self.xi[0] = 1.0
        self._u = self.xi[1: 1 + d]
        self._g = self.xi[1 + d:]
        self._mean = np.array(m.in_mean, float)
        self._inv_scale = 1.0 / np.array(m.in_scale, float)
        self._y = np.empty(6 * self.horizon)
        self._rpy_buf = np.empty((MAX_HORIZON, 3))
        self._meas: Measurement | None = None
        self._started = False
        self._ref_rot = np.eye(3)

    def reset(self, meas: Measurement) -> None:
        self.features.reset(meas)
        self._ref_rot = heading_rot(self.features.ref_yaw)
        self.reservoir.reset()
        self._meas = None
        self._started = True

    def _step(self, meas: Measurement) -> None:
        if not self._started:
            self.reset(meas)
        self._g[:] = self.reservoir.step(self._input(meas))
        self._meas = meas

    def _input(self, meas: Measurement) -> np.ndarray:
        """The features of this tick's measurement, normalised, into the regressor's u (returned)."""
        x = self.features.step(meas)
        u = self._u
        np.subtract(x, self._mean, out=u)
        u *= self._inv_scale
        return u

    def update(self, meas: Measurement) -> None:
        self._step(meas)

    def increments(self, n: int) -> np.ndarray:
        """Predicted pose increments at steps 1..n, shape (n, 6) (heading-frame position [m],
        roll/pitch/yaw [rad])."""
        y = self._y[: 6 * n]
        np.dot(self.w_out[: 6 * n], self.xi, out=y)
        return y.reshape(n, 6)

    def forecast(self, n: int) -> Forecast:
        m = forecast_origin(self._meas, n, self.horizon)
        return forecast_from_increments(m, self.increments(n), self._ref_rot, self.dt, self._rpy_buf[:n])

    def stats(self) -> dict[str, Any]:
        return {}


class ESNRLSPredictor(ESNPredictor):
    """'esn-rls': the ESN with W_out adapted online by RLS (Algorithm 2), updated at tick t with
    Xi(t - H) and the pose increments observed since, and forecasting with the per-axis
    combination of the offline and the adapted readout (module docstring)."""

    name = "esn-rls"

    def __init__(self, cfg: ESNRLSConfig, ctx: PredictorContext, model: ESNModel | None = None) -> None:
        super().__init__(ESNConfig(cfg.model_path), ctx, model)
        self.rls_cfg = cfg
        h = self.horizon
        dim = len(self.xi)
        gram = np.array(self.model.gram, float)
        lam = 1.0 / (1.0 - cfg.forgetting) if cfg.forgetting < 1.0 else 1e4
        ridge = self.model.hyper.ridge * float(np.trace(gram)) / dim
        self.phi0 = cfg.phi0_scale * np.linalg.inv(gram * lam + ridge * lam * np.eye(dim))
        self.phi0 = 0.5 * (self.phi0 + self.phi0.T)
        self.w_fixed = np.array(self.model.w_out, float, order="F")   # the kernel's loops run over columns
        self.w_fixed.setflags(write=False)
        self.phi0.setflags(write=False)
        """The offline readout W0, shape (6 H, D)."""
        self.rls = RLS(self.w_fixed, self.phi0, cfg.forgetting, cfg.trace_bound * float(np.trace(self.phi0)))
        self.w_out = self.rls.w  # the adapted weights (updated in place)
        self._xi_ring = np.zeros((h + 1, dim))
        self._pose_ring = np.zeros((h + 1, 6))
        self._fc_ring = np.zeros((2, h + 1, 6 * h))
        self._fixed_ring, self._adapted_ring = self._fc_ring     # views (the kernel takes both as one array)
        """W0 Xi(s) of the last H + 1 ticks: the offline readout's forecast made at tick s; and
        W_out(s) Xi(s): the adapted readout's forecast made at tick s (after that tick's update)."""
        self._count = 0
        kernel, m = _kernel(), 6 * h
        self._work = np.zeros(kernel.work_size(h, m, dim))
        """The kernel's small vectors in one array (rls_kernel.work_views), of which these views:"""
        self._target, self._num, self._den, self.mix, self._y_mix, *_ = kernel.work_views.py_func(self._work, h, m, dim)
        self._num[:] = _MIX_SEED
        """_num: exponentially weighted sum of e0 (e0 - e1) per axis (e0, e1: errors of the offline
        and the adapted forecast against the observed increments) [m^2] or [rad^2]."""
        self._den[:] = _MIX_SEED
        """_den: exponentially weighted sum of (e0 - e1)^2 per axis, the same units."""
        self.mix[:] = 1.0
        """mix: combination weight lambda per pose axis (x, y, z, roll, pitch, yaw) in [0, 1];
        _y_mix: this tick's combined forecast, (step, axis) flattened (`increments`)."""
        self._primed = False
        """The work vector holds Phi Xi and W_out Xi of the next update's regressor (made by the
        last tick's update, and nothing changed Phi or W_out since): the kernel need not make them."""
        self.rls_enabled = True
        """False freezes W_out and the combination weights at their current values (the operator's
        RLS switch); forecasts go on."""
        self._warm_up()

    def _warm_up(self) -> None:
        """Load the compiled loops now, not in the flight's first tick (numba: about 0.55 s of CPU
        from its cache, 2-3 s more to compile after an install), which a paced console would count
        as missed ticks. They run once on copies of the arrays they write (the same array types, so
        the same compiled code): nothing of the predictor changes. (The forecast's pose loop is warmed
        by the features, `StateFeatures`.)"""
        r, cfg = self.rls, self.rls_cfg
        w = [a.copy(order="K") for a in (self.reservoir.g, self.reservoir._h, self.xi, self.features.pose,
                                         self._xi_ring, self._pose_ring, self._fc_ring, r.w, r._phi)]
        _kernel().esn_rls_tick(False, cfg.combine, False, 0, 1, cfg.combine_forgetting, r.forgetting, r._scale,
                               self.reservoir.gamma, *w, self.w_fixed, self._work.copy())

    def reset(self, meas: Measurement) -> None:
        super().reset(meas)
        self._count = 0
        self._primed = False

    def update(self, meas: Measurement) -> None:
        """Step the reservoir (its activation here, the mixing into its state in the kernel), then
        (control/predict/rls_kernel.py `esn_rls_tick`) fold the increments
        observed since tick t - H into the combination weights and RLS, and make this tick's two
        forecasts. The combination weight per axis is lambda = argmin sum_s beta^(t-s) |e0 - lambda
        (e0 - e1)|^2 = num / den, clipped to [0, 1] (e0, e1: errors of the offline and the adapted
        forecast made at tick t - H against the observed increments)."""
        if not self._started:
            self.reset(meas)
        res = self.reservoir     # eq. 19's mixing of h into g, and g into Xi, are the kernel's (as in Reservoir.step)
        act = res.activation(self._input(meas))
        self._meas = meas
        h = self.horizon
        slot = self._count % (h + 1)    # Xi(t) and the pose go there (the kernel stores them)
        self._count += 1
        learn = self._count > h and self.rls_enabled
        old = self._count % (h + 1)  # slot of tick t - H
        r, cfg = self.rls, self.rls_cfg
        done, tr = _kernel().esn_rls_tick(
            learn, cfg.combine, learn and self._primed, slot, old, cfg.combine_forgetting, r.forgetting, r._scale,
            res.gamma, res.g, act, self.xi, self.features.pose, self._xi_ring, self._pose_ring, self._fc_ring, r.w, r._phi, self.w_fixed,
            self._work)
        # the next tick's update may start from the products this one made (Xi(t - H + 1) is in the ring)
        self._primed = r.after_update(done, tr) if learn else False

    def increments(self, n: int) -> np.ndarray:
        """Predicted pose increments at steps 1..n, shape (n, 6): W0 Xi + lambda (W_out - W0) Xi
        per axis, or W_out Xi with `combine` off."""
        if self._count == 0:
            return super().increments(n)
        slot = (self._count - 1) % (self.horizon + 1)
        f1 = self._adapted_ring[slot, : 6 * n]
        if not self.rls_cfg.combine:
            return f1.reshape(n, 6)
        return self._y_mix[: 6 * n].reshape(n, 6)      # made by this tick's update

    def stats(self) -> dict[str, Any]:
        r = self.rls
        return {"rls": {"updates": r.updates, "trace_clamps": r.clamps, "skipped": r.skipped,
                        "phi_trace": float(np.trace(r.phi)),
                        "mix": [float(v) for v in self.mix] if self.rls_cfg.combine else None}}
