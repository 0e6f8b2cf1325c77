"""The layout of ARCHITECTURE.md stays true: sim/ and control/ never import each other or
console/, and the generic package names resolve to this project's packages."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FORBIDDEN = {"control": {"sim", "console"}, "sim": {"control", "console"}}


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module.split(".")[0])
    return out


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_dependency_rules(package: str) -> None:
    offenders = {str(p.relative_to(ROOT)): sorted(_imports(p) & FORBIDDEN[package])
                 for p in (ROOT / package).rglob("*.py") if _imports(p) & FORBIDDEN[package]}
    assert not offenders, f"{package}/ must not import {sorted(FORBIDDEN[package])}: {offenders}"


def test_generic_package_names_resolve_to_ours() -> None:
    """`sim` and `control` are common names (PyPI has a `control`): whether the tests run against
    the checkout or a non-editable install, each import must be this project's current code."""
    import assets
    import console
    import control
    import sim

    for mod, probe in ((control, "kinematics.py"), (sim, "lab.py"), (console, "runner.py"), (assets, "lab.xml")):
        assert mod.__file__ is not None, f"{mod.__name__} resolved to a namespace package: {mod.__path__}"
        installed = Path(mod.__file__).parent / probe
        assert installed.read_bytes() == (ROOT / mod.__name__ / probe).read_bytes(), installed


def test_assets_travel_with_the_package() -> None:
    from assets import LAB_XML, ROBOT_XML, mission_dir

    assert LAB_XML.is_file() and ROBOT_XML.is_file()
    assert {p.stem for p in mission_dir().glob("*.toml")} >= {"hold", "setpoint", "ellipse", "wind", "gain-schedule"}
