"""The handler of each console command (`HANDLERS`, by command type).

A handler runs on the simulation thread between two control ticks, when the session drains its
queue (console/live/session.py); it changes the session through the session's simulation-thread
methods (`load`, `tick`, `publish`, `notify`, `set_mission`, the recording's start and stop) and
leaves what a command changes in the run to the module that owns it: targets.py (targets, the
peg-in-hole task's objects), handover.py (controller and predictor switches, the MPC retune) and
disturbances.py (fans, noise). A handler raises a ValueError naming the field, the value and the
allowed range for input it refuses; the session reports it to whoever sent the command.
"""

from __future__ import annotations

from typing import Any, Callable

from amc.console.live.commands import (
    AskForControls,
    CommandError,
    GoBack,
    LoadMission,
    Pause,
    Refusal,
    ReleaseControls,
    Reset,
    ResumeArm,
    SetFan,
    SetGainScale,
    SetPredictorFlag,
    SetRealism,
    SetRecording,
    SetRotorNoise,
    SetSensorNoise,
    SetSpeed,
    SetTarget,
    Start,
    Step,
    SwitchController,
    SwitchPredictor,
    TakeControls,
    UpdateMPC,
)
from amc.console.live.disturbances import set_fan, set_rotor_noise, set_sensor_noise
from amc.console.live.handover import (
    apply_mpc_config,
    mpc_config_with,
    mpc_params,
    predictor_flags,
    switch_controller,
    switch_predictor,
)
from amc.console.live.targets import PEG_TARGETS, move_task_object, place_target, targets
from amc.console.mission.envelope import check_controller_params, check_fan_speed, check_field, check_gain_scale
from amc.console.mission.schema import MissionError
from amc.control.reference.sequencer import PegInHoleRef
from amc.control.reference.trajectories import SetpointRef

__all__ = ["ENDED", "HANDLERS"]

ENDED = ("finished", "aborted", "error")
"""Session states in which the run is over (Start begins it again)."""


def edits_text(s: Any, limit: int = 8) -> str:
    """The operator's edits of the mission file in words (`controller.name baseline1, ...`), or ''."""
    diff = s.edits()
    if not diff:
        return ""
    shown = [f"{k} {_value(new)}" for k, (_, new) in list(diff.items())[:limit]]
    more = f" and {len(diff) - limit} more" if len(diff) > limit else ""
    return ", ".join(shown) + more


