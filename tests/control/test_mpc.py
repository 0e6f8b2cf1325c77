"""The MPC controller: feasibility, refinement, fallback, config, reference transform, tracking."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from amc.control.arm.kinematics import ARM, damped_pinv
from amc.control.controllers.base import ControlContext
from amc.control.controllers.registry import CONTROLLERS, make_controller
from amc.control.frames import P_DELTA_FLU, arm_base_to_world, euler_to_mat, world_to_arm_base, world_to_arm_base_along
from amc.control.mpc.controller import MPCConfig, MPCController
from amc.control.mpc.qp import QPProblem, QPResult, make_backend
from amc.control.mpc.terms import MPCState
from amc.control.types import Forecast, Measurement, ReferenceWindow, SafeRegion
from amc.control.validate import ControlConfigError

DT = 0.002
HOVER = np.array([0.0, 0.0, 1.0])
Q0 = np.array([0.0, 0.3, 0.3, -0.6])
REGION = SafeRegion(np.vstack([np.eye(3), -np.eye(3)]), np.array([0.35, 0.15, 0.35, -0.05, 0.15, -0.05]))


def ctx(region: SafeRegion | None = REGION) -> ControlContext:
    return ControlContext(dt=DT, hover_pos=HOVER, hover_yaw=0.0, safe_region=region)


def meas(q: np.ndarray, t: float = 0.0, uav_pos=HOVER, uav_rot=np.eye(3)) -> Measurement:
    return Measurement(t, np.asarray(uav_pos, float), np.zeros(3), np.asarray(uav_rot, float), np.zeros(3),
                       np.zeros(3), np.array(q, float), np.zeros(4), 0.02)


def window(p_world: np.ndarray, N: int = 15) -> ReferenceWindow:
    return ReferenceWindow(0.0, DT, np.tile(p_world, (N + 1, 1)), np.zeros((N + 1, 3)))


def target_world(offset_delta) -> np.ndarray:
    return arm_base_to_world(ARM.position(Q0) + np.asarray(offset_delta), HOVER, np.eye(3))


def run_open_loop(c: MPCController, ref: ReferenceWindow, ticks: int) -> np.ndarray:
    """Fixed base, perfect servos: the measured joints are the last command. Returns q (4,)."""
    q = Q0.copy()
    c.reset(meas(q), ref)
    for k in range(ticks):
        q = c.step(meas(q, k * DT), ref, None).q
    return q


class FailingBackend:
    name = "failing"

    def __init__(self) -> None:
        self.calls = 0

    def solve(self, problem: QPProblem) -> QPResult:
        self.calls += 1
        return QPResult("max_iter", np.full(problem.n, np.nan), 60, 1.0)


def test_registry_builds_the_mpc_by_name():
    c = make_controller("mpc", {"horizon": 10}, ctx())
    assert isinstance(c, MPCController) and c.cfg.horizon == 10
    assert CONTROLLERS["mpc"].config_type is MPCConfig


def test_step_in_arm_frame_converges_with_fixed_base():
    c = MPCController(MPCConfig(), ctx())
    step = np.array([0.01, 0.005, 0.01])
    q = run_open_loop(c, window(target_world(step)), 300)
    err = np.linalg.norm(ARM.position(q) - (ARM.position(Q0) + step))
    assert err < 1e-5                      # 0.6 s after a 15 mm step
    assert c.stats()["qp"]["failures"] == 0


def test_solutions_respect_bounds_and_joint_rows():
    """Near the joint-2 upper limit and pulled beyond it: every solved plan is feasible."""
    cfg = MPCConfig(joint_margin=0.0)
    c = MPCController(cfg, ctx(None))
    c.recorder = []
    q_start = np.array([0.0, ARM.q_max[1] - 0.02, 0.3, -0.6])
    p_far = ARM.position(np.array([0.0, ARM.q_max[1] + 0.3, 0.3, -0.6]))
    ref = window(arm_base_to_world(p_far, HOVER, np.eye(3)))
    q = q_start.copy()
    c.reset(meas(q), ref)
    for k in range(60):
        q = c.step(meas(q, k * DT), ref, None).q
        x = c.last_plan.ravel()
        assert np.all(np.abs(x) <= cfg.u_max + 1e-6)
    assert any(p.m > 0 for p in c.recorder)           # joint rows were active
    assert q[1] <= ARM.q_max[1] + 1e-3
    assert c.stats()["qp"]["failures"] == 0


def test_reference_outside_safe_region_triggers_refinement():
    cfg = MPCConfig(margin_weight=1e4, refine_factor=10.0, max_refinements=3)
    c = MPCController(cfg, ctx())
    p0 = ARM.position(Q0)
    outside = p0.copy()
    outside[0] = 0.35 + 0.05                             # 5 cm beyond the x = 0.35 face
    start = p0.copy()
    start[0] = 0.345                                     # start 5 mm inside it
    q_start = ARM.ik(start, q_init=Q0)
    ref = window(arm_base_to_world(outside, HOVER, np.eye(3)))
    q = q_start.copy()
    c.reset(meas(q), ref)
    before = c.refinements
    for k in range(100):
        q = c.step(meas(q, k * DT), ref, None).q
    assert c.refinements > before
    assert c.stats()["qp"]["refinements"] == c.refinements
    assert REGION.distances(ARM.position(q)).min() > -1e-3   # held at the border, not 5 cm out


class FailAfterFirst:
    """Solves the first problem of every tick with PIQP and fails every later one."""

    name = "fail-after-first"

    def __init__(self) -> None:
        self.piqp = make_backend("piqp")
        self.first = True

    def solve(self, problem: QPProblem) -> QPResult:
        if self.first:
            self.first = False
            return self.piqp.solve(problem)
        return FailingBackend().solve(problem)


def test_failed_refinement_keeps_the_ticks_first_solution():
    c = MPCController(MPCConfig(margin_weight=1e4, shortcut=False), ctx())
    outside = ARM.position(Q0)
    outside[0] = 0.40
    start = outside.copy()
    start[0] = 0.349
    q = ARM.ik(start, q_init=Q0)
    ref = window(arm_base_to_world(outside, HOVER, np.eye(3)))
    c.reset(meas(q), ref)
    c.set_backend(FailAfterFirst())
    c.step(meas(q), ref, None)
    assert c.last_refinements == 1 and c.failures == 1
    assert c.last_status == "refined"
    assert np.any(c.last_plan != 0.0)


def test_no_refinement_when_reference_is_inside():
    c = MPCController(MPCConfig(margin_weight=1e4), ctx())
    run_open_loop(c, window(target_world([0.005, 0.0, 0.0])), 50)
    assert c.refinements == 0


def test_failed_solve_holds_the_shifted_plan_and_counts():
    c = MPCController(MPCConfig(shortcut=False), ctx())
    ref = window(target_world([0.01, 0.0, 0.0]))
    q = Q0.copy()
    c.reset(meas(q), ref)
    for k in range(5):
        q = c.step(meas(q, k * DT), ref, None).q
    plan = c.last_plan.copy()
    failing = FailingBackend()
    c.set_backend(failing)
    cmd = c.step(meas(q, 5 * DT), ref, None)
    assert failing.calls == 1
    assert c.failures == 1 and c.stats()["qp"]["failures"] == 1
    assert c.last_status == "fallback"
    assert np.array_equal(c.last_plan[:-1], plan[1:]) and np.all(c.last_plan[-1] == 0.0)
    assert np.all(np.isfinite(cmd.q))


def test_shortcut_is_the_solver_optimum_when_nothing_is_active():
    """Small errors far from every face: the unconstrained optimum is used, and PIQP agrees."""
    c = MPCController(MPCConfig(), ctx())
    c.recorder = []
    run_open_loop(c, window(target_world([0.001, 0.0, -0.001])), 20)
    assert c.shortcuts > 0
    piqp = make_backend("piqp")
    checked = 0
    for prob in c.recorder:
        x = c.qp.unconstrained_optimum(prob)
        if x is not None:
            res = piqp.solve(prob)
            assert res.ok and np.max(np.abs(res.x - x)) < 1e-4      # [m/s^2], PIQP eps_abs 1e-7
            checked += 1
    assert checked == c.shortcuts


def test_shortcut_rejects_a_point_that_violates_a_bound():
    c = MPCController(MPCConfig(), ctx())
    c.recorder = []
    run_open_loop(c, window(target_world([0.02, 0.0, 0.0])), 1)     # 2 cm step: u saturates
    assert c.qp.unconstrained_optimum(c.recorder[0]) is None and c.shortcuts == 0


def test_config_validation_names_field_and_range():
    with pytest.raises(ControlConfigError, match=r"mpc\.horizon = 31: must be an integer in \[1, 30\]"):
        MPCConfig(horizon=31)
    with pytest.raises(ControlConfigError, match=r"mpc\.d0 = -0\.1: must be a finite number in \[0, 0\.1\]"):
        MPCConfig(d0=-0.1)
    with pytest.raises(ControlConfigError, match=r"mpc\.u_max = nan"):
        MPCConfig(u_max=float("nan"))
    with pytest.raises(ControlConfigError, match=r"mpc\.backend = 'cvxopt': must be one of piqp"):
        MPCConfig(backend="cvxopt")


def test_update_config_applies_at_next_tick_and_rebuilds_horizon():
    c = MPCController(MPCConfig(), ctx())
    ref = window(target_world([0.01, 0.0, 0.0]), N=20)
    q = Q0.copy()
    c.reset(meas(q), ref)
    q = c.step(meas(q), ref, None).q
    c.update_config(MPCConfig(horizon=20, track_weight=2e6))
    assert c.cfg.horizon == 15                      # not before the next tick
    c.step(meas(q, DT), ref, None)
    assert c.cfg.horizon == 20 and c.last_plan.shape == (20, 3)


def test_reference_uses_forecast_poses_per_step():
    c = MPCController(MPCConfig(horizon=4), ctx())
    p_ref = np.array([[0.3, 0.0, 0.8]] * 5) + np.arange(5)[:, None] * 0.001
    ref = ReferenceWindow(0.0, DT, p_ref, np.zeros((5, 3)))
    pos = HOVER + np.arange(1, 5)[:, None] * np.array([0.0, 0.002, -0.001])
    rot = np.array([euler_to_mat(0.01 * i, -0.02 * i, 0.03 * i) for i in range(1, 5)])
    y = c.reference(meas(Q0), ref, Forecast(0.0, DT, pos, rot))
    for i in range(4):
        assert np.allclose(y[i], world_to_arm_base(p_ref[i + 1], pos[i], rot[i]), atol=1e-14)
    held = c.reference(meas(Q0, uav_pos=pos[0], uav_rot=rot[0]), ref, None)
    assert np.allclose(held, world_to_arm_base(p_ref[1:], pos[0], rot[0]), atol=1e-14)


def test_lead_steps_transform_step_i_with_the_forecast_pose_i_plus_lead():
    c = MPCController(MPCConfig(horizon=4, lead_steps=2), ctx())
    p_ref = np.array([[0.3, 0.0, 0.8]] * 5) + np.arange(5)[:, None] * 0.001
    ref = ReferenceWindow(0.0, DT, p_ref, np.zeros((5, 3)))
    pos = HOVER + np.arange(1, 6)[:, None] * np.array([0.0, 0.002, -0.001])      # 5 forecast rows
    rot = np.array([euler_to_mat(0.01 * i, -0.02 * i, 0.03 * i) for i in range(1, 6)])
    y = c.reference(meas(Q0), ref, Forecast(0.0, DT, pos, rot))
    for i in range(4):
        k = min(i + 2, 4)                                   # beyond the forecast: its last row
        assert np.allclose(y[i], world_to_arm_base(p_ref[i + 1], pos[k], rot[k]), atol=1e-14)
    with pytest.raises(ControlConfigError, match="lead_steps"):
        MPCConfig(lead_steps=21)


def test_stats_report_solves_and_solve_times():
    c = MPCController(MPCConfig(shortcut=False), ctx())
    run_open_loop(c, window(target_world([0.002, 0.0, 0.0])), 10)
    qp = c.stats()["qp"]
    assert qp["solves"] == 10 and qp["failures"] == 0 and qp["iterations_median"] > 0
    assert c.last_solve_us > 0 and len(c.solve_times_us) == 10


# -- the fast tick against a straightforward implementation -----------------------------------------

class ReferenceMPC:
    """The MPC tick written plainly (the pre-optimisation algorithm): every tick builds the full QP
    from the terms (np.block, no caches), takes -H_u^-1 g_u by a linear solve when `shortcut` and it
    is feasible, else asks `backend`; refines lambda3 per Remark 4; applies u_0 by eq. 28."""

    def __init__(self, cfg: MPCConfig, region: SafeRegion | None, backend: str, shortcut: bool) -> None:
        c = MPCController(cfg, ctx(region))          # only for its terms (constant parts)
        self.cfg, self.qp = cfg, c.qp
        self.backend = make_backend(backend)
        self.shortcut = shortcut
        self.statuses: list[str] = []

    def reset(self, q: np.ndarray) -> None:
        self.q_cmd, self.q_nom = q.copy(), q.copy()
        self.v, self.u_prev, self.plan = np.zeros(3), np.zeros(3), None

    def sync(self, state: tuple) -> None:
        """Continue from another controller's state (q_cmd, q_nom, v, u_prev, plan)."""
        self.q_cmd, self.q_nom, self.v, self.u_prev, self.plan = (None if a is None else a.copy() for a in state)

    def problem(self, st: MPCState, lam3: float) -> QPProblem:
        qp = self.qp
        g_u = qp.tracking.gradient(st) + qp.smoothness.gradient(st)
        g_j, h_j = qp.joints.rows(st)
        steps, faces = qp.margin.select(st) if qp.margin is not None else (np.zeros(0, int), np.zeros(0, int))
        n_s, n_u = len(steps), qp.n_u
        g_w, h_w = qp.margin.rows(st, steps, faces) if n_s else (np.zeros((0, n_u)), np.zeros(0))
        H = np.block([[qp.H_u, np.zeros((n_u, n_s))], [np.zeros((n_s, n_u)), 2.0 * lam3 * np.eye(n_s)]])
        G = np.block([[g_w, -np.eye(n_s)], [g_j, np.zeros((len(h_j), n_s))]])
        lb_u, ub_u = qp.accel.bounds()
        return QPProblem(H, np.concatenate([g_u, np.zeros(n_s)]), G, np.concatenate([h_w, h_j]),
                         np.concatenate([lb_u, np.zeros(n_s)]), np.concatenate([ub_u, np.full(n_s, np.inf)]))

    def step(self, m: Measurement, ref: ReferenceWindow, fc: Forecast | None) -> tuple[np.ndarray, np.ndarray]:
        cfg, qp, N = self.cfg, self.qp, self.cfg.horizon
        p0, jv = ARM.position_and_jacobian(self.q_nom)
        jp = jv.T @ np.linalg.inv(jv @ jv.T + 1e-8 * np.eye(3))
        rows = np.minimum(np.arange(1, N + 1), len(ref.pos) - 1)
        if fc is None:
            y_ref = world_to_arm_base(ref.pos[rows], m.uav_pos, m.uav_rot)
        else:
            idx = np.minimum(np.arange(N), len(fc.pos) - 1)
            y_ref = np.array([world_to_arm_base(ref.pos[r], fc.pos[i], fc.rot[i]) for r, i in zip(rows, idx)])
        st = MPCState(p0=p0, v0=self.v, u_prev=self.u_prev, y_ref=y_ref, q0=self.q_cmd, jv_pinv=jp,
                      dq_corr=cfg.varsigma * (m.q - self.q_nom))
        lam3, refined, solved = cfg.margin_weight, 0, None
        while True:
            prob = self.problem(st, lam3)
            x = np.concatenate([-np.linalg.solve(qp.H_u, prob.g[:qp.n_u]), np.zeros(prob.n - qp.n_u)])
            if not (self.shortcut and prob.violation(x) <= 0.0):
                res = self.backend.solve(prob)
                if not res.ok:
                    break
                x = res.x
            solved = x[:qp.n_u]
            y = qp.pred.positions(p0, self.v, solved)
            if qp.margin is None or np.min(qp.margin.distances(y)) >= 0.0 or refined >= cfg.max_refinements:
                break
            lam3 *= cfg.refine_factor
            refined += 1
        if solved is None:
            plan = np.zeros((N, 3))
            if self.plan is not None:
                plan[:-1] = self.plan[1:]
            self.statuses.append("fallback")
        else:
            plan = solved.reshape(N, 3)
            self.statuses.append("ok" if refined == 0 else "refined")
        self.plan = plan
        self.v = self.v + DT * plan[0]
        qdot = jp @ self.v
        # the servos' bounds: rates scaled together to QDOT_MAX, joints stopped at their limits,
        # and then the velocity the joints really take
        from amc.control.arm.kinematics import QDOT_MAX
        scale = min(1.0, QDOT_MAX / np.max(np.abs(qdot)))
        q_next = np.clip(self.q_nom + DT * scale * qdot, ARM.q_min, ARM.q_max)
        if scale < 1.0 or np.any(q_next != self.q_nom + DT * qdot):
            qdot = (q_next - self.q_nom) / DT
            self.v = jv @ qdot
        self.q_nom = q_next
        self.q_cmd = np.clip(self.q_cmd + DT * (qdot - st.dq_corr), ARM.q_min, ARM.q_max)
        self.u_prev = plan[0].copy()
        return self.q_cmd.copy(), plan


