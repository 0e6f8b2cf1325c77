"""The MPC controller: feasibility, refinement, fallback, config, reference transform, tracking."""

from __future__ import annotations

import numpy as np
import pytest

from control.controllers import CONTROLLERS, ControlContext, SafeRegion, make_controller
from control.frames import arm_base_to_world, euler_to_mat, world_to_arm_base
from control.kinematics import ARM
from control.mpc import MPCConfig, MPCController
from control.qp import QPProblem, QPResult, make_backend
from control.types import ControlConfigError, Forecast, Measurement, ReferenceWindow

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
    with pytest.raises(ControlConfigError, match=r"mpc\.d0 = -0\.1: must be a number in \[0, 0\.1\]"):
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


def test_stats_report_solves_and_solve_times():
    c = MPCController(MPCConfig(shortcut=False), ctx())
    run_open_loop(c, window(target_world([0.002, 0.0, 0.0])), 10)
    qp = c.stats()["qp"]
    assert qp["solves"] == 10 and qp["failures"] == 0 and qp["iterations_median"] > 0
    assert c.last_solve_us > 0 and len(c.solve_times_us) == 10
