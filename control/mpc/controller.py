"""The constrained MPC on end-effector acceleration (paper Section IV-B, eqs. 20-30, Remarks 2-4).

One tick:
  1. y_ref(t+i), i = 1..N: the world reference rows 1..N in F_Delta (eq. 10), with the forecast
     UAV poses when a Forecast is given, else the measured pose held over the horizon.
  2. State h = [p0; v0] in F_Delta: p0 = FK(q_nom), the position of the kinematic joint
     trajectory the MPC commands, and v0 = the MPC's own integrated velocity (continuous,
     Remark 3). Not FK(measured encoders): that would close the MPC loop through the servos' ~7 Hz
     position bandwidth and one tick of bus latency, which a 30 ms horizon cannot stabilise. The
     measured joints enter through Delta q instead.
  3. Build the QP from the terms of control/mpc/terms.py and solve it; if a predicted y_i leaves
     the safe region, multiply lambda3 by `refine_factor` and solve again (Remark 4).
     The common tick skips all of it: the unconstrained optimum (one precomputed matrix times the
     tick's vector) is taken when it is within its bounds and cheap conservative tests show that
     the QP would have no rows (no slack pair, no joint row), which also rules out a refinement.
  4. Apply u_0 only: v0 <- v0 + dt u_0 and, eq. 28,
        q_cmd <- q_cmd + dt (J_v^+ v0 - varsigma Delta q).

Delta q (eq. 28, "the joint tracking error at the current time") is measured minus *desired*
joint position, Delta q = q_meas - q_nom, where q_nom <- q_nom + dt J_v^+ v0 is the kinematic joint
trajectory without the correction. With Delta q = q_meas - q_cmd instead, a servo that sags
under gravity (a steady q_meas != q_cmd) would make the correction integrate for ever; with
q_nom the correction is an integral action that settles when the joints reach q_nom, i.e. the
command is offset by exactly the sag.

A failed solve never raises and is counted: the last feasible plan is shifted by one step
(zero-padded) and its first acceleration applied (a failed refinement keeps the tick's earlier
solution instead).
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from amc.control.arm.kinematics import QDOT_MAX, ArmModel, damped_pinv, pinv_kernel
from amc.control.controllers.base import ControlContext
from amc.control.frames import P_DELTA_FLU, R_DELTA_FLU, world_to_arm_base
from amc.control.mpc.qp import BACKENDS, QPBackend, QPProblem, QPResult, make_backend
from amc.control.mpc.terms import (
    AccelerationBounds,
    JointLimits,
    MPCState,
    Prediction,
    SmoothnessCost,
    TrackingCost,
    WorkspaceMargin,
)
from amc.control.types import ArmCommand, Forecast, Measurement, ReferenceWindow, SafeRegion
from amc.control.validate import ControlConfigError, check_number

__all__ = ["MPCConfig", "MPCQP", "MPCController", "pitch_task_rate"]


def _peak(xs: list[float]) -> float:
    """max |x| as float(np.max(np.abs(xs))): a NaN if any x is one."""
    p = abs(xs[0])
    for x in xs[1:]:
        a = abs(x)
        if a > p or a != a:
            p = a
    return p


def _reference_kernel() -> Any:
    """control/mpc/reference_kernel.py's `reference_along`, imported on first use (it loads numba,
    about 0.3 s, which a process flying no MPC does not pay), then kept."""
    global _reference_along
    if _reference_along is None:
        from amc.control.mpc.reference_kernel import reference_along

        _reference_along = reference_along
    return _reference_along


_reference_along = None
"""reference_kernel.reference_along once `_reference_kernel` has loaded it."""

_SIGNS = np.diag(R_DELTA_FLU).copy()
"""The diagonal of R_Delta^FLU (diagonal: the signs of the y and z flips), for `_reference_kernel`."""

_READ_ONLY_ROW = np.zeros((1, 3))
_READ_ONLY_ROW.flags.writeable = False
"""A read-only (1, 3) array, to warm `_reference_kernel` for a fixed reference's window."""


def _clip(x: float, lo: float, hi: float) -> float:
    """np.clip / np.minimum(np.maximum(x, lo), hi) of one float (a NaN passes through)."""
    x = lo if x < lo else x
    return hi if x > hi else x


_HISTORY = 100_000
"""Per-solve statistics kept (the most recent ones) [-]."""