def closed_loop(c: MPCController, q_start: np.ndarray, ref: ReferenceWindow, ticks: int, moving: bool):
    """Fly the controller with perfect servos, the base swaying when `moving` (a forecast of poses
    that differ per step), recording every input and output: [(meas, ref, forecast, q_cmd, plan, status)]."""
    q = q_start.copy()
    c.reset(meas(q), ref)
    log = []
    c.states = []            # the controller's state before each tick, for a reference to start from
    for k in range(ticks):
        c.states.append((c._q_cmd.copy(), c._q_nom.copy(), c._v.copy(), c._u_prev.copy(),
                         None if c._plan is None else c._plan.copy()))
        t = k * DT
        if moving:
            s = np.arange(1, c.cfg.horizon + 1) * DT + t
            pos = HOVER + 0.01 * np.stack([np.sin(3 * s), np.cos(2 * s) - 1.0, 0.5 * np.sin(s)], axis=1)
            rot = np.array([euler_to_mat(0.05 * np.sin(2 * si), 0.04 * np.sin(3 * si), 0.02 * si) for si in s])
            fc, m = Forecast(t, DT, pos, rot), meas(q, t, pos[0], rot[0])
        else:
            fc, m = Forecast(t, DT, np.tile(HOVER, (20, 1)), np.tile(np.eye(3), (20, 1, 1))), meas(q, t)
        cmd = c.step(m, ref, fc)
        log.append((m, ref, fc, cmd.q.copy(), c.last_plan.copy(), c.last_status))
        q = cmd.q
    return log


