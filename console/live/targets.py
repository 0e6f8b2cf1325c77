"""The operator's draggable targets of a mission: the setpoint, the ellipse centre, the waypoints,
or the peg-in-hole task's pick and hole; moved targets must stay inside the arm's safe region."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from amc.console.live.commands import CommandError
from amc.console.mission.schema import Mission
from amc.control.frames import euler_to_mat, world_to_arm_base
from amc.control.reference.sequencer import PegInHoleRef
from amc.control.reference.trajectories import CircleRef, EllipseRef, SetpointRef, WaypointsRef
from amc.control.types import SafeRegion

__all__ = ["PEG_TARGETS", "targets", "with_target", "target_is_safe"]

PEG_TARGETS = ("pick", "hole")
"""The peg-in-hole reference's editable points, in `targets()` order: the pen's grasp point and
the rim centre (each moves its physical object too)."""


def targets(mission: Mission) -> list[tuple[float, float, float]]:
    """The reference's editable points, world frame [m]: the setpoint, the ellipse or circle
    centre, every waypoint, or the peg-in-hole task's pick (the pen's grasp point) and hole (the
    rim centre)."""
    ref = mission.reference
    if isinstance(ref, SetpointRef):
        return [tuple(ref.position)]
    if isinstance(ref, (EllipseRef, CircleRef)):
        return [tuple(ref.centre)]
    if isinstance(ref, WaypointsRef):
        return [tuple(w.position) for w in ref.waypoints]
    if isinstance(ref, PegInHoleRef):
        return [tuple(getattr(ref, name)) for name in PEG_TARGETS]
    return []


def with_target(mission: Mission, index: int, p: tuple[float, float, float]) -> Mission:
    """The mission with target `index` moved to p [m] (not validated). Raises CommandError."""
    ref = mission.reference
    n = len(targets(mission))
    if not 0 <= index < n:
        raise CommandError("target index", index, f"must be in [0, {n - 1}] for a {ref.kind} reference")
    p = tuple(float(v) for v in p)
    if isinstance(ref, SetpointRef):
        new = replace(ref, position=p)
    elif isinstance(ref, (EllipseRef, CircleRef)):
        new = replace(ref, centre=p)
    elif isinstance(ref, PegInHoleRef):
        new = replace(ref, **{PEG_TARGETS[index]: p})   # validated by PegInHoleRef (ControlConfigError)
    else:
        wps = list(ref.waypoints)
        wps[index] = replace(wps[index], position=p)
        new = replace(ref, waypoints=tuple(wps))
    return replace(mission, reference=new)


def target_is_safe(mission: Mission, region: SafeRegion) -> bool:
    """True if every key point of the reference lies in the safe region at nominal hover
    (control.frames.world_to_arm_base with the mission's hover pose)."""
    rot = euler_to_mat(0.0, 0.0, mission.yaw)
    pts = mission.reference.build().key_points()
    p_delta = world_to_arm_base(pts, np.asarray(mission.hover), rot)
    return bool(np.all(region.distances(p_delta) >= 0.0))


# ------------------------------------------------------------------------------ handovers