def _check(field: str, value: float, lo: float, hi: float) -> None:
    check_number("mpc." + field, value, lo, hi)


@dataclass(frozen=True)
class MPCConfig:
    """Weights and limits of the MPC. Defaults are tuned for dt = 2 ms, N = 15.

    Scale of the default weights: a 1 mm tracking error held over the horizon costs
    N * 1e6 * 1e-6 = 15; an acceleration increment of 5 m/s^2 costs 0.5 * 25 = 12.5. So the
    plan reacts to millimetres with increments of a few m/s^2 per tick, and the Hessian entries
    are O(1) (good conditioning for the solver).
    """

    horizon: int = 15
    """Prediction horizon N [steps] (paper Remark 2: 15)."""
    track_weight: float = 1e6
    """Lambda1, tracking weight on every axis and step [1/m^2]."""
    smooth_weight: float = 0.5
    """Lambda2, weight on acceleration increments Delta u [s^4/m^2]."""
    margin_weight: float = 1e7
    """lambda3, workspace margin weight [1/m^2] (10x Lambda1: the margin wins over tracking)."""
    d0: float = 0.01
    """Safe distance d0 to the workspace faces [m]."""
    u_max: float = 20.0
    """Acceleration bound |u| <= u_max per axis [m/s^2]. Justification: the XM430's 4.1 N.m stall
    torque on the ~0.02 kg m^2 arm inertia about joint 2 (links plus reflected rotor) leaves, after
    ~1 N.m of gravity load, about 150 rad/s^2, i.e. ~40 m/s^2 at 0.27 m reach; half of it is kept."""
    varsigma: float = 10.0
    """Gain of the eq.-28 joint-error correction [1/s]: an integral action on the servo error,
    kept well below the ~44 rad/s servo bandwidth (20 already overshoots a step)."""
    correction_lead: float = 0.04
    """Lead time tau of the eq.-28 correction [s]: the command also gets -varsigma tau Delta q, a
    proportional part beside the integral (q_cmd = q_int - varsigma (integral of Delta q + tau Delta q)).
    `amc analyze loop` measures the correction loop in flight: through the arm's reaction on the
    UAV its plant lags 105 deg at 3.5 Hz in the shoulder, where the paper's plain integrator
    (tau = 0) goes unstable from varsigma = 13 (gain margin 2 dB at varsigma = 10). tau = 0.04 s
    adds the phase that loop lacks there: unstable from about 56, and the end-effector error of
    the setpoint mission halves (mu 2.2 -> 1.3 mm, wind 2.9 -> 2.0 mm, 20 s, seed 0)."""
    joint_margin: float = 0.05
    """Joint limits are kept this far inside the arm's limits [rad]."""
    backend: str = "piqp"
    """QP backend name (control/mpc/qp.py BACKENDS)."""
    refine_factor: float = 10.0
    """Factor on lambda3 per iterative refinement (Remark 4) [-]."""
    max_refinements: int = 3
    """Largest number of refinements per tick [-]."""
    shortcut: bool = True
    """Skip the solver when the unconstrained optimum -H^-1 g (H on u is constant, factored once)
    satisfies every bound and row: it is then the exact constrained optimum (KKT with zero
    multipliers). False sends every problem to the backend."""
    tool_pitch: float | None = None
    """Orientation task in the arm's null space, off (None) by default: hold the tool pitch
    q2 + q3 + q4 at this value [rad] (-pi/2: pointing down, the peg-in-hole missions). The MPC
    controls the end-effector position only and J_v^+ leaves the redundant DOF free, so the pitch
    drifts as the arm moves (about 0.13 rad rms with the tool down in hover); with the task, eq. 28's
    joint rate J_v^+ v gets n k (pitch* - pitch) / (g^T n), n = (I - J_v^+ J_v) g, g = [0, 1, 1, 1],
    which does not move the end-effector (n is in J_v's null space) and is dropped while it would
    push a joint past its margin. It does not cancel the pitch rate of J_v^+ v (full task
    priority): the joint motions that asks for destabilise the coupled arm and UAV."""
    tool_pitch_gain: float = 5.0
    """Rate k of the tool-pitch task [1/s]."""
    lead_steps: int = 0
    """Transform step i's reference with the forecast pose at i + lead_steps (capped at the last
    forecast row): the servos realise a joint command about 20 ms (10 ticks) after it is sent, so
    the arm should be where the UAV will be then. 0: the paper's eq. 10, pose i for step i."""
    pitch_rate_weight: float = 0.0
    """w >= 0: the joint rates of eq. 28 minimise |qdot|^2 + w (qdot2 + qdot3 + qdot4)^2 among
    those giving the end-effector velocity (a weighted pseudo-inverse, `weighted_pinv`), so the
    arm moves the point with less swing of the tool pitch; 0: the plain J_v^+ of eq. 15. (In
    peg-in-hole-wind, w = 3 and 30 made the coupled loop worse: moving the point with the shoulder and
    elbow instead of the wrist swings more of the arm's mass against the UAV.)"""
    def __post_init__(self) -> None:
        if not isinstance(self.horizon, int) or isinstance(self.horizon, bool) or not 1 <= self.horizon <= 30:
            raise ControlConfigError("mpc.horizon", self.horizon, "must be an integer in [1, 30]")
        _check("track_weight", self.track_weight, 1e-6, 1e12)
        _check("smooth_weight", self.smooth_weight, 1e-9, 1e9)
        _check("margin_weight", self.margin_weight, 1e-6, 1e14)
        _check("d0", self.d0, 0.0, 0.1)
        _check("u_max", self.u_max, 0.1, 200.0)
        _check("varsigma", self.varsigma, 0.0, 100.0)
        _check("correction_lead", self.correction_lead, 0.0, 0.5)
        if self.tool_pitch is not None:
            _check("tool_pitch", self.tool_pitch, -math.pi, math.pi)
        _check("tool_pitch_gain", self.tool_pitch_gain, 0.0, 100.0)
        _check("pitch_rate_weight", self.pitch_rate_weight, 0.0, 1e6)
        if not isinstance(self.lead_steps, int) or isinstance(self.lead_steps, bool) or not 0 <= self.lead_steps <= 20:
            raise ControlConfigError("mpc.lead_steps", self.lead_steps, "must be an integer in [0, 20]")
        _check("joint_margin", self.joint_margin, 0.0, 0.5)
        _check("refine_factor", self.refine_factor, 1.0, 1e4)
        if not isinstance(self.shortcut, bool):
            raise ControlConfigError("mpc.shortcut", self.shortcut, "must be true or false")
        if not isinstance(self.max_refinements, int) or not 0 <= self.max_refinements <= 10:
            raise ControlConfigError("mpc.max_refinements", self.max_refinements, "must be an integer in [0, 10]")
        if self.backend not in BACKENDS:
            raise ControlConfigError("mpc.backend", self.backend, f"must be one of {', '.join(BACKENDS)}")


