"""'oracle': the true future of the UAV pose, for analysis only (non-causal).

Each tick it clones the whole simulated lab (MuJoCo data, autopilot, servo bus, sensors and every
noise generator, so the clone draws the same noise the real future will) and rolls the clone
forward n ticks with the arm command held at the last one sent. The forecast is therefore exact
when the command does not change over the horizon (e.g. the 'hold' controller) and otherwise
misses only the effect of the commands still to come.

It lives in console/ because it needs the simulator; importing this module adds it to
control.predictors.PREDICTORS with causal=False (control/ never imports it). It must be attached
to the runner whose lab it clones:

    from console.oracle import attach_oracle
    runner = Runner(mission)
    attach_oracle(runner)          # replaces runner.predictor, sets runner.predictor_name
    runner.run()

A runner built with predictor 'oracle' gets an unattached oracle; `attach_oracle(runner)` (or
`runner.predictor.attach(runner)`) connects it. It costs about n simulation ticks per tick.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from control.frames import quat_to_mat
from control.predictors import MAX_HORIZON, PREDICTORS, PredictorContext, PredictorInfo
from control.types import ControlConfigError, Forecast, Measurement
from sim.lab import Lab

if TYPE_CHECKING:
    from console.runner import Runner

__all__ = ["OracleConfig", "OraclePredictor", "attach_oracle", "clone_lab", "LabMirror"]


_SHARED = frozenset({"model", "idx", "cfg", "nominal", "dt"})
"""Lab attributes that never change after construction: shared with the clone."""
_VIEWS = frozenset({"data", "_badqacc", "_gyro", "_accel", "_fingers"})
"""MjData and views into it: copied with mj_copyData and re-bound."""


def _bind_views(twin: Lab) -> None:
    d, idx = twin.data, twin.idx
    twin._badqacc = d.warning[int(mujoco.mjtWarning.mjWARN_BADQACC)]
    twin._gyro = d.sensordata[idx.gyro_adr: idx.gyro_adr + 3]
    twin._accel = d.sensordata[idx.accel_adr: idx.accel_adr + 3]
    twin._fingers = d.qpos[idx.qpos_fingers[0]: idx.qpos_fingers[0] + 2]


def clone_lab(lab: Lab) -> Lab:
    """An independent copy of the lab's whole state (sharing only the immutable MjModel)."""
    twin: Lab = copy.deepcopy(lab, {id(lab.model): lab.model})
    _bind_views(twin)
    return twin


class LabMirror:
    """A persistent clone brought back to a lab's current state by `sync` (MuJoCo state by
    mj_copyData, the rest of the lab's state, noise generators included, by deep copy)."""

    def __init__(self, lab: Lab) -> None:
        self.twin = clone_lab(lab)

    def sync(self, lab: Lab) -> Lab:
        twin = self.twin
        mujoco.mj_copyData(twin.data, lab.model, lab.data)
        memo = {id(lab.model): lab.model}
        for k, v in lab.__dict__.items():
            if k not in _SHARED and k not in _VIEWS:
                setattr(twin, k, copy.deepcopy(v, memo))
        _bind_views(twin)
        return twin


@dataclass(frozen=True)
class OracleConfig:
    """No parameters."""


class OraclePredictor:
    """The simulator's own future over the horizon (module docstring)."""

    name = "oracle"
    causal = False

    def __init__(self, cfg: OracleConfig, ctx: PredictorContext) -> None:
        self.dt = ctx.dt
        self.runner: "Runner | None" = None
        self._mirror: LabMirror | None = None
        self._meas: Measurement | None = None
        self.rollouts = 0

    def attach(self, runner: "Runner") -> None:
        """Clone this runner's lab on every forecast."""
        self.runner = runner
        self._mirror = None

    def reset(self, meas: Measurement) -> None:
        self._meas = meas

    def update(self, meas: Measurement) -> None:
        self._meas = meas

    def forecast(self, n: int) -> Forecast:
        m = self._meas
        if m is None:
            raise RuntimeError("forecast before the first update")
        if self.runner is None:
            raise RuntimeError("the 'oracle' predictor is not attached to a runner: call "
                               "console.oracle.attach_oracle(runner) after building the Runner")
        if not 1 <= n <= MAX_HORIZON:
            raise ControlConfigError("forecast n", n, f"must be in [1, {MAX_HORIZON}]")
        runner = self.runner
        lab = runner.lab
        last = getattr(runner, "last_command", None)
        q_cmd = np.array(last.q if last is not None else lab.servo_target, float)
        grip = float(last.gripper) if last is not None else 0.02
        if self._mirror is None:
            self._mirror = LabMirror(lab)
        twin = self._mirror.sync(lab)
        pos = np.empty((n, 3))
        rot = np.empty((n, 3, 3))
        for i in range(n):
            twin.step(q_cmd, grip)
            pos[i] = twin.uav_pos
            rot[i] = quat_to_mat(twin.uav_quat)
        self.rollouts += 1
        return Forecast(t0=m.t, dt=self.dt, pos=pos, rot=rot)

    def stats(self) -> dict[str, Any]:
        return {"oracle": {"rollouts": self.rollouts}}


def attach_oracle(runner: "Runner") -> OraclePredictor:
    """Make the runner forecast with the oracle on its own lab (replaces runner.predictor)."""
    pred = runner.predictor if isinstance(runner.predictor, OraclePredictor) else \
        OraclePredictor(OracleConfig(), PredictorContext(dt=runner.dt))
    pred.attach(runner)
    runner.predictor = pred
    runner.predictor_name = "oracle"
    return pred


PREDICTORS["oracle"] = PredictorInfo("oracle", "the simulator's true future (analysis only, non-causal; "
                                     "attach with console.oracle.attach_oracle)", OracleConfig, OraclePredictor,
                                     causal=False)
