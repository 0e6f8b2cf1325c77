"""The arm's reachable workspace (paper Section III-B, Fig. 3), as the mission layer needs it:
mission targets are checked against its safe region, and every runner's controller stays inside it.

`compute_workspace` samples the arm with MuJoCo (sim/reach.py) and builds the workspace model
(control/arm/workspace.py), cached under `cache_dir()` keyed by the model file and the parameters.
"""

from __future__ import annotations

import os
from pathlib import Path

from amc.assets import ROBOT_XML
from amc.control.arm.workspace import D0, Workspace, build_workspace, load_cached, polytope_vertices, workspace_key
from amc.sim.reach import ReachConfig, ReachSampler

__all__ = ["cache_dir", "compute_workspace", "workspace_summary"]


def cache_dir() -> Path:
    """Folder for cached analyses: $AMC_CACHE_DIR, else $XDG_CACHE_HOME/amc, else ~/.cache/amc."""
    if os.environ.get("AMC_CACHE_DIR"):
        return Path(os.environ["AMC_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "amc"


def compute_workspace(n: int = 20000, seed: int = 0, reach: ReachConfig = ReachConfig(), d0: float = D0,
                      model_path: Path | str = ROBOT_XML, cache: Path | str | None = None,
                      refresh: bool = False) -> Workspace:
    """The arm's workspace model from n seeded joint samples, from the cache when it is there.

    Args:
        n: joint configurations to sample (the paper: 20,000).
        seed: sampling seed.
        reach: feasibility margins (sim/reach.py).
        d0: safe distance of the safe region [m].
        model_path: the aerial manipulator's MJCF.
        cache: cache folder (default `cache_dir()`).
        refresh: recompute even if a cached result exists.
    """
    model_path = Path(model_path)
    params: dict[str, object] = {
        "n": int(n), "seed": int(seed), "d0": float(d0), "guard_margin": reach.guard_margin,
        "frame_margin": reach.frame_margin, "finger_opening": reach.finger_opening,
    }
    key = workspace_key(model_path.read_bytes(), params)
    path = Path(cache) if cache is not None else cache_dir()
    path = path / f"workspace-{key[:16]}.npz"
    if not refresh:
        ws = load_cached(path, key)
        if ws is not None:
            return ws
    samples = ReachSampler(reach, model_path).sample(n, seed)
    ok = samples.feasible
    ws = build_workspace(samples.ee[ok], samples.ee[~ok], key=key, params=params, d0=d0)
    ws.save(path)
    return ws


def workspace_summary(ws: Workspace) -> str:
    """Text summary: sample counts, the safe region's faces and its extent (F_Delta, z down)."""
    lines = [f"samples {ws.n_samples}, feasible {ws.points.shape[0]} ({100.0 * ws.points.shape[0] / ws.n_samples:.1f} %)"
             " (paper: about 12,000 of 20,000)",
             f"safe region in F_Delta (x forward, y right, z down), {ws.region.A.shape[0]} faces, d0 = {ws.d0:g} m:",
             "  normal                     offset [m]"]
    for a, b in zip(ws.region.A, ws.region.b):
        lines.append(f"  [{a[0]:+.3f} {a[1]:+.3f} {a[2]:+.3f}]   {b:+.3f}")
    v = polytope_vertices(ws.region)
    lo, hi = v.min(axis=0), v.max(axis=0)
    lines.append("  extent: " + ", ".join(f"{c} {lo[i]:+.3f}..{hi[i]:+.3f}" for i, c in enumerate("xyz")) + " m")
    return "\n".join(lines)