def _scenarios():
    p0 = ARM.position(Q0)
    outside = p0.copy()
    outside[0] = 0.40
    start = p0.copy()
    start[0] = 0.345
    q_face = ARM.ik(start, q_init=Q0)
    q_joint = np.array([0.0, ARM.q_max[1] - 0.02, 0.3, -0.6])
    p_far = ARM.position(np.array([0.0, ARM.q_max[1] + 0.3, 0.3, -0.6]))
    p_near = ARM.position(np.array([0.0, ARM.q_max[1] + 0.01, 0.3, -0.6]))
    return {
        "small-step, swaying base": (MPCConfig(), REGION, Q0, window(target_world([0.004, 0.002, -0.003])), True),
        "2 cm step, bounds saturate": (MPCConfig(), REGION, Q0, window(target_world([0.02, 0.0, 0.01])), False),
        "joint rows": (MPCConfig(joint_margin=0.0), None, q_joint,
                       window(arm_base_to_world(p_far, HOVER, np.eye(3))), False),
        "joint rows, gentle pull": (MPCConfig(joint_margin=0.0), None, q_joint,
                                    window(arm_base_to_world(p_near, HOVER, np.eye(3))), False),
        "beyond a face, refinement": (MPCConfig(margin_weight=1e4), REGION, q_face,
                                      window(arm_base_to_world(outside, HOVER, np.eye(3))), True),
    }


