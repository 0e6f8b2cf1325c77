"""`amc analyze loop`: the eq. 28 correction loop of the flying arm, measured in flight.

The correction `q_cmd <- q_cmd - dt varsigma Delta q` (control/mpc/controller.py) closes a loop
around everything between the joint command and the joint error Delta q = q_meas - q_nom: the
servos (their PD, the firmware's integral, the bus latency), the arm's reaction on the floating
UAV, the autopilot that answers it, and the MPC's own response to the UAV's motion (its reference
is replanned in F_Delta from the UAV pose). No model of that chain is assumed: its plant P, the
joint error per command offset, is measured in flight with the loop open (varsigma = 0) by adding a
multisine offset to one joint's command at a time while everything else flies as the mission says
(4 flights, one per joint, in worker processes). With the loop closed the offset is the
integrator's output, w_k = w_{k-1} - dt varsigma Delta q_k, so the loop transfer is
L = varsigma k P with k(z) = dt z / (z - 1), and the loop goes unstable at the smallest varsigma
for which an eigenvalue of k P (a 4 x 4 matrix at each frequency) reaches -1 / varsigma: its
crossing of the negative real axis (generalised Nyquist).

What it cannot see: the loop's nonlinear parts (rate limits, the UAV's large-angle dynamics) and
anything slower than the window's resolution; what it measures is the small-signal loop around the
mission's hover and pose, which is where the envelope sweep's edge lies.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from amc.control.types import ArmCommand

__all__ = ["LoopResult", "DEFAULT_FREQS", "identify", "loop_margins", "multisine", "format_loop"]

DEFAULT_FREQS = tuple(float(f) for f in np.round(np.r_[np.arange(0.5, 8.0, 0.25), np.arange(8.0, 20.01, 0.5)], 2))
"""Injected frequencies [Hz], 0.5-20 Hz (the servos' ~7 Hz bandwidth and beyond): multiples of
1/window so each lies on one DFT bin."""


def multisine(t: np.ndarray, freqs: Sequence[float], amplitude: float) -> np.ndarray:
    """Sum of cosines at `freqs` [Hz], each of `amplitude` [rad], with Schroeder phases (a low crest
    factor: the peak stays near amplitude * sqrt(2 n))."""
    n = len(freqs)
    out = np.zeros_like(np.asarray(t, float))
    for i, f in enumerate(freqs):
        out += amplitude * np.cos(2.0 * math.pi * f * t - math.pi * i * (i + 1) / n)
    return out


class _Injector:
    """Wraps the flying controller: adds the multisine to one joint's command from `t_start` on and
    logs the joint error the eq. 28 correction would see (measured joints minus the last command,
    which is q_nom when varsigma = 0)."""

    def __init__(self, inner: Any, joint: int, freqs: Sequence[float], amplitude: float, t_start: float) -> None:
        self.inner, self.joint, self.freqs, self.amplitude, self.t_start = inner, joint, freqs, amplitude, t_start
        self.prev: np.ndarray | None = None
        self.rows: list[tuple[float, np.ndarray, float]] = []

    def reset(self, meas: Any, ref: Any) -> None:
        self.inner.reset(meas, ref)
        self.prev = None

    def step(self, meas: Any, ref: Any, forecast: Any) -> ArmCommand:
        cmd = self.inner.step(meas, ref, forecast)
        t = float(meas.t)
        w = float(multisine(np.array([t - self.t_start]), self.freqs, self.amplitude)[0]) if t >= self.t_start else 0.0
        if self.prev is not None:
            self.rows.append((t, np.asarray(meas.q, float) - self.prev, w))
        self.prev = np.asarray(cmd.q, float).copy()
        q = cmd.q.copy()
        q[self.joint] += w
        return ArmCommand(q=q, gripper=cmd.gripper)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


def _fly(job: tuple[str, int, tuple[float, ...], float, float, float, list[str]]) -> dict[str, Any]:
    from amc.console.mission.schema import load_mission, resolve_mission
    from amc.console.run.runner import Runner

    mission, joint, freqs, amplitude, settle, window, overrides = job
    ov = [f"duration={settle + window + 0.01}", "controller.params.varsigma=0.0", "supervisor.enabled=false",
          "envelope=false", *overrides]
    runner = Runner(load_mission(resolve_mission(mission), ov), telemetry="recent")
    inj = _Injector(runner.controller, joint, freqs, amplitude, settle)
    runner.controller = inj
    result = runner.run()
    t = np.array([r[0] for r in inj.rows])
    dq = np.array([r[1] for r in inj.rows])
    w = np.array([r[2] for r in inj.rows])
    return {"status": result.metrics["status"], "reason": result.metrics.get("reason", ""), "t": t, "dq": dq, "w": w}


@dataclass
class LoopResult:
    """The measured plant and what it says about the eq. 28 loop."""

    freqs: np.ndarray
    """[Hz], shape (F,)."""
    P: np.ndarray
    """Joint error per command offset, P[f, i, j] = Delta q_i / w_j [-], complex, shape (F, 4, 4)."""
    dt: float
    critical_varsigma: float
    """The smallest varsigma at which an eigenvalue of the loop crosses -1 [1/s] (inf: none)."""
    critical_hz: float
    """Where it crosses [Hz]."""
    critical_joint: int
    """The joint (0-based) the crossing eigenvector is largest in."""
    lead: float = 0.0
    """The mission's correction lead tau [s] the critical gain is for."""
    plain_varsigma: float = math.inf
    """The critical varsigma of the paper's plain integrator (tau = 0) [1/s]."""
    plain_hz: float = math.nan


def _dft(x: np.ndarray, t: np.ndarray, f: float) -> complex:
    return complex(np.sum(x * np.exp(-2j * math.pi * f * t)))


def loop_margins(freqs: np.ndarray, P: np.ndarray, dt: float, lead: float = 0.0,
                 shaping: np.ndarray | None = None) -> tuple[float, float, int]:
    """(critical varsigma, its frequency [Hz], its joint) of the loop varsigma (k + lead) shaping P:
    `lead` the correction's lead time tau [s] (MPCConfig.correction_lead: the command also gets
    -varsigma tau Delta q), `shaping` (F,) any further filter on Delta q (None: none).

    The characteristic loci (eigenvalues of k P over frequency, paired by nearest neighbour)
    are interpolated linearly where one crosses the negative real axis."""
    z = np.exp(2j * math.pi * freqs * dt)
    k = dt * z / (z - 1.0) + lead
    if shaping is not None:
        k = k * shaping
    G = k[:, None, None] * P
    lam = [np.linalg.eig(G[0])]
    for i in range(1, len(freqs)):
        vals, vecs = np.linalg.eig(G[i])
        prev = lam[-1][0]
        order = []
        for p in prev:                      # pair each locus with its nearest continuation
            free = [j for j in range(len(vals)) if j not in order]
            order.append(min(free, key=lambda j: abs(vals[j] - p)))
        lam.append((vals[order], vecs[:, order]))
    best = (math.inf, math.nan, -1)
    for m in range(P.shape[1]):
        for i in range(len(freqs) - 1):
            a, b = lam[i][0][m], lam[i + 1][0][m]
            if a.imag == 0.0 or np.sign(a.imag) == np.sign(b.imag):
                continue
            s = a.imag / (a.imag - b.imag)
            re = a.real + s * (b.real - a.real)
            if re >= 0.0:
                continue
            vs = -1.0 / re
            if vs < best[0]:
                f = freqs[i] + s * (freqs[i + 1] - freqs[i])
                best = (vs, float(f), int(np.argmax(np.abs(lam[i][1][:, m]))))
    return best


def identify(mission: str = "setpoint", freqs: Sequence[float] = DEFAULT_FREQS, amplitude: float = 0.0015,
             settle: float = 4.0, window: float = 16.0, overrides: Sequence[str] = (), workers: int = 2) -> LoopResult:
    """Fly the 4 open-loop injections of `mission` and return the plant and the loop's margin.
    `freqs` must be multiples of 1 / `window` [Hz]; `amplitude` is each sine's [rad]."""
    from amc.console.studies.trials import in_workers

    freqs = tuple(float(f) for f in freqs)
    jobs = [(mission, j, freqs, amplitude, settle, window, list(overrides)) for j in range(4)]
    runs: list[dict[str, Any]] = [{}] * 4
    for i, r in in_workers(_fly, jobs, workers):
        runs[i] = r
    for j, r in enumerate(runs):
        if r["status"] != "ok":
            raise RuntimeError(f"the joint-{j + 1} injection flight {r['status']}: {r['reason']}")
    F = np.asarray(freqs)
    P = np.zeros((len(F), 4, 4), complex)
    dt = float(np.median(np.diff(runs[0]["t"])))
    for j, r in enumerate(runs):
        sel = (r["t"] >= settle) & (r["t"] < settle + window - 1e-9)
        t = r["t"][sel] - settle
        for fi, f in enumerate(F):
            W = _dft(r["w"][sel], t, f)
            for i in range(4):
                P[fi, i, j] = _dft(r["dq"][sel, i], t, f) / W
    lead = _mission_lead(mission, overrides)
    vs, hz, joint = loop_margins(F, P, dt, lead)
    plain, plain_hz, _ = loop_margins(F, P, dt)
    return LoopResult(F, P, dt, vs, hz, joint, lead, plain, plain_hz)


def _mission_lead(mission: str, overrides: Sequence[str]) -> float:
    """The correction lead [s] the mission's MPC flies with (its params, else MPCConfig's default)."""
    from amc.console.mission.schema import load_mission, resolve_mission
    from amc.control.mpc.controller import MPCConfig

    m = load_mission(resolve_mission(mission), [*overrides, "envelope=false"])
    params = m.controller.params if m.controller.name == "mpc" else {}
    return float(params.get("correction_lead", MPCConfig().correction_lead))


def format_loop(res: LoopResult) -> str:
    """The diagonal of P over frequency and the loop's critical gain, as text."""
    lines = ["  f [Hz]  " + "  ".join(f"|P{j + 1}{j + 1}|  arg[deg]" for j in range(4))]
    for fi, f in enumerate(res.freqs):
        cells = [f"{abs(res.P[fi, j, j]):6.3f} {math.degrees(np.angle(res.P[fi, j, j])):8.1f}" for j in range(4)]
        lines.append(f"  {f:6.2f}  " + "  ".join(cells))
    if res.lead > 0.0:
        plain = (f"{res.plain_varsigma:.1f} 1/s at {res.plain_hz:.2f} Hz" if math.isfinite(res.plain_varsigma)
                 else "no crossing in the measured band")
        lines.append(f"the paper's plain eq. 28 (correction_lead = 0): unstable from varsigma = {plain}")
    if math.isfinite(res.critical_varsigma):
        lines.append(f"eq. 28 loop (correction_lead = {res.lead:g} s): unstable from varsigma = "
                     f"{res.critical_varsigma:.1f} 1/s, at {res.critical_hz:.2f} Hz, mostly joint {res.critical_joint + 1}")
    else:
        lines.append(f"eq. 28 loop (correction_lead = {res.lead:g} s): no crossing of the negative real axis "
                     "in the measured band")
    return "\n".join(lines)
