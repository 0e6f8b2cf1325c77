"""The layout of the README's "Layout" section stays true, measured from the code's own imports:
the package rules, the console's internal direction, no import cycles, no reading or writing of
another module's `_private` names, every package installed under `amc.`, and `amc` whole beside
PyPI's `control` and `console`."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("console", "control", "sim", "assets")
FORBIDDEN = {"amc.control": {"amc.sim", "amc.console"}, "amc.sim": {"amc.control", "amc.console"}}

CONSOLE_ROOMS = ("mission", "run", "record", "live", "web", "studies")
"""The console's rooms. Each may import the console's base modules (its top-level files but the CLI)
and the rooms listed for it, no other."""
MAY_IMPORT = {
    "mission": set(),
    "run": {"mission"},
    "record": {"mission", "run"},
    "live": {"mission", "run", "record"},
    "web": {"mission", "run", "record", "live"},
    "studies": {"mission", "run", "record"},
    "": set(),          # the base modules (kernels, paths, oracle, registry): no room
}


def _modules() -> dict[str, Path]:
    """Every module of the project by its installed name."""
    out = {}
    for pkg in PACKAGES:
        for p in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(p.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out["amc." + ".".join(parts)] = p
    return out


MODULES = _modules()


def _resolve(name: str) -> str | None:
    """The project module an imported name lands in (`amc.x.y.Name` -> `amc.x.y`), or None."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def _imports(module: str) -> set[str]:
    """Project modules this module imports, anywhere in it (inside functions too)."""
    path = MODULES[module]
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1] + ([base] if base else []))
            names = [f"{base}.{a.name}" for a in node.names] + [base]
        else:
            continue
        out |= {m for m in map(_resolve, names) if m and m != module}
    return out


GRAPH = {m: _imports(m) for m in MODULES}


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_dependency_rules(package: str) -> None:
    offenders = {m: sorted(d for d in deps if d.startswith(tuple(FORBIDDEN[package])))
                 for m, deps in GRAPH.items() if m.startswith(package + ".") or m == package}
    offenders = {m: d for m, d in offenders.items() if d}
    assert not offenders, f"{package} must not import {sorted(FORBIDDEN[package])}: {offenders}"


def _room(module: str) -> str | None:
    """The console room of a console module ('' for a base module), None for the CLI or outside."""
    parts = module.split(".")
    if parts[:2] != ["amc", "console"] or module == "amc.console.cli":
        return None
    return parts[2] if len(parts) > 3 or (len(parts) == 3 and parts[2] in CONSOLE_ROOMS) else ""


def test_the_console_rooms_import_in_one_direction() -> None:
    offenders = []
    for m, deps in GRAPH.items():
        room = _room(m)
        if room is None:
            continue
        for d in deps:
            target = _room(d)
            if d == "amc.console.cli" or (target not in (None, "", room) and target not in MAY_IMPORT[room]):
                offenders.append(f"{m} -> {d}")
    assert not offenders, "imports against the console's direction (README, Layout):\n" + "\n".join(sorted(offenders))


def test_the_console_has_the_rooms_of_the_layout() -> None:
    assert {p.name for p in (ROOT / "console").iterdir() if (p / "__init__.py").is_file()} == set(CONSOLE_ROOMS)


def test_no_import_cycles() -> None:
    """Tarjan's strongly connected components of the module graph: every one a single module."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    cycles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in GRAPH[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    sys.setrecursionlimit(10000)
    for v in GRAPH:
        if v not in index:
            visit(v)
    assert not cycles, f"import cycles: {cycles}"


def _own_private_names(tree: ast.AST) -> set[str]:
    """`_names` this module defines: functions, classes, assignments and attributes it assigns."""
    own: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            own.add(node.name)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            own.add(node.id)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store) and \
                isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"):
            own.add(node.attr)
        elif isinstance(node, ast.arg):
            own.add(node.arg)
    return {n for n in own if n.startswith("_")}


PROJECT_PRIVATE = set().union(*(_own_private_names(ast.parse(p.read_text())) for p in MODULES.values()))
"""Every `_name` some project module defines (third-party privates are not this test's business)."""


def _private_uses(path: Path) -> list[str]:
    """Uses of another project module's `_names`: imported by name, or read / written as attributes
    that this module does not define itself."""
    tree = ast.parse(path.read_text())
    own = _own_private_names(tree)
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and _resolve(node.module or ""):
            found += [f"{path.relative_to(ROOT)}:{node.lineno} imports {a.name} from {node.module}"
                      for a in node.names if a.name.startswith("_") and not a.name.startswith("__")]
        elif isinstance(node, ast.Attribute) and node.attr in PROJECT_PRIVATE and node.attr not in own:
            found.append(f"{path.relative_to(ROOT)}:{node.lineno} uses .{node.attr}")
    return found


@pytest.mark.parametrize("package", PACKAGES)
def test_no_module_touches_another_modules_private_names(package: str) -> None:
    """A project `_name` is read or written only in the module that defines it."""
    found = [u for p in sorted((ROOT / package).rglob("*.py")) for u in _private_uses(p)]
    assert not found, "\n".join(found)


def test_every_package_is_installed_under_amc() -> None:
    """Every folder with an __init__.py is listed in pyproject's packages, under `amc.`, and the
    console script is amc's."""
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())
    st = cfg["tool"]["setuptools"]
    listed = set(st["packages"])
    found = {"amc." + ".".join(p.parent.relative_to(ROOT).parts) for pkg in PACKAGES
             for p in (ROOT / pkg).rglob("__init__.py")}
    assert listed == found, f"not listed: {sorted(found - listed)}; listed but absent: {sorted(listed - found)}"
    assert st["package-dir"] == {f"amc.{p}": p for p in PACKAGES}
    assert cfg["project"]["scripts"] == {"amc": "amc.console.cli:main"}


