"""Product-of-exponentials kinematics of the 4-joint arm (paper eqs. 1-6, Table II) in F_Delta,
and the aerial manipulator kinematics (eqs. 7-9) through control/frames.py.

Table II, F_Delta (z down):
    joint  omega_i      r_i [m]              link mass [kg]
    1      [0, 0, 1]    [0, 0, 0.077]        0.210
    2      [0, 1, 0]    [0, 0, 0.077]        0.146
    3      [0, 1, 0]    [0.024, 0, 0.205]    0.138
    4      [0, 1, 0]    [0.148, 0, 0.205]    0.236
End-effector point: 0.126 m beyond joint 4 along the tool axis (x at q = 0), OpenMANIPULATOR-X:
T_0 = (I, [0.274, 0, 0.205]).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["ArmModel", "ARM", "skew", "twist_exp", "adjoint", "IKError"]


class IKError(ValueError):
    """Inverse kinematics found no joint configuration within limits for a target."""

    def __init__(self, target: np.ndarray, residual: float, allowed: str) -> None:
        self.target = np.asarray(target)
        self.residual = residual
        super().__init__(
            f"end-effector target {np.round(self.target, 4).tolist()} m (arm-base frame) is unreachable: "
            f"closest reach misses by {residual * 1000:.1f} mm; {allowed}"
        )


def skew(w: np.ndarray) -> np.ndarray:
    """The skew-symmetric matrix w^x, shape (3, 3), with (w^x) v = w x v."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def twist_exp(omega: np.ndarray, v: np.ndarray, theta: float) -> np.ndarray:
    """exp(theta * xi^) for a unit revolute twist xi = (omega, v), shape (4, 4) (paper eq. 3)."""
    wx = skew(omega)
    r = np.eye(3) + math.sin(theta) * wx + (1.0 - math.cos(theta)) * (wx @ wx)
    t = (np.eye(3) - r) @ np.cross(omega, v) + theta * omega * float(omega @ v)
    out = np.eye(4)
    out[:3, :3] = r
    out[:3, 3] = t
    return out


def adjoint(t: np.ndarray) -> np.ndarray:
    """Adjoint map Ad(T) of a homogeneous transform, shape (6, 6), for twists (omega, v)."""
    r, p = t[:3, :3], t[:3, 3]
    ad = np.zeros((6, 6))
    ad[:3, :3] = r
    ad[3:, 3:] = r
    ad[3:, :3] = skew(p) @ r
    return ad


