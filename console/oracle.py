"""'oracle': the true future of the UAV pose, for analysis only (non-causal).

Each tick it clones the whole simulated lab (MuJoCo data, autopilot, servo bus, sensors and every
noise generator, so the clone draws the same noise the real future will) and rolls the clone
forward n ticks with the arm command held at the last one sent. The forecast is therefore exact
when the command does not change over the horizon (e.g. the 'hold' controller) and otherwise
misses only the effect of the commands still to come.

It lives in console/ because it needs the simulator (control/ never imports sim/); the console's
predictor registry (amc.console.registry) adds it to control's, with causal=False. It must be
attached to the runner whose lab it clones:

    from amc.console.oracle import attach_oracle
    runner = Runner(mission)
    attach_oracle(runner)          # replaces runner.predictor, sets runner.predictor_name
    runner.run()

A runner built with predictor 'oracle' gets an unattached oracle; `attach_oracle(runner)` (or
`runner.predictor.attach(runner)`) connects it. It costs about n simulation ticks per tick.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from amc.control.frames import quat_to_mat
from amc.control.predict.base import MAX_HORIZON, PredictorContext, PredictorInfo, forecast_origin
from amc.control.types import Forecast, Measurement
from amc.sim.lab import Lab

__all__ = ["ORACLE", "OracleConfig", "OraclePredictor", "attach_oracle"]


@dataclass(frozen=True)
class OracleConfig:
    """No parameters."""


class OraclePredictor:
    """The simulator's own future over the horizon (module docstring)."""

    name = "oracle"
    causal = False

    def __init__(self, cfg: OracleConfig, ctx: PredictorContext) -> None:
        self.dt = ctx.dt
        self.runner: Any = None
        """The runner whose lab is cloned (an amc.console.run.runner.Runner)."""
        self._twin: Lab | None = None
        self._meas: Measurement | None = None
        self.rollouts = 0

    def attach(self, runner: Any) -> None:
        """Clone this runner's lab on every forecast."""
        self.runner = runner
        self._twin = None

    def reset(self, meas: Measurement) -> None:
        self._meas = meas

    def update(self, meas: Measurement) -> None:
        self._meas = meas

    def forecast(self, n: int) -> Forecast:
        m = forecast_origin(self._meas, n, MAX_HORIZON, "")
        if self.runner is None:
            raise RuntimeError("the 'oracle' predictor is not attached to a runner: call "
                               "amc.console.oracle.attach_oracle(runner) after building the Runner")
        runner = self.runner
        lab = runner.lab
        last = getattr(runner, "last_command", None)
        q_cmd = np.array(last.q if last is not None else lab.servo_target, float)
        grip = float(last.gripper) if last is not None else 0.02
        if self._twin is None:
            self._twin = lab.clone()
        else:
            self._twin.copy_state_from(lab)
        twin = self._twin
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


def attach_oracle(runner: Any) -> OraclePredictor:
    """Make the runner forecast with the oracle on its own lab (replaces runner.predictor)."""
    pred = runner.predictor if isinstance(runner.predictor, OraclePredictor) else \
        OraclePredictor(OracleConfig(), PredictorContext(dt=runner.dt))
    pred.attach(runner)
    runner.predictor = pred
    runner.predictor_name = "oracle"
    return pred


ORACLE = PredictorInfo("oracle", "the simulator's true future (analysis only, non-causal)", OracleConfig,
                       OraclePredictor, causal=False)
"""The oracle's registry entry (amc.console.registry adds it to control's predictors)."""
