"""The measurement adapter's tick (control/estimation.py `MeasurementAdapter.__call__`) and the
'none' predictor's held forecast (control/predict/base.py `HoldPose.forecast`) as compiled loops
(numba).

In Python the tick is the velocity filter in scalar code, control/frames.py `quat_to_mat` (nine
scalar expressions, then a numpy array), two `tolist`s, libm's asin, CPython's atan2 and two more
small arrays (about 3.5 us). The loop makes the same IEEE operations in the same order (no
fastmath, so no reassociation and no fused multiply-add contraction; the readings widened to
float64 first, as `tolist` widened them) into arrays the caller allocates anew every tick (an
array numba allocates costs about 0.45 us more to hand back than one passed in). CPython's
`min`/`max` (which keep their first argument against a NaN) and its `math.atan2` (which answers
NaN, infinite and zero arguments itself before calling libm's) are written out, so non-unit, NaN
and infinite quaternions give the Python form's bits too, but for the sign and payload of a NaN
made from two NaNs, which depend on the compiler's operand order (tested against the Python form,
tests/control/test_scalar_forms.py).

The held forecast was two `repeat`s (about 1.4 us); `hold_poses` copies the pose into the two new
arrays the caller allocates (the forecast owns them: consumers keep forecasts).

Compiled once per install and CPU and cached on disk as the predictors' loops (control/predict/
jit.py); loaded, and run once on dummy arrays, when an adapter or a HoldPose is made, not by `amc`
itself.
"""

from __future__ import annotations

import math

import numpy as np

from amc.control.predict.jit import compiled

__all__ = ["measure", "py_atan2", "hold_poses"]


@compiled
def py_atan2(y: float, x: float) -> float:
    """CPython's `math.atan2` (Modules/mathmodule.c `m_atan2`): NaN, infinities and a zero y
    answered before libm's atan2 is called."""
    if math.isnan(x) or math.isnan(y):
        return np.nan
    if math.isinf(y):
        if math.isinf(x):
            if math.copysign(1.0, x) == 1.0:
                return math.copysign(0.25 * math.pi, y)
            return math.copysign(0.75 * math.pi, y)
        return math.copysign(0.5 * math.pi, y)
    if math.isinf(x) or y == 0.0:
        if math.copysign(1.0, x) == 1.0:
            return math.copysign(0.0, y)
        return math.copysign(math.pi, y)
    return math.atan2(y, x)


@compiled
def measure(pos: np.ndarray, quat: np.ndarray, state: np.ndarray, dt: float, alpha: float, yaw: float,
            vel: np.ndarray, rot: np.ndarray, rpy: np.ndarray) -> None:
    """One tick of `MeasurementAdapter`: the motion-capture position pos (3,) [m] through the
    velocity filter, whose state (7,) is the last position, the filtered velocity and 1.0 once a
    position has been seen (0.0 before); the filtered velocity into vel (3,), `quat_to_mat(quat)`
    (quat (4,) (w, x, y, z)) into rot (3, 3), (roll, pitch, yaw) from it into rpy (3,)."""
    if state[6] != 0.0:
        # vel += alpha ((p - prev) / dt - vel), element by element
        for i in range(3):
            v = state[3 + i]
            state[3 + i] = v + ((np.float64(pos[i]) - state[i]) / dt - v) * alpha
    for i in range(3):
        state[i] = np.float64(pos[i])
        vel[i] = state[3 + i]
    state[6] = 1.0
    # quat_to_mat, entry by entry (its integers 1 and 2 are these doubles)
    w, x, y, z = np.float64(quat[0]), np.float64(quat[1]), np.float64(quat[2]), np.float64(quat[3])  # widened, as tolist
    rot[0, 0] = 1.0 - 2.0 * (y * y + z * z)
    rot[0, 1] = 2.0 * (x * y - w * z)
    rot[0, 2] = 2.0 * (x * z + w * y)
    rot[1, 0] = 2.0 * (x * y + w * z)
    rot[1, 1] = 1.0 - 2.0 * (x * x + z * z)
    rot[1, 2] = 2.0 * (y * z - w * x)
    r20 = 2.0 * (x * z - w * y)
    r21 = 2.0 * (y * z + w * x)
    r22 = 1.0 - 2.0 * (x * x + y * y)
    rot[2, 0] = r20
    rot[2, 1] = r21
    rot[2, 2] = r22
    # asin(max(-1.0, min(1.0, -r20))): CPython's min keeps 1.0 unless -r20 < 1.0, max keeps -1.0
    # unless that is > -1.0 (so a NaN gives asin(1.0))
    s = -r20
    c = s if s < 1.0 else 1.0
    c = c if c > -1.0 else -1.0
    rpy[0] = py_atan2(r21, r22)
    rpy[1] = math.asin(c)
    rpy[2] = yaw


@compiled
def hold_poses(pos: np.ndarray, rot: np.ndarray, fpos: np.ndarray, frot: np.ndarray) -> bool:
    """pos (3,) into every row of fpos (n, 3), rot (3, 3) into every matrix of frot (n, 3, 3) (of
    their dtypes: copies). False, and nothing written, if a shape is not that."""
    if pos.shape[0] != 3 or rot.shape[0] != 3 or rot.shape[1] != 3 or fpos.shape[1] != 3 \
            or frot.shape[0] != fpos.shape[0] or frot.shape[1] != 3 or frot.shape[2] != 3:
        return False
    for k in range(fpos.shape[0]):
        for i in range(3):
            fpos[k, i] = pos[i]
            for j in range(3):
                frot[k, i, j] = rot[i, j]
    return True