_PITCH_GRAD = np.array([0.0, 1.0, 1.0, 1.0])


def weighted_pinv(j: np.ndarray, w: float, damping: float = 1e-4) -> np.ndarray:
    """M^-1 J^T (J M^-1 J^T + damping^2 I)^-1 with M = I + w g g^T, g = [0, 1, 1, 1], shape (4, 3):
    the joint rate of least |qdot|^2 + w (g^T qdot)^2 that gives J qdot = v (w = 0: damped_pinv).
    M^-1 = I - w / (1 + 3 w) g g^T (Sherman-Morrison, g^T g = 3)."""
    if w <= 0.0:
        return damped_pinv(j, damping)
    m_inv = np.eye(4) - (w / (1.0 + 3.0 * w)) * np.outer(_PITCH_GRAD, _PITCH_GRAD)
    jm = j @ m_inv
    return jm.T @ np.linalg.inv(jm @ j.T + damping * damping * np.eye(j.shape[0]))


def pitch_task_rate(q: np.ndarray, jv: np.ndarray, jp: np.ndarray, pitch: float, gain: float,
                    q_lo: np.ndarray | None = None, q_hi: np.ndarray | None = None) -> np.ndarray:
    """Joint rate [rad/s], shape (4,), in the null space of J_v (3, 4) (J_v^+ = jp, (4, 3)) that
    brings the tool pitch q2 + q3 + q4 to `pitch` [rad] at rate `gain` [1/s] (MPCConfig.tool_pitch).
    Zero when it would push a joint already at q_lo / q_hi [rad] further out (limits come first)."""
    n = _PITCH_GRAD - jp @ (jv @ _PITCH_GRAD)
    g = float(_PITCH_GRAD @ n)
    if g < 1e-6:                   # the pitch cannot move without moving the end-effector
        return np.zeros(4)
    dq = n * (gain * (pitch - float(q[1] + q[2] + q[3])) / g)
    if q_lo is not None and q_hi is not None and bool(np.any(((q <= q_lo) & (dq < 0)) | ((q >= q_hi) & (dq > 0)))):
        return np.zeros(4)
    return dq


