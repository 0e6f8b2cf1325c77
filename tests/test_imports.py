"""Every third-party import is declared in pyproject.toml: the package's modules' in `dependencies`
or an extra (`optional-dependencies`), the tests' in `dependencies` or the `test` extra. A package
that arrives only as another one's dependency (zstandard through mcap, Pillow through matplotlib)
could be dropped by it in any release, so an import of it must be our own declaration too.

Import names are mapped to distributions by the installed metadata
(`importlib.metadata.packages_distributions()`: `PIL` -> pillow, `sklearn` -> scikit-learn); an
optional package that is not installed (proxsuite, probed by control/mpc/qp.py) must be declared
under its import name."""

from __future__ import annotations

import ast
import re
import sys
import tomllib
from functools import cache
from importlib.metadata import packages_distributions
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("console", "control", "sim", "assets")
FIRST_PARTY = {"amc", "tests", "conftest", *PACKAGES}


def _normal(name: str) -> str:
    """A distribution name as PEP 503 compares them."""
    return re.sub(r"[-_.]+", "-", name).lower()


def _names(requirements: list[str]) -> set[str]:
    """The distribution names of requirement strings ("numpy>=1.26", "foo[bar]; python_version<'3.12'")."""
    out = set()
    for req in requirements:
        m = re.match(r"\s*([A-Za-z0-9][A-Za-z0-9._-]*)", req)
        assert m, f"pyproject.toml: cannot read the requirement {req!r}"
        out.add(_normal(m.group(1)))
    return out


@cache
def _declared() -> dict[str, set[str]]:
    """Distributions declared for the package code ('package') and for the tests ('tests')."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    base = _names(project.get("dependencies", []))
    extras = project.get("optional-dependencies", {})
    return {"package": base.union(*(_names(v) for v in extras.values())),
            "tests": base | _names(extras.get("test", []))}


def _top_level_imports(path: Path) -> dict[str, int]:
    """Absolute imports of a file, anywhere in it (inside functions too): top-level name -> first line."""
    found: dict[str, int] = {}
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        else:
            continue
        for name in names:
            found.setdefault(name.split(".")[0], node.lineno)
    return found


def _undeclared(files: list[Path], declared: set[str]) -> list[str]:
    dists = packages_distributions()
    problems = []
    for path in files:
        for name, line in sorted(_top_level_imports(path).items()):
            if name in FIRST_PARTY or name in sys.stdlib_module_names or name == "__future__":
                continue
            where = f"{path.relative_to(ROOT)}:{line} imports {name}"
            # an optional package that is not installed here: its import name must be its distribution's
            provided = {_normal(d) for d in dists.get(name, [])} or {_normal(name)}
            if not provided & declared:
                problems.append(f"{where}: from {sorted(provided)}, not declared")
    return problems


def test_the_modules_declare_every_third_party_import() -> None:
    files = [p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))]
    assert len(files) > 50
    problems = _undeclared(files, _declared()["package"])
    assert not problems, "declare these in pyproject.toml's dependencies (or an extra):\n" + "\n".join(problems)


def test_the_tests_declare_every_third_party_import() -> None:
    files = sorted((ROOT / "tests").rglob("*.py"))
    problems = _undeclared(files, _declared()["tests"])
    assert not problems, "declare these in pyproject.toml's dependencies or the test extra:\n" + "\n".join(problems)


@pytest.mark.parametrize(("source", "expected"), [
    ("import numpy as np\nfrom scipy.linalg import blas\n", {"numpy": 1, "scipy": 2}),
    ("def f():\n    import matplotlib.pyplot\n", {"matplotlib": 2}),
    ("from . import sibling\nfrom .x import y\nimport os.path\n", {"os": 3}),
])
def test_the_import_walk_sees_what_python_would_import(tmp_path, source: str, expected: dict[str, int]) -> None:
    """Imports inside functions count, relative imports are the project's own."""
    path = tmp_path / "m.py"
    path.write_text(source)
    assert _top_level_imports(path) == expected


def test_an_undeclared_import_is_reported(tmp_path, monkeypatch) -> None:
    """A module importing an installed package that pyproject does not declare fails the check."""
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    (tmp_path / "m.py").write_text("import numpy\nimport zstandard\nimport not_installed_anywhere\n")
    problems = _undeclared([tmp_path / "m.py"], {"numpy"})
    assert problems == ["m.py:3 imports not_installed_anywhere: from ['not-installed-anywhere'], not declared",
                        "m.py:2 imports zstandard: from ['zstandard'], not declared"]
