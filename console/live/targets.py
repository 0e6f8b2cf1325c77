"""The operator's draggable targets of a mission: the setpoint, the ellipse centre, the waypoints,
or the peg-in-hole task's pick and hole (which move their physical objects too); moved targets
must stay inside the arm's safe region."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from amc.console.live.commands import CommandError
from amc.console.mission.schema import Mission, with_overrides
from amc.control.frames import euler_to_mat, world_to_arm_base
from amc.control.reference.sequencer import PegInHoleRef
from amc.control.reference.trajectories import CircleRef, EllipseRef, SetpointRef, WaypointsRef
from amc.control.types import SafeRegion
from amc.sim.config import SimConfigError
from amc.sim.peg_scene import has_task_objects, place_task_objects

__all__ = ["PEG_TARGETS", "targets", "with_target", "target_is_safe", "place_target", "move_task_object"]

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


def place_target(mission: Mission, region: SafeRegion, index: int,
                 position: tuple[float, float, float]) -> tuple[Mission, bool]:
    """The mission with target `index` moved to `position` (world frame [m]) or, if that puts the
    reference outside the safe region, as far towards it from the current target as stays safe.
    Returns the mission and whether the target was clamped. Raises CommandError for a bad index."""
    old = targets(mission)
    if not 0 <= index < len(old):
        raise CommandError("target index", index, f"must be in [0, {len(old) - 1}]")
    a = np.asarray(old[index], float)
    b = np.asarray(position, float)
    want = with_target(mission, index, tuple(b))
    if target_is_safe(want, region):
        new, clamped = want, False
    else:
        # the largest step from the current target towards the request that stays safe
        # (the set of safe targets is convex, so bisection finds its border on the segment)
        lo, hi = 0.0, 1.0
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            if target_is_safe(with_target(mission, index, tuple(a + mid * (b - a))), region):
                lo = mid
            else:
                hi = mid
        p = a + lo * (b - a)
        new, clamped = with_target(mission, index, tuple(p)), True
        for digits in (4, 6):   # a rounder number for the mission file, if it is still safe
            cand = with_target(mission, index, tuple(np.round(p, digits)))
            if target_is_safe(cand, region):
                new = cand
                break
    # validated; the points are inside the safe region, itself inside the reachable
    # workspace, so the slow IK check of every point is skipped: a drag must not stall the tick
    return with_overrides(new, check_reach=False), clamped


def move_task_object(runner: Any, mission: Mission, region: SafeRegion, index: int,
                     position: tuple[float, float, float], ended: bool) -> Mission:
    """Move the peg-in-hole task's pick (index 0) or hole (1): the mission's point and the
    physical object with it (the bracket with the pen, or the hollow cylinder) in `runner`'s lab.
    Returns the mission with the point moved; `ended`: the run is over (finished, aborted, error).

    Allowed before the approach starts: paused at t = 0 (also after a Reset) or while the
    vehicle settles at its start point (sequencer phase `settle`). Later the pen may be in
    the fingers, so the move is refused; a Reset goes back to t = 0 with the edited mission.
    A point that puts the task outside the safe workspace, or objects that would overlap
    each other, the floor or the vehicle, are refused too; nothing moves then (CommandError,
    ControlConfigError or SimConfigError naming the field)."""
    if not 0 <= index < len(PEG_TARGETS):
        raise CommandError("target index", index,
                           f"must be in [0, {len(PEG_TARGETS) - 1}] for a peg-in-hole reference")
    name = PEG_TARGETS[index]
    field_ = f"reference.{name}"
    shown = [round(float(v), 4) for v in position]
    phase = getattr(runner.trajectory, "phase", "settle")
    started = runner.telemetry.k > 0
    if ended or (started and (phase != "settle" or getattr(runner.trajectory, "failure", None) is not None)):
        raise CommandError(field_, shown, f"the task objects can be moved only before the approach starts "
                                          f"(now: {phase}); press Reset to move them at t = 0")
    p = tuple(round(float(v), 6) for v in position)     # a micrometre: a round number for the file
    want = with_target(mission, index, p)                 # ControlConfigError if invalid
    if not target_is_safe(want, region):
        raise CommandError(field_, shown, "puts a point of the task (grasp, lift, transport, insert) outside the "
                                          "arm's safe workspace at nominal hover; not moved")
    want = with_overrides(want, check_reach=False)   # inside the safe region, itself inside the reachable one
    ref = want.reference
    if has_task_objects(runner.lab.model):
        try:
            place_task_objects(runner.lab.model, runner.lab.data, ref.pick, ref.hole, ref.tip_below_grasp)
        except SimConfigError as exc:          # nothing moved
            raise CommandError(exc.field, exc.value, exc.allowed) from exc
    return want
