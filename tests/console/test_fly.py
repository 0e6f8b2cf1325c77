"""Short missions flown end to end (integration): the controllers' ordering of Table VI, the MPC
cancelling the floating base, joint limits, and the error amplification of the uncompensated arm.
Same seeds for every controller."""

from __future__ import annotations

import numpy as np
import pytest

from amc.console.mission.schema import load_mission, resolve_mission
from amc.console.run.runner import Runner, RunResult
from amc.control.arm.kinematics import ARM

pytestmark = pytest.mark.slow


def fly_mission(mission: str, controller: str, seconds: float, seed: int) -> RunResult:
    """A shipped mission flown headless for `seconds`, metrics from 10 s."""
    m = load_mission(resolve_mission(mission), [f"duration={seconds}", f"seed={seed}", "metrics.start=10",
                                                 f'controller.name="{controller}"'])
    return Runner(m).run()


def _metrics(job: tuple[str, str]) -> dict:
    return fly_mission(*job, seconds=30.0, seed=0).metrics


@pytest.fixture(scope="module")
def table() -> dict[tuple[str, str], dict]:
    """Eight 30 s flights, on every core (the executor's workers: the same bits as in one process)."""
    from amc.console.studies.executor import LocalExecutor

    jobs = [(mission, controller) for mission in ("setpoint", "ellipse")
            for controller in ("mpc", "baseline1", "baseline2", "hold")]
    with LocalExecutor() as ex:
        return {jobs[i]: metrics for i, metrics in ex.map(_metrics, jobs)}


@pytest.mark.parametrize("mission", ["setpoint", "ellipse"])
def test_mpc_beats_both_baselines_and_baseline2_beats_baseline1(table, mission: str) -> None:
    mpc, b1, b2 = (table[mission, c]["ee_mm"] for c in ("mpc", "baseline1", "baseline2"))
    for key in ("kappa", "mu"):
        assert mpc[key] < b1[key] and mpc[key] < b2[key], (key, mpc, b1, b2)
    assert mpc["sigma"] < b1["sigma"]
    assert b2["mu"] < b1["mu"]


@pytest.mark.parametrize("mission", ["setpoint", "ellipse"])
def test_the_mpc_cancels_the_floating_base(table, mission: str) -> None:
    m = table[mission, "mpc"]
    assert m["status"] == "ok"
    assert m["ee_mm"]["mu"] < 0.5 * m["uav_mm"]["mu"]
    assert m["qp"]["failures"] == 0


def test_the_uncompensated_arm_amplifies_the_uav_error(table) -> None:
    m = table["setpoint", "hold"]
    assert m["ee_mm"]["mu"] > m["uav_mm"]["mu"]


def test_joint_limits_are_never_exceeded_in_60_s() -> None:
    result = fly_mission("ellipse", "mpc", seconds=60.0, seed=1)
    q = result.telemetry.trimmed()["q"]
    assert result.ok
    assert np.all(q >= ARM.q_min - 1e-6) and np.all(q <= ARM.q_max + 1e-6)