@dataclass(frozen=True)
class ArmModel:
    """POE model of the arm in F_Delta."""

    omegas: np.ndarray = field(default_factory=lambda: np.array(
        [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [0.0, 1.0, 0.0], [0.0, 1.0, 0.0]]))
    """Unit joint axes omega_i, shape (4, 3)."""
    points: np.ndarray = field(default_factory=lambda: np.array(
        [[0.0, 0.0, 0.077], [0.0, 0.0, 0.077], [0.024, 0.0, 0.205], [0.148, 0.0, 0.205]]))
    """A point r_i on each joint axis [m], shape (4, 3)."""
    ee_offset: float = 0.126
    """End-effector point beyond joint 4 along the tool axis [m]."""
    link_masses: tuple[float, ...] = (0.210, 0.146, 0.138, 0.236)
    """Link masses [kg] (Table II)."""
    q_min: np.ndarray = field(default_factory=lambda: np.array([-2.6, -1.2, -1.6, -1.8]))
    """Lower joint limits [rad] (as in the MJCF)."""
    q_max: np.ndarray = field(default_factory=lambda: np.array([2.6, 1.7, 1.5, 1.9]))
    """Upper joint limits [rad]."""

    @property
    def twists(self) -> np.ndarray:
        """xi_i = (omega_i, r_i x omega_i), shape (4, 6) (paper eq. 1)."""
        return np.hstack([self.omegas, np.cross(self.points, self.omegas)])

    @property
    def t0(self) -> np.ndarray:
        """End-effector pose in F_Delta at q = 0, shape (4, 4)."""
        t = np.eye(4)
        t[:3, 3] = self.points[3] + np.array([self.ee_offset, 0.0, 0.0])
        return t

    def fk(self, q: np.ndarray) -> np.ndarray:
        """T_E^Delta(q) = Theta_1 ... Theta_4 T_0, shape (4, 4) (paper eq. 4)."""
        t = np.eye(4)
        for w, xi_v, qi in zip(self.omegas, self.twists[:, 3:], q):
            t = t @ twist_exp(w, xi_v, float(qi))
        return t @ self.t0

    def position(self, q: np.ndarray) -> np.ndarray:
        """End-effector position in F_Delta [m], shape (3,)."""
        return self.fk(q)[:3, 3]

    def space_jacobian(self, q: np.ndarray) -> np.ndarray:
        """J(q) = [xi_1*, ..., xi_4*], shape (6, 4), rows (omega, v) (paper eqs. 5-6)."""
        j = np.zeros((6, 4))
        t = np.eye(4)
        xis = self.twists
        for i in range(4):
            j[:, i] = adjoint(t) @ xis[i]
            t = t @ twist_exp(self.omegas[i], xis[i, 3:], float(q[i]))
        return j

    def jacobian_v(self, q: np.ndarray) -> np.ndarray:
        """J_v(q): linear velocity of the end-effector point in F_Delta per joint rate,
        shape (3, 4): p_dot = v_s + omega x p."""
        js = self.space_jacobian(q)
        p = self.position(q)
        return js[3:] - skew(p) @ js[:3]

    def position_and_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(position [m] shape (3,), J_v shape (3, 4)) in one pass."""
        j = np.zeros((6, 4))
        t = np.eye(4)
        xis = self.twists
        for i in range(4):
            j[:, i] = adjoint(t) @ xis[i]
            t = t @ twist_exp(self.omegas[i], xis[i, 3:], float(q[i]))
        p = (t @ self.t0)[:3, 3]
        return p, j[3:] - skew(p) @ j[:3]

    def tool_pitch(self, q: np.ndarray) -> float:
        """Angle of the tool axis about y of F_Delta [rad]: q2 + q3 + q4 (0: horizontal forward,
        -pi/2: pointing down, z of F_Delta)."""
        return float(q[1] + q[2] + q[3])

    def ik(self, target: np.ndarray, q_init: np.ndarray | None = None, tool_pitch: float | None = None,
           tol: float = 1e-6, iterations: int = 200) -> np.ndarray:
        """Joint positions [rad] putting the end-effector at `target` (F_Delta) [m], within limits.

        The redundancy (4 joints, 3-D position) is resolved by holding the tool pitch
        (q2 + q3 + q4) at `tool_pitch` (default: that of q_init) as a secondary task.
        Raises IKError if the target cannot be reached within tol.
        """
        q = np.zeros(4) if q_init is None else np.array(q_init, float)
        pitch = self.tool_pitch(q) if tool_pitch is None else float(tool_pitch)
        lo, hi = self.q_min, self.q_max
        target = np.asarray(target, float)
        err = np.inf
        for _ in range(iterations):
            p, jv = self.position_and_jacobian(q)
            e = target - p
            e_pitch = pitch - self.tool_pitch(q)
            err = float(np.linalg.norm(e))
            if err < tol and abs(e_pitch) < 1e-6:
                break
            a = np.vstack([jv, 0.05 * np.array([0.0, 1.0, 1.0, 1.0])])
            b = np.concatenate([e, [0.05 * e_pitch]])
            dq = np.linalg.solve(a.T @ a + 1e-6 * np.eye(4), a.T @ b)
            n = float(np.linalg.norm(dq))
            if n > 0.3:
                dq *= 0.3 / n
            q = np.clip(q + dq, lo, hi)
        if err > max(tol, 1e-5):
            raise IKError(target, err, f"joint limits {lo.tolist()} .. {hi.tolist()} rad")
        return q


ARM = ArmModel()
"""The arm of paper Table II."""
