"""Facts about a MuJoCo model's geoms that both drawings of the scene share (viser's in scene.py,
Foxglove's in foxglove.py). Imports nothing heavy: the recording's writer process uses it while it
records."""

from __future__ import annotations

import mujoco
import numpy as np

__all__ = ["VISIBLE_GROUPS", "geom_rgba"]

VISIBLE_GROUPS = (0, 1, 2)
"""Geom groups drawn (MuJoCo's default visible groups); higher groups hold collision proxies."""


def geom_rgba(model: mujoco.MjModel, g: int) -> np.ndarray:
    """Geom g's colour and opacity (r, g, b, a) in [0, 1]: its rgba, else its material's (a light grey
    for a textured one)."""
    rgba = np.array(model.geom_rgba[g], float)
    mat = int(model.geom_matid[g])
    default = np.allclose(rgba, (0.5, 0.5, 0.5, 1.0))
    if mat >= 0 and default:
        rgba = np.array(model.mat_rgba[mat], float)
        if np.any(np.asarray(model.mat_texid[mat]) >= 0):   # textured: a light grey
            rgba[:3] = (0.78, 0.78, 0.76)
    return rgba
