"""The Disturb tab: the mission's fans (one switch and one speed slider each, rebuilt when a
mission with other fans is loaded), rotor thrust and sensor noise, the lab's realism profile, and
the autopilot's gain scales."""

from __future__ import annotations

from typing import Any

from amc.console.live.commands import SetFan, SetGainScale, SetRealism, SetRotorNoise, SetSensorNoise
from amc.console.live.views import Settings
from amc.console.mission.envelope import ENVELOPE, FIELD_RANGES
from amc.console.web.context import PanelContext
from amc.sim.config import REALISM_PROFILES

__all__ = ["DisturbTab", "FAN_SPEED_MAX"]

FAN_SPEED_MAX = 15.0
"""Top of a fan's speed slider at the target point, for a mission flown outside the flight
envelope (`envelope = false`) [m/s]; inside it the envelope's top (8 m/s)."""


class DisturbTab:
    """Fans, noise and gains (handles: no_fans, rotor_noise, rotor_std, sensor_noise, gain_t,
    gain_r, gain_nominal)."""

    def __init__(self, ctx: PanelContext) -> None:
        self.ctx = ctx
        self.fan_handles: list[tuple[Any, Any]] = []
        """(on, speed) handles of each fan, in the mission's order."""
        self._fans_folder: Any = None

    def build(self, st: Settings) -> None:
        """Create the tab's controls in the current GUI container (the fans' come with `build_fans`)."""
        gui, h, ctx = self.ctx.server.gui, self.ctx.handles, self.ctx
        s, guard, cid = ctx.session, ctx.guard, ctx.cid
        self._fans_folder = gui.add_folder("Fans")
        m = st.mission
        with gui.add_folder("Rotor and sensor noise"):
            h["rotor_noise"] = gui.add_checkbox("Rotor thrust noise", initial_value=m.rotor_noise.enabled)
            noise = FIELD_RANGES["rotor_noise.relative_std"]
            h["rotor_std"] = gui.add_slider("Rotor noise (x hover thrust)", min=0.0,
                                            max=max(noise.hi, m.rotor_noise.relative_std), step=0.005,
                                            initial_value=m.rotor_noise.relative_std,
                                            hint=f"the flight envelope's stable range: 0 to {noise.hi:g}")
            h["sensor_noise"] = gui.add_checkbox("Sensor noise", initial_value=m.sensors.enabled,
                                                 hint="off: exact sensors (analysis only)")
        with gui.add_folder("Lab"):
            h["realism"] = gui.add_dropdown(
                "Lab realism", REALISM_PROFILES, initial_value=m.lab.realism,
                hint="ideal: clean sensors, a rigid arm, exact timing; paper: the paper's lab (mocap latency "
                     "and losses, vibration, servo stiffness, backlash, bracket bending). A change resets the "
                     "mission as edited to t = 0, paused")
        with gui.add_folder("Autopilot gains"):
            gt, gr = FIELD_RANGES["gain_schedule.N.translational"], FIELD_RANGES["gain_schedule.N.rotational"]
            h["gain_t"] = gui.add_slider("Translational x", min=gt.lo, max=gt.hi, step=0.01, initial_value=1.0,
                                         hint=f"position-loop gains times this; stable range {gt.lo:g} to {gt.hi:g}")
            h["gain_r"] = gui.add_slider("Rotational x", min=gr.lo, max=gr.hi, step=0.01, initial_value=1.0,
                                         hint=f"attitude-loop gains times this; stable range {gr.lo:g} to {gr.hi:g}")
            h["gain_nominal"] = gui.add_button("Nominal gains")

        def rotor(ev: Any) -> None:
            s.submit(SetRotorNoise(bool(h["rotor_noise"].value), h["rotor_std"].value, cid(ev)))

        def gains(ev: Any) -> None:
            s.submit(SetGainScale(h["gain_t"].value, h["gain_r"].value, cid(ev)))

        h["rotor_noise"].on_update(guard(rotor))
        h["rotor_std"].on_update(guard(rotor))
        h["sensor_noise"].on_update(guard(lambda ev: s.submit(SetSensorNoise(bool(h["sensor_noise"].value),
                                                                             cid(ev)))))
        h["realism"].on_update(guard(lambda ev: s.submit(SetRealism(str(h["realism"].value), cid(ev)))))
        h["gain_t"].on_update(guard(gains))
        h["gain_r"].on_update(guard(gains))
        h["gain_nominal"].on_click(guard(lambda ev: s.submit(SetGainScale(1.0, 1.0, cid(ev)))))

    def build_fans(self, st: Settings) -> None:
        """(Re)create one switch and one speed slider per fan of the mission."""
        gui, h = self.ctx.server.gui, self.ctx.handles
        for on, speed in self.fan_handles:
            on.remove()
            speed.remove()
        self.fan_handles = []
        with self._fans_folder:
            if "no_fans" not in h:
                h["no_fans"] = gui.add_markdown("This mission has no fans.")
            h["no_fans"].visible = not st.mission.wind.fans
            stable = ENVELOPE["wind.fans.N.speed"].hi if st.mission.envelope else FAN_SPEED_MAX
            for i, fan in enumerate(st.mission.wind.fans):
                on = gui.add_checkbox(f"Fan {i + 1} on", initial_value=fan.enabled)
                speed = gui.add_slider(f"Fan {i + 1} speed [m/s]", min=0.0, max=max(stable, fan.speed), step=0.1,
                                       initial_value=fan.speed, hint=f"the flight envelope's stable range: "
                                                                     f"0 to {stable:g} m/s")

                def cb(ev: Any, i: int = i, on: Any = on, speed: Any = speed) -> None:
                    self.ctx.session.submit(SetFan(i, bool(on.value), speed.value, self.ctx.cid(ev)))

                on.on_update(self.ctx.guard(cb))
                speed.on_update(self.ctx.guard(cb))
                self.fan_handles.append((on, speed))

    def sync(self, st: Settings) -> None:
        """Show the session's fans, noise settings and gain scales."""
        ctx, h, m = self.ctx, self.ctx.handles, st.mission
        for i, fan in enumerate(m.wind.fans):
            if i < len(self.fan_handles):
                ctx.set(self.fan_handles[i][0], fan.enabled)
                ctx.set(self.fan_handles[i][1], float(fan.speed))
        ctx.set(h["rotor_noise"], m.rotor_noise.enabled)
        ctx.set(h["rotor_std"], float(m.rotor_noise.relative_std))
        ctx.set(h["sensor_noise"], m.sensors.enabled)
        ctx.set(h["realism"], m.lab.realism)
        ctx.set(h["gain_t"], float(st.gain_scale[0]))
        ctx.set(h["gain_r"], float(st.gain_scale[1]))
