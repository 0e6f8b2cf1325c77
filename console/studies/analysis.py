"""Offline analysis of paper Section III-C (Fig. 4): the kinematic error amplification of the
floating base. (The reachable workspace of III-B is `amc.console.mission.workspace`.)

- `amplification`: end-effector deviation, paper eq. (7), when the UAV is off its setpoint by up
  to +-3 cm in position and +-5 deg in roll, pitch and yaw with the arm held in its "L" pose;
  `AmplificationResult.table()` prints it beside the paper's ranges, `write_amplification_plot`
  draws it (PNG and SVG).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from amc.control.arm.kinematics import ARM
from amc.control.frames import S_FLIP, arm_base_to_world, euler_to_mat
from amc.control.validate import ControlConfigError

__all__ = [
    "PAPER_AMPLIFICATION_CM",
    "AmplificationResult",
    "AnalysisError",
    "amplification",
    "write_amplification_plot",
]

PAPER_AMPLIFICATION_CM = np.array([[-5.5, 5.0], [-8.0, 8.1], [-6.1, 6.2]])
"""End-effector deviation ranges of paper Section III-C, (min, max) per axis x, y, z of its z-down
frame [cm], shape (3, 2)."""


class AnalysisError(ControlConfigError):
    """An analysis parameter is out of range."""


# ----------------------------------------------------------------------------- amplification


@dataclass(frozen=True)
class AmplificationResult:
    """End-effector deviations for sampled UAV pose errors, in the paper's z-down axes."""

    pos_offsets: np.ndarray
    """UAV position errors [m], shape (n, 3)."""
    att_offsets: np.ndarray
    """UAV attitude errors (roll, pitch, yaw) [rad], shape (n, 3)."""
    deviation: np.ndarray
    """End-effector position change [m], paper axes (x forward, y right, z down), shape (n, 3)."""
    corner_deviation: np.ndarray
    """The same for the 64 extreme combinations (every bound at +-its limit) [m], shape (64, 3)."""
    pos_range: float
    """Position error bound [m]."""
    att_range: float
    """Attitude error bound [rad]."""
    q: np.ndarray
    """Arm joint positions held [rad], shape (4,)."""

    def range_cm(self) -> np.ndarray:
        """(min, max) of the sampled deviation per axis [cm], shape (3, 2)."""
        return 100.0 * np.column_stack([self.deviation.min(axis=0), self.deviation.max(axis=0)])

    def corner_range_cm(self) -> np.ndarray:
        """(min, max) over the extreme combinations per axis [cm], shape (3, 2)."""
        return 100.0 * np.column_stack([self.corner_deviation.min(axis=0), self.corner_deviation.max(axis=0)])

    def table(self) -> str:
        """The ranges beside the paper's, as text."""
        s, c, p = self.range_cm(), self.corner_range_cm(), PAPER_AMPLIFICATION_CM
        lines = [
            f"End-effector deviation, UAV off by +-{100 * self.pos_range:g} cm and +-{math.degrees(self.att_range):g} deg "
            f"(roll, pitch, yaw), arm held at q = {np.round(self.q, 3).tolist()} rad",
            f"axes of the paper (z down); {self.deviation.shape[0]} samples; [cm]",
            "axis   sampled min..max   worst corner min..max   paper min..max",
        ]
        for i, name in enumerate("xyz"):
            lines.append(f"  {name}    {s[i, 0]:+6.2f}..{s[i, 1]:+5.2f}       {c[i, 0]:+6.2f}..{c[i, 1]:+5.2f}"
                         f"           {p[i, 0]:+5.1f}..{p[i, 1]:+4.1f}")
        return "\n".join(lines)


def _deviation(q_delta: np.ndarray, pos: np.ndarray, att: np.ndarray) -> np.ndarray:
    nominal = arm_base_to_world(q_delta, np.zeros(3), np.eye(3))
    out = np.empty((pos.shape[0], 3))
    for k in range(pos.shape[0]):
        r = euler_to_mat(float(att[k, 0]), float(att[k, 1]), float(att[k, 2]))
        out[k] = arm_base_to_world(q_delta, pos[k], r) - nominal
    return out @ S_FLIP.T


