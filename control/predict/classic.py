"""The comparison set of UAV motion predictors (paper Section IV-A, Table III):

- `ar`: autoregression on the UAV's own pose history (position and attitude, each channel on its
  own past only), direct multi-horizon, fitted by least squares on the training data by
  `amc train` and stored in the model file next to the ESN readout. It ignores the arm.
- `linearized`: the UAV's hover dynamics linearised with the autopilot's *nominal* cascaded PD
  loops (the gains the companion computer knows; the integrators, the arm and the disturbances
  are ignored), integrated exactly over each step from the current measured state and setpoint.
  Position and velocity come from the same quadratic fit of the motion-capture history as the
  learned predictors' features (control/predict/features.py), attitude from the measurement, rates from
  the gyro.

Both work in the heading frame of control/predict/features.py.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from amc.control.predict.base import MAX_HORIZON, PredictorContext, forecast_origin
from amc.control.predict.features import (
    StateFeatures,
    euler_to_mats,
    forecast_from_increments,
    heading_rot,
    pose_vector,
    quadratic_fit_weights,
    wrap_angle,
)
from amc.control.types import Forecast, Measurement
from amc.control.validate import ControlConfigError

__all__ = ["ARConfig", "ARPredictor", "fit_ar", "ar_regressors", "AR_LAGS", "LinearizedConfig",
           "LinearizedPredictor", "hover_dynamics", "discretise"]

GRAVITY = 9.81

AR_LAGS = (1, 2, 3, 4, 6, 8, 12, 16, 20)
"""Default lags of the AR model [ticks]."""


def ar_regressors(poses: np.ndarray, lags: tuple[int, ...]) -> np.ndarray:
    """AR regressors of a pose sequence (T, 6): for each tick and channel [1, x(t), x(t) - x(t - l)
    for l in lags] (yaw differences wrapped), shape (T, 6, 2 + len(lags)); rows with too short a
    history are NaN."""
    t_len = len(poses)
    out = np.full((t_len, 6, 2 + len(lags)), np.nan)
    out[:, :, 0] = 1.0
    out[:, :, 1] = poses
    for j, lag in enumerate(lags):
        d = poses[lag:] - poses[:-lag]
        d[:, 5] = wrap_angle(d[:, 5])
        out[lag:, :, 2 + j] = d
    return out


def ar_targets(poses: np.ndarray, horizon: int) -> np.ndarray:
    """Pose increments x(t + h) - x(t) for h = 1..H, shape (T, H, 6); NaN past the end."""
    t_len = len(poses)
    out = np.full((t_len, horizon, 6), np.nan)
    for h in range(1, horizon + 1):
        d = poses[h:] - poses[:-h]
        d[:, 5] = wrap_angle(d[:, 5])
        out[: t_len - h, h - 1] = d
    return out


def fit_ar(segments: list[tuple[np.ndarray, np.ndarray]], lags: tuple[int, ...] = AR_LAGS,
           horizon: int = MAX_HORIZON, ridge: float = 1e-9) -> np.ndarray:
    """Least-squares AR coefficients from pose sequences.

    Args:
        segments: (poses (T, 6), use (T,) bool) pairs: each a continuous pose sequence and which
            of its ticks are training samples.
        lags: lags [ticks]; horizon: steps H; ridge: tiny Tikhonov term on the normal equations.
    Returns:
        Coefficients, shape (6, 2 + len(lags), H): channel c's increment at step h is
        regressors[c] @ coef[c, :, h - 1].
    """
    p = 2 + len(lags)
    gram = np.zeros((6, p, p))
    cross = np.zeros((6, p, horizon))
    for poses, use in segments:
        reg = ar_regressors(poses, lags)
        tgt = ar_targets(poses, horizon)
        ok = use & np.all(np.isfinite(reg), axis=(1, 2)) & np.all(np.isfinite(tgt), axis=(1, 2))
        r, y = reg[ok], tgt[ok]
        gram += np.einsum("tcp,tcq->cpq", r, r)
        cross += np.einsum("tcp,thc->cph", r, y)
    coef = np.empty((6, p, horizon))
    for c in range(6):
        a = gram[c] + ridge * np.trace(gram[c]) / p * np.eye(p)
        coef[c] = np.linalg.solve(a, cross[c])
    return coef


@dataclass(frozen=True)
class ARConfig:
    """'ar': coefficients from a model file (`amc train` fits them with the ESN)."""

    model_path: str | None = None
    """Model file (.npz from `amc train`); None: the shipped assets/esn_default.npz."""


class ARPredictor:
    """'ar': each pose channel's increments from its own recent history (module docstring)."""

    name = "ar"
    causal = True

    def __init__(self, cfg: ARConfig, ctx: PredictorContext, coef: np.ndarray | None = None,
                 lags: tuple[int, ...] | None = None) -> None:
        from amc.control.predict.esn import TRAIN_COMMAND, ModelFileError, load_model

        self.dt = ctx.dt
        if coef is None:
            a = load_model(cfg.model_path)
            if "ar_coef" not in a:
                raise ModelFileError(f"the model file has no AR coefficients; recreate it with `{TRAIN_COMMAND}`")
            coef, lags = a["ar_coef"], tuple(int(v) for v in a["ar_lags"])
        self.coef = np.ascontiguousarray(coef, float)
        self.lags = tuple(lags if lags is not None else AR_LAGS)
        if self.coef.shape[:2] != (6, 2 + len(self.lags)):
            raise ControlConfigError("ar.coef", self.coef.shape, f"must be (6, {2 + len(self.lags)}, H)")
        self.horizon = self.coef.shape[2]
        self.features = StateFeatures(ctx.dt)
        self._ring = np.zeros((max(self.lags) + 1, 6))
        self._lags = np.array(self.lags)
        self._count = 0
        self._reg = np.ones((6, 2 + len(self.lags)))
        self._meas: Measurement | None = None
        self._ref_rot = np.eye(3)
        self._started = False

    def reset(self, meas: Measurement) -> None:
        self.features.reset(meas)
        self._ref_rot = heading_rot(self.features.ref_yaw)
        self._count = 0
        self._meas = None
        self._started = True

    def update(self, meas: Measurement) -> None:
        if not self._started:
            self.reset(meas)
        f = self.features
        pose = pose_vector(meas, f.ref_pos, f.ref_rot_t, f.ref_yaw, out=f.pose)
        size = len(self._ring)
        slot = self._count % size
        if self._count == 0:
            self._ring[:] = pose  # no history yet: as if the vehicle had been still
        self._ring[slot] = pose
        self._count += 1
        past = self._ring[(slot - self._lags) % size]  # (L, 6)
        d = pose - past
        d[:, 5] = (d[:, 5] + math.pi) % (2.0 * math.pi) - math.pi
        self._reg[:, 1] = pose
        self._reg[:, 2:] = d.T
        self._meas = meas

    def forecast(self, n: int) -> Forecast:
        m = forecast_origin(self._meas, n, self.horizon)
        return forecast_from_increments(m, np.einsum("cp,cph->hc", self._reg, self.coef[:, :, :n]), self._ref_rot,
                                        self.dt)

    def stats(self) -> dict[str, Any]:
        return {}


