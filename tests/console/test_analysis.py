"""Section III analyses: cached workspace computation and the error amplification of eq. (7)."""

from __future__ import annotations

import numpy as np
import pytest

import amc.console.mission.workspace as workspace_module
import amc.console.studies.analysis as analysis
from amc.assets import ROBOT_XML
from amc.console.mission.workspace import cache_dir, compute_workspace, workspace_summary
from amc.console.studies.analysis import PAPER_AMPLIFICATION_CM, AnalysisError, amplification, write_amplification_plot
from amc.control.arm.workspace import D0, SETPOINT, distance_to_border, operating_points
from tests.figure_checks import check_figure


@pytest.fixture(scope="module")
def amp() -> analysis.AmplificationResult:
    return amplification(n=5000, seed=0)


# ----------------------------------------------------------------------------- amplification


def test_amplification_sign_structure_and_size(amp: analysis.AmplificationResult) -> None:
    r = amp.range_cm()
    assert np.all(r[:, 0] < 0.0) and np.all(r[:, 1] > 0.0)
    # symmetric-ish: the two sides within 20 % of each other
    assert np.all(np.abs(r[:, 0] + r[:, 1]) < 0.2 * (r[:, 1] - r[:, 0]) / 2)
    # a few cm, well beyond the 3 cm position error alone, and y (yaw and roll) the largest
    assert np.all(np.abs(r) > 3.0) and np.all(np.abs(r) < 10.0)
    assert r[1, 1] > r[2, 1] > r[0, 1]


def test_amplification_is_near_the_papers_ranges(amp: analysis.AmplificationResult) -> None:
    # the worst corner of the error box, and the samples inside it, against paper Section III-C
    np.testing.assert_allclose(amp.corner_range_cm(), PAPER_AMPLIFICATION_CM, atol=0.6)
    np.testing.assert_allclose(amp.range_cm(), PAPER_AMPLIFICATION_CM, atol=0.8)
    assert np.all(np.abs(amp.range_cm()) <= np.abs(amp.corner_range_cm()) + 1e-9)


def test_amplification_against_a_first_order_model() -> None:
    # small errors: dp_e = dp + dtheta x r (r: end-effector from P_b), in the paper's z-down axes
    res = amplification(n=200, seed=1, pos_range=0.001, att_range_deg=0.2)
    r_flu = np.array([0.384, 0.0, -0.235])  # q = 0: T_0 in F_Delta, shifted and flipped to FLU
    lin = res.pos_offsets + np.cross(res.att_offsets, r_flu)  # small (roll, pitch, yaw) about x, y, z
    np.testing.assert_allclose(res.deviation, lin * np.array([1.0, -1.0, -1.0]), atol=2e-5)


def test_no_error_no_deviation() -> None:
    res = amplification(n=10, seed=0, pos_range=0.0, att_range_deg=0.0)
    np.testing.assert_allclose(res.deviation, 0.0, atol=1e-15)


def test_amplification_is_seeded() -> None:
    a, b = amplification(n=50, seed=3), amplification(n=50, seed=3)
    np.testing.assert_array_equal(a.deviation, b.deviation)
    assert not np.array_equal(a.deviation, amplification(n=50, seed=4).deviation)


def test_amplification_table(amp: analysis.AmplificationResult) -> None:
    text = amp.table()
    assert "+-3 cm and +-5 deg" in text
    assert "paper" in text and "5000 samples" in text
    rows = [line.split() for line in text.splitlines() if line.strip()[:2] in ("x ", "y ", "z ")]
    assert [row[0] for row in rows] == ["x", "y", "z"]
    assert rows[1][-1] == "-8.0..+8.1"


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"n": 0}, "n = 0: must be an integer in [1, 1000000]"),
    ({"pos_range": -0.01}, "pos_range = -0.01: must be in [0, 0.5] m"),
    ({"att_range_deg": 90.0}, "att_range_deg = 90.0: must be in [0, 45] deg"),
    ({"q": np.array([0.0, 3.0, 0.0, 0.0])}, "q = [0.0, 3.0, 0.0, 0.0]: must be 4 joint positions within"),
])
def test_amplification_validation(kwargs: dict, message: str) -> None:
    with pytest.raises(AnalysisError) as exc:
        amplification(**kwargs)
    assert str(exc.value).startswith(message)


def test_amplification_plot(tmp_path, amp: analysis.AmplificationResult) -> None:
    files = write_amplification_plot(amp, tmp_path / "plots" / "amplification.png")
    assert files == (tmp_path / "plots" / "amplification.png", tmp_path / "plots" / "amplification.svg")
    texts = check_figure(files[0], "x [cm]", "y [cm]", "z [cm]", "x-y plane", "sampled range",
                         "paper's range (Sec. III-C)")
    assert "worst corner" in texts
    # a path without a suffix gets both (`--out plot` wrote a PNG named `plot`)
    assert write_amplification_plot(amp, tmp_path / "plot")[1] == tmp_path / "plot.svg"


# ----------------------------------------------------------------------------- workspace


def test_cache_dir_follows_the_environment(monkeypatch, tmp_path) -> None:
    monkeypatch.setenv("AMC_CACHE_DIR", str(tmp_path / "amc"))
    assert cache_dir() == tmp_path / "amc"
    monkeypatch.delenv("AMC_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_dir() == tmp_path / "xdg" / "amc"


@pytest.fixture(scope="module")
def cached(tmp_path_factory) -> tuple:
    folder = tmp_path_factory.mktemp("amc-cache")
    return folder, compute_workspace(n=20000, seed=0, cache=folder)


def test_compute_workspace(cached: tuple) -> None:
    folder, ws = cached
    assert len(list(folder.glob("workspace-*.npz"))) == 1
    assert ws.n_samples == 20000
    assert 13000 < ws.points.shape[0] < 15500  # about 71 % feasible (the paper: about 60 %)
    assert np.all(distance_to_border(ws.region, operating_points()) >= D0 - 1e-12)
    assert ws.params["n"] == 20000 and ws.params["seed"] == 0


def test_compute_workspace_reads_the_cache(monkeypatch, tmp_path, cached: tuple) -> None:
    folder, ws = cached
    monkeypatch.setenv("AMC_CACHE_DIR", str(folder))

    def no_sampling(*args, **kwargs):
        raise AssertionError("sampled although a cached workspace exists")

    monkeypatch.setattr(workspace_module.ReachSampler, "sample", no_sampling)
    again = compute_workspace(n=20000, seed=0)
    assert again.key == ws.key
    np.testing.assert_array_equal(again.region.b, ws.region.b)
    # other parameters, a refresh or another model file mean sampling again
    with pytest.raises(AssertionError, match="sampled although"):
        compute_workspace(n=20000, seed=1)
    with pytest.raises(AssertionError, match="sampled although"):
        compute_workspace(n=20000, seed=0, refresh=True)
    edited = tmp_path / "robot.xml"
    edited.write_bytes(ROBOT_XML.read_bytes() + b"<!-- edited -->\n")
    with pytest.raises(AssertionError, match="sampled although"):
        compute_workspace(n=20000, seed=0, model_path=edited)


def test_workspace_summary(cached: tuple) -> None:
    ws = cached[1]
    text = workspace_summary(ws)
    assert f"samples 20000, feasible {ws.points.shape[0]}" in text
    assert text.count("\n  [") == ws.region.A.shape[0]
    assert ws.region.contains(SETPOINT, margin=D0)
