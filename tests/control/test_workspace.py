"""Workspace model: KDE, safe-region fit (checked against MuJoCo collisions via IK), cache."""

from __future__ import annotations

import math

import numpy as np
import pytest

from amc.control.arm.kinematics import ARM, IKError
from amc.control.arm.workspace import (
    D0,
    FACE_NORMALS,
    SETPOINT,
    Workspace,
    WorkspaceError,
    build_workspace,
    distance_to_border,
    fit_safe_region,
    kde_density,
    load_cached,
    operating_points,
    polytope_vertices,
    scott_bandwidth,
    workspace_key,
)
from amc.control.types import SafeRegion
from amc.sim.reach import ReachSampler

CUBE = SafeRegion(A=np.vstack([np.eye(3), -np.eye(3)]), b=np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0]))
"""The unit cube [0, 1]^3."""


def exact_kde(points: np.ndarray, query: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Reference: the direct Gaussian sum (unnormalised)."""
    return np.array([np.exp(-0.5 * (((points - x) / h) ** 2).sum(axis=1)).sum() for x in query])


@pytest.fixture(scope="module")
def sampler() -> ReachSampler:
    return ReachSampler()


@pytest.fixture(scope="module")
def workspace(sampler: ReachSampler) -> Workspace:
    r = sampler.sample(20000, seed=0)
    return build_workspace(r.ee[r.feasible], r.ee[~r.feasible], key="test")


def random_inside(region: SafeRegion, n: int, rng: np.random.Generator) -> np.ndarray:
    v = polytope_vertices(region)
    p = rng.uniform(v.min(axis=0), v.max(axis=0), size=(20 * n, 3))
    p = p[np.all(region.distances(p) >= 0.0, axis=1)]
    assert p.shape[0] >= n
    return p[:n]


# ----------------------------------------------------------------------------- density


def test_scott_bandwidth() -> None:
    rng = np.random.default_rng(0)
    p = rng.normal(size=(4000, 3)) * np.array([0.1, 0.2, 0.05])
    np.testing.assert_allclose(scott_bandwidth(p), p.std(axis=0, ddof=1) * 4000 ** (-1 / 7))
    np.testing.assert_allclose(scott_bandwidth(p) / 4000 ** (-1 / 7), [0.1, 0.2, 0.05], rtol=0.05)


def test_kde_is_normalised_and_denser_regions_score_higher() -> None:
    rng = np.random.default_rng(1)
    broad = rng.uniform(-0.3, 0.3, size=(3000, 3))
    cluster = rng.normal(0.1, 0.02, size=(1000, 3))
    d = kde_density(np.vstack([broad, cluster]))
    assert d.max() == pytest.approx(1.0)
    assert d.min() > 0.0
    assert np.median(d[3000:]) > 3.0 * np.median(d[:3000])


def test_kde_matches_the_exact_sum() -> None:
    rng = np.random.default_rng(2)
    p = np.vstack([rng.normal(0.0, 0.1, size=(3000, 3)), rng.uniform(0.1, 0.4, size=(2000, 3))])
    h = scott_bandwidth(p)
    d = kde_density(p)
    idx = np.arange(0, p.shape[0], 25)
    ref = exact_kde(p, p[idx], h)
    scale = (d[idx] @ ref) / (d[idx] @ d[idx])
    # binning error at 4 grid cells per bandwidth: about 2 % at most (documented)
    np.testing.assert_allclose(d[idx] * scale, ref, rtol=0.025)
    # finer grids converge to it
    fine = kde_density(p, cells_per_bandwidth=8)[idx]
    np.testing.assert_allclose(fine * (fine @ ref) / (fine @ fine), ref, rtol=0.01)


def test_kde_validation() -> None:
    with pytest.raises(WorkspaceError, match=r"points = 'array of shape \(5, 2\)': must have shape \(M, 3\)"):
        kde_density(np.zeros((5, 2)))
    with pytest.raises(WorkspaceError, match="bandwidth = .*must be three positive lengths"):
        kde_density(np.ones((5, 3)) * np.arange(5)[:, None], bandwidth=np.array([0.1, 0.0, 0.1]))
    with pytest.raises(WorkspaceError, match="cells_per_bandwidth = 0: must be an integer in"):
        kde_density(np.random.default_rng(0).normal(size=(10, 3)), cells_per_bandwidth=0)


# ----------------------------------------------------------------------------- polytopes


def test_distance_to_border_of_a_cube() -> None:
    assert distance_to_border(CUBE, np.array([0.5, 0.5, 0.5])) == pytest.approx(0.5)
    assert distance_to_border(CUBE, np.array([0.1, 0.5, 0.9])) == pytest.approx(0.1)
    assert distance_to_border(CUBE, np.array([1.3, 0.5, 0.5])) == pytest.approx(-0.3)
    d = distance_to_border(CUBE, np.zeros((4, 2, 3)))
    assert d.shape == (4, 2)


def test_vertices_of_a_cube() -> None:
    v = polytope_vertices(CUBE)
    assert v.shape == (8, 3)
    assert {tuple(x) for x in v} == {tuple(x) for x in np.array(np.meshgrid([0, 1], [0, 1], [0, 1])).T.reshape(-1, 3)}


def test_fit_keeps_away_from_rejected_samples() -> None:
    rng = np.random.default_rng(3)
    pts = rng.uniform(-0.3, 0.3, size=(30000, 3))
    blocked = pts[:, 0] > 0.1  # everything beyond x = 0.1 collides
    required = np.array([[0.0, 0.0, 0.0], [0.05, 0.05, -0.05]])
    region = fit_safe_region(pts[~blocked], pts[blocked], required, d0=0.01, clearance=0.01)
    assert np.all(distance_to_border(region, required) >= 0.01 - 1e-12)
    assert np.all(distance_to_border(region, pts[blocked]) < -0.01)
    np.testing.assert_allclose(np.linalg.norm(region.A, axis=1), 1.0)
    v = polytope_vertices(region)
    # grown up to the blocked side (within clearance + step) and out to the sampled cube elsewhere
    assert 0.08 <= v[:, 0].max() <= 0.1
    assert v[:, 1].max() > 0.25 and v[:, 2].min() < -0.25
    # every returned face touches the polytope
    assert np.all(np.any(np.abs(v @ region.A.T - region.b) < 1e-9, axis=0))


def test_fit_stays_inside_the_sampled_reach() -> None:
    # a ball of feasible samples and nothing rejected: only the outer reach bounds the region
    rng = np.random.default_rng(8)
    pts = rng.normal(size=(40000, 3))
    pts = 0.2 * pts / np.linalg.norm(pts, axis=1, keepdims=True) * rng.uniform(size=(40000, 1)) ** (1 / 3)
    region = fit_safe_region(pts, pts[:0], np.zeros((1, 3)), overshoot=0.005)
    radius = np.linalg.norm(polytope_vertices(region), axis=1)
    assert radius.max() <= 0.2 + 0.005 + 1e-3
    assert radius.min() > 0.15  # and it fills most of the ball


def test_fit_refuses_operating_points_in_a_collision() -> None:
    rng = np.random.default_rng(4)
    pts = rng.uniform(-0.3, 0.3, size=(5000, 3))
    blocked = np.linalg.norm(pts, axis=1) < 0.05
    with pytest.raises(WorkspaceError, match="no safe region holds them 0.01 m inside: a rejected sample"):
        fit_safe_region(pts[~blocked], pts[blocked], np.zeros((1, 3)))
    with pytest.raises(WorkspaceError, match=r"required = \[0.6, 0.0, 0.0\]: is outside the sampled workspace"):
        fit_safe_region(pts[~blocked], pts[:0], np.array([[0.6, 0.0, 0.0]]))
    # inside the sampled box but in an empty pocket
    pocket = np.linalg.norm(pts, axis=1) < 0.1
    with pytest.raises(WorkspaceError, match=r"required = \[0.0, 0.0, 0.0\]: is outside the sampled workspace"):
        fit_safe_region(pts[~pocket], pts[:0], np.zeros((1, 3)))
    # the operating points are fine but the tightest region around them cuts into a pocket
    with pytest.raises(WorkspaceError, match="no safe region holds them 0.01 m inside: part of it has no feasible"):
        fit_safe_region(pts[~pocket], pts[:0], np.array([[0.14, 0.0, 0.0], [-0.14, 0.0, 0.0]]))


def test_fit_validation() -> None:
    p = np.random.default_rng(5).uniform(size=(100, 3))
    with pytest.raises(WorkspaceError, match=r"d0 = 0.2: must be in \[0.0, 0.05\] m"):
        fit_safe_region(p, p[:0], p[:1], d0=0.2)
    with pytest.raises(WorkspaceError, match=r"feasible = '3 points': needs at least 10"):
        fit_safe_region(p[:3], p[:0], p[:1])
    with pytest.raises(WorkspaceError, match=r"normals = .*must have shape \(m, 3\) with m >= 4"):
        fit_safe_region(p, p[:0], p[:1], normals=np.eye(3))


def test_operating_points() -> None:
    ops = operating_points()
    np.testing.assert_allclose(ops[0], SETPOINT)
    np.testing.assert_allclose(ops[1], SETPOINT * [1, -1, 1])
    ellipse = ops[2:26] - SETPOINT
    np.testing.assert_allclose(np.ptp(ellipse, axis=0), 2 * 0.06 * np.array([1 / math.sqrt(1.25), 1 / math.sqrt(5), 1]),
                               rtol=0.02)
    np.testing.assert_allclose(np.abs(ops[26:, 1] - SETPOINT[1]), 0.08)


# ----------------------------------------------------------------------------- the real arm


def test_safe_region_holds_the_operating_points(workspace: Workspace) -> None:
    region = workspace.region
    assert 6 <= region.A.shape[0] <= FACE_NORMALS.shape[0]
    np.testing.assert_allclose(np.linalg.norm(region.A, axis=1), 1.0)
    assert np.all(distance_to_border(region, operating_points()) >= D0 - 1e-12)
    assert region.contains(SETPOINT, margin=D0)
    # the "L" pose of the arm is a feasible sample but not an operating point: nothing forces it in
    assert workspace.points.shape[0] + workspace.rejected.shape[0] == 20000


def test_safe_region_points_are_collision_free_through_ik(workspace: Workspace, sampler: ReachSampler) -> None:
    rng = np.random.default_rng(6)
    targets = random_inside(workspace.region, 120, rng)
    qs = []
    for p in targets:
        try:
            qs.append(ARM.ik(p))
        except IKError:
            continue  # outside the reach of the horizontal-tool family: nothing to check
    assert len(qs) > 90
    r = sampler.evaluate(np.array(qs))
    assert r.feasible.all(), r.summary()


def test_safe_region_is_inside_the_sampled_cloud(workspace: Workspace) -> None:
    region = workspace.region
    v = polytope_vertices(region)
    lo, hi = workspace.points.min(axis=0), workspace.points.max(axis=0)
    assert np.all(v >= lo - 1e-9) and np.all(v <= hi + 1e-9)
    # no rejected sample ends inside
    assert np.all(distance_to_border(region, workspace.rejected) < 0.0)
    # every part of it is near a feasible sample, and within the arm's outer reach (links 2-4 and
    # the tool stretched out from joint 2: 0.130 + 0.124 + 0.126 m)
    p = random_inside(region, 1500, np.random.default_rng(7))
    nearest = np.array([np.min(np.sum((workspace.points - x) ** 2, axis=1)) for x in p]) ** 0.5
    assert nearest.max() < 0.04
    reach = np.linalg.norm(ARM.points[2] - ARM.points[1]) + np.linalg.norm(ARM.points[3] - ARM.points[2]) + ARM.ee_offset
    assert np.all(np.linalg.norm(v - ARM.points[1], axis=1) <= reach + 0.01)


# ----------------------------------------------------------------------------- cache


def test_cache_round_trip(tmp_path, workspace: Workspace) -> None:
    ws = Workspace(points=workspace.points, density=workspace.density, rejected=workspace.rejected,
                   region=workspace.region, d0=workspace.d0, key="abc", params={"n": 20000, "seed": 0})
    path = tmp_path / "sub" / "ws.npz"
    ws.save(path)
    back = Workspace.load(path)
    np.testing.assert_array_equal(back.points, ws.points)
    np.testing.assert_array_equal(back.density, ws.density)
    np.testing.assert_array_equal(back.rejected, ws.rejected)
    np.testing.assert_array_equal(back.region.A, ws.region.A)
    np.testing.assert_array_equal(back.region.b, ws.region.b)
    assert (back.d0, back.key, back.params, back.n_samples) == (ws.d0, "abc", {"n": 20000, "seed": 0}, 20000)
    assert load_cached(path, "abc") is not None
    assert load_cached(path, "other") is None
    assert load_cached(tmp_path / "missing.npz", "abc") is None
    (tmp_path / "bad.npz").write_bytes(b"not an npz")
    assert load_cached(tmp_path / "bad.npz", "abc") is None
    with pytest.raises(WorkspaceError, match="is not a readable workspace cache"):
        Workspace.load(tmp_path / "bad.npz")


def test_workspace_key_depends_on_model_and_parameters() -> None:
    k = workspace_key(b"<mujoco/>", {"n": 20000, "seed": 0})
    assert k == workspace_key(b"<mujoco/>", {"seed": 0, "n": 20000})
    assert k != workspace_key(b"<mujoco />", {"n": 20000, "seed": 0})
    assert k != workspace_key(b"<mujoco/>", {"n": 20000, "seed": 1})


def test_workspace_validates_shapes() -> None:
    with pytest.raises(WorkspaceError, match=r"density = 'array of shape \(2,\)': must have shape \(3,\)"):
        Workspace(points=np.zeros((3, 3)), density=np.zeros(2), rejected=np.zeros((0, 3)), region=CUBE, d0=D0, key="k")
