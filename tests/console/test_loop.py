"""The eq. 28 loop analysis: its margin computation against closed forms, and one measured loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from amc.console.studies.loop import loop_margins, multisine

DT = 0.002


def _delay_plant(freqs: np.ndarray, d: int, gain: float = 1.0) -> np.ndarray:
    z = np.exp(2j * math.pi * freqs * DT)
    return gain * z[:, None, None] ** -d * np.eye(4)[None]


def test_a_pure_delay_loop_goes_unstable_where_the_closed_form_says():
    # L = varsigma dt z / (z - 1) z^-d: its phase -pi/2 - theta (d - 1/2) reaches -pi at
    # theta = pi / (2 d - 1), where |L| = 1 gives varsigma = 2 sin(theta / 2) / dt
    freqs = np.arange(0.25, 40.0, 0.01)
    for d in (5, 10, 25):
        theta = math.pi / (2 * d - 1)
        vs, hz, _ = loop_margins(freqs, _delay_plant(freqs, d), DT)
        assert vs == pytest.approx(2 * math.sin(theta / 2) / DT, rel=1e-3)
        assert hz == pytest.approx(theta / (2 * math.pi * DT), rel=1e-3)


def test_the_weakest_joint_sets_the_margin_and_is_named():
    freqs = np.arange(0.25, 40.0, 0.01)
    P = _delay_plant(freqs, 10)
    P[:, 2, 2] *= 3.0                 # joint 3 three times as sensitive: a third of the gain
    vs, _, joint = loop_margins(freqs, P, DT)
    theta = math.pi / 19
    assert vs == pytest.approx(2 * math.sin(theta / 2) / DT / 3.0, rel=1e-3)
    assert joint == 2


def test_a_loop_that_never_reaches_minus_180_degrees_has_no_limit():
    freqs = np.arange(0.25, 40.0, 0.25)
    vs, hz, joint = loop_margins(freqs, np.repeat(np.eye(4, dtype=complex)[None], len(freqs), 0), DT)
    assert vs == math.inf and math.isnan(hz) and joint == -1


def test_the_multisine_puts_each_sine_on_its_bin_with_its_amplitude():
    t = np.arange(0, 16.0, DT)
    freqs = (0.5, 1.25, 3.5)
    x = multisine(t, freqs, 0.002)
    spec = np.fft.rfft(x) / len(t) * 2
    f = np.fft.rfftfreq(len(t), DT)
    for fi in freqs:
        assert abs(spec[np.argmin(abs(f - fi))]) == pytest.approx(0.002, rel=1e-9)
    assert np.abs(x).max() < 0.002 * math.sqrt(2 * len(freqs)) * 1.5


@pytest.mark.slow
def test_the_measured_setpoint_loop_has_its_edge_where_the_envelope_sweep_found_it():
    """The envelope sweep flew the paper's plain eq. 28 (no lead) stable at varsigma 12 and into a
    crash at 15, oscillating at 3.5 Hz in the shoulder; the loop measured with the correction open
    predicts the edge between them, at that frequency, in that joint (an 8 s window over 2-5 Hz:
    coarser than the command's). The shipped lead (0.04 s) moves the edge far beyond 20."""
    from amc.console.studies.loop import identify

    res = identify("setpoint", freqs=tuple(np.arange(2.0, 5.01, 0.125)), window=8.0, workers=2)
    assert 10.0 < res.plain_varsigma < 17.0, res.plain_varsigma
    assert 2.8 < res.plain_hz < 4.2, res.plain_hz
    assert res.lead == 0.04 and res.critical_varsigma > 20.0, (res.lead, res.critical_varsigma)
    plain_joint = loop_margins(res.freqs, res.P, res.dt)[2]
    assert plain_joint == 1                     # the shoulder