class MPCQP:
    """Builds the MPC's QP from its terms; the constant parts are built once here.

    Decision vector x = [u (3N) ; s (n_s)], see control/mpc/terms.py. `build` only computes the
    per-tick vectors and the rows of the terms that can become active.

    The shortcut's pieces are precomputed too: with e = f - y_ref (the free tracking error, shape
    (N, 3)), the gradient on u is g_u = 2 kron(gamma^T, W1) e - 2 [W2 u_prev; 0], so the
    unconstrained optimum -H_u^-1 g_u is one constant matrix K, shape (3N, 3N + 3), times
    [e.ravel(); u_prev] (`unconstrained`), with no QPProblem built.
    """

    _SLACK_CACHE = 64
    """Largest number of (n_s, lambda3) slack blocks kept by `build` [-]."""

    def __init__(self, cfg: MPCConfig, dt: float, arm: ArmModel, region: "SafeRegion | None") -> None:
        self.cfg = cfg
        N = cfg.horizon
        self.pred = Prediction(N, dt)
        self.tracking = TrackingCost(self.pred, np.full(3, cfg.track_weight))
        self.smoothness = SmoothnessCost(self.pred, np.full(3, cfg.smooth_weight))
        self.accel = AccelerationBounds(self.pred, np.full(3, -cfg.u_max), np.full(3, cfg.u_max))
        self.margin = (WorkspaceMargin(self.pred, region, cfg.d0, self.accel.abs_max)
                       if region is not None else None)
        self.joints = JointLimits(self.pred, arm.q_min, arm.q_max, cfg.joint_margin, self.accel.abs_max)
        self.n_u = 3 * N
        self.H_u = self.tracking.hessian() + self.smoothness.hessian()
        """Constant Hessian on u, shape (3N, 3N)."""
        self._H_u_inv = np.linalg.inv(self.H_u)     # H_u is positive definite (Q2 alone is)
        ge = 2.0 * np.kron(self.pred.gamma.T, np.diag(self.tracking.w))      # g_u = ge e.ravel() + ...
        self._K = np.hstack([-self._H_u_inv @ ge, 2.0 * self._H_u_inv[:, :3] * self.smoothness.w[None, :]])
        """The unconstrained optimum's map from [e.ravel(); u_prev], shape (3N, 3N + 3)."""
        self._z = np.zeros(self.n_u + 3)
        self._e = self._z[:self.n_u].reshape(N, 3)      # a view: e is written straight into z
        self._t_col = self.pred.t[:, None]
        self._slack: dict[tuple[int, float], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._no_rows = (np.zeros((0, self.n_u)), np.zeros(0))
        self._no_pairs = np.zeros(0, dtype=int)

    def unconstrained(self, p0: np.ndarray, v0: np.ndarray, u_prev: np.ndarray, y_ref: np.ndarray) -> np.ndarray:
        """-H_u^-1 g_u for the tick's p0, v0 [m, m/s] (3,), u_prev [m/s^2] (3,) and y_ref (N, 3) [m]:
        the optimum when no constraint is active, shape (3N,) (a new array)."""
        e = self._e
        np.multiply(self._t_col, v0, out=e)
        e += p0                                 # f = p0 + t v0, as Prediction.free
        e -= y_ref
        self._z[self.n_u:] = u_prev
        return self._K @ self._z

    def shortcut_applies(self, st: MPCState, u: np.ndarray) -> bool:
        """True if `u` (the unconstrained optimum) is within its bounds and no slack pair or joint
        row can be needed: then `build(st, lam3)` has no rows, u is its exact optimum, and every
        predicted point stays >= d0 inside every face (so no refinement is needed either). False
        does not mean the shortcut fails, only that the full problem must be looked at."""
        if not self.accel.contains(u):
            return False
        if self.margin is not None and self.margin.may_select(st):
            return False
        return not self.joints.may_bind(st)

    def unconstrained_optimum(self, problem: QPProblem) -> np.ndarray | None:
        """x = [-H_u^-1 g_u ; 0] if it satisfies all constraints of `problem` (then it is the
        problem's exact optimum: no constraint active, and zero slacks minimise lambda3 s^2),
        else None. Shape (n,)."""
        x = np.zeros(problem.n)
        x[:self.n_u] = -self._H_u_inv @ problem.g[:self.n_u]
        return x if problem.violation(x) <= 0.0 else None

    def _slack_parts(self, n_s: int, lam3: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(H, lb, ub) of the problem with n_s slacks and margin weight lam3; constant, so cached
        (never written to after they are made)."""
        key = (n_s, lam3)
        parts = self._slack.get(key)
        if parts is None:
            n_u = self.n_u
            n = n_u + n_s
            H = np.zeros((n, n))
            H[:n_u, :n_u] = self.H_u
            H.flat[n_u * (n + 1)::n + 1] = 2.0 * lam3
            lb_u, ub_u = self.accel.bounds()
            lb = np.concatenate([lb_u, np.zeros(n_s)])
            ub = np.concatenate([ub_u, np.full(n_s, np.inf)])
            if len(self._slack) >= self._SLACK_CACHE:
                self._slack.clear()
            parts = self._slack[key] = (H, lb, ub)
        return parts

    def build(self, st: MPCState, lam3: float) -> tuple[QPProblem, int]:
        """The QP of one tick for margin weight lam3 [1/m^2], and its number of slacks n_s.
        H, lb and ub are shared between calls (read only); copy the problem to keep it."""
        n_u = self.n_u
        g_u = self.tracking.gradient(st) + self.smoothness.gradient(st)
        lb_u, ub_u = self.accel.bounds()
        # the cheap tests first: when they rule rows out, the (N, 4) / (N, m) selections are skipped
        g_j, h_j = self.joints.rows(st) if self.joints.may_bind(st) else self._no_rows
        if self.margin is not None and self.margin.may_select(st):
            steps, faces = self.margin.select(st)
        else:
            steps = faces = self._no_pairs
        n_s = len(steps)
        if n_s == 0:
            return QPProblem(self.H_u, g_u, g_j, h_j, lb_u, ub_u), 0
        g_w, h_w = self.margin.rows(st, steps, faces)
        H, lb, ub = self._slack_parts(n_s, lam3)
        n = n_u + n_s
        G = np.zeros((n_s + len(h_j), n))
        G[:n_s, :n_u] = g_w
        G.flat[n_u:n_s * (n + 1):n + 1] = -1.0              # -I on the slacks of the margin rows
        G[n_s:, :n_u] = g_j
        g = np.zeros(n)
        g[:n_u] = g_u
        return QPProblem(H, g, G, np.concatenate([h_w, h_j]), lb, ub), n_s


class MPCController:
    """The paper's predictive optimization scheme (Algorithm 3, steps 14-21) as a Controller.

    Per-tick diagnostics: `last_solve_us` (all solves of the last tick, [us]), `last_status`,
    `last_refinements`, `last_plan` (the accelerations applied from, shape (N, 3) [m/s^2]),
    `last_prediction` (y_1..y_N, shape (N, 3) [m]). Set `recorder` to a list to have every
    solved QPProblem appended (copies), e.g. for `benchmark_backends`.
    """

    name = "mpc"

    def __init__(self, cfg: MPCConfig, ctx: "ControlContext") -> None:
        self.ctx = ctx
        self.dt = float(ctx.dt)
        self.arm = ctx.arm
        """The arm model of the controlled point (ctx.arm with the reference's tool, `_use_tool`)."""
        self.region = ctx.safe_region
        self.recorder: list[QPProblem] | None = None
        self._pending: MPCConfig | None = None
        self._apply_config(cfg)
        # load the compiled reference and pseudo-inverse loops now, not in the flight's first tick (a
        # paced console would count numba's load, about 0.5 s, as missed ticks; on an empty cache a
        # compile, seconds). Both kinds of reference window: a fixed reference's is read-only, which
        # numba compiles apart (tests/console/test_warm_kernels.py)
        for p in (np.zeros((1, 3)), _READ_ONLY_ROW):
            _reference_kernel()(p, np.zeros((1, 3)), np.eye(3)[None], P_DELTA_FLU, _SIGNS, np.empty((1, 3)))
        pinv_kernel()
        self._q_cmd = np.zeros(4)
        self._q_nom = np.zeros(4)
        self._v = np.zeros(3)
        self._u_prev = np.zeros(3)
        self._plan: np.ndarray | None = None
        self.solves = 0
        self.shortcuts = 0
        """Solves answered by the unconstrained optimum (no backend call)."""
        self.refinements = 0
        self.failures = 0
        self.unsafe = 0
        """Ticks whose plan still left the safe region after the last refinement."""
        self.rate_limited = 0
        """Ticks whose joint rates were scaled to QDOT_MAX or whose nominal joints met a limit."""
        self.solve_times_us: deque[float] = deque(maxlen=_HISTORY)
        self.iterations: deque[int] = deque(maxlen=_HISTORY)
        """Iterations of the backend calls (shortcut solves excluded)."""
        self.last_solve_us = 0.0
        self.last_status = "none"
        self.last_refinements = 0
        self.last_plan = np.zeros((cfg.horizon, 3))
        self._last_from: tuple[Prediction, np.ndarray, np.ndarray] | None = None   # last_prediction's (pred, p0, v0)

    @property
    def last_prediction(self) -> np.ndarray:
        """y_1..y_N predicted from the last tick's state under `last_plan`, shape (N, 3) [m]
        (computed when asked: the tick itself does not need it)."""
        if self._last_from is None:
            return np.zeros((self.cfg.horizon, 3))
        pred, p0, v0 = self._last_from
        return pred.positions(p0, v0, self.last_plan)

    # -- configuration ---------------------------------------------------------------------------
    def _apply_config(self, cfg: MPCConfig) -> None:
        old = getattr(self, "cfg", None)
        self.cfg = cfg
        self.qp = MPCQP(cfg, self.dt, self.arm, self.region)
        if old is None or old.backend != cfg.backend:
            self.backend: QPBackend = make_backend(cfg.backend)
        if old is not None and old.horizon != cfg.horizon and getattr(self, "_plan", None) is not None:
            plan = np.zeros((cfg.horizon, 3))
            k = min(cfg.horizon, old.horizon)
            plan[:k] = self._plan[:k]
            self._plan = plan

    def update_config(self, cfg: MPCConfig) -> None:
        """Use `cfg` from the next tick on (weights, limits, horizon, backend); state is kept."""
        if not isinstance(cfg, MPCConfig):
            raise ControlConfigError("mpc", cfg, "must be an MPCConfig")
        self._pending = cfg

    def set_backend(self, backend: QPBackend) -> None:
        """Use a backend object directly (tests inject failing ones, benchmarks others)."""
        self.backend = backend

    # -- Controller protocol ---------------------------------------------------------------------
    def reset(self, meas: Measurement, ref: ReferenceWindow) -> None:
        """Start from the measured joints at rest: no jump in the command."""
        self._q_cmd = np.array(meas.q, float)
        self._q_nom = self._q_cmd.copy()
        self._v = np.zeros(3)
        self._u_prev = np.zeros(3)
        self._plan = None
        self.arm = self.ctx.arm.with_tool(ref.tool)

    def reference(self, meas: Measurement | None, ref: ReferenceWindow, forecast: Forecast | None) -> np.ndarray:
        """y_ref(t+i), i = 1..N, in F_Delta [m], shape (N, 3) (eq. 10). Rows beyond the window
        or the forecast repeat their last row. `meas` is only read without a forecast."""
        N = self.cfg.horizon
        pos = ref.pos
        p = pos[1:N + 1] if len(pos) > N else pos[np.minimum(np.arange(1, N + 1), len(pos) - 1)]
        if forecast is None or len(forecast.pos) == 0:
            return world_to_arm_base(p, meas.uav_pos, meas.uav_rot)
        fpos, frot = forecast.pos, forecast.rot
        lead = self.cfg.lead_steps
        if len(fpos) >= N + lead:
            fpos, frot = fpos[lead:N + lead], frot[lead:N + lead]
        else:
            idx = np.minimum(np.arange(N) + lead, len(fpos) - 1)
            fpos, frot = fpos[idx], frot[idx]
        # world_to_arm_base_along(p, fpos, frot), its bits, in one compiled loop (also when every row
        # holds one pose: 'none')
        y = np.empty((N, 3))
        _reference_kernel()(np.ascontiguousarray(p), np.ascontiguousarray(fpos), np.ascontiguousarray(frot), P_DELTA_FLU,
                            _SIGNS, y)
        return y

    def step(self, meas: Measurement, ref: ReferenceWindow, forecast: Forecast | None) -> ArmCommand:
        if self._pending is not None:
            self._apply_config(self._pending)
            self._pending = None
        if ref.tool is not None or self.arm is not self.ctx.arm:
            self._use_tool(ref.tool)
        cfg, qp, dt = self.cfg, self.qp, self.dt
        q_nom, v0 = self._q_nom, self._v
        dq = np.asarray(meas.q, float) - q_nom
        p0, jv = self.arm.position_and_jacobian(q_nom)
        jp = damped_pinv(jv) if cfg.pitch_rate_weight <= 0.0 else weighted_pinv(jv, cfg.pitch_rate_weight)
        shift = None if self.arm is self.ctx.arm else self.arm.tool_rotation(q_nom) @ np.asarray(self.arm.tool)
        st = MPCState(p0=p0, v0=v0, u_prev=self._u_prev, y_ref=self.reference(meas, ref, forecast),
                      q0=self._q_cmd, jv_pinv=jp, dq_corr=cfg.varsigma * dq, shift=shift)
        plan = self._shortcut(st) if cfg.shortcut and self.recorder is None else None
        if plan is None:
            plan, status = self._solve(st)
        else:
            status = "ok"
        self._plan = self.last_plan = plan
        self._last_from = (qp.pred, p0, v0)
        u0 = plan[0]
        # Remark 3 / eq. 28: apply the first acceleration only (new arrays: st and _last_from keep theirs)
        v = v0 + dt * u0
        qdot = jp @ v
        if cfg.tool_pitch is not None:
            qdot += pitch_task_rate(q_nom, jv, jp, cfg.tool_pitch, cfg.tool_pitch_gain, qp.joints.q_lo,
                                    qp.joints.q_hi)
        # the servos' speed and the joint limits bound what a command can do (as the baselines'):
        # the rates scaled down together (same direction) past QDOT_MAX, the nominal joints stopped
        # at their limits, and the nominal velocity then the one the joints really take, so that
        # nothing winds up near a singularity or against a blocked arm (a pen wedged in the bore
        # would otherwise integrate the command without bound)
        # from here on element by element in scalar Python on the 4 joints (each numpy call on 4
        # numbers costs more than its arithmetic): the same operations in the same order as the
        # array form, np.clip / np.minimum / np.maximum's NaN passing through, the peak a NaN if any is
        peak = _peak(qd := qdot.tolist())
        if peak > QDOT_MAX:
            scale = QDOT_MAX / peak
            qd = [qd[0] * scale, qd[1] * scale, qd[2] * scale, qd[3] * scale]
        qn = q_nom.tolist()
        lo, hi = self.arm.q_min.tolist(), self.arm.q_max.tolist()
        q_next = [qn[0] + dt * qd[0], qn[1] + dt * qd[1], qn[2] + dt * qd[2], qn[3] + dt * qd[3]]
        inside = True
        for i in range(4):
            if q_next[i] < lo[i] or q_next[i] > hi[i]:
                inside = False
        if peak > QDOT_MAX or not inside:
            for i in range(4):
                q_next[i] = _clip(q_next[i], lo[i], hi[i])
                qd[i] = (q_next[i] - qn[i]) / dt
            v = jv @ np.array(qd)
            self.rate_limited += 1
        self._v = v
        self._q_nom = np.array(q_next)
        corr, q_cmd = st.dq_corr.tolist(), self._q_cmd.tolist()
        for i in range(4):
            q_cmd[i] = _clip(q_cmd[i] + dt * (qd[i] - corr[i]), lo[i], hi[i])
        self._q_cmd = np.array(q_cmd)
        self._u_prev = u0.copy()
        self.last_status = status
        if cfg.correction_lead <= 0.0:
            return ArmCommand(q=np.array(q_cmd), gripper=ref.gripper)
        k, out = cfg.varsigma * cfg.correction_lead, dq.tolist()      # clipped as q_cmd
        for i in range(4):
            out[i] = _clip(q_cmd[i] - k * out[i], lo[i], hi[i])
        return ArmCommand(q=np.array(out), gripper=ref.gripper)

    def _use_tool(self, tool: "tuple[float, float, float] | None") -> None:
        """Control the point `tool` of the tool frame (ReferenceWindow.tool) from this tick on.
        On a change the nominal velocity is re-expressed for the new point (the same joint rates),
        so the command does not jump."""
        if (self.arm.tool == (0.0, 0.0, 0.0)) if tool is None else (self.arm.tool == tuple(tool)):
            return                     # the tick's usual case: no new ArmModel
        arm = self.ctx.arm.with_tool(tool)
        _, jv_old = self.arm.position_and_jacobian(self._q_nom)
        _, jv_new = arm.position_and_jacobian(self._q_nom)
        self._v = jv_new @ (damped_pinv(jv_old) @ self._v)
        self.arm = arm

    def _shortcut(self, st: MPCState) -> np.ndarray | None:
        """The plan (N, 3) when the unconstrained optimum is provably the tick's answer without
        building the QP (`MPCQP.shortcut_applies`); None to go through `_solve`. What `_solve`
        would have returned and counted in that case, bit for bit apart from round-off in u."""
        t0 = time.perf_counter()
        qp = self.qp
        u = qp.unconstrained(st.p0, st.v0, st.u_prev, st.y_ref)
        if not qp.shortcut_applies(st, u):
            return None
        us = (time.perf_counter() - t0) * 1e6
        self.solves += 1
        self.shortcuts += 1
        self.solve_times_us.append(us)
        self.last_refinements = 0
        self.last_solve_us = us
        return u.reshape(self.cfg.horizon, 3)

    def _solve(self, st: MPCState) -> tuple[np.ndarray, str]:
        """Solve with iterative refinement; returns the plan (N, 3) to apply from and a status."""
        cfg, qp = self.cfg, self.qp
        N = cfg.horizon
        lam3 = cfg.margin_weight
        total_us = 0.0
        refined = 0
        solved: np.ndarray | None = None      # the last converged u (3N,) of this tick
        while True:
            problem, _ = qp.build(st, lam3)
            if self.recorder is not None:
                self.recorder.append(problem.copy())
            res = self._solve_one(problem)
            total_us += res.solve_time_us
            self.solve_times_us.append(res.solve_time_us)
            if not res.ok:
                self.failures += 1
                break
            solved = res.x[:qp.n_u]
            y = qp.pred.positions(st.p0, st.v0, solved)
            if qp.margin is None or np.min(qp.margin.distances(y, st.shift)) >= 0.0:
                break
            if refined >= cfg.max_refinements:
                self.unsafe += 1
                break
            lam3 *= cfg.refine_factor
            refined += 1
        self.refinements += refined
        self.last_refinements = refined
        self.last_solve_us = total_us
        if solved is not None:     # a failed refinement keeps this tick's previous solution
            plan = solved.reshape(N, 3).copy()
            status = "ok" if refined == 0 else "refined"
        else:
            plan = np.zeros((N, 3))
            if self._plan is not None:
                plan[:N - 1] = self._plan[1:N]
            status = "fallback"
        return plan, status

    def _solve_one(self, problem: QPProblem) -> QPResult:
        """The shortcut if it applies, else the backend (whose iterations are recorded)."""
        self.solves += 1
        if self.cfg.shortcut:
            t0 = time.perf_counter()
            x = self.qp.unconstrained_optimum(problem)
            if x is not None:
                self.shortcuts += 1
                return QPResult("ok", x, 0, (time.perf_counter() - t0) * 1e6)
        res = self.backend.solve(problem)
        self.iterations.append(res.iterations)
        return res

    def stats(self) -> dict[str, Any]:
        its = [i for i in self.iterations if i >= 0]
        times = np.asarray(self.solve_times_us) if self.solve_times_us else np.array([np.nan])
        return {"qp": {
            "solves": self.solves,
            "shortcuts": self.shortcuts,
            "refinements": self.refinements,
            "failures": self.failures,
            "unsafe": self.unsafe,
            "rate_limited": self.rate_limited,
            "iterations_median": float(np.median(its)) if its else float("nan"),
            "solve_us_median": float(np.median(times)),
            "solve_us_p99": float(np.percentile(times, 99)),
            "backend": self.backend.name,
        }}
