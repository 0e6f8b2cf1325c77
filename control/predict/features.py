"""The UAV and arm state as the companion computer measures it, turned into predictor features.

Every learned predictor (ESN, ESN-RLS, AR) sees the same measured state, built here one tick at a
time from `Measurement` (so the offline training in console/studies/train.py and the online predictors
share one code path):

- UAV position relative to the reference pose (the pose at `reset`, which is the hover setpoint
  when a run starts), in the *heading frame* (world axes rotated by the reference yaw, so a model
  trained at yaw 0 applies at any hover yaw) [m];
- UAV velocity [m/s] and acceleration [m/s^2], and the smoothed position minus the measured one
  [m], from a local quadratic least-squares fit of the last `window` motion-capture positions
  evaluated at the newest sample (a causal Savitzky-Golay filter: exact for constant
  acceleration, so no lag from the smoothing). The Measurement's own velocity (differences
  low-passed at 25 Hz) is not used: with 0.2 mm motion-capture noise at 500 Hz it carries about
  5 cm/s of noise, 0.5 mm over 10 ms;
- roll, pitch and yaw relative to the reference yaw [rad]; body angular rate (gyro) [rad/s];
- joint positions [rad] and velocities [rad/s] from the encoders, and joint accelerations
  [rad/s^2] by filtering: the encoder velocity (quantised to 0.229 rpm) differenced and passed
  through two cascaded first-order low-passes (corner `qdd_corner_hz` each).

The vector, in order (FEATURE_NAMES): position (3), fitted velocity (3), roll, pitch, yaw (3),
gyro (3), q (4), qd (4), filtered qdd (4), fitted minus measured position (3), fitted
acceleration (3).

Pose increments (the learned predictors' outputs) are also in the heading frame: position deltas
[m] and roll/pitch/yaw deltas [rad] (yaw wrapped to [-pi, pi)).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from amc.control.types import Forecast, Measurement

__all__ = ["forecast_from_increments", "FEATURE_NAMES", "N_FEATURES", "POSE_NAMES", "StateFeatures", "pose_vector", "wrap_angle",
           "heading_rot", "euler_to_mats", "quadratic_fit_weights", "pose_kernel"]

FEATURE_NAMES = (
    "dx", "dy", "dz", "vx", "vy", "vz", "roll", "pitch", "dyaw", "wx", "wy", "wz",
    "q1", "q2", "q3", "q4", "qd1", "qd2", "qd3", "qd4", "qdd1", "qdd2", "qdd3", "qdd4",
    "sx", "sy", "sz", "ax", "ay", "az",
)
"""Names of the feature vector's entries, in order (see the module docstring for units)."""
N_FEATURES = len(FEATURE_NAMES)

POSE_NAMES = ("x", "y", "z", "roll", "pitch", "yaw")
"""Pose vector entries: heading-frame position [m] and roll/pitch/yaw [rad]."""


def wrap_angle(a: np.ndarray | float) -> np.ndarray | float:
    """Angle(s) wrapped to [-pi, pi) [rad]."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def heading_rot(yaw: float) -> np.ndarray:
    """Rz(yaw), shape (3, 3): heading frame -> world."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def euler_to_mats(rpy: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) for each row of rpy (K, 3) [rad]: shape (K, 3, 3)."""
    c = np.cos(rpy)
    s = np.sin(rpy)
    cr, cp, cy = c[:, 0], c[:, 1], c[:, 2]
    sr, sp, sy = s[:, 0], s[:, 1], s[:, 2]
    r = np.empty((len(rpy), 3, 3)) if out is None else out
    # each entry's last operation writes into r (out=); cy sp and sy sp are formed once
    mul, sub, add = np.multiply, np.subtract, np.add
    cysp, sysp = cy * sp, sy * sp
    mul(cy, cp, out=r[:, 0, 0])
    sub(cysp * sr, sy * cr, out=r[:, 0, 1])
    add(cysp * cr, sy * sr, out=r[:, 0, 2])
    mul(sy, cp, out=r[:, 1, 0])
    add(sysp * sr, cy * cr, out=r[:, 1, 1])
    sub(sysp * cr, cy * sr, out=r[:, 1, 2])
    np.negative(sp, out=r[:, 2, 0])
    mul(cp, sr, out=r[:, 2, 1])
    mul(cp, cr, out=r[:, 2, 2])
    return r


def quadratic_fit_weights(window: int, dt: float) -> np.ndarray:
    """Weights w (3, window) such that w @ x[-window:] gives the value, first and second
    derivative at the newest sample of a least-squares quadratic through the last `window`
    samples (oldest first) spaced dt [s]."""
    if window < 3:
        raise ValueError(f"window = {window}: must be at least 3 samples")
    tt = (np.arange(window) - (window - 1)) * dt
    a = np.vander(tt, 3, increasing=True)  # [1, t, t^2]
    w = np.linalg.pinv(a)
    w[2] *= 2.0
    return w


def pose_vector(meas: Measurement, ref_pos: np.ndarray, ref_rot_t: np.ndarray, ref_yaw: float,
                out: np.ndarray | None = None) -> np.ndarray:
    """The measured pose relative to the reference pose: heading-frame position [m], roll, pitch,
    yaw - ref_yaw [rad]; shape (6,). `ref_rot_t` is heading_rot(ref_yaw).T."""
    o = np.empty(6) if out is None else out
    np.matmul(ref_rot_t, meas.uav_pos - ref_pos, out=o[0:3])
    roll, pitch, yaw = meas.uav_rpy.tolist()
    o[3:6] = (roll, pitch, wrap_angle(yaw - ref_yaw))
    return o


