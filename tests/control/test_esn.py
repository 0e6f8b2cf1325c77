"""ESN (Algorithm 1) and RLS (Algorithm 2) against independent references.

Tolerances: the reservoir states and readout outputs against reservoirpy agree to 1e-10 (the
same float64 operations in a different order); RLS with forgetting 1 against batch least squares
to 1e-6 relative (RLS starts from a small prior, which the batch solution does not have)."""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from amc.control.predict.base import PredictorContext
from amc.control.predict.esn import (
    RLS,
    ESNConfig,
    ESNHyper,
    ESNModel,
    ESNPredictor,
    ESNRLSConfig,
    ESNRLSPredictor,
    ModelFileError,
    Reservoir,
    ridge_readout,
)
from amc.control.predict.features import N_FEATURES, StateFeatures, heading_rot
from amc.control.predict.registry import make_predictor
from amc.control.types import Measurement
from amc.control.validate import ControlConfigError

CTX = PredictorContext(dt=0.002)


def _loop_reference(w_in: np.ndarray, w: np.ndarray, gamma: float, u: np.ndarray) -> np.ndarray:
    """Algorithm 1, lines 8-15, transcribed literally."""
    g = np.zeros(w.shape[0])
    out = []
    for t in range(len(u)):
        h = np.tanh(w_in @ np.concatenate([[1.0], u[t]]) + w @ g)
        g = (1.0 - gamma) * g + gamma * h
        out.append(g.copy())
    return np.array(out)


def test_reservoir_matches_reservoirpy_and_the_loop(rng: np.random.Generator) -> None:
    rp = pytest.importorskip("reservoirpy.nodes")
    n, d, t_len = 30, 5, 400
    hyper = ESNHyper(n=n, leak=0.7, spectral_radius=0.9, seed=3)
    ours = Reservoir(hyper, d)
    u = rng.standard_normal((t_len, d))
    states = ours.run(u)
    ref = rp.Reservoir(n, lr=0.7, W=ours.w.copy(), Win=ours.w_in[:, 1:].copy(), bias=ours.w_in[:, 0].copy())
    ref_states = ref.run(u)
    np.testing.assert_allclose(states, ref_states, atol=1e-10, rtol=0)
    np.testing.assert_allclose(states, _loop_reference(ours.w_in, ours.w, 0.7, u), atol=1e-12, rtol=0)
    # the readout: ridge on Xi = [1; u; g] (no unpenalised bias), outputs compared
    xi = np.concatenate([np.ones((t_len, 1)), u, states], axis=1)
    y = np.column_stack([np.sin(0.05 * np.arange(t_len)), u[:, 0] * u[:, 1]])
    w_out = ridge_readout(xi.T @ xi, y.T @ xi, 1e-3)
    ridge = rp.Ridge(ridge=1e-3, fit_bias=False).fit(xi, y)
    np.testing.assert_allclose(xi @ w_out.T, ridge.run(xi), atol=1e-10, rtol=0)


def test_reservoir_is_seeded_and_scaled() -> None:
    a = Reservoir(ESNHyper(n=40, seed=7, spectral_radius=0.8), 6)
    b = Reservoir(ESNHyper(n=40, seed=7, spectral_radius=0.8), 6)
    c = Reservoir(ESNHyper(n=40, seed=8, spectral_radius=0.8), 6)
    np.testing.assert_array_equal(a.w, b.w)
    np.testing.assert_array_equal(a.w_in, b.w_in)
    assert not np.array_equal(a.w, c.w)
    assert max(abs(np.linalg.eigvals(a.w))) == pytest.approx(0.8, rel=1e-9)


