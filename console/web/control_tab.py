"""The Control tab: the controller and the predictor (switched in flight), the ESN-RLS predictor's
online-learning switch, and the MPC's weights and limits: a form generated from `MPCConfig`'s
fields, types and attribute docstrings, applied as one UpdateMPC."""

from __future__ import annotations

import math
import types
import typing
from dataclasses import fields, replace
from typing import Any

from amc.console.live.commands import SetPredictorFlag, SwitchController, SwitchPredictor, UpdateMPC
from amc.console.live.handover import flyable_predictors
from amc.console.live.views import Settings
from amc.console.mission.describe import field_docs
from amc.console.mission.envelope import ENVELOPE, check_controller_params
from amc.console.mission.schema import MissionError
from amc.console.registry import CONTROLLERS, PREDICTORS
from amc.console.web.context import PanelContext
from amc.control.mpc.controller import MPCConfig
from amc.control.mpc.qp import BACKENDS
from amc.control.validate import ControlConfigError

__all__ = ["ControlTab", "RLS_FLAG", "MPC_LABELS", "field_docs", "optional_float", "mpc_label", "predictor_label"]

MPC_LABELS: dict[str, tuple[str, str]] = {
    "horizon": ("Horizon N", "steps"),
    "track_weight": ("Tracking weight", "1/m^2"),
    "smooth_weight": ("Smoothness weight", "s^4/m^2"),
    "margin_weight": ("Workspace margin weight", "1/m^2"),
    "d0": ("Safe distance to the workspace", "m"),
    "u_max": ("Acceleration bound", "m/s^2"),
    "varsigma": ("Joint correction gain (eq. 28)", "1/s"),
    "correction_lead": ("Joint correction lead", "s"),
    "joint_margin": ("Joint limit margin", "rad"),
    "backend": ("QP solver", ""),
    "refine_factor": ("Refinement factor", "-"),
    "max_refinements": ("Refinements per tick, at most", ""),
    "shortcut": ("Skip the solver when unconstrained", ""),
    "tool_pitch": ("Tool pitch hold (empty: off)", "rad"),
    "tool_pitch_gain": ("Tool pitch rate", "1/s"),
    "lead_steps": ("Reference lead", "steps of 2 ms"),
    "pitch_rate_weight": ("Pitch-rate weight", "-"),
}
"""The MPC's fields in an operator's words: field name -> (human name, unit)."""

NON_CAUSAL = " (non-causal: knows the future, analysis only)"
"""What a non-causal predictor's choice says."""


def short_number(v: float) -> str:
    """A number as an operator types it: 0.05, 15, 1e5, 1e-9."""
    if v != 0 and not 1e-3 <= abs(v) < 1e4:
        m, e = f"{v:.0e}".split("e")
        return f"{m}e{int(e)}"
    return f"{v:g}"


def mpc_label(name: str) -> str:
    """The MPC field's label: human name, unit and the flight envelope's stable range."""
    human, unit = MPC_LABELS.get(name, (name, ""))
    stable = ENVELOPE.get(f"controller.params.{name}")
    unit_s = f" [{unit}]" if unit and unit != "-" else ""
    rng = f" (stable {short_number(stable.lo)} to {short_number(stable.hi)})" if stable is not None else ""
    return f"{human}{unit_s}{rng}"


def predictor_label(name: str) -> str:
    """A predictor's choice in the list: its name, marked when it is not causal."""
    return name + (NON_CAUSAL if not PREDICTORS[name].causal else "")

RLS_FLAG = "rls_enabled"
"""The ESN-RLS predictor's online-learning switch (control/predict/esn.py)."""


def optional_float(tp: Any) -> bool:
    """True for an annotation `float | None`."""
    return typing.get_origin(tp) in (typing.Union, types.UnionType) and set(typing.get_args(tp)) == {float, type(None)}


def _parse_float(name: str, raw: Any, optional: bool) -> float | None:
    """A typed MPC number; empty or 'none' is None (off) where `optional`. Raises ControlConfigError."""
    text = str(raw).strip()
    if optional and (text == "" or text.lower() == "none"):
        return None
    off = ", or empty for off" if optional else ""
    try:
        v = float(text)
    except ValueError:
        raise ControlConfigError(f"mpc.{name}", raw, "must be a number, or empty for off" if optional
                                 else "must be a number (e.g. 1e6)") from None
    if not math.isfinite(v):
        raise ControlConfigError(f"mpc.{name}", raw, f"must be a finite number{off}")
    return v


