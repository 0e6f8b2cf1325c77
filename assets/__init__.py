"""Shipped assets: MJCF models, missions (TOML) and the default pre-trained predictor.

They travel inside the installed package, so a non-editable install finds them too.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = ["asset_path", "campaign_dir", "mission_dir", "LAB_XML", "ROBOT_XML"]

_ROOT = Path(str(resources.files(__name__)))

LAB_XML = _ROOT / "lab.xml"
ROBOT_XML = _ROOT / "aerial_manipulator.xml"


def asset_path(name: str) -> Path:
    """Absolute path of a shipped asset file by its file name."""
    return _ROOT / name


def mission_dir() -> Path:
    """Folder holding the shipped mission TOML files."""
    return _ROOT / "missions"


def campaign_dir() -> Path:
    """Folder holding the shipped campaign files (TOML) and their JSON Schema."""
    return _ROOT / "campaigns"
