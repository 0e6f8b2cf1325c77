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
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

__all__ = ["ArmModel", "ARM", "QDOT_MAX", "skew", "twist_exp", "adjoint", "IKError", "damped_pinv", "pinv_kernel"]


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
class _Cached:
    """Constants of the fast path, computed once per model (plain floats)."""

    omegas_t: tuple[tuple[float, float, float], ...]
    points_t: tuple[tuple[float, float, float], ...]
    t0_t: tuple[float, float, float]
    zyyy: bool
    """Joint 1 about z through (0, 0, a), joints 2-4 about y through (b, 0, c) (the arm of Table
    II): `_poe_zyyy` applies."""


def _mm(a: tuple, b: tuple) -> tuple:
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a
    (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = b
    return ((a00 * b00 + a01 * b10 + a02 * b20, a00 * b01 + a01 * b11 + a02 * b21, a00 * b02 + a01 * b12 + a02 * b22),
            (a10 * b00 + a11 * b10 + a12 * b20, a10 * b01 + a11 * b11 + a12 * b21, a10 * b02 + a11 * b12 + a12 * b22),
            (a20 * b00 + a21 * b10 + a22 * b20, a20 * b01 + a21 * b11 + a22 * b21, a20 * b02 + a21 * b12 + a22 * b22))


def _mv(r: tuple, x: float, y: float, z: float) -> tuple[float, float, float]:
    return (r[0][0] * x + r[0][1] * y + r[0][2] * z, r[1][0] * x + r[1][1] * y + r[1][2] * z,
            r[2][0] * x + r[2][1] * y + r[2][2] * z)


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
    tool: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Offset of the controlled point from the end-effector point in the tool frame [m] (a tool
    centre point, e.g. the tip of a held pen; zero: the end-effector point itself). The tool frame
    is F_Delta at q = 0, turned by `tool_rotation(q)`."""
    link_masses: tuple[float, ...] = (0.210, 0.146, 0.138, 0.236)
    """Link masses [kg] (Table II)."""
    q_min: np.ndarray = field(default_factory=lambda: np.array([-2.6, -1.2, -1.6, -1.8]))
    """Lower joint limits [rad] (as in the MJCF)."""
    q_max: np.ndarray = field(default_factory=lambda: np.array([2.6, 1.7, 1.5, 1.9]))
    """Upper joint limits [rad]."""

    def __post_init__(self) -> None:
        t0 = self._t0_point()
        object.__setattr__(self, "_fast", _Cached(
            omegas_t=tuple(tuple(float(v) for v in w) for w in self.omegas),
            points_t=tuple(tuple(float(v) for v in r) for r in self.points),
            t0_t=(float(t0[0]), float(t0[1]), float(t0[2])),
            zyyy=(self.omegas.shape == (4, 3) and self.omegas.tolist() == [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0],
                                                                           [0.0, 1.0, 0.0], [0.0, 1.0, 0.0]]
                  and float(self.points[0, 0]) == 0.0 and float(self.points[0, 1]) == 0.0
                  and all(float(v) == 0.0 for v in self.points[1:, 1]))))

    @property
    def twists(self) -> np.ndarray:
        """xi_i = (omega_i, r_i x omega_i), shape (4, 6) (paper eq. 1)."""
        return np.hstack([self.omegas, np.cross(self.points, self.omegas)])

    def _t0_point(self) -> np.ndarray:
        return self.points[3] + np.array([self.ee_offset, 0.0, 0.0]) + np.asarray(self.tool, float)

    @property
    def t0(self) -> np.ndarray:
        """Pose of the controlled point (end-effector point plus `tool`) in F_Delta at q = 0, shape (4, 4)."""
        t = np.eye(4)
        t[:3, 3] = self._t0_point()
        return t

    def with_tool(self, tool: "tuple[float, float, float] | np.ndarray | None") -> "ArmModel":
        """The same arm controlling the point `tool` [m] (tool frame) from the end-effector point;
        None or zero: the end-effector point."""
        t = (0.0, 0.0, 0.0) if tool is None else tuple(float(v) for v in tool)
        if len(t) != 3 or not all(math.isfinite(v) for v in t):
            raise ValueError(f"tool offset must be 3 finite numbers [m], got {tool!r}")
        return self if t == tuple(self.tool) else replace(self, tool=t)

    def tool_rotation(self, q: np.ndarray) -> np.ndarray:
        """Rotation of the tool frame in F_Delta, Rz(q1) Ry(q2 + q3 + q4), shape (3, 3) (joint 1
        about z, joints 2-4 about y, T_0 without rotation)."""
        c1, s1 = math.cos(float(q[0])), math.sin(float(q[0]))
        p = float(q[1] + q[2] + q[3])
        cp, sp = math.cos(p), math.sin(p)
        return np.array([[c1 * cp, -s1, c1 * sp], [s1 * cp, c1, s1 * sp], [-sp, 0.0, cp]])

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
        """(position [m] shape (3,), J_v shape (3, 4)) in one pass; the fast path of the control tick.

        The same POE product as `fk`, specialised to revolute twists: exp(q_i xi_i) is the rotation
        R_i about omega_i through r_i, with translation (I - R_i) r_i (eq. 3 with v_i = r_i x omega_i).
        Column i of J_v is omega_i* x (p - r_i*), with omega_i*, r_i* the axis moved by the joints
        before it: the linear part of the space Jacobian (eqs. 5-6) taken at the end-effector point.
        Scalar Python on purpose: on 3-vectors it is about twice as fast as numpy here.
        """
        (ex, ey, ez), axes, pts = self._poe(q, True)
        r0, r1, r2 = [], [], []     # J_v's rows, made into one array at the end (not 12 item writes)
        for i in range(4):
            a0, a1, a2 = axes[i]
            d0, d1, d2 = ex - pts[i][0], ey - pts[i][1], ez - pts[i][2]
            r0.append(a1 * d2 - a2 * d1)
            r1.append(a2 * d0 - a0 * d2)
            r2.append(a0 * d1 - a1 * d0)
        return np.array((ex, ey, ez)), np.array((r0, r1, r2))

    def point(self, q: np.ndarray) -> np.ndarray:
        """The controlled point's position in F_Delta [m], shape (3,): `position_and_jacobian`'s
        position, the same bits, without the Jacobian (the supervisor's path)."""
        return np.array(self._poe(q, False)[0])

    def point_xyz(self, q: np.ndarray) -> tuple[float, float, float]:
        """`point` as three floats [m] (the same bits, no array)."""
        return self._poe(q, False)[0]

    def _poe_zyyy(self, q: list, moved_axes: bool) -> tuple[tuple[float, float, float], list, list]:
        """`_poe` for the z-y-y-y arm, with the products by the axes' exact zeros and ones left
        out: x * 0 added to a sum, or y * 1, change no bit of a non-zero result (only, at most, the
        sign of an exact zero), so these are `_poe`'s bits in a third of the operations. Every other
        operation is `_poe`'s, in its order (cs + (1 - cs) on the axis stays: it is not exactly 1)."""
        c: _Cached = self._fast  # type: ignore[attr-defined]
        pts = c.points_t
        th = float(q[0])
        sn, cs = math.sin(th), math.cos(th)
        a = pts[0][2]
        # joint 1 (about z through (0, 0, a)) from the identity: R = R_1, p = (0, 0, a - (cs + (1 - cs)) a)
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = cs, -sn, 0.0, sn, cs, 0.0, 0.0, 0.0, cs + (1.0 - cs)
        px, py, pz = 0.0, 0.0, a - r22 * a
        axes: list[tuple[float, float, float]] = [(0.0, 0.0, 1.0)] if moved_axes else []
        points: list[tuple[float, float, float]] = [(0.0, 0.0, a)] if moved_axes else []
        for i in (1, 2, 3):     # about y through (bx, 0, bz): R_i = ((cs, 0, sn), (0, cs + cc, 0), (-sn, 0, cs))
            bx, _, bz = pts[i]
            if moved_axes:      # R (0, 1, 0) and R r_i + p
                axes.append((r01, r11, r21))
                points.append((r00 * bx + r02 * bz + px, r10 * bx + r12 * bz + py, r20 * bx + r22 * bz + pz))
            th = float(q[i])
            sn, cs = math.sin(th), math.cos(th)
            ux, uz = bx - (cs * bx + sn * bz), bz - (cs * bz - sn * bx)     # (I - R_i) r_i, its y 0
            px += r00 * ux + r02 * uz
            py += r10 * ux + r12 * uz
            pz += r20 * ux + r22 * uz
            k = cs + (1.0 - cs)
            r00, r01, r02 = r00 * cs - r02 * sn, r01 * k, r00 * sn + r02 * cs
            r10, r11, r12 = r10 * cs - r12 * sn, r11 * k, r10 * sn + r12 * cs
            r20, r21, r22 = r20 * cs - r22 * sn, r21 * k, r20 * sn + r22 * cs
        x, y, z = c.t0_t
        return ((r00 * x + r01 * y + r02 * z + px, r10 * x + r11 * y + r12 * z + py,
                 r20 * x + r21 * y + r22 * z + pz), axes, points)

    def _poe(self, q: np.ndarray, moved_axes: bool) -> tuple[tuple[float, float, float], list, list]:
        """(the controlled point, the moved joint axes omega_i*, points on them r_i*) in F_Delta
        [m] at q [rad] (`position_and_jacobian`); the axes and points only if `moved_axes`."""
        if self._fast.zyyy:  # type: ignore[attr-defined]
            return self._poe_zyyy(q.tolist() if isinstance(q, np.ndarray) else q, moved_axes)
        return self._poe_general(q, moved_axes)

    def _poe_general(self, q: np.ndarray, moved_axes: bool) -> tuple[tuple[float, float, float], list, list]:
        """`_poe` for any revolute axes and points."""
        c: _Cached = self._fast  # type: ignore[attr-defined]
        r = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
        px = py = pz = 0.0
        axes: list[tuple[float, float, float]] = []
        pts: list[tuple[float, float, float]] = []
        for i, th in enumerate(q.tolist() if isinstance(q, np.ndarray) else q):
            wx, wy, wz = c.omegas_t[i]
            rx, ry, rz = c.points_t[i]
            (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = r     # _mv(r, .) written out
            if moved_axes:
                axes.append((r00 * wx + r01 * wy + r02 * wz, r10 * wx + r11 * wy + r12 * wz,
                             r20 * wx + r21 * wy + r22 * wz))
                pts.append((r00 * rx + r01 * ry + r02 * rz + px, r10 * rx + r11 * ry + r12 * rz + py,
                            r20 * rx + r21 * ry + r22 * rz + pz))
            th = float(th)
            sn, cs = math.sin(th), math.cos(th)
            cc = 1.0 - cs
            ri = ((cs + wx * wx * cc, wx * wy * cc - wz * sn, wx * wz * cc + wy * sn),
                  (wy * wx * cc + wz * sn, cs + wy * wy * cc, wy * wz * cc - wx * sn),
                  (wz * wx * cc - wy * sn, wz * wy * cc + wx * sn, cs + wz * wz * cc))
            tx, ty, tz = _mv(ri, rx, ry, rz)
            ux, uy, uz = rx - tx, ry - ty, rz - tz
            px += r00 * ux + r01 * uy + r02 * uz
            py += r10 * ux + r11 * uy + r12 * uz
            pz += r20 * ux + r21 * uy + r22 * uz
            r = _mm(r, ri)
        ex, ey, ez = _mv(r, *c.t0_t)
        return (ex + px, ey + py, ez + pz), axes, pts

    def tool_pitch(self, q: np.ndarray) -> float:
        """Angle of the tool axis about y of F_Delta [rad]: q2 + q3 + q4 (0: horizontal forward,
        -pi/2: pointing down, z of F_Delta)."""
        return float(q[1] + q[2] + q[3])

    def ik(self, target: np.ndarray, q_init: np.ndarray | None = None, tool_pitch: float | None = None,
           tol: float = 1e-6, iterations: int = 100) -> np.ndarray:
        """Joint positions [rad] putting the end-effector at `target` (F_Delta) [m], within limits.

        Gauss-Newton on the position; the redundancy (4 joints, 3-D position) is used, in the
        Jacobian's null space, to bring the tool pitch (q2 + q3 + q4) to `tool_pitch` (default:
        that of q_init) where the position and the joint limits allow. If that combination does not
        converge (the pitch is not reachable there), the position alone is solved from the best
        configuration found. Raises IKError if the target cannot be reached within tol.
        """
        q = np.zeros(4) if q_init is None else np.array(q_init, float)
        pitch = self.tool_pitch(q) if tool_pitch is None else float(tool_pitch)
        target = np.asarray(target, float)
        q, err = self._ik_iterate(target, q, pitch, tol, iterations)
        if err > tol:
            q, err = self._ik_iterate(target, q, None, tol, iterations)
        if err > max(tol, 1e-5):
            raise IKError(target, err, f"joint limits {self.q_min.tolist()} .. {self.q_max.tolist()} rad")
        return q

    def _ik_iterate(self, target: np.ndarray, q: np.ndarray, pitch: float | None, tol: float,
                    iterations: int) -> tuple[np.ndarray, float]:
        lo, hi = self.q_min, self.q_max
        grad_pitch = np.array([0.0, 1.0, 1.0, 1.0])
        best_q, best_err = q, np.inf
        for _ in range(iterations):
            p, jv = self.position_and_jacobian(q)
            e = target - p
            err = float(np.linalg.norm(e))
            if err < best_err:
                best_q, best_err = q, err
            j_pinv = jv.T @ np.linalg.inv(jv @ jv.T + 1e-9 * np.eye(3))
            secondary = np.zeros(4)
            if pitch is not None:
                ng = (np.eye(4) - j_pinv @ jv) @ grad_pitch
                gain = float(grad_pitch @ ng)
                if gain > 1e-6:  # Newton step on the tool pitch inside the position task's null space
                    secondary = ng * float(np.clip((pitch - self.tool_pitch(q)) / gain, -0.1, 0.1))
            if err < tol and float(np.linalg.norm(secondary)) < 1e-7:
                break
            dq = j_pinv @ e + secondary
            n = float(np.linalg.norm(dq))
            if n > 0.2:
                dq *= 0.2 / n
            q = np.clip(q + dq, lo, hi)
        return best_q, best_err


ARM = ArmModel()

QDOT_MAX = 4.8
"""Joint-rate bound on every controller's commands [rad/s]: the XM430's no-load speed (46 rpm)."""
"""The arm of paper Table II."""


def pinv_kernel() -> Any:
    """control/arm/pinv_kernel.py's `damped_pinv_3x4`, imported on first use (it loads numba, about
    0.3 s, which a process that never inverts a Jacobian does not pay), then kept. Controllers call
    it once when they are made, so that no flight's first tick loads it."""
    global _pinv_kernel
    if _pinv_kernel is None:
        from amc.control.arm.pinv_kernel import damped_pinv_3x4

        _pinv_kernel = damped_pinv_3x4
        damped_pinv_3x4(np.zeros((3, 4)), 1e-4, np.empty((4, 3)))
    return _pinv_kernel


_pinv_kernel = None
"""pinv_kernel.damped_pinv_3x4 once `pinv_kernel` has loaded it."""


def damped_pinv(j: np.ndarray, damping: float = 1e-4) -> np.ndarray:
    """J^T (J J^T + damping^2 I)^-1 (eq. 15, damped near singularities), shape (4, 3) for J (3, 4).

    For three rows the symmetric 3x3 inverse is taken by its adjugate (the control tick's path: a
    LAPACK call costs more than the arithmetic here); for a 3 x 4 C-ordered J (the arm's) all of it
    is control/arm/pinv_kernel.py's compiled loop, the bits of the form below (tested)."""
    if j.shape == (3, 4) and j.dtype == np.float64 and j.flags.c_contiguous:
        out = np.empty((4, 3))
        pinv_kernel()(j, float(damping), out)
        return out
    if j.shape[0] != 3:
        return j.T @ np.linalg.inv(j @ j.T + damping * damping * np.eye(j.shape[0]))
    (a, b, c), (_, e, f), (_, _, i) = (j @ j.T).tolist()       # J J^T is symmetric
    d2 = damping * damping
    a += d2
    e += d2
    i += d2
    c00, c01, c02 = e * i - f * f, c * f - b * i, b * f - c * e
    c11, c12, c22 = a * i - c * c, b * c - a * f, a * e - b * b
    r = 1.0 / (a * c00 + b * c01 + c * c02)
    inv = np.array(((c00 * r, c01 * r, c02 * r), (c01 * r, c11 * r, c12 * r), (c02 * r, c12 * r, c22 * r)))
    return j.T @ inv