class ControlTab:
    """Controller, predictor, RLS switch and the MPC form (handles: controller, controller_desc,
    predictor, rls, mpc_apply, show_plan)."""

    def __init__(self, ctx: PanelContext) -> None:
        self.ctx = ctx
        self.mpc_fields: dict[str, Any] = {}
        """The MPC form's field handles by MPCConfig field name."""
        self._mpc_types: dict[str, Any] = {}
        self._mpc_form: Any = None
        self._shown_mpc: Any = None

    def build(self, st: Settings) -> None:
        """Create the tab's controls in the current GUI container."""
        gui, h, ctx = self.ctx.server.gui, self.ctx.handles, self.ctx
        s, guard, cid = ctx.session, ctx.guard, ctx.cid
        h["controller"] = gui.add_dropdown("Controller", list(CONTROLLERS), initial_value=st.controller,
                                           hint="switch in flight: the new one starts from the current measurement")
        h["controller_desc"] = gui.add_markdown(CONTROLLERS[st.controller].description)
        self._flyable = flyable_predictors(st.mission, s.runner.dt)
        self._flyable_for = st.mission.name
        h["predictor"] = gui.add_dropdown("Predictor", self._predictor_options(st.predictor),
                                          initial_value=predictor_label(st.predictor),
                                          hint="UAV motion predictor feeding the MPC's reference transform")
        h["predictor_note"] = gui.add_markdown(self._predictor_note())
        h["rls"] = gui.add_checkbox("Online learning (RLS)",
                                    initial_value=bool(st.predictor_flags.get(RLS_FLAG, False)),
                                    visible=RLS_FLAG in st.predictor_flags)
        h["controller"].on_update(guard(lambda ev: s.submit(SwitchController(h["controller"].value, cid(ev)))))
        h["predictor"].on_update(guard(lambda ev: s.submit(SwitchPredictor(self.predictor_name(h["predictor"].value),
                                                                           cid(ev)))))
        h["rls"].on_update(guard(lambda ev: s.submit(SetPredictorFlag(RLS_FLAG, bool(h["rls"].value), cid(ev)))))
        self._build_mpc_form(st)
        h["show_plan"] = gui.add_checkbox("Show MPC plan and transformed reference", initial_value=True)

    def _build_mpc_form(self, st: Settings) -> None:
        """One field per MPCConfig field, typed after its annotation, hinted by its docstring."""
        gui, h = self.ctx.server.gui, self.ctx.handles
        docs = field_docs(MPCConfig)
        hints = typing.get_type_hints(MPCConfig)
        self._mpc_form = gui.add_form("MPC weights and limits")
        with self._mpc_form:
            gui.add_markdown("Type, then **Apply** (or Enter): the MPC uses them from its next tick. "
                             "Labels give the unit and, where measured, the stable range of the flight envelope.")
            for f in fields(MPCConfig):
                tp = hints[f.name]
                v = getattr(st.mpc, f.name)
                hint = docs.get(f.name, "")[:300] or None
                stable = ENVELOPE.get(f"controller.params.{f.name}")
                if stable is not None:
                    hint = f"Stable range [{stable.lo:g}, {stable.hi:g}] {stable.unit}. " + (hint or "")
                hint = f"({f.name}) {hint or ''}"
                label = mpc_label(f.name)
                if tp is bool:
                    hd = gui.add_checkbox(label, initial_value=bool(v), hint=hint)
                elif f.name == "backend":
                    hd = gui.add_dropdown(label, list(BACKENDS), initial_value=str(v), hint=hint)
                elif tp is int:
                    hd = gui.add_number(label, initial_value=int(v), step=1, hint=hint)
                elif tp is float:   # text: weights span 1e-9 .. 1e14, typed as 1e6
                    hd = gui.add_text(label, initial_value=f"{v:g}", hint=hint)
                elif optional_float(tp):   # empty: off
                    hd = gui.add_text(label, initial_value="" if v is None else f"{v:g}",
                                      hint=(hint or "") + " (empty: off)")
                else:
                    hd = gui.add_text(label, initial_value=str(v), hint=hint)
                self.mpc_fields[f.name] = hd
                self._mpc_types[f.name] = tp
            h["mpc_apply"] = gui.add_button("Apply MPC settings")
        self._mpc_form.on_submit(self.ctx.guard(self._mpc_apply))
        h["mpc_apply"].on_click(self.ctx.guard(self._mpc_apply))
        self._shown_mpc = st.mpc

    def _predictor_options(self, current: str) -> list[str]:
        """The predictors that can fly now (and the one flying), labelled."""
        names = [n for n, why in self._flyable.items() if not why or n == current]
        return [predictor_label(n) for n in names]

    def _predictor_note(self) -> str:
        """Which predictors the list leaves out, and why."""
        out = [n for n, why in self._flyable.items() if why]
        if not out:
            return ""
        return (f"Not offered: {', '.join(out)} (each needs a fitted model file: `amc experiments` writes "
                "`OUT/models/NAME.npz`; fly it with `predictor.params.model_path` in the mission).")

    @staticmethod
    def predictor_name(label: str) -> str:
        """The predictor name of a choice in the list (its label without the marks)."""
        return str(label).split(" (", 1)[0]

    def mpc_value(self, name: str) -> Any:
        """The typed value of MPC field `name`, converted to the field's type. Raises
        ControlConfigError naming the field."""
        tp, raw = self._mpc_types[name], self.mpc_fields[name].value
        if tp is float or optional_float(tp):
            return _parse_float(name, raw, optional=tp is not float)
        if tp is int:
            if isinstance(raw, bool) or not isinstance(raw, (int, float)) or not math.isfinite(raw) or raw != int(raw):
                raise ControlConfigError(f"mpc.{name}", raw, "must be an integer")
            return int(raw)
        if tp is bool:
            return bool(raw)
        return str(raw)

    def _mpc_apply(self, ev: Any) -> None:
        """Validate every MPC field and send the changed ones as one UpdateMPC."""
        cur = self.ctx.session.settings.mpc
        changes = {}
        for name in self.mpc_fields:
            v = self.mpc_value(name)
            if v != getattr(cur, name):
                changes[name] = v
        replace(cur, **changes)   # validate here: ControlConfigError names the field and its range
        if self.ctx.session.settings.mission.envelope:
            refused = check_controller_params("mpc", changes)
            if refused is not None:
                raise MissionError(*refused)
        if changes:
            self.ctx.session.submit(UpdateMPC(tuple(changes.items()), self.ctx.cid(ev)))
        self.ctx.form_done(self._mpc_form)

    def forget(self) -> None:
        """Show the session's MPC settings at the next sync, over what is typed in the form."""
        self._shown_mpc = None

    def sync(self, st: Settings) -> None:
        """Show the session's controller, predictor, RLS switch and (when they changed) MPC settings."""
        ctx, h = self.ctx, self.ctx.handles
        ctx.set(h["controller"], st.controller)
        h["controller_desc"].content = CONTROLLERS[st.controller].description
        if st.mission.name != self._flyable_for:      # another mission: other parameters, maybe a model file
            self._flyable = flyable_predictors(st.mission, ctx.session.runner.dt)
            self._flyable_for = st.mission.name
            h["predictor_note"].content = self._predictor_note()
        options = self._predictor_options(st.predictor)
        if list(h["predictor"].options) != options:
            h["predictor"].options = options
        ctx.set(h["predictor"], predictor_label(st.predictor))
        h["rls"].visible = RLS_FLAG in st.predictor_flags
        if RLS_FLAG in st.predictor_flags:
            ctx.set(h["rls"], bool(st.predictor_flags[RLS_FLAG]))
        if st.mpc != self._shown_mpc:     # not on every change: a user may be typing in the form
            self._shown_mpc = st.mpc
            for name, hd in self.mpc_fields.items():
                v = getattr(st.mpc, name)
                ctx.set(hd, f"{v:g}" if isinstance(v, float) else ("" if v is None else v))