class RecordingBackend:
    """A named backend that keeps a copy of every problem it is asked."""

    def __init__(self, name: str) -> None:
        self.inner = make_backend(name)
        self.name = name
        self.problems: list[QPProblem] = []
        self.results: list[QPResult] = []

    def solve(self, problem: QPProblem) -> QPResult:
        self.problems.append(problem.copy())
        self.results.append(self.inner.solve(problem))
        return self.results[-1]


def _same_problem(a: QPProblem, b: QPProblem, tol: float) -> bool:
    if (a.n, a.m) != (b.n, b.m):
        return False
    return all(np.allclose(x, y, rtol=tol, atol=tol) for x, y in
               ((a.H, b.H), (a.g, b.g), (a.G, b.G), (a.h, b.h), (a.lb, b.lb), (a.ub, b.ub)))


@pytest.mark.parametrize("name", list(_scenarios()))
@pytest.mark.parametrize("backend", ["daqp", "piqp"])
def test_fast_tick_matches_a_straightforward_implementation(name, backend):
    """Closed-loop runs through each path (shortcut, bounds, joint rows, slacks and refinement),
    replayed through the plain implementation with the same recorded inputs.

    DAQP (active set: exact up to round-off), the reference never taking the shortcut and running
    on its own state: commands and plans agree to 1e-9 [rad, m/s^2] over the whole run, so the
    shortcut is checked against a solver.
    PIQP (interior point, eps_abs 1e-7), the reference taking the shortcut as the controller does
    and restarted from the controller's state every tick: the same problems reach the solver (to
    1e-9, relative), the commands agree to 1e-9 and the plans to SOLUTION_TOL = 1e-4. (On the
    joint-row problems PIQP's answer moves by ~1e-6 under round-off-sized changes of its data: the
    solver's accuracy, not the builder's; closed loop, that reaches the next problem via u_prev.)"""
    cfg, region, q_start, ref, moving = _scenarios()[name]
    cfg = MPCConfig(**{**cfg.__dict__, "backend": backend})
    c = MPCController(cfg, ctx(region))
    c.set_backend(RecordingBackend(backend))
    log = closed_loop(c, q_start, ref, 150, moving)
    plain = ReferenceMPC(cfg, region, backend, shortcut=backend == "piqp")
    plain.backend = RecordingBackend(backend)
    plain.reset(q_start)
    worst_q = worst_u = 0.0
    for (m, r, fc, q_cmd, plan, status), state in zip(log, c.states):
        if backend == "piqp":
            plain.sync(state)
        q_ref, plan_ref = plain.step(m, r, fc)
        worst_q = max(worst_q, float(np.max(np.abs(q_cmd - q_ref))))
        worst_u = max(worst_u, float(np.max(np.abs(plan - plan_ref))))
    assert [s for *_, s in log] == plain.statuses
    assert worst_q < 1e-9, worst_q
    ours, theirs = c.backend.problems, plain.backend.problems
    if backend == "daqp":
        assert worst_u < 1e-9, worst_u
    else:
        assert worst_u < 1e-4, worst_u
        assert len(ours) == len(theirs) and all(_same_problem(a, b, 1e-9) for a, b in zip(ours, theirs))
    paths = {"small-step, swaying base": c.shortcuts == c.solves,
             "2 cm step, bounds saturate": 0 < c.shortcuts < c.solves,
             "joint rows": any(p.m > 0 for p in ours),
             "joint rows, gentle pull": any(p.m > 0 and np.all(np.abs(r.x) < cfg.u_max - 1e-3)
                                            for p, r in zip(ours, c.backend.results)),
             "beyond a face, refinement": c.refinements > 0 and any(p.n > 45 for p in ours)}
    assert paths[name]           # the scenario exercised the path it is named after