def test_rls_with_unit_forgetting_converges_to_batch_least_squares(rng: np.random.Generator) -> None:
    dim, m, t_len = 12, 4, 3000
    x = np.column_stack([np.ones(t_len), rng.standard_normal((t_len, dim - 1))])
    w_true = rng.standard_normal((m, dim))
    y = x @ w_true.T + 0.01 * rng.standard_normal((t_len, m))
    delta = 1e6  # Phi(0) = delta I: a vanishing prior
    rls = RLS(np.zeros((m, dim)), delta * np.eye(dim), forgetting=1.0, trace_max=1e12)
    for t in range(t_len):
        rls.update(x[t], y[t])
    batch = np.linalg.lstsq(x, y, rcond=None)[0].T
    # exact RLS solves (X^T X + I / delta) W^T = X^T Y
    exact = np.linalg.solve(x.T @ x + np.eye(dim) / delta, x.T @ y).T
    np.testing.assert_allclose(rls.w, exact, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(rls.w, batch, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(rls.phi, np.linalg.inv(x.T @ x + np.eye(dim) / delta), rtol=1e-5, atol=1e-12)


def test_kernel_matvec_sums_each_output_in_column_order(rng: np.random.Generator) -> None:
    """rls_kernel.matvec_columns: each output the plain left-to-right sum over the columns, to the
    last bit (the order its docstring fixes, whatever the CPU's vector width), and a @ x to 1e-13."""
    from amc.control.predict import rls_kernel

    for m, n in ((120, 131), (7, 5), (3, 1)):
        a = np.asfortranarray(rng.standard_normal((m, n)))
        x = rng.standard_normal(n)
        out = np.empty(m)
        rls_kernel.matvec_columns(a, x, out)
        in_order = []
        for r in range(m):
            acc = 0.0
            for j in range(n):
                acc += float(a[r, j]) * float(x[j])
            in_order.append(acc)
        assert out.tolist() == in_order
        np.testing.assert_allclose(out, a @ x, rtol=1e-13, atol=1e-13)


def test_kernel_rls_update_is_algorithm_2_and_keeps_phi_symmetric(rng: np.random.Generator) -> None:
    """One rls_kernel.rls_update against Algorithm 2 written out in numpy (L = Phi Xi / (varphi +
    Xi^T Phi Xi), W += (Y - W Xi) L^T, Phi = (Phi - L Xi^T Phi) / varphi) to 1e-12, over many
    updates Phi symmetric to the last bit, and a non-finite regressor skipped with nothing changed."""
    dim, m = 9, 4
    a = rng.standard_normal((dim, dim))
    phi0 = a @ a.T + np.eye(dim)
    w0 = rng.standard_normal((m, dim))
    rls = RLS(w0, phi0, forgetting=0.98, trace_max=1e9)
    phi_ref = rls.phi
    xi, y = rng.standard_normal(dim), rng.standard_normal(m)
    rls.update(xi, y)
    gain = phi_ref @ xi / (0.98 + xi @ phi_ref @ xi)
    np.testing.assert_allclose(rls.w, w0 + np.outer(y - w0 @ xi, gain), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(rls.phi, (phi_ref - np.outer(gain, xi @ phi_ref)) / 0.98, rtol=1e-12, atol=1e-12)
    for _ in range(500):
        rls.update(rng.standard_normal(dim), rng.standard_normal(m))
    assert np.array_equal(rls.phi, rls.phi.T) and rls.updates == 501
    # the forecast fused into the correction's pass: the bits of a separate product
    from amc.control.predict import rls_kernel

    nxt, fused, apart = rng.standard_normal(dim), np.empty(m), np.empty(m)
    done, _ = rls_kernel.rls_update(rls.w, rls._phi, xi, y, np.empty(dim), np.empty(m), 0.98, 1.0, nxt, fused)
    rls_kernel.matvec_columns(rls.w, nxt, apart)
    assert done and fused.tolist() == apart.tolist()
    w, phi = rls.w.copy(), rls.phi
    bad = rng.standard_normal(dim)
    bad[3] = np.nan
    rls.update(bad, y)
    assert rls.skipped == 1 and np.array_equal(rls.w, w) and np.array_equal(rls.phi, phi)


def test_rls_bounds_the_trace_without_excitation() -> None:
    dim = 6
    rls = RLS(np.zeros((2, dim)), np.eye(dim), forgetting=0.99, trace_max=50.0)
    xi = np.zeros(dim)
    xi[0] = 1.0  # only the constant: the other directions wind up without the bound
    for _ in range(5000):
        rls.update(xi, np.array([1.0, -1.0]))
    assert np.trace(rls.phi) <= 50.0 + 1e-9
    assert rls.clamps > 0
    assert np.all(np.isfinite(rls.w))
    np.testing.assert_allclose(rls.w[:, 0], [1.0, -1.0], atol=1e-3)  # still converging (the clamp slows it)
    np.testing.assert_allclose(rls.phi, rls.phi.T, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(rls.phi) > 0)


# ---------------------------------------------------------------------------- predictors
def _meas(t: float, rng: np.random.Generator, pos: np.ndarray | None = None) -> Measurement:
    p = np.array([0.0, 0.0, 1.0]) + (1e-3 * rng.standard_normal(3) if pos is None else pos)
    return Measurement(t=t, uav_pos=p, uav_vel=1e-2 * rng.standard_normal(3), uav_rot=np.eye(3),
                       uav_rpy=1e-3 * rng.standard_normal(3), uav_omega=1e-2 * rng.standard_normal(3),
                       q=0.1 * rng.standard_normal(4), qd=0.1 * rng.standard_normal(4), gripper=0.02)


def _model(rng: np.random.Generator, n: int = 20, scale: float = 1e-4) -> ESNModel:
    hyper = ESNHyper(n=n, seed=1)
    dim = 1 + N_FEATURES + n
    x = rng.standard_normal((500, dim))
    return ESNModel(hyper, scale * rng.standard_normal((6 * hyper.horizon, dim)), rng.standard_normal(N_FEATURES),
                    1.0 + rng.random(N_FEATURES), x.T @ x / 500, extra={"ar_coef": np.zeros((6, 11, 20)),
                                                                        "ar_lags": np.arange(1, 10)},
                    meta={"note": "test"})


def test_model_round_trip(tmp_path, rng: np.random.Generator) -> None:
    m = _model(rng)
    path = tmp_path / "m.npz"
    m.save(path)
    back = ESNModel.load(path)
    assert back.hyper == m.hyper
    for name in ("w_out", "in_mean", "in_scale", "gram"):
        np.testing.assert_array_equal(getattr(back, name), getattr(m, name))
    np.testing.assert_array_equal(back.extra["ar_coef"], m.extra["ar_coef"])
    assert back.meta == {"note": "test"}
    # saving twice gives the same bytes
    path2 = tmp_path / "m2.npz"
    back.save(path2)
    assert hashlib.sha256(path.read_bytes()).digest() == hashlib.sha256(path2.read_bytes()).digest()
    # predictors from the file forecast what the in-memory model does
    ms = [_meas(0.002 * i, rng) for i in range(50)]
    a = make_predictor("esn", {"model_path": str(path)}, CTX)
    b = ESNPredictor(ESNConfig(), CTX, m)
    for p in (a, b):
        p.reset(ms[0])
        for x in ms:
            p.update(x)
    np.testing.assert_array_equal(a.forecast(20).pos, b.forecast(20).pos)


def test_missing_model_file_names_the_command(tmp_path) -> None:
    with pytest.raises(ModelFileError, match="amc train"):
        make_predictor("esn", {"model_path": str(tmp_path / "nope.npz")}, CTX)
    with pytest.raises(ModelFileError, match="amc train"):
        make_predictor("esn-rls", {"model_path": str(tmp_path / "nope.npz")}, CTX)


@pytest.mark.parametrize("name", ["esn", "esn-rls"])
def test_forecast_shapes_and_online_equals_offline(name: str, rng: np.random.Generator) -> None:
    m = _model(rng)
    pred = ESNPredictor(ESNConfig(), CTX, m) if name == "esn" else ESNRLSPredictor(ESNRLSConfig(), CTX, m)
    ms = [_meas(0.002 * i, rng) for i in range(60)]
    pred.reset(ms[0])
    for x in ms:
        pred.update(x)
    for n in (1, 5, 15, 20):
        fc = pred.forecast(n)
        assert fc.pos.shape == (n, 3) and fc.rot.shape == (n, 3, 3)
        np.testing.assert_allclose(np.einsum("nij,nkj->nik", fc.rot, fc.rot), np.broadcast_to(np.eye(3), (n, 3, 3)),
                                   atol=1e-12)
    with pytest.raises(ControlConfigError):
        pred.forecast(21)
    if name == "esn":
        # the online regressor equals the offline pipeline (features -> scaling -> reservoir)
        sf = StateFeatures(CTX.dt, m.qdd_corner_hz)
        sf.reset(ms[0])
        feats = np.array([sf.step(x).copy() for x in ms])
        u = (feats - m.in_mean) * (1.0 / m.in_scale)
        g = m.reservoir().run(u)
        xi = np.concatenate([[1.0], u[-1], g[-1]])
        np.testing.assert_array_equal(pred.xi, xi)
        inc = (m.w_out @ xi).reshape(20, 6)
        np.testing.assert_allclose(pred.forecast(20).pos, ms[-1].uav_pos + inc[:, :3] @ heading_rot(float(ms[0].uav_rpy[2])).T,
                                   atol=1e-15)


def test_rls_predictor_learns_a_constant_drift(rng: np.random.Generator) -> None:
    """The UAV drifts at 1 cm/s in x, which the (zero) offline readout does not know: RLS learns it."""
    m = _model(rng, scale=0.0)
    pred = ESNRLSPredictor(ESNRLSConfig(forgetting=0.995), CTX, m)
    v = np.array([0.01, 0.0, 0.0])
    ms = [_meas(0.002 * i, rng, pos=v * 0.002 * i) for i in range(3000)]
    pred.reset(ms[0])
    for x in ms:
        pred.update(x)
    fc = pred.forecast(20)
    np.testing.assert_allclose(fc.pos[:, 0] - ms[-1].uav_pos[0], v[0] * 0.002 * np.arange(1, 21), atol=2e-5)
    assert pred.stats()["rls"]["updates"] == 3000 - 20


def test_making_the_predictor_loads_its_compiled_loops_so_no_tick_compiles(rng: np.random.Generator) -> None:
    """The warm-up at construction compiles (or loads) exactly the code the ticks run: no new
    signature appears in the ticks (a paced console would count a compile as missed ticks), and
    the warm-up changes nothing (a warmed predictor forecasts as a second one made after it)."""
    from amc.control.predict import features_kernel, pose_kernel, rls_kernel

    def signatures() -> tuple[int, int, int]:
        return (len(rls_kernel.esn_rls_tick.signatures), len(pose_kernel.poses_from_increments.signatures),
                len(features_kernel.features_step.signatures))

    m = _model(rng)
    a = ESNRLSPredictor(ESNRLSConfig(), CTX, m)
    seen = signatures()
    assert min(seen) >= 1
    b = ESNRLSPredictor(ESNRLSConfig(), CTX, m)
    ms = [_meas(0.002 * i, rng) for i in range(60)]
    for p in (a, b):
        p.reset(ms[0])
        for x in ms:
            p.update(x)
    assert signatures() == seen
    fa, fb = a.forecast(20), b.forecast(20)
    assert np.array_equal(fa.pos, fb.pos) and np.array_equal(fa.rot, fb.rot)
    assert np.array_equal(a.rls.w, b.rls.w) and a.rls.updates == b.rls.updates > 0


def test_update_from_the_last_ticks_products_has_the_bits_of_making_them(rng: np.random.Generator) -> None:
    """The kernel makes Phi Xi and W_out Xi of the next tick's regressor in this tick's passes over
    Phi and W_out (`primed`): the bits of making them in the next tick, across updates, the RLS
    switch off and on, and Phi's rescaling (forgetting 0.9 without a trace bound moves the scale
    out of range every 130 updates), which must make the next tick make them itself."""
    m = _model(rng)
    cfg = ESNRLSConfig(forgetting=0.9, trace_bound=1e9)
    a, b = ESNRLSPredictor(cfg, CTX, m), ESNRLSPredictor(cfg, CTX, m)
    ms = [_meas(0.002 * i, rng) for i in range(600)]
    rescaled, primed = 0, 0
    for p in (a, b):
        p.reset(ms[0])
    for i, x in enumerate(ms):
        for p in (a, b):
            p.rls_enabled = not 200 <= i < 230
        b._primed = False                   # b makes them each tick
        scale = a.rls._scale
        primed += a._primed
        a.update(x)
        b.update(x)
        rescaled += a.rls._scale == 1.0 != scale
        assert np.array_equal(a.rls.w, b.rls.w) and np.array_equal(a.rls._phi, b.rls._phi)
        assert np.array_equal(a.increments(20), b.increments(20)) and np.array_equal(a.mix, b.mix)
    assert rescaled >= 3 and primed > 500


def _rls_step_unblocked(w, phi, xi, y, forgetting, scale, xi_next, xi_after):
    """rls_kernel.rls_step's fused passes as plain loops, one column of W_out and one row of Phi at
    a time (the form before they took four a pass): (done, trace, w, phi, w xi_next, phi xi_after,
    w xi_after) after the update, on copies."""
    w, phi = w.copy(order="F"), phi.copy()
    m, d = w.shape
    px = [sum_in_order(phi[:, b], xi) for b in range(d)]
    q = sum_in_order(xi, np.array(px))
    denom = forgetting + scale * q
    if not (denom > 0.0 and math.isfinite(denom)):
        return False, 0.0, w, phi, None, None, None
    c = scale / denom
    err = [y[r] - sum_in_order(w[r], xi) for r in range(m)]
    nxt, err_after, px_after = [0.0] * m, [0.0] * m, [0.0] * d
    for j in range(d):
        kj = c * px[j]
        for r in range(m):
            v = w[r, j] + err[r] * kj
            w[r, j] = v
            nxt[r] += v * xi_next[j]
            err_after[r] += v * xi_after[j]
    tr = 0.0
    for a in range(d):
        for b in range(d):
            v = phi[a, b] - c * (px[a] * px[b])
            phi[a, b] = v
            px_after[b] += v * xi_after[a]
        tr += phi[a, a]
    return True, tr, w, phi, np.array(nxt), np.array(px_after), np.array(err_after)


def sum_in_order(a: np.ndarray, x: np.ndarray) -> float:
    """sum_i a_i x_i, left to right from 0.0."""
    s = 0.0
    for ai, xi in zip(a.tolist(), x.tolist()):
        s += ai * xi
    return s


@settings(max_examples=60, deadline=None)
@given(d=st.integers(1, 13), m=st.integers(1, 9), seed=st.integers(0, 2**32 - 1))
def test_kernel_fused_passes_have_the_bits_of_one_column_and_one_row_at_a_time(d: int, m: int, seed: int) -> None:
    """rls_step's passes over W_out and Phi take four columns / rows at a time (fewer loads and
    stores of the sums they make); every number they write has the bits of the plain loops, for
    sizes that leave every remainder of four."""
    from amc.control.predict import rls_kernel

    rng = np.random.default_rng(seed)
    a = rng.standard_normal((d, d))
    phi = a @ a.T + np.eye(d)
    phi = 0.5 * (phi + phi.T)
    w = np.asfortranarray(rng.standard_normal((m, d)))
    xi, xi_next, xi_after, y = (rng.standard_normal(k) for k in (d, d, d, m))
    done, tr, w_ref, phi_ref, nxt_ref, px_ref, err_ref = _rls_step_unblocked(w, phi, xi, y, 0.99, 0.7, xi_next, xi_after)
    w2, phi2 = w.copy(order="F"), phi.copy()
    nxt, px_after, err_after = np.empty(m), np.empty(d), np.empty(m)
    got = rls_kernel.rls_step(w2, phi2, xi, y, np.empty(d), np.empty(m), 0.99, 0.7, False, xi_next, nxt, xi_after,
                              px_after, err_after)
    assert got == (done, tr) and done
    for x, ref in ((w2, w_ref), (phi2, phi_ref), (nxt, nxt_ref), (px_after, px_ref), (err_after, err_ref)):
        assert np.array_equal(x.view(np.int64), ref.view(np.int64))


def _random_walk(n: int, rng: np.random.Generator, step: float = 2e-5) -> list[Measurement]:
    """A UAV whose position and attitude random-walk: every future increment is independent of
    everything measured so far, so forecasting no increment (a zero readout) is optimal."""
    pos = np.array([0.0, 0.0, 1.0]) + np.cumsum(step * rng.standard_normal((n, 3)), axis=0)
    rpy = np.cumsum(step * rng.standard_normal((n, 3)), axis=0)
    return [Measurement(t=0.002 * i, uav_pos=pos[i], uav_vel=1e-2 * rng.standard_normal(3), uav_rot=np.eye(3),
                        uav_rpy=rpy[i], uav_omega=1e-2 * rng.standard_normal(3), q=0.1 * rng.standard_normal(4),
                        qd=0.1 * rng.standard_normal(4), gripper=0.02) for i in range(n)]


def test_rls_combination_weight_against_a_reference(rng: np.random.Generator) -> None:
    """The per-axis weight lambda is the clipped weighted least-squares fit of the observed increments
    on the two forecasts made H ticks earlier (recomputed here from a run with the combination off:
    the combination does not feed back into RLS), and the forecast is W0 Xi + lambda (W_out - W0) Xi."""
    m = _model(rng, scale=1e-4)
    cfg = ESNRLSConfig(forgetting=0.995, combine_forgetting=0.99)
    a = ESNRLSPredictor(cfg, CTX, m)
    b = ESNRLSPredictor(ESNRLSConfig(forgetting=0.995, combine=False), CTX, m)
    ms = _random_walk(400, rng)
    h = a.horizon
    f0, f1, poses = [], [], []
    for p in (a, b):
        p.reset(ms[0])
    for x in ms:
        a.update(x)
        b.update(x)
        f0.append(m.w_out @ b.xi)
        f1.append(b.rls.w @ b.xi)
        poses.append(b.features.pose.copy())
        np.testing.assert_array_equal(a.rls.w, b.rls.w)
        np.testing.assert_allclose(b.increments(h), (b.rls.w @ b.xi).reshape(h, 6), rtol=1e-12, atol=1e-18)
    f0, f1, poses = np.array(f0).reshape(-1, h, 6), np.array(f1).reshape(-1, h, 6), np.array(poses)
    num = np.zeros(6)
    den = np.zeros(6)
    beta = cfg.combine_forgetting
    for s in range(len(ms) - h):  # the forecasts of tick s are scored at tick s + H
        y = poses[s + 1: s + h + 1] - poses[s]
        e0, d = y - f0[s], f1[s] - f0[s]
        num = beta * num + np.sum(e0 * d, axis=0)
        den = beta * den + np.sum(d * d, axis=0)
    lam = np.clip(num / den, 0.0, 1.0)
    np.testing.assert_allclose(a.mix, lam, rtol=1e-9, atol=1e-12)
    assert a.stats()["rls"]["mix"] == pytest.approx(lam.tolist(), rel=1e-9, abs=1e-12)
    want = f0[-1] + lam * (f1[-1] - f0[-1])
    np.testing.assert_allclose(a.increments(h), want, rtol=1e-9, atol=1e-15)
    assert b.stats()["rls"]["mix"] is None


def test_rls_combination_falls_back_on_the_offline_readout(rng: np.random.Generator) -> None:
    """On a random walk the zero offline readout is the best forecast and fast-forgetting RLS only
    fits noise: the combination weights go towards 0 and its forecasts are about as good as the
    zero readout's, better than the adapted readout's."""
    m = _model(rng, scale=0.0)
    a = ESNRLSPredictor(ESNRLSConfig(forgetting=0.995), CTX, m)
    b = ESNRLSPredictor(ESNRLSConfig(forgetting=0.995, combine=False), CTX, m)
    ms = _random_walk(4000, rng)
    h = a.horizon
    err: dict[str, list[np.ndarray]] = {"combined": [], "adapted": [], "held": []}
    fc: dict[str, list[np.ndarray]] = {"combined": [], "adapted": []}
    for p in (a, b):
        p.reset(ms[0])
    for i, x in enumerate(ms):
        a.update(x)
        b.update(x)
        for name, p in (("combined", a), ("adapted", b)):
            fc[name].append(p.forecast(h).pos)
            if i >= 2000 + h:  # after a settling second, forecast of tick i - H against tick i
                err[name].append(abs(fc[name][i - h][-1] - x.uav_pos))
        if i >= 2000 + h:
            err["held"].append(abs(ms[i - h].uav_pos - x.uav_pos))
    assert np.all(a.mix[:3] < 0.5), a.mix
    # within 1 % of the best forecast (no motion: the held pose), while RLS alone is 2 % worse
    assert np.mean(err["combined"]) < 1.01 * np.mean(err["held"])
    assert np.mean(err["combined"]) < 0.99 * np.mean(err["adapted"])


def _synthetic_flight(n: int, dt: float, rng: np.random.Generator) -> list[Measurement]:
    """A hovering UAV swayed by an arm circling at 1.5 rad/s, with noise (vectorised)."""
    t = dt * np.arange(n)
    w = 1.5
    q = np.column_stack([0.3 * np.sin(w * t), 0.4 + 0.2 * np.cos(w * t), -0.5 + 0.1 * np.sin(w * t), 0 * t])
    qd = np.gradient(q, dt, axis=0)
    pos = np.column_stack([0.003 * np.sin(w * t + 0.5), 0.002 * np.cos(w * t), 1.0 + 0.001 * np.sin(2 * w * t)])
    pos = pos + 2e-4 * rng.standard_normal(pos.shape)
    vel = np.gradient(pos, dt, axis=0)
    rpy = 0.01 * np.column_stack([np.sin(w * t), np.cos(w * t), 0.1 * np.sin(w * t)])
    om = np.gradient(rpy, dt, axis=0)
    eye = np.eye(3)
    return [Measurement(t=float(t[i]), uav_pos=pos[i], uav_vel=vel[i], uav_rot=eye, uav_rpy=rpy[i], uav_omega=om[i],
                        q=q[i], qd=qd[i], gripper=0.02) for i in range(n)]


@pytest.mark.slow
def test_rls_ten_minutes_without_blow_up(rng: np.random.Generator) -> None:
    """10 minutes of sim time at 500 Hz (300,000 updates) of ESN-RLS at the shipped size."""
    dt = 0.002
    n = int(600.0 / dt)
    m = _model(rng, n=100, scale=1e-4)
    pred = ESNRLSPredictor(ESNRLSConfig(), CTX, m)
    chunk = 30000  # build the measurements in pieces to keep memory modest
    started = False
    last = None
    for k in range(0, n, chunk):
        ms = _synthetic_flight(chunk, dt, rng)
        for x in ms:
            x = Measurement(t=x.t + k * dt, uav_pos=x.uav_pos, uav_vel=x.uav_vel, uav_rot=x.uav_rot, uav_rpy=x.uav_rpy,
                            uav_omega=x.uav_omega, q=x.q, qd=x.qd, gripper=x.gripper)
            if not started:
                pred.reset(x)
                started = True
            pred.update(x)
        last = ms[-1]
        fc = pred.forecast(20)
        assert np.all(np.isfinite(fc.pos)) and np.all(np.isfinite(pred.rls.w))
        assert np.max(np.abs(fc.pos - last.uav_pos)) < 0.05
    phi = pred.rls.phi
    assert np.all(np.isfinite(phi))
    assert np.trace(phi) <= pred.rls.trace_max * (1 + 1e-9)
    assert np.min(np.linalg.eigvalsh(0.5 * (phi + phi.T))) > -1e-9 * np.trace(phi)
    assert pred.rls.skipped == 0


def test_config_validation() -> None:
    with pytest.raises(ControlConfigError, match="forgetting"):
        ESNRLSConfig(forgetting=1.5)
    with pytest.raises(ControlConfigError, match="combine_forgetting"):
        ESNRLSConfig(combine_forgetting=0.5)
    with pytest.raises(ControlConfigError, match="combine"):
        ESNRLSConfig(combine=1)  # type: ignore[arg-type]
    with pytest.raises(ControlConfigError, match="esn.n"):
        ESNHyper(n=0)
    with pytest.raises(ControlConfigError, match="esn.leak"):
        ESNHyper(leak=0.0)
    assert math.isclose(ESNHyper().leak, 0.7)
