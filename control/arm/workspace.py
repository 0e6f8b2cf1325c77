"""The arm's reachable workspace (paper Section III-B, Fig. 3) and the safe region of the MPC's
kinematic-feasibility term (Section IV-B, eqs. 25-26).

Inputs are end-effector positions in the arm-base frame F_Delta (x forward, y right, z down;
control/frames.py) of sampled joint configurations, split into feasible ones (no collision, below
the propeller guards, inside the outer frame) and rejected ones. Producing them needs the
simulator's collision model, so it is done outside control/ (sim/reach.py, driven by
console/studies/analysis.py); this module only turns points into models:

- `kde_density`: a Gaussian kernel density estimate at every feasible point, for display
  (Fig. 3 f-h), normalised to [0, 1].
- `fit_safe_region`: a conservative convex polytope `SafeRegion` (A p <= b, unit outward normals)
  grown from the operating points while it stays inside sampled, collision-free space.
- `distance_to_border`: d(y) of eq. (26), the distance to the nearest face.
- `Workspace`: points, density and safe region bundled, saved to and loaded from an npz cache
  keyed by `workspace_key` (a hash of the model file and the sampling parameters).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from amc.control.types import SafeRegion
from amc.control.validate import ControlConfigError

__all__ = [
    "D0",
    "FACE_NORMALS",
    "SETPOINT",
    "WorkspaceError",
    "Workspace",
    "build_workspace",
    "distance_to_border",
    "fit_safe_region",
    "kde_density",
    "load_cached",
    "operating_points",
    "polytope_vertices",
    "scott_bandwidth",
    "workspace_key",
]

D0 = 0.01
"""Default safe distance d0 of eq. (26) [m]."""

SETPOINT = np.array([0.24, 0.03, 0.23])
"""The paper's Experiment I setpoint in F_Delta [m]: 0.35 m ahead of, 0.03 m aside of and 0.26 m
below the UAV reference point (FLU body frame), minus the arm-base offset [0.11, 0, -0.03] FLU,
with y and z flipped into F_Delta."""

FACE_NORMALS = np.array([
    [1.0, 0.0, 0.0], [-1.0, 0.0, 0.0],
    [0.0, 1.0, 0.0], [0.0, -1.0, 0.0],
    [0.0, 0.0, 1.0], [0.0, 0.0, -1.0],
    [1.0, 0.0, 1.0], [1.0, 0.0, -1.0],
    [0.0, 1.0, 1.0], [0.0, -1.0, 1.0],
]) / np.array([1, 1, 1, 1, 1, 1, math.sqrt(2), math.sqrt(2), math.sqrt(2), math.sqrt(2)])[:, None]
"""Candidate outward normals of the safe region, F_Delta, shape (10, 3): the six faces of a box
(front, back, right, left, bottom, top) and four chamfers cutting the box's edges: front-bottom and
front-top (the arm's outer reach), right-bottom and left-bottom. Faces that end up redundant are
dropped by `fit_safe_region`."""

_FORMAT = 1
"""Version of the cache file layout and of the fitting procedure; part of every cache key."""


class WorkspaceError(ControlConfigError):
    """Workspace input out of range, or no safe region can hold the operating points."""


# ----------------------------------------------------------------------------- helpers


def _check_points(name: str, points: np.ndarray, min_rows: int = 0) -> np.ndarray:
    p = np.asarray(points, float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise WorkspaceError(name, f"array of shape {p.shape}", "must have shape (M, 3) [m]")
    if p.shape[0] < min_rows:
        raise WorkspaceError(name, f"{p.shape[0]} points", f"needs at least {min_rows}")
    if not np.all(np.isfinite(p)):
        raise WorkspaceError(name, "non-finite values", "must be finite [m]")
    return p


def operating_points(setpoint: np.ndarray = SETPOINT, radius: float = 0.06, pick_peg_offset: float = 0.08,
                     n_ellipse: int = 24) -> np.ndarray:
    """Positions the tasks visit, F_Delta [m], shape (2 + n_ellipse + 4, 3).

    - the setpoint and its mirror in y (the sign of the paper's y is ambiguous, both are kept);
    - the Experiment I ellipse of radius R = `radius` around the setpoint, the paper's shape
      [R sin(wt)/sqrt(5/4), R cos(wt)/sqrt(5), -R cos(wt)] in its z-down frame (F_Delta shares its
      axes at zero yaw);
    - pick and peg positions: the setpoint moved by +-`pick_peg_offset` along y (Experiment IV
      translates along y between them; the paper gives no numbers), at the setpoint's height and
      `radius` below it.
    """
    c = np.asarray(setpoint, float)
    if c.shape != (3,):
        raise WorkspaceError("setpoint", c.tolist(), "must be a 3-vector [m]")
    phase = np.linspace(0.0, 2.0 * math.pi, n_ellipse, endpoint=False)
    ellipse = c + radius * np.column_stack(
        [np.sin(phase) / math.sqrt(1.25), np.cos(phase) / math.sqrt(5.0), -np.cos(phase)])
    mirror = c * np.array([1.0, -1.0, 1.0])
    dy, dz = np.array([0.0, pick_peg_offset, 0.0]), np.array([0.0, 0.0, radius])
    pick_peg = np.array([c - dy, c + dy, c - dy + dz, c + dy + dz])
    return np.vstack([c, mirror, ellipse, pick_peg])


# ----------------------------------------------------------------------------- density


def scott_bandwidth(points: np.ndarray) -> np.ndarray:
    """Per-axis Gaussian kernel bandwidth [m], shape (3,), by Scott's rule with a diagonal
    covariance: h_j = std_j * M^(-1/(d+4)), d = 3."""
    p = _check_points("points", points, min_rows=2)
    return p.std(axis=0, ddof=1) * p.shape[0] ** (-1.0 / 7.0)


def kde_density(points: np.ndarray, bandwidth: np.ndarray | None = None, cells_per_bandwidth: int = 4) -> np.ndarray:
    """Gaussian kernel density estimate at each point, normalised so the largest is 1, shape (M,).

    Binned approximation: the points are spread onto a regular grid by linear (cloud-in-cell)
    binning, the grid is convolved with the separable Gaussian kernel axis by axis, and the result
    is interpolated back trilinearly. With `cells_per_bandwidth` = 4 grid cells per bandwidth the
    relative error against the exact sum is about 2 % at most (3: 3 %, 6: 1 %; checked in
    tests/control/test_workspace.py);
    cost is O(M + G^(4/3)) for G grid cells instead of O(M^2).

    Args:
        points: positions [m], shape (M, 3).
        bandwidth: per-axis bandwidth [m], shape (3,); default `scott_bandwidth(points)`.
        cells_per_bandwidth: grid resolution, 1 to 10.
    """
    p = _check_points("points", points, min_rows=2)
    h = scott_bandwidth(p) if bandwidth is None else np.asarray(bandwidth, float)
    if h.shape != (3,) or not np.all(h > 0):
        raise WorkspaceError("bandwidth", h.tolist(), "must be three positive lengths [m]")
    if not 1 <= int(cells_per_bandwidth) <= 10:
        raise WorkspaceError("cells_per_bandwidth", cells_per_bandwidth, "must be an integer in [1, 10]")
    step = h / int(cells_per_bandwidth)
    lo = p.min(axis=0) - 4.0 * h
    shape = np.ceil((p.max(axis=0) + 4.0 * h - lo) / step).astype(int) + 2
    f = (p - lo) / step
    i0 = np.floor(f).astype(int)
    w1 = f - i0
    w0 = 1.0 - w1
    grid = np.zeros(shape)
    corners = list(itertools.product((0, 1), repeat=3))
    for c in corners:
        idx = i0 + np.array(c)
        w = np.prod(np.where(np.array(c, bool), w1, w0), axis=1)
        np.add.at(grid, (idx[:, 0], idx[:, 1], idx[:, 2]), w)
    for axis in range(3):
        u = np.arange(shape[axis]) * step[axis]
        kernel = np.exp(-0.5 * ((u[:, None] - u[None, :]) / h[axis]) ** 2)
        grid = np.moveaxis(np.tensordot(kernel, grid, axes=([1], [axis])), 0, axis)
    dens = np.zeros(p.shape[0])
    for c in corners:
        idx = i0 + np.array(c)
        w = np.prod(np.where(np.array(c, bool), w1, w0), axis=1)
        dens += w * grid[idx[:, 0], idx[:, 1], idx[:, 2]]
    return dens / dens.max()


# ----------------------------------------------------------------------------- safe region


def distance_to_border(region: SafeRegion, p: np.ndarray) -> np.ndarray:
    """d(y) of eq. (26): distance [m] from p (..., 3) to the border of the safe region, shape (...).

    Inside a convex polytope the distance to its border is exactly the smallest distance to a face
    plane. Outside, the value is minus the largest face violation, which is negative and no larger in
    magnitude than the true distance to the polytope."""
    return np.min(region.distances(p), axis=-1)


_TRIPLES: dict[int, np.ndarray] = {}
"""Index triples of face planes, by number of faces (see `polytope_vertices`)."""


def polytope_vertices(region: SafeRegion, tol: float = 1e-9) -> np.ndarray:
    """Vertices [m], shape (V, 3), of the bounded polytope A p <= b, by intersecting every triple of
    face planes and keeping the points that satisfy all faces (fine for the ~10 faces here)."""
    a, b = np.asarray(region.A, float), np.asarray(region.b, float)
    m = a.shape[0]
    if m not in _TRIPLES:
        _TRIPLES[m] = np.array(list(itertools.combinations(range(m), 3)), int).reshape(-1, 3)
    t = _TRIPLES[m]
    mats = a[t]
    ok = np.abs(np.linalg.det(mats)) > 1e-12
    v = np.linalg.solve(mats[ok], b[t[ok]][..., None])[..., 0]
    v = v[np.all(v @ a.T <= b + tol, axis=1)]
    return np.unique(np.round(v, 12), axis=0)


def _sphere_directions(k: int) -> np.ndarray:
    """k unit vectors spread evenly over the sphere (Fibonacci lattice), shape (k, 3)."""
    i = np.arange(k) + 0.5
    z = 1.0 - 2.0 * i / k
    phi = math.pi * (3.0 - math.sqrt(5.0)) * i
    r = np.sqrt(1.0 - z * z)
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def _support_grid(feasible: np.ndarray, voxel: float) -> tuple[np.ndarray, np.ndarray]:
    """A `voxel` grid over the feasible samples with two empty cells of border: its lower corner [m],
    shape (3,), and which cells have a feasible sample in their 3 x 3 x 3 neighbourhood, bool (nx, ny, nz)."""
    lo = feasible.min(axis=0) - 2.0 * voxel
    shape = np.ceil((feasible.max(axis=0) + 2.0 * voxel - lo) / voxel).astype(int) + 1
    occ = np.zeros(shape, bool)
    i = np.floor((feasible - lo) / voxel).astype(int)
    occ[i[:, 0], i[:, 1], i[:, 2]] = True
    pad = np.pad(occ, 1)
    near = np.zeros_like(occ)
    for dx, dy, dz in itertools.product((0, 1, 2), repeat=3):
        near |= pad[dx:dx + shape[0], dy:dy + shape[1], dz:dz + shape[2]]
    return lo, near


def _check_fit_inputs(feasible: np.ndarray, rejected: np.ndarray, required: np.ndarray, normals: np.ndarray,
                      lengths: dict[str, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """`fit_safe_region`'s inputs checked: feasible (M, 3), rejected (L, 3), required (R, 3) [m] and
    the normals (m, 3), normalised; `lengths` [m] each within its range. Raises WorkspaceError."""
    feasible = _check_points("feasible", feasible, min_rows=10)
    rejected = _check_points("rejected", rejected)
    required = _check_points("required", required, min_rows=1)
    for name, lo, hi in (("d0", 0.0, 0.05), ("voxel", 0.005, 0.1), ("clearance", 0.0, 0.05),
                         ("overshoot", 0.0, 0.05), ("step", 0.001, 0.05)):
        value = lengths[name]
        if not lo <= float(value) <= hi:
            raise WorkspaceError(name, value, f"must be in [{lo}, {hi}] m")
    a = np.asarray(normals, float)
    if a.ndim != 2 or a.shape[1] != 3 or a.shape[0] < 4:
        raise WorkspaceError("normals", f"array of shape {a.shape}", "must have shape (m, 3) with m >= 4")
    return feasible, rejected, required, a / np.linalg.norm(a, axis=1, keepdims=True)


class _SafetyCheck:
    """What a candidate polytope A p <= b (A fixed, b varied) must satisfy in `fit_safe_region`.

    Obstacles: rejected samples, kept `clearance` [m] outside, and unsupported cells of the support
    grid, kept outside; the grid's empty border shell encloses the samples, so it stops every face."""

    def __init__(self, feasible: np.ndarray, rejected: np.ndarray, a: np.ndarray, voxel: float,
                 clearance: float, overshoot: float) -> None:
        self.a, self.voxel, self.clearance, self.overshoot = a, voxel, clearance, overshoot
        self.grid_lo, self.near = _support_grid(feasible, voxel)
        holes = self.grid_lo + voxel * (np.argwhere(~self.near) + 0.5)
        self.proj = np.vstack([rejected, holes]) @ a.T
        """Every obstacle projected on every normal, shape (L + holes, m) [m]."""
        self.keep = np.concatenate([np.full(rejected.shape[0], clearance), np.zeros(holes.shape[0])])
        self.n_rej = rejected.shape[0]
        self.dirs = _sphere_directions(2000)
        self.hull = np.max(feasible @ self.dirs.T, axis=0) + overshoot

    def violation(self, b: np.ndarray) -> str | None:
        """Why the polytope with offsets b [m], shape (m,), is not safe, or None if it is."""
        inside = np.max(self.proj - b, axis=1) <= self.keep
        if inside[:self.n_rej].any():
            return f"a rejected sample lies within {self.clearance} m of it"
        if inside[self.n_rej:].any():
            return "part of it has no feasible sample nearby"
        if np.any(polytope_vertices(SafeRegion(A=self.a, b=b)) @ self.dirs.T > self.hull):
            return f"it reaches more than {self.overshoot} m past the convex hull of the feasible samples"
        return None

    def check_supported(self, required: np.ndarray) -> None:
        """Raise WorkspaceError unless every required point [m], shape (R, 3), has a feasible sample nearby."""
        cell = np.floor((required - self.grid_lo) / self.voxel).astype(int)
        ok = np.all((cell >= 0) & (cell < self.near.shape), axis=1)
        ok[ok] = self.near[tuple(cell[ok].T)]
        if not ok.all():
            raise WorkspaceError("required", required[~ok][0].round(4).tolist(),
                                 f"is outside the sampled workspace (no feasible sample within {2 * self.voxel:g} m)")


def _grow_faces(check: _SafetyCheck, b: np.ndarray, step: float) -> np.ndarray:
    """Push the faces outwards in turn, `step` [m] at a time, while the polytope stays safe; the
    final offsets [m], shape (m,)."""
    limit = check.proj[check.n_rej:].max(axis=0)   # the grid's border shell, per face [m]
    moving = np.ones(b.shape[0], bool)
    while moving.any():
        for i in np.flatnonzero(moving):
            trial = b.copy()
            trial[i] += step
            if trial[i] <= limit[i] and check.violation(trial) is None:
                b = trial
            else:
                moving[i] = False
    return b


def _without_redundant_faces(a: np.ndarray, b: np.ndarray) -> SafeRegion:
    """The polytope A p <= b without the faces that touch none of its vertices."""
    verts = polytope_vertices(SafeRegion(A=a, b=b))
    active = np.any(np.abs(verts @ a.T - b) < 1e-9, axis=0)
    return SafeRegion(A=a[active].copy(), b=b[active].copy())


def fit_safe_region(feasible: np.ndarray, rejected: np.ndarray, required: np.ndarray, d0: float = D0,
                    normals: np.ndarray = FACE_NORMALS, voxel: float = 0.02, clearance: float = 0.01,
                    overshoot: float = 0.01, step: float = 0.005) -> SafeRegion:
    """A conservative convex safe region A p <= b in F_Delta holding the operating points.

    Start from the tightest polytope with the given face normals that holds every required point
    at least d0 inside, then push the faces outwards in turn, `step` at a time, while the polytope

    - keeps every rejected sample (a configuration that collides or leaves the envelope) at least
      `clearance` outside it: no sampled configuration ending inside is infeasible;
    - has a feasible sample near all of it: every `voxel`-sized cell whose centre is inside has a
      feasible sample in its 3 x 3 x 3 neighbourhood (within about 2 voxels);
    - reaches no more than `overshoot` past the convex hull of the feasible samples (its support
      function on 2000 evenly spread directions, which over-approximates the hull by well under a
      millimetre here). This bounds it by the arm's outer reach, where no sample of either kind
      exists; the tolerance absorbs the hull's sampling noise along flat borders.

    Faces that end up redundant (touching no vertex) are removed.

    Args:
        feasible: end-effector positions of feasible samples [m], shape (M, 3).
        rejected: end-effector positions of rejected samples [m], shape (L, 3).
        required: points that must be inside with margin d0 [m], shape (R, 3).
        d0: safe distance of eq. (26) [m], in [0, 0.05].
        normals: candidate outward normals, shape (m, 3), normalised here; they must bound a
            polytope (positive spanning set).
        voxel: support-grid cell [m], in [0.005, 0.1].
        clearance: distance kept from rejected samples [m], in [0, 0.05].
        overshoot: how far past the feasible samples' convex hull the region may reach [m], in [0, 0.05].
        step: growth step of a face [m], in [0.001, 0.05].
    Raises:
        WorkspaceError: on bad input, or if the operating points are not inside sampled safe space.
    """
    lengths = {"d0": d0, "voxel": voxel, "clearance": clearance, "overshoot": overshoot, "step": step}
    feasible, rejected, required, a = _check_fit_inputs(feasible, rejected, required, normals, lengths)
    check = _SafetyCheck(feasible, rejected, a, voxel, clearance, overshoot)
    check.check_supported(required)
    b = np.max(required @ a.T, axis=0) + d0
    reason = check.violation(b)
    if reason is not None:
        raise WorkspaceError("required", f"{required.shape[0]} operating points",
                             f"no safe region holds them {d0} m inside: {reason}")
    return _without_redundant_faces(a, _grow_faces(check, b, step))


# ----------------------------------------------------------------------------- bundle and cache


def workspace_key(model_bytes: bytes, params: Mapping[str, object]) -> str:
    """Cache key: SHA-256 (hex) of the model file's bytes, the sampling/fitting parameters (JSON,
    sorted keys) and the cache format version."""
    h = hashlib.sha256()
    h.update(model_bytes)
    h.update(json.dumps(dict(params), sort_keys=True, default=str).encode())
    h.update(f"format={_FORMAT}".encode())
    return h.hexdigest()


@dataclass(frozen=True)
class Workspace:
    """The reachable workspace model: feasible samples, their density and the MPC's safe region."""

    points: np.ndarray
    """End-effector positions of feasible samples, F_Delta [m], shape (M, 3)."""
    density: np.ndarray
    """Normalised kernel density at each point, in [0, 1], shape (M,)."""
    rejected: np.ndarray
    """End-effector positions of rejected samples, F_Delta [m], shape (L, 3)."""
    region: SafeRegion
    """Safe region A p <= b, F_Delta [m]."""
    d0: float
    """Safe distance of eq. (26) [m]."""
    key: str
    """Cache key (`workspace_key`) of the model and parameters this was built from."""
    params: dict[str, object] = field(default_factory=dict)
    """The sampling and fitting parameters, for display (JSON-serialisable)."""

    def __post_init__(self) -> None:
        _check_points("points", self.points)
        _check_points("rejected", self.rejected)
        if self.density.shape != (self.points.shape[0],):
            raise WorkspaceError("density", f"array of shape {self.density.shape}",
                                 f"must have shape ({self.points.shape[0]},), one value per point")

    @property
    def n_samples(self) -> int:
        """Number of sampled configurations, feasible and rejected."""
        return int(self.points.shape[0] + self.rejected.shape[0])

    def save(self, path: Path | str) -> None:
        """Write to an npz file (parent folders are created)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez_compressed(tmp, points=self.points, density=self.density, rejected=self.rejected,
                            A=self.region.A, b=self.region.b, d0=self.d0, key=self.key,
                            params=json.dumps(self.params, sort_keys=True), format=_FORMAT)
        tmp.replace(path)

    @staticmethod
    def load(path: Path | str) -> "Workspace":
        """Read a file written by `save`. Raises WorkspaceError if it is not one (or an older format)."""
        try:
            with np.load(Path(path), allow_pickle=False) as z:
                if int(z["format"]) != _FORMAT:
                    raise WorkspaceError("workspace file", str(path), f"has format {int(z['format'])}, expected {_FORMAT}")
                return Workspace(points=z["points"], density=z["density"], rejected=z["rejected"],
                                 region=SafeRegion(A=z["A"], b=z["b"]), d0=float(z["d0"]), key=str(z["key"]),
                                 params=json.loads(str(z["params"])))
        except (OSError, KeyError, ValueError) as exc:
            if isinstance(exc, WorkspaceError):
                raise
            raise WorkspaceError("workspace file", str(path), f"is not a readable workspace cache ({exc})") from exc


def load_cached(path: Path | str, key: str) -> Workspace | None:
    """The workspace cached at path if it exists, is readable and was built with `key`; else None."""
    if not Path(path).is_file():
        return None
    try:
        ws = Workspace.load(path)
    except WorkspaceError:
        return None
    return ws if ws.key == key else None


def build_workspace(feasible: np.ndarray, rejected: np.ndarray, key: str, params: Mapping[str, object] | None = None,
                    d0: float = D0, required: np.ndarray | None = None) -> Workspace:
    """Density and safe region from sampled end-effector positions (F_Delta [m]).

    Args:
        feasible: feasible samples, shape (M, 3).
        rejected: rejected samples, shape (L, 3).
        key: cache key of the inputs (`workspace_key`).
        params: parameters to record with the workspace.
        d0: safe distance [m] the operating points keep from every face.
        required: points the safe region must hold, shape (R, 3); default `operating_points()`.
    """
    feasible = _check_points("feasible", feasible, min_rows=10)
    rejected = _check_points("rejected", rejected)
    req = operating_points() if required is None else required
    region = fit_safe_region(feasible, rejected, req, d0=d0)
    return Workspace(points=feasible, density=kde_density(feasible), rejected=rejected, region=region,
                     d0=float(d0), key=key, params=dict(params or {}))