def test_last_prediction_follows_the_last_plan():
    c = MPCController(MPCConfig(), ctx())
    assert np.array_equal(c.last_prediction, np.zeros((15, 3)))
    q = run_open_loop(c, window(target_world([0.003, 0.0, 0.0])), 5)
    p0, _ = ARM.position_and_jacobian(c._q_nom - DT * damped_pinv(ARM.jacobian_v(Q0)) @ c._v)
    y = c.last_prediction
    assert y.shape == (15, 3) and np.all(np.isfinite(y)) and np.all(np.isfinite(q))
    pred, p0, v0 = c._last_from
    assert np.array_equal(y, pred.positions(p0, v0, c.last_plan))


def test_reference_of_a_held_pose_forecast_is_the_measured_transform():
    c = MPCController(MPCConfig(), ctx())
    p_ref = np.array([[0.3, 0.01, 0.8]] * 16) + np.arange(16)[:, None] * 0.001
    ref = ReferenceWindow(0.0, DT, p_ref, np.zeros((16, 3)))
    rot = euler_to_mat(0.02, -0.03, 0.4)
    pos = HOVER + np.array([0.01, -0.02, 0.03])
    held = c.reference(None, ref, Forecast(0.0, DT, np.tile(pos, (20, 1)), np.tile(rot, (20, 1, 1))))
    assert np.allclose(held, world_to_arm_base(p_ref[1:], pos, rot), atol=1e-15)
    short = c.reference(None, ref, Forecast(0.0, DT, np.tile(pos, (3, 1)), np.tile(rot, (3, 1, 1))))
    assert np.allclose(short, held, atol=1e-15)