def test_the_packages_resolve_to_this_checkout() -> None:
    """Whether the tests run against the checkout or a non-editable install, each import is this
    project's current code."""
    import hashlib
    import importlib

    for pkg, probe in (("control", "arm/kinematics.py"), ("sim", "lab.py"), ("console", "run/runner.py"),
                       ("assets", "lab.xml")):
        mod = importlib.import_module(f"amc.{pkg}")
        assert mod.__file__ is not None, f"amc.{pkg} resolved to a namespace package: {mod.__path__}"
        installed = Path(mod.__file__).parent / probe
        digest = [hashlib.sha256(p.read_bytes()).hexdigest() for p in (installed, ROOT / pkg / probe)]
        assert digest[0] == digest[1], installed


def test_assets_travel_with_the_package() -> None:
    from amc.assets import LAB_XML, ROBOT_XML, mission_dir

    assert LAB_XML.is_file() and ROBOT_XML.is_file()
    assert {p.stem for p in mission_dir().glob("*.toml")} >= {"hold", "setpoint", "ellipse", "wind", "gain-schedule"}


@pytest.mark.slow
def test_the_wheel_installs_beside_pypis_control_and_console(tmp_path) -> None:
    """PyPI's `control` (python-control) and `console` install top-level packages of those names:
    installed after ours (no dependencies), they must overwrite nothing of amc, and uninstalling
    `control` must leave amc whole. Needs the package registry, as the README's install does."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    wheels = tmp_path / "wheels"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels), str(ROOT)],
                   check=True, env=env, timeout=600, capture_output=True)
    wheel = next(wheels.glob("*.whl"))
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300)
    py = venv / "bin" / "python"
    pip = [str(py), "-m", "pip", "-q", "--disable-pip-version-check"]

    def run(*args: str) -> subprocess.CompletedProcess:
        done = subprocess.run(list(args), capture_output=True, text=True, env=env, timeout=900, cwd=tmp_path)
        assert done.returncode == 0, f"{args}: {done.stdout[-1500:]}\n{done.stderr[-3000:]}"
        return done

    run(*pip, "install", str(wheel))
    site = Path(run(str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])").stdout.strip())
    ours = sorted(p.relative_to(site) for p in (site / "amc").rglob("*") if p.is_file() and "__pycache__" not in p.parts)
    record = next(site.glob("aerial_manipulation_console-*.dist-info")) / "RECORD"
    tops = {ln.split(",")[0].split("/")[0] for ln in record.read_text().splitlines() if ln}
    tops = {t for t in tops if not t.endswith(".dist-info") and not t.startswith("..")}   # ../../bin/amc
    assert tops == {"amc"}, f"our wheel installs at the top level: {sorted(tops)}"
    run(*pip, "install", "--no-deps", "control", "console")
    probe = ("import importlib, pkgutil, amc.console, amc.control, amc.sim, amc.assets\n"
             "for pkg in (amc.console, amc.control, amc.sim):\n"
             "    for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + '.'):\n"
             "        importlib.import_module(m.name)\n"
             "print('ok')")
    assert run(str(py), "-c", probe).stdout.strip() == "ok"
    assert "setpoint" in run(str(venv / "bin" / "amc"), "missions").stdout
    run(*pip, "uninstall", "-y", "control")
    after = sorted(p.relative_to(site) for p in (site / "amc").rglob("*") if p.is_file() and "__pycache__" not in p.parts)
    assert after == ours, f"amc lost files: {sorted(set(ours) - set(after))}"
    assert "setpoint" in run(str(venv / "bin" / "amc"), "missions").stdout
