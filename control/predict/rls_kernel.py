"""ESN-RLS's per-tick arithmetic (control/predict/esn.py) as compiled loops (numba).

Each tick, Algorithm 2 touches three matrices of about 130 x 130 (Phi, the adapted W_out and the
offline W0): Phi Xi, the a-priori error, two rank-one corrections and two forecasts W Xi, on
vectors of 120-131 numbers. In numpy these are a dozen BLAS calls and as many small-array
operations, whose per-call cost (1-5 us each) is most of the tick; here they are two calls.

The loops fix the order of every sum in the source, so the bits depend neither on the CPU's vector
width nor on BLAS's kernels:

- a matrix-vector product runs over the matrix's columns, out += A[:, j] x[j] for j = 0, 1, ...
  (the matrices are kept in Fortran order so that a column is contiguous): each output is a sum
  in order of j, and the loop over the outputs is element-wise, which the compiler may vectorise
  without reordering anything (no `fastmath`, no fused multiply-add contraction);
- Phi is kept exactly symmetric: its update subtracts c (px_a px_b), the same product for (a, b)
  and (b, a), so Phi Xi is also Phi^T Xi, a loop over Phi's rows.
- each matrix is read once a tick: the two products an update begins with (Phi Xi and W_out Xi
  of its regressor Xi(t - H)) are made by the update before, in its correction passes over Phi
  and W_out (whose results they are), since that regressor is already in the ring then; each sum
  keeps the order it had as a product of its own (`rls_step`), and only a predictor that knows
  nothing changed Phi or W_out in between uses them (`primed`).
- the small vectors travel as one work array (`work_views`): every array argument of a compiled
  call costs about 0.2 us to check and unpack.

`numba` compiles each function on its first call and caches the machine code on disk (control/
predict/jit.py: under ~/.cache/amc/numba, nothing written into the installed package), so a
process pays the compilation once per install and CPU: 2-3 s, then about 0.3 s to load numba and
0.25 s its first call.
This module is imported by the ESN-RLS predictor when one is made, not by `amc` itself.
"""

from __future__ import annotations

import numpy as np

from amc.control.predict.jit import compiled

__all__ = ["rls_update", "rls_step", "matvec_columns", "esn_rls_tick", "work_size", "work_views"]