def test_damped_pinv_matches_the_svd_formula():
    """Against V diag(s / (s^2 + d^2)) U^T (accurate even near singular configurations). Going
    through J J^T + d^2 I costs cond(J J^T + d^2 I) digits, with LAPACK's inverse as with ours, so
    the tolerance is 1e-14 cond max(1, |J^+|) (both stay within ~13 eps cond on 2000 draws)."""
    rng = np.random.default_rng(3)
    for _ in range(500):
        q = rng.uniform(ARM.q_min, ARM.q_max)
        _, jv = ARM.position_and_jacobian(q)
        u, s, vt = np.linalg.svd(jv, full_matrices=False)
        ref = vt.T @ np.diag(s / (s * s + 1e-8)) @ u.T
        normal = jv @ jv.T + 1e-8 * np.eye(3)
        tol = 1e-14 * np.linalg.cond(normal) * max(1.0, np.max(np.abs(ref)))
        assert np.max(np.abs(damped_pinv(jv) - ref)) < tol
        assert np.max(np.abs(jv.T @ np.linalg.inv(normal) - ref)) < tol      # the tolerance is LAPACK's too
    j2 = rng.normal(size=(2, 4))
    assert np.allclose(damped_pinv(j2), j2.T @ np.linalg.inv(j2 @ j2.T + 1e-8 * np.eye(2)), atol=1e-14)


