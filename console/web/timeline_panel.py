"""The timeline: drag back to any moment of the last minutes of flight and fly on from there.

The slider spans the flight time the session can go back to (`Session.timeline`) and follows the
flight while it runs. Dragging it back sends `GoBack`: the session pauses at that moment, restored
bit for bit (console/run/history.py), so the scene, the overlays and the plots are what they were
then. Start flies on from there, with whatever the operator changed meanwhile (weights, fans,
targets); the flight that followed the moment is drawn in grey (the ghost: end-effector and UAV
paths) until the next mission or reset. The slider's range ends at the flight's present: after
going back it ends at that moment, so the ghost lies beyond it (a moment on the ghost is refused by
name: Start flies on), and once the new branch flies on the range grows with it; going back again
within the new branch makes its continuation the ghost.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from amc.console.live.commands import GoBack
from amc.console.web.context import PanelContext
from amc.console.web.scene_view import segments

__all__ = ["TimelinePanel"]

GHOST_COLOURS = {"ee": (150, 150, 150), "uav": (200, 200, 200)}
"""Grey of the ghost's end-effector and UAV paths (RGB)."""
GHOST_POINTS = 600
"""Most points of a ghost path drawn (every n-th tick)."""


class TimelinePanel:
    """The timeline slider (handle: timeline) and the ghost paths in the scene."""

    def __init__(self, ctx: PanelContext) -> None:
        self.ctx = ctx
        self._ghost: Any = None
        self._range = (-1.0, -1.0)

    def build(self) -> None:
        """Create the slider in the current GUI container."""
        gui, h, ctx = self.ctx.server.gui, self.ctx.handles, self.ctx
        h["timeline"] = gui.add_slider(
            "Flight time [s]", min=0.0, max=1.0, step=0.02, initial_value=0.0,
            hint="drag back to go back to that moment (the flight pauses there, exactly as it was); Start "
                 "flies on from it. The last 5 minutes are kept.")
        h["timeline"].on_update(ctx.guard(lambda ev: ctx.session.submit(
            GoBack(float(h["timeline"].value), ctx.cid(ev)))))

    def update(self) -> None:
        """Follow the flight (range and value) and draw or clear the ghost (render loop, 4 Hz)."""
        s, h = self.ctx.session, self.ctx.handles
        lo, hi = s.timeline
        slider = h["timeline"]
        if (lo, hi) != self._range or float(slider.value) > slider.max:
            self._range = (lo, hi)       # the flight's present ends the range: a ghost ahead of it is no moment to go to
            slider.min = float(np.floor(lo * 50) / 50)
            slider.max = float(max(np.ceil(hi * 50) / 50, slider.min + 0.02))
            self.ctx.set(slider, float(min(max(s.status.t, slider.min), slider.max)))
        ghost = s.ghost
        if ghost is not self._ghost:
            self._ghost = ghost
            self._draw(ghost)

    def _draw(self, ghost: tuple[float, np.ndarray, np.ndarray] | None) -> None:
        scene = self.ctx.server.scene
        for key, index in (("ee", 1), ("uav", 2)):
            name = f"/timeline/ghost_{key}"
            if ghost is None or len(ghost[index]) < 2:
                scene.add_line_segments(name, points=segments(np.zeros((0, 3))), colors=GHOST_COLOURS[key],
                                        visible=False)
                continue
            path = np.asarray(ghost[index], np.float32)
            step = max(1, len(path) // GHOST_POINTS)
            scene.add_line_segments(name, points=segments(path[::step]), colors=GHOST_COLOURS[key],
                                    thickness=2.0, thickness_units="screen")