class StateFeatures:
    """Builds the measured-state feature vector, shape (N_FEATURES,), one tick at a time.

    Args:
        dt: control period [s].
        qdd_corner_hz: corner of each of the two low-passes on the differenced joint velocity [Hz].
        window: samples of the quadratic fit of the position [-].
    """

    def __init__(self, dt: float, qdd_corner_hz: float = 15.0, window: int = 40) -> None:
        self.dt = dt
        self.window = int(window)
        self._fit = quadratic_fit_weights(self.window, dt)
        self._hist = np.zeros((self.window, 3))
        self._est = np.zeros((3, 3))
        self.alpha = 1.0 - math.exp(-2.0 * math.pi * qdd_corner_hz * dt)
        self.x = np.zeros(N_FEATURES)
        """The latest feature vector (overwritten in place by `step`)."""
        self.pose = np.zeros(6)
        """The latest pose vector (see pose_vector), overwritten in place by `step`."""
        self.ref_pos = np.zeros(3)
        self.ref_yaw = 0.0
        self.ref_rot_t = np.eye(3)
        self._rot_c = np.eye(3)
        """ref_rot_t in C order (the compiled loop's one layout; the same numbers)."""
        self._filt = np.zeros((3, 4))
        """The joint-acceleration filters' state: rows qd of the last tick, first and second low-pass."""
        self._have_prev = False
        self._fresh = True
        # load the compiled loop now, not in a flight's first tick (numba: about 0.5 s, which a paced
        # console would count as missed ticks), on copies of what it writes (the same array types)
        v3, v4 = np.zeros(3), np.zeros(4)
        features_kernel()(self._rot_c, self.ref_pos, 0.0, self._fit, self.alpha, self.dt, True, False, v3, v3.copy(),
                          v3.copy(), v4, v4.copy(), self._hist.copy(), self._est.copy(), self._filt.copy(),
                          self.pose.copy(), self.x.copy())
        # and the forecast's pose loop, which every owner of these features calls (the array types
        # `forecast_from_increments` passes: all C-ordered)
        pose_kernel()(v3.copy(), np.eye(3), v3.copy(), np.zeros((1, 6)), np.empty((1, 3)), np.empty((1, 3)),
                      np.empty((1, 3, 3)))

    def reset(self, meas: Measurement) -> None:
        """Take the reference pose from this measurement and clear the filters."""
        self.ref_pos = np.array(meas.uav_pos, float)
        self.ref_yaw = float(meas.uav_rpy[2])
        self.ref_rot_t = heading_rot(self.ref_yaw).T
        self._rot_c = np.ascontiguousarray(self.ref_rot_t)
        self._have_prev = False
        self._fresh = True
        self._filt[:] = 0.0

    def step(self, meas: Measurement) -> np.ndarray:
        """Features of this tick's measurement (the returned array is `self.x`, reused).

        control/predict/features_kernel.py's compiled loop: the pose relative to the reference
        (heading-frame position, roll, pitch, yaw - ref_yaw wrapped), the position history and its
        quadratic fit, the joint accelerations' two low-passes, with the bits of their numpy form
        (tested against it) without its dozen numpy calls on 3- and 4-vectors."""
        features_kernel()(self._rot_c, self.ref_pos, self.ref_yaw, self._fit, self.alpha, self.dt, self._fresh,
                          self._have_prev, meas.uav_pos, meas.uav_rpy, meas.uav_omega, meas.q, meas.qd, self._hist,
                          self._est, self._filt, self.pose, self.x)
        self._fresh = False
        self._have_prev = True
        return self.x


def forecast_from_increments(meas: Measurement, inc: np.ndarray, heading_rot: np.ndarray, dt: float,
                             rpy_out: np.ndarray | None = None) -> Forecast:
    """The forecast of the learned predictors from their pose increments `inc` (n, 6): position
    increments in the heading frame (rotated to the world by `heading_rot`) and roll / pitch / yaw
    increments [m, rad] added to the measured pose. `rpy_out` (n, 3): a buffer for the angles.

    The positions, angles and rotations are control/predict/pose_kernel.py's compiled loop: the
    bits of `meas.uav_pos + inc[:, 0:3] @ heading_rot.T` and `euler_to_mats(meas.uav_rpy + inc[:,
    3:6])` (tested) without a BLAS call and two dozen numpy calls."""
    n = len(inc)
    pos, rot = np.empty((n, 3)), np.empty((n, 3, 3))
    # C order throughout (AR's einsum gives its increments in Fortran order): the one layout the
    # loop was warmed for, so numba compiles no other version inside a flight
    pose_kernel()(np.ascontiguousarray(meas.uav_pos, float), np.ascontiguousarray(heading_rot, float),
                  np.ascontiguousarray(meas.uav_rpy, float), np.ascontiguousarray(inc, float),
                  pos, np.empty((n, 3)) if rpy_out is None else rpy_out, rot)
    return Forecast(t0=meas.t, dt=dt, pos=pos, rot=rot)


def pose_kernel() -> Any:
    """control/predict/pose_kernel.py's `poses_from_increments`, imported on first use: it loads
    numba (about 0.3 s), which a process that makes no learned forecast does not pay."""
    global _pose_kernel
    if _pose_kernel is None:
        from amc.control.predict.pose_kernel import poses_from_increments

        _pose_kernel = poses_from_increments
    return _pose_kernel


_pose_kernel = None
"""pose_kernel.poses_from_increments once `pose_kernel` has loaded it."""


def features_kernel() -> Any:
    """control/predict/features_kernel.py's `features_step`, imported on first use (it loads
    numba), then kept."""
    global _features_kernel
    if _features_kernel is None:
        from amc.control.predict.features_kernel import features_step

        _features_kernel = features_step
    return _features_kernel


_features_kernel = None
"""features_kernel.features_step once `features_kernel` has loaded it."""