@compiled
def matvec_columns(a: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:
    """out = a @ x for a (m, n) (Fortran order: contiguous columns), x (n,), out (m,); each
    out[r] summed in order of the columns."""
    m, n = a.shape
    for r in range(m):
        out[r] = 0.0
    j = 0
    while j + 4 <= n:                   # four columns a pass (a quarter of the loads and stores of
        x0, x1, x2, x3 = x[j], x[j + 1], x[j + 2], x[j + 3]     # out), added in the same order
        for r in range(m):
            out[r] = (((out[r] + a[r, j] * x0) + a[r, j + 1] * x1) + a[r, j + 2] * x2) + a[r, j + 3] * x3
        j += 4
    for j in range(j, n):
        xj = x[j]
        for r in range(m):
            out[r] += a[r, j] * xj


@compiled
def rls_update(w: np.ndarray, phi: np.ndarray, xi: np.ndarray, y: np.ndarray, px: np.ndarray, err: np.ndarray,
               forgetting: float, scale: float, xi_next: np.ndarray, w_xi_next: np.ndarray) -> tuple[bool, float]:
    """One update of Algorithm 2 in place, with Phi = scale * phi. Returns (done, trace of phi
    after it); done is False (nothing changed) when the denominator varphi + Xi^T Phi Xi is not
    positive and finite.

    Args:
        w: W_out (m, D), Fortran order, updated to W_out + pi L^T.
        phi: the symmetric auxiliary matrix over `scale` (D, D), updated to phi - c px px^T with
            c = scale / denominator (the division by varphi goes into the caller's scale).
        xi: the regressor (D,); y: the target (m,).
        px: scratch (D,): phi xi on return. err: scratch (m,): pi = y - W_out xi on return.
        xi_next, w_xi_next: when done and xi_next is not empty (D,), the updated W_out times
            xi_next into w_xi_next (m,) in the correction's pass over W_out, the bits of
            `matvec_columns` (ESN-RLS's forecast of the tick); empty arrays: nothing.
    """
    none = np.empty(0)
    return rls_step(w, phi, xi, y, px, err, forgetting, scale, False, xi_next, w_xi_next, none, none, none)


@compiled
def rls_step(w: np.ndarray, phi: np.ndarray, xi: np.ndarray, y: np.ndarray, px: np.ndarray, err: np.ndarray,
             forgetting: float, scale: float, primed: bool, xi_next: np.ndarray, w_xi_next: np.ndarray,
             xi_after: np.ndarray, px_after: np.ndarray, err_after: np.ndarray) -> tuple[bool, float]:
    """`rls_update` (the same arguments, the same bits), and:

    - primed: px and err already hold phi xi and W_out xi (the products of the update before, made
      by its passes as below): they are not computed again;
    - xi_after, px_after, err_after: when done and xi_after is not empty (D,), and xi_next is not
      empty, the updated phi times xi_after into px_after (D,) in phi's correction pass, and the
      updated W_out times xi_after into err_after (m,) in W_out's: the two products the next
      update (on regressor xi_after) begins with, in the order of `matvec_columns` (each sum in
      order of the rows of phi, of the columns of W_out), so its bits are those of computing them
      then, while phi and W_out are read once a tick instead of twice."""
    m, d = w.shape
    if not primed:
        matvec_columns(phi.T, xi, px)   # phi xi = phi^T xi (phi symmetric): over phi's rows
    q = 0.0
    for i in range(d):
        q += xi[i] * px[i]
    denom = forgetting + scale * q
    if not (denom > 0.0 and np.isfinite(denom)):
        return False, 0.0
    c = scale / denom                   # L = c px
    if not primed:
        matvec_columns(w, xi, err)
    for r in range(m):
        err[r] = y[r] - err[r]
    after = len(xi_after) > 0 and len(xi_next) > 0
    if len(xi_next) == 0:
        for j in range(d):              # W_out += pi L^T, column by column
            kj = c * px[j]
            for r in range(m):
                w[r, j] += err[r] * kj
    elif not after:
        for r in range(m):
            w_xi_next[r] = 0.0
        for j in range(d):              # the same, each new column then times xi_next[j]
            kj, xj = c * px[j], xi_next[j]
            for r in range(m):
                v = w[r, j] + err[r] * kj
                w[r, j] = v
                w_xi_next[r] += v * xj
    else:
        for r in range(m):
            w_xi_next[r] = 0.0
            err_after[r] = 0.0
        j = 0
        while j + 4 <= d:               # the same, and each new column times xi_after[j]: four columns
            k0, k1, k2, k3 = c * px[j], c * px[j + 1], c * px[j + 2], c * px[j + 3]     # a pass (a quarter
            x0, x1, x2, x3 = xi_next[j], xi_next[j + 1], xi_next[j + 2], xi_next[j + 3]  # of the loads and
            a0, a1, a2, a3 = xi_after[j], xi_after[j + 1], xi_after[j + 2], xi_after[j + 3]  # stores of the
            for r in range(m):          # two sums), each sum still in order of the columns
                e = err[r]
                v0 = w[r, j] + e * k0
                v1 = w[r, j + 1] + e * k1
                v2 = w[r, j + 2] + e * k2
                v3 = w[r, j + 3] + e * k3
                w[r, j] = v0
                w[r, j + 1] = v1
                w[r, j + 2] = v2
                w[r, j + 3] = v3
                w_xi_next[r] = (((w_xi_next[r] + v0 * x0) + v1 * x1) + v2 * x2) + v3 * x3
                err_after[r] = (((err_after[r] + v0 * a0) + v1 * a1) + v2 * a2) + v3 * a3
            j += 4
        for j in range(j, d):
            kj, xj, aj = c * px[j], xi_next[j], xi_after[j]
            for r in range(m):
                v = w[r, j] + err[r] * kj
                w[r, j] = v
                w_xi_next[r] += v * xj
                err_after[r] += v * aj
    tr = 0.0
    if not after:
        for a in range(d):              # phi -= c px px^T: the same product on both sides
            pa = px[a]
            for b in range(d):
                phi[a, b] -= c * (pa * px[b])
            tr += phi[a, a]
    else:
        for b in range(d):
            px_after[b] = 0.0
        a = 0
        while a + 4 <= d:               # the same, each new row a then times xi_after[a] (the sum over a
            p0, p1, p2, p3 = px[a], px[a + 1], px[a + 2], px[a + 3]     # of phi[a, b] xi_after[a] is
            x0, x1, x2, x3 = xi_after[a], xi_after[a + 1], xi_after[a + 2], xi_after[a + 3]  # (phi^T xi_after)[b]),
            for b in range(d):          # four rows a pass, each sum still in order of the rows
                pb = px[b]
                v0 = phi[a, b] - c * (p0 * pb)
                v1 = phi[a + 1, b] - c * (p1 * pb)
                v2 = phi[a + 2, b] - c * (p2 * pb)
                v3 = phi[a + 3, b] - c * (p3 * pb)
                phi[a, b] = v0
                phi[a + 1, b] = v1
                phi[a + 2, b] = v2
                phi[a + 3, b] = v3
                px_after[b] = (((px_after[b] + v0 * x0) + v1 * x1) + v2 * x2) + v3 * x3
            tr = (((tr + phi[a, a]) + phi[a + 1, a + 1]) + phi[a + 2, a + 2]) + phi[a + 3, a + 3]
            a += 4
        for a in range(a, d):
            pa, xa = px[a], xi_after[a]
            for b in range(d):
                v = phi[a, b] - c * (pa * px[b])
                phi[a, b] = v
                px_after[b] += v * xa
            tr += phi[a, a]
    return True, tr


def work_size(h: int, m: int, d: int) -> int:
    """Floats of `esn_rls_tick`'s work vector for horizon h, m = 6 h outputs, D = d inputs."""
    return 6 * h + 3 * 6 + m + 2 * (d + m)


@compiled
def work_views(work: np.ndarray, h: int, m: int, d: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                                                  np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                                                  np.ndarray]:
    """The parts of `esn_rls_tick`'s work vector (`work_size` floats), as views: (target (h, 6),
    num (6,), den (6,), mix (6,), combined (m,), px (D,), err (m,), px_next (D,), err_next (m,)).
    One array instead of nine, because each array argument costs a compiled call about 0.2 us
    to check and unpack. The predictor takes the same views with `work_views.py_func`."""
    o = 6 * h
    target = work[:o].reshape(h, 6)
    num, den, mix = work[o:o + 6], work[o + 6:o + 12], work[o + 12:o + 18]
    o += 18
    combined = work[o:o + m]
    o += m
    px, err = work[o:o + d], work[o + d:o + d + m]
    o += d + m
    px_next, err_next = work[o:o + d], work[o + d:o + d + m]
    return target, num, den, mix, combined, px, err, px_next, err_next


@compiled
def esn_rls_tick(learn: bool, combine: bool, primed: bool, slot: int, old: int, beta: float, forgetting: float,
                 scale: float, gamma: float, g: np.ndarray, act: np.ndarray, xi: np.ndarray, pose: np.ndarray,
                 xi_ring: np.ndarray, pose_ring: np.ndarray, fc_ring: np.ndarray, w: np.ndarray, phi: np.ndarray,
                 w_fixed: np.ndarray, work: np.ndarray) -> tuple[bool, float]:
    """ESN-RLS's tick after the reservoir's activation (ESNRLSPredictor.update): the reservoir state
    g (n,) mixed with the activation `act` (n,), g = (1 - gamma) g + gamma act (eq. 19, the bits of
    Reservoir.step: g (1 - gamma) plus act gamma), and copied into the end of Xi(t) `xi`; Xi(t)
    and the pose `pose` into ring slot `slot` (rings of H + 1 ticks: xi_ring (H + 1, D), pose_ring
    (H + 1, 6), fc_ring (2, H + 1, 6 H): the offline and the adapted forecast made at each tick).
    If `learn`: the target (the H pose increments observed since tick t - H, ring slot `old`; yaw
    wrapped to [-pi, pi)) into the work vector's `target` (H, 6) (`work_views`), with `combine`
    the combination weights' sums `num`, `den` (6,) and weights `mix` (6,) updated, then RLS
    (`rls_step`) on Xi(t - H), `primed` if px and err of the work vector already hold phi Xi(t - H)
    and W_out Xi(t - H) (made by the update before; the caller knows whether one was made and
    nothing changed phi or W_out since), and making them for Xi(t - H + 1) (ring slot old + 1,
    the next tick's) into px_next and err_next. Then the forecasts of tick t: W0 Xi(t) into
    fc_ring[0, slot] (with `combine`) and W_out Xi(t) into fc_ring[1, slot], and with `combine`
    their combination W0 Xi + lambda (W_out - W0) Xi per axis into `combined` (6 H,). Returns
    `rls_step`'s (done, trace), (False, 0) without `learn`: px_next and err_next are made when
    done."""
    h, n = pose_ring.shape[0] - 1, pose_ring.shape[0]
    m, d = w.shape
    target, num, den, mix, combined, px, err, px_next, err_next = work_views(work, h, m, d)
    keep, o = 1.0 - gamma, d - len(g)
    for i in range(len(g)):
        v = g[i] * keep + act[i] * gamma
        g[i] = v
        xi[o + i] = v
    xi_ring[slot, :] = xi
    pose_ring[slot, :] = pose
    fixed_ring, adapted_ring = fc_ring[0], fc_ring[1]
    done, tr = False, 0.0
    if learn:
        for s in range(h):
            a = (old + 1 + s) % n       # the H ticks after tick t - H, oldest first
            for e in range(6):
                target[s, e] = pose_ring[a, e] - pose_ring[old, e]
            target[s, 5] = (target[s, 5] + np.pi) % (2.0 * np.pi) - np.pi
        if combine:
            for e in range(6):
                sn, sd = 0.0, 0.0
                for s in range(h):
                    f0 = fixed_ring[old, 6 * s + e]
                    d1 = adapted_ring[old, 6 * s + e] - f0     # e0 - e1 = f1 - f0
                    sn += (target[s, e] - f0) * d1             # e0 (e0 - e1)
                    sd += d1 * d1
                num[e] = num[e] * beta + sn
                den[e] = den[e] * beta + sd
                mix[e] = min(max(num[e] / den[e], 0.0), 1.0)
    f0, f1 = fixed_ring[slot], adapted_ring[slot]
    if learn:
        if primed:
            px[:] = px_next
            err[:] = err_next
        done, tr = rls_step(w, phi, xi_ring[old], target.reshape(-1), px, err, forgetting, scale, primed, xi, f1,
                            xi_ring[(old + 1) % n], px_next, err_next)
    if not done:
        matvec_columns(w, xi, f1)
    if combine:
        matvec_columns(w_fixed, xi, f0)
    if combine:
        for i in range(len(combined)):
            combined[i] = (f1[i] - f0[i]) * mix[i % 6] + f0[i]
    return done, tr
