"""Identification of the arm's servo position loop, as one would on the bench: the UAV body is
clamped (its free joint removed), each joint in turn gets a small sinusoidal command through the
same servo chain the lab uses (sim/servo.py), and the gain and phase of the measured joint
position against the command give the closed-loop bandwidth (-3 dB). This is the number that
decides the accuracy the whole scheme can reach (issue: 5 / 7 / 10 Hz -> 13.4 / 7.4 / 4.5 mm).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from amc.assets import LAB_XML
from amc.sim.config import ServoConfig
from amc.sim.servo import ServoBus

__all__ = ["ServoResponse", "measure_bandwidth", "clamped_model"]

DEFAULT_POSE = (-0.124, -0.231, 0.046, 0.186)
"""Joint pose of the shipped setpoint mission [rad] (end-effector 0.26 m below the UAV)."""


def clamped_model(path: str = str(LAB_XML)) -> mujoco.MjModel:
    """The lab model with the UAV's free joint removed (body clamped at its MJCF pose)."""
    spec = mujoco.MjSpec.from_file(path)
    body = spec.body("uav")
    for j in list(body.joints):
        spec.delete(j)
    return spec.compile()


@dataclass(frozen=True)
class ServoResponse:
    """Frequency response of each joint's position loop."""

    freqs_hz: np.ndarray
    """Test frequencies [Hz], shape (F,)."""
    gain_db: np.ndarray
    """|q / q_cmd| [dB], shape (4, F)."""
    phase_deg: np.ndarray
    """Phase of q against q_cmd [deg], shape (4, F)."""
    bandwidth_hz: np.ndarray
    """-3 dB frequency per joint [Hz], shape (4,) (NaN if not crossed in the tested range)."""

    def table(self) -> str:
        """A text table of the response and the bandwidths."""
        lines = ["servo position loop (command -> encoder), arm at the setpoint pose, UAV clamped",
                 "f [Hz]  " + "  ".join(f"joint{j + 1} dB/deg " for j in range(4))]
        for i, f in enumerate(self.freqs_hz):
            cells = "  ".join(f"{self.gain_db[j, i]:6.2f}/{self.phase_deg[j, i]:6.1f}" for j in range(4))
            lines.append(f"{f:6.1f}  {cells}")
        bw = ", ".join(f"joint{j + 1} {b:.1f} Hz" for j, b in enumerate(self.bandwidth_hz))
        lines.append(f"-3 dB bandwidth: {bw}")
        return "\n".join(lines)


def _crossing(freqs: np.ndarray, gain_db: np.ndarray, level: float = -3.0) -> float:
    below = np.nonzero(gain_db < level)[0]
    if len(below) == 0:
        return math.nan
    i = int(below[0])
    if i == 0:
        return float(freqs[0])
    f0, f1, g0, g1 = freqs[i - 1], freqs[i], gain_db[i - 1], gain_db[i]
    # interpolate in log-frequency
    x = (level - g0) / (g1 - g0)
    return float(math.exp(math.log(f0) + x * (math.log(f1) - math.log(f0))))


def measure_bandwidth(freqs_hz: tuple[float, ...] = (1, 2, 3, 4, 5, 6, 7, 8, 10, 12, 15, 20),
                      amplitude: float = 0.02, pose: tuple[float, ...] = DEFAULT_POSE,
                      servo: ServoConfig | None = None, control_rate: float = 500.0,
                      cycles: int = 6) -> ServoResponse:
    """Sweep sinusoidal commands of `amplitude` [rad] at each frequency, one joint at a time."""
    servo = servo or ServoConfig()
    m = clamped_model()
    d = mujoco.MjData(m)
    dt = 1.0 / control_rate
    substeps = max(1, round(dt / m.opt.timestep))
    qadr = np.array([m.jnt_qposadr[m.joint(f"joint{i}").id] for i in range(1, 5)])
    acts = np.array([m.actuator(f"servo{i}").id for i in range(1, 5)])
    freqs = np.asarray(freqs_hz, float)
    gain = np.zeros((4, len(freqs)))
    phase = np.zeros((4, len(freqs)))
    q0 = np.asarray(pose, float)
    for j in range(4):
        for i, f in enumerate(freqs):
            mujoco.mj_resetData(m, d)
            d.qpos[qadr] = q0
            d.ctrl[acts] = q0
            mujoco.mj_forward(m, d)
            bus = ServoBus(servo, q0, dt)
            settle = 0.5
            n = int((settle + cycles / f) / dt)
            t = np.arange(n) * dt
            cmd = amplitude * np.sin(2 * math.pi * f * t)
            out = np.zeros(n)
            for k in range(n):
                q_cmd = q0.copy()
                q_cmd[j] += cmd[k]
                d.ctrl[acts] = bus.step(q_cmd, d.qpos[qadr])
                mujoco.mj_step(m, d, substeps)
                out[k] = d.qpos[qadr[j]] - q0[j]
            keep = t >= settle
            # least-squares fit of a sinusoid (plus offset) at f to the response, sample time t + dt
            tt = t[keep] + dt
            basis = np.column_stack([np.sin(2 * math.pi * f * tt), np.cos(2 * math.pi * f * tt), np.ones(keep.sum())])
            a, b, _ = np.linalg.lstsq(basis, out[keep], rcond=None)[0]
            gain[j, i] = 20 * math.log10(math.hypot(a, b) / amplitude)
            phase[j, i] = math.degrees(math.atan2(b, a))
    bw = np.array([_crossing(freqs, gain[j]) for j in range(4)])
    return ServoResponse(freqs, gain, phase, bw)
