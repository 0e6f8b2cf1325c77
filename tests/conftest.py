"""Shared fixtures. Tests are hermetic: no network, temporary folders only, loopback ports."""

from __future__ import annotations

import os

import numpy as np
import pytest

from console.mission import Mission, load_mission, resolve_mission


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> None:
    """Keep the workspace cache out of the user's home; share it within one test session."""
    if "AMC_CACHE_DIR" not in os.environ:
        monkeypatch.setenv("AMC_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "amc-cache"))


def mission(name: str, *overrides: str) -> Mission:
    """A shipped mission with `--set`-style overrides."""
    return load_mission(resolve_mission(name), list(overrides))


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)
