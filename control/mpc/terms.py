"""The MPC's costs and constraints (paper eqs. 20-28) as small composable terms.

Decision vector x = [u; s]: u, shape (3N,), is the end-effector acceleration in F_Delta [m/s^2],
step-major (u[3k:3k+3] = u_k, k = 0..N-1); s, shape (n_s,), are the workspace-margin slacks [m]
(one per face/step pair that can come within d0 of its face, see `WorkspaceMargin.select`).

Prediction (eqs. 20-21), per axis, for i = 1..N and t_i = i dt:
    y_i = p_0 + t_i v_0 + dt^2 sum_{k<i} (i - k - 1/2) u_k        (positions)
    v_i = v_0 + dt sum_{k<i} u_k                                    (velocities)
so y = f + Gamma u with f_i = p_0 + t_i v_0 and Gamma = kron(gamma, I3) constant.

Each term returns its pieces on u (cost terms: constant Hessian and per-tick gradient, in the
convention 0.5 u^T H u + g^T u; constraint terms: rows G u <= h, or bounds). The workspace-margin
term also owns its slacks. `control/mpc/controller.py` sums and stacks them into one QP.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from amc.control.types import SafeRegion

__all__ = ["Prediction", "MPCState", "TrackingCost", "SmoothnessCost", "WorkspaceMargin", "AccelerationBounds",
           "JointLimits", "ROOM_TOL"]

_max, _min = np.maximum.reduce, np.minimum.reduce      # the ufunc methods: no wrapper on tiny arrays

SCALAR_FACES = 24
"""`WorkspaceMargin.may_select` loops in scalar Python up to this many faces, else uses numpy [-]."""

ROOM_TOL = 1e-9
"""Spare room [m or rad] the cheap `may_select` / `may_bind` tests demand before declaring that no
row can be kept: far above the ~1e-16 round-off of the exact tests they stand in for."""


class Prediction:
    """Condensed double-integrator prediction over N steps of dt [s] (eqs. 20-21)."""

    def __init__(self, N: int, dt: float) -> None:
        self.N = N
        self.dt = dt
        i = np.arange(1, N + 1)[:, None]
        k = np.arange(N)[None, :]
        self.t = dt * np.arange(1, N + 1)
        """Prediction times t_i = i dt [s], shape (N,)."""
        self.gamma = np.where(k < i, dt * dt * (i - k - 0.5), 0.0)
        """Position response per axis: y_i += gamma[i-1, k] u_k [s^2], shape (N, N)."""
        self.sigma = np.where(k < i, dt, 0.0)
        """Velocity response per axis: v_i += sigma[i-1, k] u_k [s], shape (N, N)."""
        self.Gamma = np.kron(self.gamma, np.eye(3))
        """Position response of all axes, y.ravel() = f.ravel() + Gamma u, shape (3N, 3N)."""

    def free(self, p0: np.ndarray, v0: np.ndarray) -> np.ndarray:
        """Positions with u = 0, f_i = p0 + t_i v0 [m], shape (N, 3)."""
        return p0 + self.t[:, None] * v0

    def positions(self, p0: np.ndarray, v0: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Predicted y_1..y_N [m], shape (N, 3), for u of shape (3N,) or (N, 3)."""
        return self.free(p0, v0) + self.gamma @ np.reshape(u, (self.N, 3))

    def velocities(self, v0: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Predicted v_1..v_N [m/s], shape (N, 3)."""
        return v0 + self.sigma @ np.reshape(u, (self.N, 3))


@dataclass
class MPCState:
    """Everything that changes from tick to tick, in F_Delta."""

    p0: np.ndarray
    """End-effector position at t [m], shape (3,)."""
    v0: np.ndarray
    """End-effector velocity at t [m/s], shape (3,)."""
    u_prev: np.ndarray
    """Last applied acceleration u_0 of the previous tick [m/s^2], shape (3,)."""
    y_ref: np.ndarray
    """Transformed reference y_ref(t+i), i = 1..N [m], shape (N, 3)."""
    q0: np.ndarray
    """Joint position the eq.-28 prediction starts from (the last joint command) [rad], shape (4,)."""
    jv_pinv: np.ndarray
    """J_v^+ at the current configuration [rad/m], shape (4, 3)."""
    dq_corr: np.ndarray
    """varsigma * Delta q, the eq.-28 correction rate [rad/s], shape (4,)."""
    shift: np.ndarray | None = None
    """Offset of the controlled point from the end-effector point [m], shape (3,), held over the
    horizon (a tool centre point: `ArmModel.tool`); the safe region bounds the end-effector point,
    y - shift. None: the controlled point is the end-effector point."""

    def region_point(self) -> np.ndarray:
        """The end-effector point at t, which the safe region bounds [m], shape (3,)."""
        return self.p0 if self.shift is None else self.p0 - self.shift


class TrackingCost:
    """Q1 (eq. 23): sum_i (y_i - y_ref_i)^T diag(w) (y_i - y_ref_i), w [1/m^2] per axis."""

    def __init__(self, pred: Prediction, weight: np.ndarray) -> None:
        self.pred = pred
        self.w = np.asarray(weight, float)
        wt = np.tile(self.w, pred.N)
        self._H = 2.0 * pred.Gamma.T @ (wt[:, None] * pred.Gamma)

    def hessian(self) -> np.ndarray:
        """Constant Hessian, shape (3N, 3N)."""
        return self._H

    def gradient(self, st: MPCState) -> np.ndarray:
        """Linear cost 2 Gamma^T W (f - y_ref), shape (3N,)."""
        e = self.pred.free(st.p0, st.v0) - st.y_ref
        return (2.0 * self.pred.gamma.T @ (e * self.w)).ravel()

    def value(self, st: MPCState, u: np.ndarray) -> float:
        """Q1 for a given u (3N,), directly from the prediction."""
        e = self.pred.positions(st.p0, st.v0, u) - st.y_ref
        return float(np.sum(e * e * self.w))


class SmoothnessCost:
    """Q2 (eq. 24): sum_k Delta u_k^T diag(w) Delta u_k with Delta u_0 = u_0 - u_prev, w [s^4/m^2]."""

    def __init__(self, pred: Prediction, weight: np.ndarray) -> None:
        self.N = pred.N
        self.w = np.asarray(weight, float)
        d = np.eye(pred.N) - np.eye(pred.N, k=-1)
        self._H = 2.0 * np.kron(d.T @ d, np.diag(self.w))

    def hessian(self) -> np.ndarray:
        """Constant Hessian, shape (3N, 3N)."""
        return self._H

    def gradient(self, st: MPCState) -> np.ndarray:
        """Linear cost -2 W u_prev on u_0, zero elsewhere, shape (3N,)."""
        g = np.zeros(3 * self.N)
        g[:3] = -2.0 * self.w * st.u_prev
        return g

    def value(self, st: MPCState, u: np.ndarray) -> float:
        """Q2 for a given u (3N,)."""
        du = np.diff(np.vstack([st.u_prev, np.reshape(u, (self.N, 3))]), axis=0)
        return float(np.sum(du * du * self.w))


class AccelerationBounds:
    """Eq. 27: u_min <= u_k <= u_max [m/s^2] per axis, as bounds on u."""

    def __init__(self, pred: Prediction, u_min: np.ndarray, u_max: np.ndarray) -> None:
        self.lb = np.tile(np.asarray(u_min, float), pred.N)
        """Lower bounds, shape (3N,)."""
        self.ub = np.tile(np.asarray(u_max, float), pred.N)
        """Upper bounds, shape (3N,)."""
        self.abs_max = np.maximum(np.abs(u_min), np.abs(u_max))
        """Largest |u| per axis [m/s^2], shape (3,)."""
        uniform = bool(np.all(self.lb == self.lb[0]) and np.all(self.ub == self.ub[0]))
        self._uniform = (float(self.lb[0]), float(self.ub[0])) if uniform else None

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lb, ub), each shape (3N,)."""
        return self.lb, self.ub

    def contains(self, u: np.ndarray) -> bool:
        """True if lb <= u <= ub for u of shape (3N,) (False if u has a NaN)."""
        if self._uniform is not None:           # one bound pair for every axis and step: two reductions
            return bool(_max(u) <= self._uniform[1] and _min(u) >= self._uniform[0])
        return bool((u >= self.lb).all() and (u <= self.ub).all())


class WorkspaceMargin:
    """Q3 (eqs. 25-26) as an exact QP: lambda3 sum s_ij^2 with s_ij >= 0 and
    s_ij >= d0 - (b_j - A_j y_i), i.e. s_ij = max(0, d0 - d_j(y_i)) at the optimum.

    Only pairs (i, j) that can come within d0 get a slack (`select`): since |u| <= abs_max,
    d_j(y_i) >= d_j(p0) - t_i A_j v0 - t_i^2 / 2 sum_a |A_ja| abs_max_a, and pairs whose bound is
    >= d0 have F = 0 for every admissible u.
    """

    def __init__(self, pred: Prediction, region: "SafeRegion", d0: float, abs_max: np.ndarray) -> None:
        self.pred = pred
        self.A = np.asarray(region.A, float)
        self.b = np.asarray(region.b, float)
        self.d0 = d0
        self._reach = 0.5 * pred.t[:, None] ** 2 * (np.abs(self.A) @ abs_max)[None, :]   # (N, m)
        t_end = float(pred.t[-1])
        self._room = self.b - self.d0 - self._reach[-1] - ROOM_TOL      # (m,), see `may_select`
        self._A_end = t_end * self.A                                      # (m, 3)
        self._faces = tuple(zip(map(tuple, self.A.tolist()), map(tuple, self._A_end.tolist()), self._room.tolist()))
        """(A_j, t_N A_j, room_j) per face as Python floats, for the scalar `may_select`."""

    def may_select(self, st: MPCState) -> bool:
        """False guarantees that `select(st)` is empty (cheap: O(m), no (N, m) arrays).

        Each pair's bound in `select` is >= d_j(p0) - t_N max(0, A_j v0) - reach_Nj (t_i and the
        reach grow with i), so if that is >= d0 + ROOM_TOL for every face no pair is selected;
        ROOM_TOL keeps round-off in either computation from mattering. Up to SCALAR_FACES faces
        in scalar Python (a few numpy calls on 3-vectors cost more), stopping at the first face
        that fails."""
        if len(self._faces) > SCALAR_FACES:
            room = self._room - self.A @ st.region_point() - np.maximum(self._A_end @ st.v0, 0.0)
            return not bool(_min(room) >= 0.0)
        px, py, pz = st.region_point().tolist()
        vx, vy, vz = st.v0.tolist()
        for (ax, ay, az), (ex, ey, ez), room in self._faces:
            w = ex * vx + ey * vy + ez * vz
            if not room - (ax * px + ay * py + az * pz) - (w if w > 0.0 else 0.0) >= 0.0:
                return True
        return False

    def select(self, st: MPCState) -> tuple[np.ndarray, np.ndarray]:
        """Pairs that may become active: (step indices i-1 in 0..N-1, face indices), each shape (n_s,)."""
        d = self.b - self.A @ st.region_point()                         # (m,)
        lower = d[None, :] - self.pred.t[:, None] * (self.A @ st.v0)[None, :] - self._reach
        steps, faces = np.nonzero(lower < self.d0)
        return steps, faces

    def rows(self, st: MPCState, steps: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Slack rows on u: G_u u - s <= h for the selected pairs: (G_u shape (n_s, 3N), h shape (n_s,))."""
        a = self.A[faces]                                               # (n_s, 3)
        gu = (self.pred.gamma[steps][:, :, None] * a[:, None, :]).reshape(len(steps), -1)
        f = self.pred.free(st.region_point(), st.v0)[steps]             # (n_s, 3)
        h = self.b[faces] - self.d0 - np.einsum("ij,ij->i", a, f)
        return gu, h

    def distances(self, y: np.ndarray, shift: np.ndarray | None = None) -> np.ndarray:
        """Distance of each predicted point y (N, 3) to each face [m], shape (N, m): negative is
        outside. With `shift` (MPCState.shift) y are tool points and y - shift is bounded."""
        return self.b - (y if shift is None else y - shift) @ self.A.T

    def value(self, y: np.ndarray, lam3: float) -> float:
        """Q3 = lambda3 sum_i sum_j F(d_j(y_i)) for predicted points y (N, 3)."""
        short = np.maximum(0.0, self.d0 - self.distances(y))
        return float(lam3 * np.sum(short * short))


class JointLimits:
    """Eq. 28 as rows on u, kept in [q_min + margin, q_max - margin] for i = 1..N:

        q(t+i) = q0 + sum_{j=1..i} dt (J_v^+ v_j - varsigma Delta q)
               = q0 + t_i (J_v^+ v0 - varsigma Delta q) + dt^2 sum_{k<i} (i - k) J_v^+ u_k.

    The sum runs over the velocities *after* each step (v_j, j = 1..i) because that is how the
    command is applied (q_cmd += dt (J_v^+ v_cmd - varsigma Delta q) with v_cmd = v_0 + dt u_0); the
    paper's printed j = 0..i-1 differs by one step of v and would leave q(t+1) independent of u.

    Only rows that can become active are kept: a row is dropped when even the largest admissible
    |u| cannot bring the joint to its limit within t_i.
    """

    def __init__(self, pred: Prediction, q_min: np.ndarray, q_max: np.ndarray, margin: float,
                 abs_max: np.ndarray) -> None:
        self.pred = pred
        self.q_lo = np.asarray(q_min, float) + margin
        self.q_hi = np.asarray(q_max, float) - margin
        N, dt = pred.N, pred.dt
        i = np.arange(1, N + 1)[:, None]
        k = np.arange(N)[None, :]
        self.M = dt * dt * np.maximum(0.0, i - k)
        """q(t+i) depends on u_k through M[i-1, k] J_v^+ [s^2], shape (N, N)."""
        self._msum = self.M.sum(axis=1)                                 # (N,)
        self.abs_max = abs_max
        self._q_mid = 0.5 * (self.q_hi + self.q_lo)
        self._q_room = 0.5 * (self.q_hi - self.q_lo) - ROOM_TOL          # (4,), see `may_bind`
        self._t_end = float(pred.t[-1])
        self._reach_end = tuple((self._msum[-1] * np.asarray(abs_max, float)).tolist())   # (3,)
        self._joints = tuple(zip(self._q_room.tolist(), self._q_mid.tolist()))

    def may_bind(self, st: MPCState) -> bool:
        """False guarantees that `rows(st)` is empty (cheap: O(4), no (N, 4) arrays).

        A row is kept when the distance to a limit at step i, >= min(q_hi - q0, q0 - q_lo) -
        t_N |J_v^+ v0 - varsigma Delta q|, is below its reach, <= msum_N |J_v^+| abs_max (t_i and
        msum_i grow with i); the bound must hold with ROOM_TOL to spare so round-off cannot matter.
        Scalar Python: on 4 joints it is a few times faster than the dozen numpy calls."""
        t = self._t_end
        rx, ry, rz = self._reach_end
        vx, vy, vz = st.v0.tolist()
        for (a, b, c), q, corr, (room, mid) in zip(st.jv_pinv.tolist(), st.q0.tolist(), st.dq_corr.tolist(),
                                                   self._joints):
            rate = a * vx + b * vy + c * vz - corr
            if not room - abs(q - mid) - t * abs(rate) - (abs(a) * rx + abs(b) * ry + abs(c) * rz) >= 0.0:
                return True
        return False

    def free(self, st: MPCState) -> np.ndarray:
        """Joint positions with u = 0 [rad], shape (N, 4)."""
        rate = st.jv_pinv @ st.v0 - st.dq_corr
        return st.q0 + self.pred.t[:, None] * rate

    def rows(self, st: MPCState) -> tuple[np.ndarray, np.ndarray]:
        """Possibly active rows G_u u <= h: (shape (k, 3N), shape (k,)); upper limits then lower."""
        qf = self.free(st)                                              # (N, 4)
        reach = self._msum[:, None] * (np.abs(st.jv_pinv) @ self.abs_max)[None, :]   # (N, 4)
        g_parts, h_parts = [], []
        for sign, lim in ((1.0, self.q_hi), (-1.0, self.q_lo)):
            slack = sign * (lim - qf)                                   # distance to the limit (N, 4)
            steps, joints = np.nonzero(slack < reach)
            if len(steps) == 0:
                continue
            g = sign * (self.M[steps][:, :, None] * st.jv_pinv[joints][:, None, :]).reshape(len(steps), -1)
            # keep each row individually satisfiable: it can move the joint by at most its reach
            h = np.maximum(slack[steps, joints], 1e-6 - reach[steps, joints])
            g_parts.append(g)
            h_parts.append(h)
        if not g_parts:
            return np.zeros((0, 3 * self.pred.N)), np.zeros(0)
        return np.vstack(g_parts), np.concatenate(h_parts)

    def predict(self, st: MPCState, u: np.ndarray) -> np.ndarray:
        """q(t+i) for i = 1..N under u (3N,) [rad], shape (N, 4)."""
        return self.free(st) + self.M @ np.reshape(u, (self.pred.N, 3)) @ st.jv_pinv.T