# ---------------------------------------------------------------------------- linearised dynamics
@dataclass(frozen=True)
class LinearizedConfig:
    """'linearized': the autopilot's nominal gains (copied from sim/config.py AutopilotGains, which
    the companion computer knows as the flight controller's nominal tuning) and the setpoint."""

    kp_xy: float = 4.0
    """Horizontal position gain [1/s^2]."""
    kd_xy: float = 4.0
    """Horizontal velocity gain [1/s]."""
    kp_z: float = 6.0
    """Vertical position gain [1/s^2]."""
    kd_z: float = 4.5
    """Vertical velocity gain [1/s]."""
    kp_att: float = 220.0
    """Roll/pitch angle gain [1/s^2]."""
    kd_att: float = 26.0
    """Roll/pitch rate gain [1/s]."""
    kp_yaw: float = 40.0
    """Yaw angle gain [1/s^2]."""
    kd_yaw: float = 12.0
    """Yaw rate gain [1/s]."""
    hover: tuple[float, float, float] | None = None
    """Autopilot position setpoint, world frame [m]; None: the position at reset (a run starts at it)."""
    yaw: float | None = None
    """Autopilot yaw setpoint [rad]; None: the yaw at reset."""
    fit_window: int = 40
    """Samples of the quadratic fit giving position and velocity [-]."""

    def __post_init__(self) -> None:
        for name in ("kp_xy", "kd_xy", "kp_z", "kd_z", "kp_att", "kd_att", "kp_yaw", "kd_yaw"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not 1e-3 <= v <= 1e4:
                raise ControlConfigError(f"predictor.linearized.{name}", v, "must be a finite number in [0.001, 10000]")
        if isinstance(self.fit_window, bool) or not isinstance(self.fit_window, int) or not 3 <= self.fit_window <= 500:
            raise ControlConfigError("predictor.linearized.fit_window", self.fit_window, "must be an integer in [3, 500]")
        if self.hover is not None and (not isinstance(self.hover, (tuple, list)) or len(self.hover) != 3):
            raise ControlConfigError("predictor.linearized.hover", self.hover, "must be a list of 3 numbers [m] or omitted")


def hover_dynamics(cfg: LinearizedConfig) -> np.ndarray:
    """Continuous-time A (12, 12) of the linearised hover loop, state [e (3), v (3), roll, pitch,
    yaw error, body rates (3)] in the heading frame (e = position - setpoint).

    Position loop: a = kp (-e) - kd v, pitch_sp = a_x / g, roll_sp = -a_y / g (small angles);
    translational dynamics: dv_x = g pitch, dv_y = -g roll, dv_z = a_z (thrust compensated);
    attitude loop: angular acceleration = kp_att (sp - angle) - kd_att rate (nominal inertia: the
    arm's is ignored), yaw the same with its gains; euler rates = body rates (small angles).
    """
    a = np.zeros((12, 12))
    g = GRAVITY
    a[0:3, 3:6] = np.eye(3)
    a[3, 7] = g
    a[4, 6] = -g
    a[5, 2] = -cfg.kp_z
    a[5, 5] = -cfg.kd_z
    a[6:9, 9:12] = np.eye(3)
    # roll: sp = -a_y / g = (kp e_y + kd v_y) / g
    a[9, 1] = cfg.kp_att * cfg.kp_xy / g
    a[9, 4] = cfg.kp_att * cfg.kd_xy / g
    a[9, 6] = -cfg.kp_att
    a[9, 9] = -cfg.kd_att
    # pitch: sp = a_x / g = (-kp e_x - kd v_x) / g
    a[10, 0] = -cfg.kp_att * cfg.kp_xy / g
    a[10, 3] = -cfg.kp_att * cfg.kd_xy / g
    a[10, 7] = -cfg.kp_att
    a[10, 10] = -cfg.kd_att
    a[11, 8] = -cfg.kp_yaw
    a[11, 11] = -cfg.kd_yaw
    return a


def discretise(a: np.ndarray, dt: float, terms: int = 30) -> np.ndarray:
    """exp(A dt) by scaling and squaring of a Taylor series (exact to rounding for |A dt| <~ 1)."""
    norm = float(np.max(np.sum(np.abs(a), axis=1))) * dt
    s = max(0, int(math.ceil(math.log2(norm))) + 1) if norm > 0.5 else 0
    m = a * (dt / 2**s)
    out = np.eye(len(a))
    term = np.eye(len(a))
    for k in range(1, terms):
        term = term @ m / k
        out = out + term
    for _ in range(s):
        out = out @ out
    return out


class LinearizedPredictor:
    """'linearized': x(t + h dt) = exp(A dt)^h x(t) with A from hover_dynamics (module docstring)."""

    name = "linearized"
    causal = True

    def __init__(self, cfg: LinearizedConfig, ctx: PredictorContext) -> None:
        self.cfg = cfg
        self.dt = ctx.dt
        ad = discretise(hover_dynamics(cfg), ctx.dt)
        powers = [ad]
        for _ in range(MAX_HORIZON - 1):
            powers.append(ad @ powers[-1])
        self.powers = np.stack(powers)
        """exp(A dt)^h for h = 1..MAX_HORIZON, shape (H, 12, 12)."""
        self._x = np.zeros(12)
        self._fit = quadratic_fit_weights(cfg.fit_window, ctx.dt)
        self._hist = np.zeros((cfg.fit_window, 3))
        self._meas: Measurement | None = None
        self._set_setpoint(np.zeros(3), 0.0)
        self._started = False

    def _set_setpoint(self, pos: np.ndarray, yaw: float) -> None:
        self.setpoint = np.asarray(pos, float)
        self.yaw_sp = float(yaw)
        self._rot = heading_rot(self.yaw_sp)

    def reset(self, meas: Measurement) -> None:
        c = self.cfg
        self._set_setpoint(np.asarray(c.hover, float) if c.hover is not None else meas.uav_pos,
                           c.yaw if c.yaw is not None else float(meas.uav_rpy[2]))
        self._meas = None
        self._hist[:] = meas.uav_pos
        self._started = True

    def update(self, meas: Measurement) -> None:
        if not self._started:
            self.reset(meas)
        x = self._x
        rt = self._rot.T
        hist = self._hist
        hist[:-1] = hist[1:]
        hist[-1] = meas.uav_pos
        est = self._fit[:2] @ hist
        x[0:3] = rt @ (est[0] - self.setpoint)
        x[3:6] = rt @ est[1]
        x[6] = meas.uav_rpy[0]
        x[7] = meas.uav_rpy[1]
        x[8] = wrap_angle(float(meas.uav_rpy[2]) - self.yaw_sp)
        x[9:12] = meas.uav_omega
        self._meas = meas

    def forecast(self, n: int) -> Forecast:
        m = forecast_origin(self._meas, n, MAX_HORIZON, "")
        xs = self.powers[:n] @ self._x  # (n, 12)
        pos = self.setpoint + xs[:, 0:3] @ self._rot.T
        rpy = np.empty((n, 3))
        rpy[:, 0] = xs[:, 6]
        rpy[:, 1] = xs[:, 7]
        rpy[:, 2] = xs[:, 8] + self.yaw_sp
        return Forecast(t0=m.t, dt=self.dt, pos=pos, rot=euler_to_mats(rpy))

    def stats(self) -> dict[str, Any]:
        return {}