TOOL = (-0.018, 0.0, 0.122)     # a pen's tip held in the gripper (control/reference/sequencer.py)


def test_the_mpc_tracks_the_tool_point_the_reference_names():
    """ReferenceWindow.tool: the reference is for a tool centre point; fixed base, perfect servos,
    the point converges onto it, and switching the point mid-flight does not jump the command."""
    arm = ARM.with_tool(TOOL)
    c = MPCController(MPCConfig(), ctx(None))
    ref_ee = window(target_world([0.0, 0.0, 0.0]))
    q = Q0.copy()
    c.reset(meas(q), ref_ee)
    for k in range(50):
        q = c.step(meas(q, k * DT), ref_ee, None).q
    goal = arm_base_to_world(arm.position(Q0) + np.array([0.01, -0.008, 0.006]), HOVER, np.eye(3))
    ref_tip = ReferenceWindow(0.0, DT, np.tile(goal, (16, 1)), np.zeros((16, 3)), tool=TOOL)
    q_next = c.step(meas(q, 50 * DT), ref_tip, None).q
    assert np.max(np.abs(q_next - q)) < 1e-3              # no jump at the switch
    q = q_next
    for k in range(51, 400):
        q = c.step(meas(q, k * DT), ref_tip, None).q
    assert np.linalg.norm(arm_base_to_world(arm.position(q), HOVER, np.eye(3)) - goal) < 1e-4
    assert c.arm.tool == TOOL
    c.step(meas(q, 0.8), ref_ee, None)                     # back to the end-effector point
    assert c.arm is c.ctx.arm


def test_with_a_tool_point_the_safe_region_still_bounds_the_end_effector():
    """The region holds the end-effector point, not the tool point 0.12 m below it: a tool target
    whose end-effector lies inside needs no slack and no refinement, and one whose end-effector
    would leave it is pulled back (MPCState.shift)."""
    arm = ARM.with_tool(TOOL)
    ee0 = ARM.position(Q0)
    region = SafeRegion(np.vstack([np.eye(3), -np.eye(3)]),
                        np.array([ee0[0] + 0.02, 0.15, ee0[2] + 0.02, -0.05, 0.15, -0.05]))
    assert not region.contains(arm.position(Q0))            # the tip itself is outside the region
    c = MPCController(MPCConfig(), ctx(region))
    inside = arm_base_to_world(arm.position(Q0) + np.array([0.0, 0.005, 0.0]), HOVER, np.eye(3))
    ref = ReferenceWindow(0.0, DT, np.tile(inside, (16, 1)), np.zeros((16, 3)), tool=TOOL)
    q = run_open_loop(c, ref, 300)
    assert c.refinements == 0 and c.unsafe == 0
    assert np.linalg.norm(arm_base_to_world(arm.position(q), HOVER, np.eye(3)) - inside) < 1e-4
    # a tip target that would put the end-effector 30 mm beyond the x face: held near the face
    beyond = arm_base_to_world(arm.position(Q0) + np.array([0.05, 0.0, 0.0]), HOVER, np.eye(3))
    ref = ReferenceWindow(0.0, DT, np.tile(beyond, (16, 1)), np.zeros((16, 3)), tool=TOOL)
    c = MPCController(MPCConfig(), ctx(region))
    q = run_open_loop(c, ref, 600)
    assert ARM.position(q)[0] < region.b[0] + 0.002