def amplification(n: int = 20000, seed: int = 0, pos_range: float = 0.03, att_range_deg: float = 5.0,
                  q: np.ndarray | None = None) -> AmplificationResult:
    """Paper Section III-C: how UAV pose errors move the end-effector with the arm held still.

    UAV position errors are drawn uniformly in [-pos_range, pos_range]^3 [m] and attitude errors
    uniformly in [-att_range_deg, att_range_deg]^3 [deg] (roll, pitch, yaw about the hover
    attitude, level with zero yaw); the end-effector follows eq. (7) with the arm's position
    P_el^Delta = ARM.position(q). The deviation is reported in the paper's z-down axes (the sampled
    ranges are symmetric, so they are the same in either convention).

    Args:
        n: samples, 1 to 1,000,000.
        seed: sampling seed.
        pos_range: position error bound [m], in [0, 0.5].
        att_range_deg: attitude error bound [deg], in [0, 45].
        q: joint positions held [rad], shape (4,); default the "L" pose q = 0.
    """
    if int(n) != n or not 1 <= n <= 1_000_000:
        raise AnalysisError("n", n, "must be an integer in [1, 1000000]")
    if not 0.0 <= pos_range <= 0.5:
        raise AnalysisError("pos_range", pos_range, "must be in [0, 0.5] m")
    if not 0.0 <= att_range_deg <= 45.0:
        raise AnalysisError("att_range_deg", att_range_deg, "must be in [0, 45] deg")
    q = np.zeros(4) if q is None else np.asarray(q, float)
    if q.shape != (4,) or np.any(q < ARM.q_min) or np.any(q > ARM.q_max):
        raise AnalysisError("q", np.asarray(q).tolist(), f"must be 4 joint positions within {ARM.q_min.tolist()} .. "
                                                          f"{ARM.q_max.tolist()} rad")
    att_range = math.radians(att_range_deg)
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-pos_range, pos_range, size=(int(n), 3))
    att = rng.uniform(-att_range, att_range, size=(int(n), 3))
    corners = np.array(list(itertools.product((-1.0, 1.0), repeat=6)))
    p_el = ARM.position(q)
    return AmplificationResult(
        pos_offsets=pos, att_offsets=att, deviation=_deviation(p_el, pos, att),
        corner_deviation=_deviation(p_el, pos_range * corners[:, :3], att_range * corners[:, 3:]),
        pos_range=float(pos_range), att_range=att_range, q=q.copy())


def write_amplification_plot(result: AmplificationResult, path: Path | str, max_points: int = 6000) -> tuple[Path, Path]:
    """Draw the deviation cloud in the x-y, x-z and y-z planes (paper axes, cm) with the sampled
    range, the worst corners' range and the paper's range (Section III-C), as `<path>.png` and
    `<path>.svg` (a .png or .svg suffix of `path` is replaced). Returns the PNG and the SVG."""
    from amc.console.plotting import COLOURS, PAPER, Plot, label

    dev = 100.0 * result.deviation
    if dev.shape[0] > max_points:
        dev = dev[np.linspace(0, dev.shape[0] - 1, max_points).astype(int)]
    span = math.ceil(float(max(np.abs(PAPER_AMPLIFICATION_CM).max(), np.abs(result.corner_range_cm()).max())) * 1.1)
    boxes = ((result.range_cm(), {"color": COLOURS["sampled"], "linewidth": 1.5}, "sampled range"),
             (result.corner_range_cm(), {"color": COLOURS["truth"], "linestyle": ":", "linewidth": 1.2},
              "worst corner (every bound at its limit)"),
             (PAPER_AMPLIFICATION_CM, PAPER, "paper's range (Sec. III-C)"))
    with Plot(path, cols=3, size=(12.0, 4.6),
              title="End-effector deviation from UAV pose errors (paper Sec. III-C, Fig. 4)",
              note=f"UAV off by up to \u00b1{100 * result.pos_range:g} cm in position and "
                   f"\u00b1{math.degrees(result.att_range):g} deg in roll, pitch and yaw, arm held at "
                   f"q = {np.round(result.q, 3).tolist()} rad; {result.deviation.shape[0]} samples "
                   f"({len(dev)} drawn); the paper's axes (x forward, y right, z down) [cm]") as p:
        names = "xyz"
        for k, (i, j) in enumerate(((0, 1), (0, 2), (1, 2))):
            ax = p.axes[0, k]
            ax.scatter(dev[:, i], dev[:, j], s=1.5, color="#555555", alpha=0.35, linewidths=0, rasterized=True,
                       label="samples")
            for box, style, what in boxes:
                (a, b), (c, d) = box[i], box[j]
                ax.plot([a, b, b, a, a], [c, c, d, d, c], label=what, **style)
            ax.set_xlim(-span, span)
            ax.set_ylim(-span, span)
            ax.set_aspect("equal")
            label(ax, f"{names[i]} [cm]", f"{names[j]} [cm]", f"{names[i]}-{names[j]} plane")
        p.legend_below(p.axes[0, 0], markerscale=6)
    return p.files
