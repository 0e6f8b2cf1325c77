"""The mission's targets, in the Mission tab and in the scene: one transform gizmo and one typed
field per target (the setpoint, the ellipse or circle centre, the waypoints, the peg-in-hole
task's pick and hole). A drag sends a SetTarget per frame; typed positions are sent by Apply or
Enter. The session decides where a target ends up (clamped into the safe workspace, or refused)
and the next sync shows it."""

from __future__ import annotations

from typing import Any, Callable

from amc.console.live.commands import SetTarget, finite
from amc.console.live.targets import targets
from amc.console.live.views import Settings
from amc.console.web.context import PanelContext

__all__ = ["TargetsPanel", "PEG_LABELS", "TARGET_RANGE"]

PEG_LABELS = ("pick (pen grasp point)", "hole (rim centre)")
"""Names of the peg-in-hole task's targets, in `console.live.targets.targets` order."""

TARGET_RANGE = 20.0
"""Largest target coordinate a user may type, world frame [m]."""


class TargetsPanel:
    """The targets' gizmos and form (handles: targets_md, targets_apply)."""

    def __init__(self, ctx: PanelContext) -> None:
        self.ctx = ctx
        self.form: Any = None
        """The form holding one vector field per target and the Apply button."""
        self.handles: list[tuple[Any, Any]] = []
        """(gizmo, field) of each target, in `targets()` order."""
        self._dragging: set[int] = set()
        self._shown: list[Any] | None = None

    def build_form(self) -> None:
        """Create the (empty) targets form in the current GUI container; `build` fills it."""
        gui, h = self.ctx.server.gui, self.ctx.handles
        h["targets_md"] = gui.add_markdown("**Targets** (world frame: x forward, y left, z up, in m): drag the "
                                           "gizmos, or type and press Apply (or Enter)")
        self.form = gui.add_form("Targets")
        self.form.on_submit(self.ctx.guard(self._apply))
        h["targets_apply"] = None

    def build(self, st: Settings) -> None:
        """(Re)create the target gizmos and fields for the mission's reference."""
        ctx, gui = self.ctx, self.ctx.server.gui
        for gizmo, field_ in self.handles:
            gizmo.remove()
            field_.remove()
        if ctx.handles.get("targets_apply") is not None:
            ctx.handles["targets_apply"].remove()
        self.handles = []
        self._dragging.clear()
        pts = targets(st.mission)
        kind = st.mission.reference.kind
        label = {"setpoint": "setpoint", "ellipse": "ellipse centre", "circle": "circle centre"}.get(kind, "waypoint")
        hint = "world frame [m]; outside the safe workspace it is clamped"
        if kind == "peg-in-hole":
            hint = ("world frame [m]; moves the object too, before the approach starts (at t = 0 or while the "
                    "vehicle settles); a spot outside the safe workspace or overlapping is refused")
        for i, p in enumerate(pts):
            name = PEG_LABELS[i] if kind == "peg-in-hole" else label if len(pts) == 1 else f"{label} {i + 1}"
            name = f"{name} x, y, z [m]"
            gizmo = ctx.server.scene.add_transform_controls(f"/targets/t{i}", scale=0.12, disable_rotations=True,
                                                            depth_test=False, position=p)
            with self.form:
                field_ = gui.add_vector3(name, initial_value=p, step=0.001, hint=hint)
            gizmo.on_update(ctx.guard(self._drag_cb(i)))
            self.handles.append((gizmo, field_))
        with self.form:
            ctx.handles["targets_apply"] = gui.add_button("Apply targets")
        ctx.handles["targets_apply"].on_click(ctx.guard(self._apply))
        self._shown = pts

    def _drag_cb(self, i: int) -> Callable[[Any], None]:
        def cb(ev: Any) -> None:
            if ev.phase == "start":
                self._dragging.add(i)
            p = tuple(float(v) for v in ev.target.position)
            self.ctx.session.submit(SetTarget(i, p, self.ctx.cid(ev), dragging=ev.phase != "end"))
            if ev.phase == "end":
                self._dragging.discard(i)
                self.ctx.invalidate()   # show where the target ended up (snapped or clamped)
        return cb

    def _apply(self, ev: Any) -> None:
        """Apply the typed target positions that differ from the mission's."""
        current = targets(self.ctx.session.settings.mission)
        cmds = []
        for i, (_, field_) in enumerate(self.handles):
            p = tuple(finite(f"target {i + 1} [{'xyz'[k]}]", x, -TARGET_RANGE, TARGET_RANGE)
                      for k, x in enumerate(field_.value))
            if i < len(current) and p != tuple(current[i]):
                cmds.append(SetTarget(i, p, self.ctx.cid(ev)))
        for c in cmds:
            self.ctx.session.submit(c)
        self.ctx.form_done(self.form)

    def forget(self) -> None:
        """Show the mission's targets at the next sync even where a field seems to show them."""
        self._shown = None

    def sync(self, st: Settings) -> None:
        """Move the fields (where the target changed) and the gizmos (not one being dragged) to
        the mission's targets."""
        pts = targets(st.mission)
        for i, p in enumerate(pts):
            if i < len(self.handles):
                gizmo, field_ = self.handles[i]
                if self._shown is None or i >= len(self._shown) or self._shown[i] != p:
                    self.ctx.set(field_, tuple(float(x) for x in p))
                if i not in self._dragging:
                    gizmo.position = p
        self._shown = pts