def test_weighted_pinv_gives_the_velocity_with_less_pitch_rate():
    from amc.control.mpc.controller import weighted_pinv

    q = np.array([0.2, 0.3, 0.4, -0.5])
    _, jv = ARM.position_and_jacobian(q)
    g = np.array([0.0, 1.0, 1.0, 1.0])
    v = np.array([0.03, -0.02, 0.01])
    assert np.allclose(weighted_pinv(jv, 0.0), damped_pinv(jv))
    rates = []
    for w in (0.0, 10.0, 1e4):
        jp = weighted_pinv(jv, w)
        assert np.allclose(jv @ jp, np.eye(3), atol=1e-6)
        rates.append(abs(float(g @ (jp @ v))))
    assert rates[0] > rates[1] > rates[2] and rates[2] < 1e-3 * rates[0]


def test_a_blocked_arm_chasing_an_unreachable_tool_point_never_commands_past_the_servos():
    """The crash this guards against (peg-in-hole-wind seed 39 before the bound): a pen held 12 cm
    below the fingers, the arm blocked while the reference stays out of reach; the nominal joints
    walked into a singular fold and the commands grew to -60 rad. Now the nominal joint rates stay
    within QDOT_MAX, the nominal joints and the commands within the joint limits, and the counter
    says the bound acted."""
    from amc.control.arm.kinematics import QDOT_MAX

    tool = (-0.018, 0.0, -0.122)
    c = MPCController(MPCConfig(), ctx(None))
    q_blocked = Q0.copy()
    far = arm_base_to_world(ARM.position(Q0) + np.array([0.25, 0.0, -0.25]), HOVER, np.eye(3))
    ref = ReferenceWindow(0.0, DT, np.tile(far, (16, 1)), np.zeros((16, 3)), tool=tool)
    c.reset(meas(q_blocked), ref)
    q_nom_prev = c._q_nom.copy()
    for k in range(1500):                                  # 3 s, the arm never moves
        cmd = c.step(meas(q_blocked, k * DT), ref, None).q
        assert np.all(np.isfinite(cmd))
        assert np.all(cmd >= ARM.q_min - 1e-12) and np.all(cmd <= ARM.q_max + 1e-12)
        assert np.all(np.abs(c._q_nom - q_nom_prev) <= QDOT_MAX * DT + 1e-12)
        q_nom_prev = c._q_nom.copy()
    assert c.stats()["qp"]["rate_limited"] > 0


@settings(max_examples=80, deadline=None)
@given(n=st.integers(1, 25), seed=st.integers(0, 2**32 - 1), scale=st.sampled_from([1e-3, 1.0, 30.0]))
def test_reference_kernel_has_the_bits_of_the_numpy_transform(n: int, seed: int, scale: float) -> None:
    """control/mpc/reference_kernel.py's loop (the MPC's reference along the forecast) against
    world_to_arm_base_along: every entry the same bits through OpenBLAS here (its matrix-vector
    products fused, its vector-matrix ones not), for any tilt, yaw and distance."""
    from amc.control.mpc.controller import _SIGNS
    from amc.control.mpc.reference_kernel import reference_along

    rng = np.random.default_rng(seed)
    rot = np.array([euler_to_mat(*r) for r in rng.uniform([-0.6, -0.6, -np.pi], [0.6, 0.6, np.pi], (n, 3))])
    pos = scale * rng.standard_normal((n, 3))
    p = pos + rng.standard_normal((n, 3))
    out = np.empty((n, 3))
    reference_along(p, pos, rot, P_DELTA_FLU, _SIGNS, out)
    assert np.array_equal(out.view(np.int64), world_to_arm_base_along(p, pos, rot).view(np.int64))
