"""The MPC's horizon at the predictors' longest forecast, N = 20 (issue #4: "forecasting further
ahead can destabilise the coupled loop; the prototype went unstable at 30 steps"): the shipped
setpoint mission with ESN-RLS, flown at N = 20 and at the default N = 15 on the same seed.

Measured (seed 0, 20 s, metrics from 10 s), EE kappa/mu/sigma [mm]: N = 15 7.99/2.98/1.53,
N = 20 8.09/3.01/1.55 (seeds 1 and 2: mu 3.1 -> 3.2 and 2.4 -> 2.4); mean EE error 3.37 mm over
10-15 s, 2.66 mm over 15-20 s at N = 20. The bounds below leave about 20 % (mu, sigma) and 50 %
(kappa) over N = 15: a loop that starts to ring or drift at N = 20 fails them long before it
diverges, and so does losing the forecast's benefit (N = 20 with predictor 'none': 15.8/4.64/2.69).
"""

from __future__ import annotations

import numpy as np
import pytest

from amc.console.mission.schema import load_mission, resolve_mission
from amc.console.run.runner import Runner

pytestmark = pytest.mark.slow

SECONDS = 20.0
START = 10.0


def fly(horizon: int, seed: int = 0) -> tuple[dict, dict[str, np.ndarray], Runner]:
    """`amc run setpoint --duration 20 --seed S --set controller.params.horizon=N` (predictor esn-rls,
    the mission's), headless."""
    m = load_mission(resolve_mission("setpoint"), [f"duration={SECONDS}", f"seed={seed}", f"metrics.start={START}",
                                                   'controller.name="mpc"', 'predictor.name="esn-rls"',
                                                   f"controller.params.horizon={horizon}"])
    runner = Runner(m)
    result = runner.run()
    return result.metrics, runner.telemetry.trimmed(), runner


@pytest.fixture(scope="module")
def flights() -> dict[int, tuple[dict, dict[str, np.ndarray], Runner]]:
    return {n: fly(n) for n in (15, 20)}


def _ee_err_mm(tel: dict[str, np.ndarray], t0: float, t1: float) -> np.ndarray:
    w = (tel["t"] >= t0) & (tel["t"] <= t1)
    return np.linalg.norm(tel["ee_ref"][w] - tel["ee_pos"][w], axis=1) * 1000.0


def test_the_runs_use_the_horizons_asked_for(flights) -> None:
    for n, (metrics, _, runner) in flights.items():
        assert runner.controller.cfg.horizon == n
        assert metrics["predictor"] == "esn-rls" and metrics["controller"] == "mpc"


def test_n20_flies_the_whole_mission_without_diverging(flights) -> None:
    metrics, tel, _ = flights[20]
    assert metrics["status"] == "ok", metrics.get("reason")
    assert metrics["sim_time_s"] == pytest.approx(SECONDS)
    assert metrics["qp"]["failures"] == 0
    assert np.all(np.isfinite(tel["ee_pos"])) and np.all(np.isfinite(tel["q"]))
    # no slow drift: the last 5 s are no worse than the 5 s before them
    early, late = _ee_err_mm(tel, START, START + 5.0), _ee_err_mm(tel, SECONDS - 5.0, SECONDS)
    assert late.mean() < 1.5 * early.mean(), (early.mean(), late.mean())
    # and the arm still cancels most of the floating base
    assert metrics["ee_mm"]["mu"] < 0.5 * metrics["uav_mm"]["mu"]


def test_n20_tracks_about_as_well_as_n15(flights) -> None:
    ee15, ee20 = flights[15][0]["ee_mm"], flights[20][0]["ee_mm"]
    assert flights[15][0]["status"] == "ok"
    assert ee20["mu"] < 1.2 * ee15["mu"], (ee15, ee20)
    assert ee20["sigma"] < 1.2 * ee15["sigma"], (ee15, ee20)
    assert ee20["kappa"] < 1.5 * ee15["kappa"], (ee15, ee20)