def _value(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    return "off" if v is None else str(v)


def _start(s: Any, cmd: Start) -> None:
    if s.state in ENDED:
        s.load(s.mission)
        edits = edits_text(s)
        s.notify("info", "Restarted", f"{s.mission.name} from t = 0 "
                 + (f"with your edits: {edits}" if edits else "as the mission file (no edits)"))
    if s.state != "running":
        s.pacer.rtf_samples.clear()      # the real-time factor measures flying time, not the pause before
    s.state = "running"


def _go_back(s: Any, cmd: GoBack) -> None:
    s.go_back(cmd.t)


def _pause(s: Any, cmd: Pause) -> None:
    if s.state == "running":
        s.state = "paused"


def _step(s: Any, cmd: Step) -> None:
    if s.state == "running":
        s.state = "paused"
    for _ in range(cmd.ticks):
        if s.state != "paused" or not s.tick():
            break
    s.publish(force=True)


def _reset(s: Any, cmd: Reset) -> None:
    if cmd.as_file:
        dropped = edits_text(s)
        s.load(s.mission_file)
        s.notify("info", "Reset as the mission file", f"{s.mission.name} at t = 0, paused"
                 + (f"; edits dropped: {dropped}" if dropped else " (there were no edits)"), cmd.client)
    else:
        s.load(s.mission)
        edits = edits_text(s)
        s.notify("info", "Reset as edited", f"{s.mission.name} at t = 0, paused"
                 + (f", with your edits: {edits}" if edits else " (no edits: as the mission file)"), cmd.client)


def _resume_arm(s: Any, cmd: ResumeArm) -> None:
    sup = s.runner.supervisor
    if sup.mode != "hold":
        raise CommandError("resume", sup.mode, "the supervisor is not holding the arm (nothing to resume)")
    sup.resume()


def _speed(s: Any, cmd: SetSpeed) -> None:
    s.pacer.speed = cmd.factor


def _realism(s: Any, cmd: SetRealism) -> None:
    from dataclasses import replace

    if cmd.profile == s.mission.lab.realism:
        return
    s.load(replace(s.mission, lab=replace(s.mission.lab, realism=cmd.profile)))
    edits = edits_text(s)
    what = ("the ideal lab (clean sensors, rigid arm, exact timing)" if cmd.profile == "ideal" else
            "the paper's lab (mocap latency and losses, vibration, servo stiffness, backlash, bracket bending)")
    s.notify("info", f"Lab realism: {cmd.profile}", f"{s.mission.name} at t = 0, paused, in {what}"
             + (f", with your edits: {edits}" if edits else ""), cmd.client)


def _load_mission(s: Any, cmd: LoadMission) -> None:
    s.mission_file = cmd.mission
    s.load(cmd.mission)
    s.notify("info", "Mission loaded", f"{cmd.mission.name}: {cmd.mission.description}"[:300])


def _predictor_flag(s: Any, cmd: SetPredictorFlag) -> None:
    r = s.runner
    pred = getattr(r.predictor, "inner", r.predictor)
    if cmd.name not in predictor_flags(pred):
        raise CommandError("predictor flag", cmd.name, f"predictor {r.predictor_name} has no such switch")
    setattr(pred, cmd.name, bool(cmd.value))


def _recording(s: Any, cmd: SetRecording) -> None:
    if cmd.on and s.state in ENDED:
        # the run is over: a folder now would hold the ended run's tail; record the next run instead
        s.record_next = True
        s.notify("info", "Recording armed", "the run is over: the recording starts with the next run "
                 "(press Start or Reset)", cmd.client)
    elif cmd.on:
        s.start_recording()
    else:
        s.record_next = False
        s.stop_recording()


def _within_envelope(s: Any, refused: tuple[str, Any, str] | None) -> None:
    """Raise the envelope's refusal (field, value, allowed) unless the mission flies beyond it on
    purpose (`envelope = false`)."""
    if refused is not None and s.mission.envelope:
        raise MissionError(*refused)


def _gain_scale(s: Any, cmd: SetGainScale) -> None:
    _within_envelope(s, check_gain_scale(cmd.translational, cmd.rotational))
    s.runner.lab.set_gain_scale(cmd.translational, cmd.rotational)
    s.gain_scale = (cmd.translational, cmd.rotational)


def _where(p: Any) -> str:
    return "[" + ", ".join(f"{float(v):.3f}" for v in p) + "] m"


def _target(s: Any, cmd: SetTarget) -> None:
    if isinstance(s.mission.reference, PegInHoleRef):
        try:
            _task_object(s, cmd)
        except ValueError as exc:
            if cmd.dragging:
                return      # the object stays at the drag's last accepted point; the drag's end says where
            name = PEG_TARGETS[cmd.index] if 0 <= cmd.index < len(PEG_TARGETS) else "target"
            now = targets(s.mission)[cmd.index] if 0 <= cmd.index < len(PEG_TARGETS) else None
            allowed = getattr(exc, "allowed", str(exc)).replace("; not moved", "")
            stays = f"; the {name} stays at {_where(now)}" if now is not None else ""
            raise Refusal(f"{name} at {_where(cmd.position)}: {allowed}{stays}", f"reference.{name}",
                          cmd.position) from exc
        return
    old = targets(s.mission)
    new, clamped = place_target(s.mission, s.region, cmd.index, cmd.position)
    s.set_mission(new)
    s.runner.set_trajectory(new.reference.build())
    if clamped:
        got = targets(new)[cmd.index]
        whole = cmd.index == 0 and len(old) == 1 and not isinstance(new.reference, SetpointRef)
        s.notify("warning", "Target kept in the workspace",
                 f"{[round(v, 3) for v in cmd.position]} m is outside the arm's safe workspace at nominal "
                 f"hover{' (the whole ellipse must fit)' if whole else ''}; "
                 f"clamped to {[round(v, 3) for v in got]} m", cmd.client)


def _task_object(s: Any, cmd: SetTarget) -> None:
    """Move the peg-in-hole task's pick or hole and its object (targets.move_task_object)."""
    new = move_task_object(s.runner, s.mission, s.region, cmd.index, cmd.position, s.state in ENDED)
    s.set_mission(new)
    s.runner.set_trajectory(new.reference.build())   # the runner feeds the new sequencer from the next tick
    s.layout += 1
    s.publish(force=True)


def _switch_controller(s: Any, cmd: SwitchController) -> None:
    params = mpc_params(s.mpc_config) if cmd.name == "mpc" else s.controller_params.get(cmd.name, {})
    before = s.runner.controller_name
    s.set_mission(switch_controller(s.runner, s.mission, cmd.name, params))
    if cmd.name != before:
        s.mark(f"controller {cmd.name}")


def _switch_predictor(s: Any, cmd: SwitchPredictor) -> None:
    before = s.runner.predictor_name
    s.set_mission(switch_predictor(s.runner, s.mission, cmd.name))
    if cmd.name != before:
        s.mark(f"predictor {cmd.name}")


def _update_mpc(s: Any, cmd: UpdateMPC) -> None:
    cfg = mpc_config_with(s.mpc_config, dict(cmd.changes))
    _within_envelope(s, check_controller_params("mpc", dict(cmd.changes)))
    s.mpc_config = cfg
    s.set_mission(apply_mpc_config(s.runner, s.mission, s.mpc_config))


def _fan(s: Any, cmd: SetFan) -> None:
    known = 0 <= cmd.index < len(s.mission.wind.fans)      # an unknown fan: set_fan names it
    if known:
        _within_envelope(s, check_fan_speed(cmd.index, cmd.speed))
    was = s.mission.wind.fans[cmd.index].enabled if known else None
    s.set_mission(set_fan(s.runner, s.mission, cmd))
    if was is not None and was != cmd.enabled:
        s.mark(f"fan {cmd.index + 1} {'on' if cmd.enabled else 'off'}")


def _rotor_noise(s: Any, cmd: SetRotorNoise) -> None:
    _within_envelope(s, check_field("rotor_noise.relative_std", cmd.relative_std))
    s.set_mission(set_rotor_noise(s.runner, s.mission, cmd))


def _sensor_noise(s: Any, cmd: SetSensorNoise) -> None:
    s.set_mission(set_sensor_noise(s.runner, s.mission, cmd))


def _pilot_changed(s: Any, text: str, cmd: Any) -> None:
    if text:
        s.notify("info", "Controls", text + ("; the others watch" if s.pilot.holder is not None else ""))


def _take(s: Any, cmd: TakeControls) -> None:
    if cmd.client is None:
        raise CommandError("client", None, "only a browser can hold the controls")
    _pilot_changed(s, s.pilot.take(cmd.client), cmd)


def _release(s: Any, cmd: ReleaseControls) -> None:
    _pilot_changed(s, s.pilot.release(cmd.client, cmd.reason), cmd)


def _ask(s: Any, cmd: AskForControls) -> None:
    if cmd.client is None:
        raise CommandError("client", None, "only a browser can ask for the controls")
    holder = s.pilot.holder
    text = s.pilot.ask(cmd.client)
    if holder is None or holder == cmd.client:
        _pilot_changed(s, text, cmd)
    else:
        s.notify("info", "Controls asked for", f"{text}: press Release the controls to hand them over", holder)
        s.notify("info", "Controls asked for", f"asked client {holder}; you get them when it releases them",
                 cmd.client)


HANDLERS: dict[type, Callable[[Any, Any], None]] = {
    Start: _start, Pause: _pause, Step: _step, Reset: _reset, ResumeArm: _resume_arm, SetSpeed: _speed, LoadMission: _load_mission,
    SetTarget: _target, SwitchController: _switch_controller, SwitchPredictor: _switch_predictor,
    SetPredictorFlag: _predictor_flag, UpdateMPC: _update_mpc, SetFan: _fan, SetRotorNoise: _rotor_noise,
    SetSensorNoise: _sensor_noise, SetRecording: _recording, SetGainScale: _gain_scale, SetRealism: _realism,
    TakeControls: _take, ReleaseControls: _release, AskForControls: _ask, GoBack: _go_back,
}
"""The handler of each command type: handler(session, command), on the simulation thread."""
